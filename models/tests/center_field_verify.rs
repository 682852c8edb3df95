//! The centre-field verification API: shapes, checkpoints, the gate/DBSCAN rule, batching.

use foundobj_models::center_field::verify::{normalise, verdict};
use foundobj_models::center_field::{
    CenterField, CenterFieldConfig, CenterFieldError, FieldHead, VerifyParams,
};
use tch::{Device, Kind, Tensor};

fn tiny() -> CenterFieldConfig {
    CenterFieldConfig {
        grid: 8,
        channels: vec![4, 8],
        width: 16,
        heads: 2,
        attention_blocks: 1,
        ..CenterFieldConfig::small()
    }
}

/// A blob of `n` points around `c` with radius `r` (deterministic).
fn blob(c: [f32; 3], r: f32, n: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            let t = i as f32 * 0.618_034;
            let u = (i as f32 * 0.414_213_5).fract();
            let v = (i as f32 * 0.732_050_8).fract();
            [
                c[0] + r * (t.fract() - 0.5),
                c[1] + r * (u - 0.5),
                c[2] + r * (v - 0.5),
            ]
        })
        .collect()
}

#[test]
fn presets_validate_and_full_has_the_reference_latent() {
    let full = CenterFieldConfig::full();
    full.validate().unwrap();
    assert_eq!(full.latent_side(), 8);
    assert_eq!(full.latent_channels(), 512);
    assert_eq!(full.fourier_dim(), 39);
    CenterFieldConfig::small().validate().unwrap();
    assert!(CenterFieldConfig::preset("huge").is_err());
    let bad = CenterFieldConfig {
        grid: 10,
        ..CenterFieldConfig::small()
    };
    assert!(matches!(bad.validate(), Err(CenterFieldError::Config(_))));
}

