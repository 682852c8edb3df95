//! `foundobj center-field verify|eval`: runs the geometric verification on PLY candidates, or
//! measures its pass rate per sample kind on `foundobj synth objects` samples.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use foundobj_cli::commands::center_field::{Command, Common, EvalArgs, VerifyArgs};
use foundobj_core::ply::read_ply;
use foundobj_core::synth::objects::{SampleKind, list_samples, read_sample};
use foundobj_models::center_field::verify::verify_known_field;
use foundobj_models::center_field::{CenterField, VerifyParams, default_checkpoint};
use foundobj_models::device::ResolveDevice;

/// Runs `foundobj center-field …`.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Verify(args) => verify(args),
        Command::Eval(args) => eval(args),
    }
}

fn verify_params(common: &Common) -> anyhow::Result<VerifyParams> {
    let params = VerifyParams {
        batch_size: common.batch_size,
        min_samples_fraction: common.min_samples_fraction,
        min_moved_share: common.min_moved_share,
        ..VerifyParams::default()
    };
    params.validate().context(
        "bad verification flags (--batch-size, --min-samples-fraction, --min-moved-share)",
    )?;
    Ok(params)
}

fn load(common: &Common) -> anyhow::Result<(CenterField, VerifyParams)> {
    anyhow::ensure!(common.threads > 0, "--threads must be at least 1");
    let params = verify_params(common)?;
    tch::set_num_threads(common.threads);
    let path = common.checkpoint.clone().unwrap_or_else(default_checkpoint);
    let net = CenterField::load(&path, common.device.resolve()?)
        .with_context(|| format!("loading centre field {}", path.display()))?;
    Ok((net, params))
}

