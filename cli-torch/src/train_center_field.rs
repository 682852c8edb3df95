//! `foundobj train-center-field`: trains the centre field on `foundobj synth objects` samples.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use foundobj_cli::commands::train_center_field::{Args, Head};
use foundobj_models::center_field::train::{SampleSet, TrainParams, Trainer};
use foundobj_models::center_field::{CenterField, CenterFieldConfig, FieldHead};
use foundobj_models::device::ResolveDevice;
use indicatif::{ProgressBar, ProgressStyle};

fn save(
    tr: &Trainer,
    out: &Path,
    args: &Args,
    elapsed: f64,
    last: Option<f64>,
) -> anyhow::Result<()> {
    tr.save(out)
        .with_context(|| format!("writing checkpoint {}", out.display()))?;
    let summary = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "seed": args.seed,
        "step": tr.step(),
        "data": args.data,
        "init_from": args.init_from,
        "config": tr.net.config(),
        "train": tr.params,
        "elapsed_s": elapsed,
        "last_loss": last,
    });
    let path = out.with_extension("json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Runs `foundobj train-center-field`.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.batch_size > 0, "--batch-size must be at least 1");
    anyhow::ensure!(args.max_points > 0, "--max-points must be at least 1");
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.elastic_probability),
        "--elastic-probability {} is not in [0, 1]",
        args.elastic_probability
    );
    anyhow::ensure!(
        (0.0..1.0).contains(&args.ema_decay),
        "--ema-decay {} is not in [0, 1)",
        args.ema_decay
    );
    anyhow::ensure!(args.threads > 0, "--threads must be at least 1");
    tch::set_num_threads(args.threads);
    let device = args.device.resolve()?;
    let samples = SampleSet::open(&args.data)?;
    let params = TrainParams {
        lr: args.lr,
        batch_size: args.batch_size,
        max_points: args.max_points,
        augment: foundobj_models::center_field::augment::AugmentParams {
            elastic_probability: args.elastic_probability,
            ..Default::default()
        },
        ema_decay: args.ema_decay,
        ..TrainParams::default()
    };
    let mut tr = if args.resume {
        Trainer::resume(&args.out, params, device)
            .with_context(|| format!("resuming from {}", args.out.display()))?
    } else {
        let mut config = CenterFieldConfig::preset(&args.config)?;
        if let Some(head) = args.head {
            config.head = match head {
                Head::Offset => FieldHead::Offset,
                Head::GatedCentre => FieldHead::GatedCentre,
            };
        }
        if let Some(n) = args.attention_blocks {
            config.attention_blocks = n;
        }
        if let Some(n) = args.middle_blocks {
            config.middle_blocks = n;
        }
        if let Some(g) = args.grid {
            config.grid = g;
        }
        let mut net = CenterField::new(config, args.seed, device)?;
        if let Some(init) = &args.init_from {
            let kept = net
                .init_from(init)
                .with_context(|| format!("initialising from {}", init.display()))?;
            eprintln!(
                "initialised from {}; {} tensors keep their fresh values: {}",
                init.display(),
                kept.len(),
                kept.join(", ")
            );
        }
        Trainer::new(net, params)?
    };
    let metrics = args
        .metrics
        .clone()
        .unwrap_or_else(|| args.out.with_extension("metrics.csv"));
    let fresh = !args.resume || !metrics.exists();
    let mut csv = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&metrics)
        .with_context(|| format!("opening {}", metrics.display()))?;
    if fresh {
        writeln!(csv, "step,loss,fg,bg,grad_norm,elapsed_s")?;
    }
    eprintln!(
        "training {} samples in {} scenes, {} parameters, from step {}",
        samples.len(),
        samples.num_scenes(),
        tr.net
            .var_store()
            .variables()
            .values()
            .map(|t| t.numel())
            .sum::<usize>(),
        tr.step()
    );
    let bar = ProgressBar::new(args.steps).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {elapsed} eta {eta} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("train-center-field");
    bar.set_position(tr.step());
    let start = std::time::Instant::now();
    let mut last = None;
    while tr.step() < args.steps {
        let (batch, mut rng) = samples.batch(args.seed, tr.step(), args.batch_size)?;
        let m = tr.train_step(&batch, &mut rng);
        anyhow::ensure!(
            m.loss.is_finite(),
            "loss became {} at step {}",
            m.loss,
            tr.step()
        );
        last = Some(m.loss);
        let elapsed = start.elapsed().as_secs_f64();
        writeln!(
            csv,
            "{},{:.6},{:.6},{:.6},{:.6},{:.1}",
            tr.step(),
            m.loss,
            m.fg,
            m.bg,
            m.grad_norm,
            elapsed
        )?;
        bar.set_position(tr.step());
        bar.set_message(format!(
            "loss {:.4} (fg {:.4}, bg {:.4})",
            m.loss, m.fg, m.bg
        ));
        if tr.step() % args.checkpoint_every == 0 {
            csv.flush()?;
            save(&tr, &args.out, &args, elapsed, last)?;
        }
    }
    bar.finish_and_clear();
    save(&tr, &args.out, &args, start.elapsed().as_secs_f64(), last)?;
    eprintln!(
        "wrote {} at step {} (last loss {:?})",
        args.out.display(),
        tr.step(),
        last
    );
    Ok(())
}