#[test]
fn forward_shapes_and_save_load_round_trip() {
    let net = CenterField::new(tiny(), 3, Device::Cpu).unwrap();
    let occ = Tensor::rand([2, 1, 8, 8, 8], (tch::Kind::Float, Device::Cpu)).round();
    let q = Tensor::rand([2, 37, 3], (tch::Kind::Float, Device::Cpu)) - 0.5;
    let latent = net.encode(&occ);
    assert_eq!(latent.size(), vec![2, 8, 4, 4, 4]);
    let out = tch::no_grad(|| net.forward(&occ, &q));
    assert_eq!(out.size(), vec![2, 37, 3]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cf.safetensors");
    net.save(&path).unwrap();
    let back = CenterField::load(&path, Device::Cpu).unwrap();
    assert_eq!(back.config(), net.config());
    let again = tch::no_grad(|| back.forward(&occ, &q));
    assert_eq!(f64::try_from((out - again).abs().max()).unwrap(), 0.0);
    // A different seed gives different weights (the zero-initialised head hides them in c).
    let other = CenterField::new(tiny(), 4, Device::Cpu).unwrap();
    let diff = tch::no_grad(|| other.encode(&occ) - back.encode(&occ));
    assert!(f64::try_from(diff.abs().max()).unwrap() > 0.0);
}

#[test]
fn a_checkpoint_whose_configuration_has_an_unknown_field_is_refused_by_name() {
    // A checkpoint from another build (say one with an extra input channel) must not load
    // under a configuration that ignores the field and then fails on a tensor shape.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cf.safetensors");
    let mut config = serde_json::to_value(tiny()).unwrap();
    config["input_channels"] = serde_json::json!(4);
    let meta = std::collections::HashMap::from([(
        foundobj_models::center_field::CONFIG_METADATA_KEY.to_string(),
        config.to_string(),
    )]);
    let no_tensors: Vec<(String, safetensors::tensor::TensorView)> = Vec::new();
    std::fs::write(
        &path,
        safetensors::serialize(no_tensors, Some(meta)).unwrap(),
    )
    .unwrap();
    match CenterField::load(&path, Device::Cpu) {
        Err(CenterFieldError::Checkpoint { path: p, message }) => {
            assert_eq!(p, path);
            assert!(
                message.contains("unknown field `input_channels`"),
                "{message}"
            );
        }
        Err(other) => panic!("wrong error: {other}"),
        Ok(_) => panic!("a configuration with an unknown field loaded"),
    }
}

#[test]
fn query_chunking_does_not_change_the_field() {
    let net = CenterField::new(tiny(), 5, Device::Cpu).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cf.safetensors");
    net.save(&path).unwrap();
    let chunked = CenterField::load_with_config(
        &path,
        CenterFieldConfig {
            query_chunk: 7,
            ..tiny()
        },
        Device::Cpu,
    )
    .unwrap();
    let occ = Tensor::rand([3, 1, 8, 8, 8], (tch::Kind::Float, Device::Cpu)).round();
    let q = Tensor::rand([3, 50, 3], (tch::Kind::Float, Device::Cpu)) - 0.5;
    let a = tch::no_grad(|| net.forward(&occ, &q));
    let b = tch::no_grad(|| chunked.forward(&occ, &q));
    assert!(f64::try_from((a - b).abs().max()).unwrap() < 1e-5);
}

#[test]
fn normalise_centres_the_box_and_scales_the_longest_side_to_one() {
    let pts = vec![[1.0, 2.0, 3.0], [3.0, 3.0, 3.5], [2.0, 2.5, 3.0]];
    let n = normalise(&pts).unwrap();
    assert_eq!(n[0], [-0.5, -0.25, -0.125]);
    assert_eq!(n[1], [0.5, 0.25, 0.125]);
    assert!(normalise(&[[1.0, 1.0, 1.0]; 4]).is_none());
}

#[test]
fn verdict_follows_gate_and_exactly_one_cluster() {
    let params = VerifyParams::default();
    assert_eq!(params.min_samples(100), 50);
    assert_eq!(params.min_samples(1000), 300);
    // One object: every point's field points to the origin → one tight cluster.
    let pts = blob([0.0; 3], 0.8, 400);
    let to_centre: Vec<[f32; 3]> = pts.clone();
    let v = verdict(&pts, &to_centre, &params).unwrap();
    assert!(v.pass);
    assert_eq!(v.clusters, 1);
    assert!((v.fraction - 1.0).abs() < 1e-6);
    assert_eq!(v.moved_share, 1.0);
    assert_eq!(v.points, 400);
    // Two objects: halves pointing to two centres 0.5 apart → two clusters → fail.
    let mut two = blob([-0.25, 0.0, 0.0], 0.4, 400);
    two.extend(blob([0.25, 0.0, 0.0], 0.4, 400));
    let field: Vec<[f32; 3]> = two
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let cx = if i < 400 { -0.25 } else { 0.25 };
            [p[0] - cx, p[1], p[2]]
        })
        .collect();
    let v = verdict(&two, &field, &params).unwrap();
    assert!(!v.pass);
    assert_eq!(v.clusters, 2);
    assert!((v.fraction - 0.5).abs() < 1e-6);
    // Gate: a field of (almost) zero everywhere fails before DBSCAN.
    let zero = vec![[0.01, 0.0, 0.0]; 400];
    let v = verdict(&pts, &zero, &params).unwrap();
    assert_eq!((v.pass, v.clusters, v.fraction), (false, 0, 0.0));
    // Exactly 50 strong points do not open the gate, 51 do.
    let mut field: Vec<[f32; 3]> = vec![[0.0; 3]; 400];
    for c in field.iter_mut().take(50) {
        *c = [0.2, 0.0, 0.0];
    }
    assert_eq!(verdict(&pts, &field, &params).unwrap().clusters, 0);
    field[50] = [0.2, 0.0, 0.0];
    assert!(verdict(&pts, &field, &params).is_ok());
}