fn verify(args: VerifyArgs) -> anyhow::Result<()> {
    let (net, params) = load(&args.common)?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&args.ply_dir)
        .with_context(|| format!("reading {}", args.ply_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ply")))
        .collect();
    files.sort();
    anyhow::ensure!(
        !files.is_empty(),
        "no *.ply files in {}",
        args.ply_dir.display()
    );
    let clouds = files
        .iter()
        .map(|f| {
            read_ply(f)
                .map(|m| m.vertices)
                .with_context(|| format!("reading {}", f.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let refs: Vec<&[[f32; 3]]> = clouds.iter().map(Vec::as_slice).collect();
    let results = net.verify_batch_with(&refs, &params).map_err(|e| match e {
        foundobj_models::center_field::CenterFieldError::Candidate { index, problem } => {
            anyhow::anyhow!("{}: {problem}", files[index].display())
        }
        other => other.into(),
    })?;
    if args.json {
        let rows: Vec<VerifyRow> = files
            .iter()
            .zip(&results)
            .map(|(f, v)| VerifyRow {
                file: file_name(f),
                pass: v.pass,
                fraction: v.fraction,
                clusters: v.clusters,
                points: v.points,
                moved_share: v.moved_share,
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:<40} {:>5} {:>8} {:>8} {:>7} {:>11}",
            "file", "pass", "fraction", "clusters", "points", "moved share"
        );
        for (f, v) in files.iter().zip(&results) {
            println!(
                "{:<40} {:>5} {:>8.3} {:>8} {:>7} {:>11.3}",
                file_name(f),
                v.pass,
                v.fraction,
                v.clusters,
                v.points,
                v.moved_share
            );
        }
    }
    Ok(())
}

/// One line of `verify --json`, fields in the documented order.
#[derive(serde::Serialize)]
struct VerifyRow {
    file: String,
    pass: bool,
    fraction: f32,
    clusters: usize,
    points: usize,
    moved_share: f32,
}

fn file_name(f: &Path) -> String {
    f.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Counts of one sample kind.
#[derive(Default, serde::Serialize)]
struct KindRow {
    samples: usize,
    passed: usize,
    correct: usize,
    /// Samples whose own training target (a perfect field) passes.
    oracle_passed: usize,
    /// Samples whose verdict equals the perfect field's.
    agrees: usize,
}

impl KindRow {
    /// Counts one sample of `kind` whose verdict is `pass` and whose perfect field's is
    /// `perfect`.
    fn add(&mut self, kind: SampleKind, pass: bool, perfect: bool) {
        self.samples += 1;
        self.passed += usize::from(pass);
        self.correct += usize::from(pass == kind.expected_pass());
        self.oracle_passed += usize::from(perfect);
        self.agrees += usize::from(pass == perfect);
    }
}

fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let (net, params) = if args.oracle {
        (None, verify_params(&args.common)?)
    } else {
        let (net, params) = load(&args.common)?;
        (Some(net), params)
    };
    let files =
        list_samples(&args.data).with_context(|| format!("listing {}", args.data.display()))?;
    anyhow::ensure!(
        !files.is_empty(),
        "no samples under {}",
        args.data.display()
    );
    let mut rows: BTreeMap<SampleKind, KindRow> = BTreeMap::new();
    let mut classes: BTreeMap<(SampleKind, String), KindRow> = BTreeMap::new();
    let mut overlaps: BTreeMap<(SampleKind, String), KindRow> = BTreeMap::new();
    let start = std::time::Instant::now();
    for chunk in files.chunks(64) {
        let mut samples = chunk
            .iter()
            .map(|f| read_sample(f).with_context(|| format!("reading {}", f.display())))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if let Some(max) = args.max_points {
            samples.retain(|s| s.points.len() < max);
        }
        let results = match &net {
            Some(net) => {
                let refs: Vec<&[[f32; 3]]> = samples.iter().map(|s| s.points.as_slice()).collect();
                net.verify_batch_with(&refs, &params)?
            }
            None => samples
                .iter()
                .map(|s| verify_known_field(&s.points, &s.targets(), &params))
                .collect::<Result<_, _>>()?,
        };
        for (s, v) in samples.iter().zip(results) {
            let perfect = verify_known_field(&s.points, &s.targets(), &params)?.pass;
            rows.entry(s.kind).or_default().add(s.kind, v.pass, perfect);
            if args.by_class {
                classes
                    .entry((s.kind, s.class.clone()))
                    .or_default()
                    .add(s.kind, v.pass, perfect);
            }
            if args.by_overlap {
                overlaps
                    .entry((s.kind, overlap_bin(s.main_overlap)))
                    .or_default()
                    .add(s.kind, v.pass, perfect);
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    anyhow::ensure!(
        !rows.is_empty(),
        "no sample under {} has fewer than --max-points points",
        args.data.display()
    );
    if args.json {
        let table: BTreeMap<&str, serde_json::Value> = rows
            .iter()
            .map(|(k, r)| {
                let mut entry = serde_json::json!({
                    "samples": r.samples,
                    "expected": if k.expected_pass() { "pass" } else { "fail" },
                    "pass_rate": r.passed as f64 / r.samples as f64,
                    "accuracy": r.correct as f64 / r.samples as f64,
                    "oracle_pass_rate": r.oracle_passed as f64 / r.samples as f64,
                    "oracle_agreement": r.agrees as f64 / r.samples as f64,
                });
                if args.by_class {
                    entry["by_class"] = breakdown_json(&classes, *k);
                }
                if args.by_overlap {
                    entry["by_overlap"] = breakdown_json(&overlaps, *k);
                }
                (k.name(), entry)
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&table)?);
    } else {
        println!(
            "{:<10} {:>8} {:>9} {:>10} {:>9} {:>12} {:>15}",
            "kind",
            "samples",
            "expected",
            "pass rate",
            "accuracy",
            "oracle pass",
            "agrees w/ oracle"
        );
        let pct = |a: usize, n: usize| 100.0 * a as f64 / n as f64;
        for (k, r) in &rows {
            println!(
                "{:<10} {:>8} {:>9} {:>9.1}% {:>8.1}% {:>11.1}% {:>15.1}%",
                k.name(),
                r.samples,
                if k.expected_pass() { "pass" } else { "fail" },
                pct(r.passed, r.samples),
                pct(r.correct, r.samples),
                pct(r.oracle_passed, r.samples),
                pct(r.agrees, r.samples)
            );
        }
        let (n, c, o, a) = rows.values().fold((0, 0, 0, 0), |t, r| {
            (
                t.0 + r.samples,
                t.1 + r.correct,
                t.2 + r.oracle_passed,
                t.3 + r.agrees,
            )
        });
        println!(
            "{:<10} {:>8} {:>9} {:>10} {:>8.1}% {:>11.1}% {:>15.1}%",
            "all",
            n,
            "",
            "",
            pct(c, n),
            pct(o, n),
            pct(a, n)
        );
        if args.by_class {
            print_breakdown("class (accuracy)", &rows, &classes);
        }
        if args.by_overlap {
            print_breakdown("overlap (acc.)", &rows, &overlaps);
        }
    }
    let verified: usize = rows.values().map(|r| r.samples).sum();
    eprintln!(
        "verified {verified} of {} samples in {elapsed:.1} s",
        files.len()
    );
    Ok(())
}

/// Upper edges of the `--by-overlap` bins below the last, `[0.8, 1]`.
const OVERLAP_EDGES: [f32; 7] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8];

/// The `--by-overlap` bin of a sample's main-object overlap, named so that bins sort in order.
fn overlap_bin(overlap: Option<f32>) -> String {
    let Some(o) = overlap else {
        return "unrecorded".into();
    };
    let mut lo = 0.0;
    for hi in OVERLAP_EDGES {
        if o < hi {
            return format!("[{lo:.1}, {hi:.1})");
        }
        lo = hi;
    }
    format!("[{lo:.1}, 1]")
}

/// One kind's groups (a class, an overlap bin) as `{group: {samples, accuracy}}`.
fn breakdown_json(
    groups: &BTreeMap<(SampleKind, String), KindRow>,
    kind: SampleKind,
) -> serde_json::Value {
    let map: serde_json::Map<String, serde_json::Value> = groups
        .iter()
        .filter(|((k, _), _)| *k == kind)
        .map(|((_, group), c)| {
            let value = serde_json::json!({
                "samples": c.samples,
                "accuracy": c.correct as f64 / c.samples as f64,
            });
            (group.clone(), value)
        })
        .collect();
    map.into()
}

/// The accuracy of every group (rows: a class, an overlap bin) in every kind (columns), with
/// its sample count.
fn print_breakdown(
    title: &str,
    rows: &BTreeMap<SampleKind, KindRow>,
    groups: &BTreeMap<(SampleKind, String), KindRow>,
) {
    let names: std::collections::BTreeSet<&str> = groups.keys().map(|(_, c)| c.as_str()).collect();
    println!();
    print!("{title:<16}");
    for k in rows.keys() {
        print!(" {:>14}", k.name());
    }
    println!();
    for name in names {
        print!("{name:<16}");
        for k in rows.keys() {
            match groups.get(&(*k, name.to_string())) {
                Some(c) => {
                    let cell = format!(
                        "{:.1}% ({})",
                        100.0 * c.correct as f64 / c.samples as f64,
                        c.samples
                    );
                    print!(" {cell:>14}");
                }
                None => print!(" {:>14}", "-"),
            }
        }
        println!();
    }
}
