//! The centre-field trainer: the loss goes down on a fixed sample, and a resumed run
//! continues exactly where the saved one stopped.

use foundobj_models::center_field::augment::AugmentParams;
use foundobj_models::center_field::train::{TrainParams, TrainSample, Trainer, ema_path};
use foundobj_models::center_field::{CenterField, CenterFieldConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Device;

fn config() -> CenterFieldConfig {
    CenterFieldConfig {
        grid: 8,
        channels: vec![8, 16],
        width: 32,
        heads: 2,
        attention_blocks: 1,
        ..CenterFieldConfig::small()
    }
}

/// An "object" (a shell around (0.3, 0, 0)) on a background slab.
fn sample() -> TrainSample {
    let mut points = Vec::new();
    let mut labels = Vec::new();
    for i in 0..200 {
        let a = i as f32 * 0.31;
        let b = i as f32 * 0.17;
        points.push([
            0.3 + 0.2 * a.cos() * b.sin(),
            0.2 * a.sin() * b.sin(),
            0.2 * b.cos(),
        ]);
        labels.push(1);
    }
    for i in 0..150 {
        points.push([
            -0.5 + (i % 15) as f32 * 0.05,
            -0.3 + (i / 15) as f32 * 0.06,
            -0.3,
        ]);
        labels.push(0);
    }
    TrainSample {
        points,
        labels,
        centres: vec![[0.3, 0.0, 0.0]],
    }
}

fn params() -> TrainParams {
    TrainParams {
        lr: 3e-3,
        batch_size: 2,
        max_points: 256,
        augment: AugmentParams {
            elastic_probability: 0.5,
            ..AugmentParams::default()
        },
        ..TrainParams::default()
    }
}

fn rng(step: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(100 + step)
}

#[test]
fn loss_decreases_on_a_fixed_sample() {
    tch::set_num_threads(1);
    let net = CenterField::new(config(), 1, Device::Cpu).unwrap();
    let fixed = TrainParams {
        augment: AugmentParams {
            tilt: 0.0,
            jitter: 0.0,
            elastic_probability: 0.0,
            ..AugmentParams::default()
        },
        ..params()
    };
    let mut tr = Trainer::new(net, fixed).unwrap();
    let batch = vec![sample(), sample()];
    let first: f64 = (0..5)
        .map(|s| tr.train_step(&batch, &mut rng(s)).loss)
        .sum::<f64>()
        / 5.0;
    for s in 5..60 {
        tr.train_step(&batch, &mut rng(s));
    }
    let last: f64 = (60..65)
        .map(|s| tr.train_step(&batch, &mut rng(s)).loss)
        .sum::<f64>()
        / 5.0;
    assert_eq!(tr.step(), 65);
    eprintln!("loss {first:.4} → {last:.4}");
    assert!(last < 0.75 * first, "loss {first:.4} → {last:.4}");
}

#[test]
fn resume_continues_exactly() {
    tch::set_num_threads(1);
    let batch = vec![sample(), sample()];
    // Both runs start from the same saved weights (libtorch's generator is process-wide, so
    // two constructions in parallel tests need not draw the same numbers).
    let dir = tempfile::tempdir().unwrap();
    let init = dir.path().join("init.safetensors");
    CenterField::new(config(), 2, Device::Cpu)
        .unwrap()
        .save(&init)
        .unwrap();
    let mut straight =
        Trainer::new(CenterField::load(&init, Device::Cpu).unwrap(), params()).unwrap();
    for s in 0..5 {
        straight.train_step(&batch, &mut rng(s));
    }
    let mut first = Trainer::new(CenterField::load(&init, Device::Cpu).unwrap(), params()).unwrap();
    for s in 0..3 {
        first.train_step(&batch, &mut rng(s));
    }
    let path = dir.path().join("cf.safetensors");
    first.save(&path).unwrap();
    let mut resumed = Trainer::resume(&path, params(), Device::Cpu).unwrap();
    assert_eq!(resumed.step(), 3);
    for s in 3..5 {
        resumed.train_step(&batch, &mut rng(s));
    }
    let a = straight.net.var_store().variables();
    let b = resumed.net.var_store().variables();
    for (name, t) in &a {
        let d = f64::try_from((t - &b[name]).abs().max()).unwrap();
        assert!(d < 1e-6, "{name} differs by {d} after resuming");
    }
    assert!(ema_path(&path).exists(), "the moving average was not saved");
    let a = straight.ema.as_ref().unwrap().var_store().variables();
    let b = resumed.ema.as_ref().unwrap().var_store().variables();
    for (name, t) in &a {
        let d = f64::try_from((t - &b[name]).abs().max()).unwrap();
        assert!(d < 1e-6, "average of {name} differs by {d} after resuming");
    }
}

#[test]
fn moving_average_follows_the_weights() {
    tch::set_num_threads(1);
    let batch = vec![sample(), sample()];
    let net = CenterField::new(config(), 3, Device::Cpu).unwrap();
    let start = net.duplicate().unwrap();
    let half = TrainParams {
        ema_decay: 0.5,
        ..params()
    };
    let mut tr = Trainer::new(net, half).unwrap();
    tr.train_step(&batch, &mut rng(0));
    let (w, init) = (
        tr.net.var_store().variables(),
        start.var_store().variables(),
    );
    let ema = tr.ema.as_ref().unwrap().var_store().variables();
    let mut moved = 0;
    for (name, avg) in &ema {
        let want = (&init[name] + &w[name]) * 0.5;
        let d = f64::try_from((avg - want).abs().max()).unwrap();
        assert!(d < 1e-6, "average of {name} is off by {d}");
        moved += usize::from(f64::try_from((&w[name] - &init[name]).abs().max()).unwrap() > 0.0);
    }
    assert!(moved > 0, "the step changed no weight");
    let off = TrainParams {
        ema_decay: 0.0,
        ..params()
    };
    let tr = Trainer::new(CenterField::new(config(), 3, Device::Cpu).unwrap(), off).unwrap();
    assert!(tr.ema.is_none());
}