#[test]
fn min_moved_share_fails_a_candidate_whose_second_object_points_elsewhere() {
    // A large object whose field points to the origin, a smaller one (under min_samples, so
    // DBSCAN calls it noise) whose field points to (0.3, 0, 0), and background points with a
    // zero field away from both centres.
    let main = blob([0.0; 3], 0.8, 700);
    let second = blob([0.3, 0.0, 0.0], 0.5, 250);
    let background = blob([0.3, 0.3, 0.3], 0.2, 200);
    let mut pts = main.clone();
    pts.extend(&second);
    pts.extend(&background);
    let mut field: Vec<[f32; 3]> = main.clone();
    field.extend(second.iter().map(|p| [p[0] - 0.3, p[1], p[2]]));
    field.extend(std::iter::repeat_n([0.0; 3], background.len()));
    let strong = |c: &[f32; 3]| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() > 0.1;
    let share = field[..700].iter().filter(|c| strong(c)).count() as f64
        / field.iter().filter(|c| strong(c)).count() as f64;
    assert!((0.7..0.8).contains(&share), "moved share {share}");

    // The reference rule sees one cluster and passes it.
    let reference = VerifyParams::default();
    assert_eq!(reference.min_moved_share, 0.0);
    let v = verdict(&pts, &field, &reference).unwrap();
    assert_eq!((v.pass, v.clusters), (true, 1));
    assert!((f64::from(v.moved_share) - share).abs() < 1e-6, "{v:?}");
    // A share above the main object's part of the moved points fails it; one below passes.
    let strict = VerifyParams {
        min_moved_share: 0.8,
        ..VerifyParams::default()
    };
    let v = verdict(&pts, &field, &strict).unwrap();
    assert_eq!((v.pass, v.clusters), (false, 1));
    let loose = VerifyParams {
        min_moved_share: 0.7,
        ..VerifyParams::default()
    };
    assert!(verdict(&pts, &field, &loose).unwrap().pass);

    // Background points (zero field) do not count against a single object, even at share 1.
    let mut alone = main.clone();
    alone.extend(&background);
    let mut alone_field = main.clone();
    alone_field.extend(std::iter::repeat_n([0.0; 3], background.len()));
    let all = VerifyParams {
        min_moved_share: 1.0,
        ..VerifyParams::default()
    };
    assert!(verdict(&alone, &alone_field, &all).unwrap().pass);

    // A field that opens the gate but gathers no cluster moves nothing into one.
    let spread = vec![[0.2, 0.0, 0.0]; main.len()];
    let v = verdict(&main, &spread, &reference).unwrap();
    assert_eq!((v.pass, v.clusters, v.moved_share), (false, 0, 0.0));
}

#[test]
fn verification_thresholds_out_of_range_are_refused_by_name() {
    assert!(VerifyParams::default().validate().is_ok());
    let cases = [
        (
            VerifyParams {
                min_moved_share: 1.5,
                ..VerifyParams::default()
            },
            "min_moved_share 1.5",
        ),
        (
            VerifyParams {
                min_samples_fraction: -0.1,
                ..VerifyParams::default()
            },
            "min_samples_fraction -0.1",
        ),
        (
            VerifyParams {
                eps: f64::NAN,
                ..VerifyParams::default()
            },
            "eps NaN",
        ),
        (
            VerifyParams {
                batch_size: 0,
                ..VerifyParams::default()
            },
            "batch_size",
        ),
    ];
    for (params, named) in cases {
        let err = params.validate().unwrap_err().to_string();
        assert!(err.contains(named), "{err}");
    }
}

#[test]
fn verify_batch_is_ordered_batched_and_rejects_bad_candidates() {
    let net = CenterField::new(tiny(), 7, Device::Cpu).unwrap();
    let a = blob([1.0, 2.0, 0.5], 0.9, 300);
    let b = blob([0.0, 0.0, 0.0], 0.5, 120);
    let c = blob([5.0, 1.0, 1.0], 1.5, 700);
    let batch = net.verify_batch(&[&a, &b, &c]).unwrap();
    assert_eq!(
        batch.iter().map(|v| v.points).collect::<Vec<_>>(),
        vec![300, 120, 700]
    );
    for (cand, v) in [&a, &b, &c].iter().zip(&batch) {
        let single = net.verify_batch(&[cand.as_slice()]).unwrap();
        assert_eq!(single[0].pass, v.pass);
        assert_eq!(single[0].clusters, v.clusters);
        assert!((single[0].fraction - v.fraction).abs() < 1e-6);
    }
    let params = VerifyParams {
        batch_size: 2,
        ..VerifyParams::default()
    };
    let small_batches = net.verify_batch_with(&[&a, &b, &c], &params).unwrap();
    assert_eq!(small_batches.len(), 3);
    let empty: Vec<[f32; 3]> = Vec::new();
    match net.verify_batch(&[&a, &empty]) {
        Err(CenterFieldError::Candidate { index: 1, .. }) => {}
        other => panic!("expected candidate 1 to be rejected, got {other:?}"),
    }
    let mut nan = a.clone();
    nan[3][1] = f32::NAN;
    assert!(matches!(
        net.verify_batch(&[&nan]),
        Err(CenterFieldError::Candidate { index: 0, .. })
    ));
    let degenerate = vec![[1.0, 1.0, 1.0]; 80];
    let v = net.verify_batch(&[&degenerate]).unwrap();
    assert!(!v[0].pass);
}

#[test]
fn predict_without_padding_equals_the_padded_forward() {
    use foundobj_models::center_field::verify::occupancy;
    let net = CenterField::new(tiny(), 9, Device::Cpu).unwrap();
    tch::manual_seed(10);
    tch::no_grad(|| {
        for (_, mut v) in net.var_store().variables() {
            v.copy_(&(Tensor::randn(v.size(), (tch::Kind::Float, Device::Cpu)) * 0.3));
        }
    });
    let a = normalise(&blob([0.0; 3], 1.0, 90)).unwrap();
    let b = normalise(&blob([1.0, 0.0, 0.0], 0.5, 40)).unwrap();
    let sets: Vec<&[[f32; 3]]> = vec![&a, &b];
    let fields = net.predict(&sets);
    let mut padded = vec![0f32; 2 * 90 * 3];
    for (i, set) in sets.iter().enumerate() {
        for (j, p) in set.iter().enumerate() {
            padded[(i * 90 + j) * 3..(i * 90 + j) * 3 + 3].copy_from_slice(p);
        }
    }
    let q = Tensor::from_slice(&padded).view([2, 90, 3]);
    let full = tch::no_grad(|| net.forward(&occupancy(&sets, 8), &q));
    for (i, f) in fields.iter().enumerate() {
        assert_eq!(f.len(), sets[i].len());
        for (j, c) in f.iter().enumerate() {
            for (a, &want) in c.iter().enumerate() {
                let got = full.double_value(&[i as i64, j as i64, a as i64]) as f32;
                assert!(
                    (got - want).abs() < 1e-5,
                    "set {i} point {j}: {got} vs {want}"
                );
            }
        }
    }
}

/// A tiny network with the reference's offset head.
fn offset_net(seed: u64) -> CenterField {
    let config = CenterFieldConfig {
        head: FieldHead::Offset,
        ..tiny()
    };
    CenterField::new(config, seed, Device::Cpu).unwrap()
}

/// Sets the head's last linear layer to zero weights and the given bias.
fn set_head_bias(net: &CenterField, bias: &[f32]) {
    tch::no_grad(|| {
        for (name, mut v) in net.var_store().variables() {
            match name.as_str() {
                "decoder.head.weight" => {
                    let _ = v.zero_();
                }
                "decoder.head.bias" => v.copy_(&Tensor::from_slice(bias)),
                _ => {}
            }
        }
    });
}

#[test]
fn the_two_heads_turn_their_outputs_into_the_field() {
    let occ = Tensor::rand([2, 1, 8, 8, 8], (tch::Kind::Float, Device::Cpu)).round();
    let q = Tensor::rand([2, 20, 3], (tch::Kind::Float, Device::Cpu)) - 0.5;
    // Offset: the three outputs are c(p).
    let offset = offset_net(1);
    set_head_bias(&offset, &[0.1, -0.2, 0.3]);
    let c = tch::no_grad(|| offset.forward(&occ, &q));
    let want = Tensor::from_slice(&[0.1f32, -0.2, 0.3]).expand([2, 20, 3], false);
    assert!(f64::try_from((c - want).abs().max()).unwrap() < 1e-6);
    // Gated centre: c(p) = σ(s)·(p − ĉ) with ĉ = (0.1, −0.2, 0.3) and s = 1.5.
    let gated = CenterField::new(tiny(), 1, Device::Cpu).unwrap();
    assert_eq!(gated.config().head, FieldHead::GatedCentre);
    set_head_bias(&gated, &[0.1, -0.2, 0.3, 1.5]);
    let c = tch::no_grad(|| gated.forward(&occ, &q));
    let centre = Tensor::from_slice(&[0.1f32, -0.2, 0.3]);
    let want = (&q - centre) * (1.0 / (1.0 + (-1.5f64).exp()));
    assert!(f64::try_from((c - want).abs().max()).unwrap() < 1e-6);
}

#[test]
fn init_from_copies_every_tensor_of_matching_name_and_shape() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("offset.safetensors");
    let offset = offset_net(8);
    offset.save(&path).unwrap();
    let mut gated = CenterField::new(tiny(), 9, Device::Cpu).unwrap();
    let kept = gated.init_from(&path).unwrap();
    assert_eq!(kept, vec!["decoder.head.bias", "decoder.head.weight"]);
    let src = offset.var_store().variables();
    for (name, v) in gated.var_store().variables() {
        if !kept.contains(&name) {
            let d = f64::try_from((&v - &src[&name]).abs().max()).unwrap();
            assert_eq!(d, 0.0, "{name} was not copied");
        }
    }
    assert!(matches!(
        gated.init_from(&dir.path().join("missing.safetensors")),
        Err(CenterFieldError::Checkpoint { .. })
    ));
}

#[test]
fn a_warm_start_into_a_deeper_network_keeps_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shallow.safetensors");
    let shallow = CenterField::new(tiny(), 3, Device::Cpu).unwrap();
    // Trained-looking weights: every residual branch and the head non-zero.
    tch::manual_seed(4);
    tch::no_grad(|| {
        for (_, mut v) in shallow.var_store().variables() {
            v.copy_(&(Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 0.3));
        }
    });
    shallow.save(&path).unwrap();
    let deeper_config = CenterFieldConfig {
        attention_blocks: 3,
        middle_blocks: 2,
        ..tiny()
    };
    let mut deeper = CenterField::new(deeper_config, 5, Device::Cpu).unwrap();
    let kept = deeper.init_from(&path).unwrap();
    assert!(
        kept.iter().all(|n| n.starts_with("decoder.blocks.1.")
            || n.starts_with("decoder.blocks.2.")
            || n.starts_with("middle_block.1.")),
        "{kept:?}"
    );
    assert_eq!(kept.len(), 2 * 8 + 8, "{kept:?}");
    let occ = Tensor::rand([2, 1, 8, 8, 8], (Kind::Float, Device::Cpu))
        .gt(0.6)
        .to_kind(Kind::Float);
    let queries = Tensor::rand([2, 40, 3], (Kind::Float, Device::Cpu)) - 0.5;
    let (a, b) = tch::no_grad(|| {
        (
            shallow.forward(&occ, &queries),
            deeper.forward(&occ, &queries),
        )
    });
    let scale = f64::try_from(a.abs().max()).unwrap();
    assert!(scale > 1e-3, "degenerate field (max |c| = {scale})");
    let d = f64::try_from((&a - &b).abs().max()).unwrap();
    assert!(d < 1e-6, "the new blocks changed the field by {d}");
}

#[test]
fn a_warm_start_into_a_finer_grid_copies_every_weight() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("coarse.safetensors");
    let coarse = CenterField::new(tiny(), 3, Device::Cpu).unwrap();
    coarse.save(&path).unwrap();
    let finer_config = CenterFieldConfig { grid: 12, ..tiny() };
    let mut finer = CenterField::new(finer_config, 5, Device::Cpu).unwrap();
    let kept = finer.init_from(&path).unwrap();
    assert!(kept.is_empty(), "{kept:?} kept their fresh values");
    let src = coarse.var_store().variables();
    for (name, v) in finer.var_store().variables() {
        let d = f64::try_from((&v - &src[&name]).abs().max()).unwrap();
        assert_eq!(d, 0.0, "{name} was not copied");
    }
    // The finer network reads its own grid: 12³ occupancy, 6³ latent tokens.
    let occ = Tensor::rand([2, 1, 12, 12, 12], (Kind::Float, Device::Cpu))
        .gt(0.6)
        .to_kind(Kind::Float);
    assert_eq!(finer.encode(&occ).size(), vec![2, 8, 6, 6, 6]);
    let queries = Tensor::rand([2, 40, 3], (Kind::Float, Device::Cpu)) - 0.5;
    let field = tch::no_grad(|| finer.forward(&occ, &queries));
    assert_eq!(field.size(), vec![2, 40, 3]);
}
