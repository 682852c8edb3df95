//! The centre field's tensor layout against a PyTorch statement of the same module
//! (`center_field_reference.py`, run with the torch of the project's setup venv; both heads,
//! so `scripts/bench-reference.sh` times the shipped network exactly), and loading
//! a file with TRELLIS's encoder names and shapes (fp16) into the `full` network.

#[path = "support/venv.rs"]
mod venv;

use std::path::PathBuf;
use std::process::Command;

use foundobj_models::center_field::{CenterField, CenterFieldConfig, FieldHead};
use tch::{Device, Kind, Tensor};

fn venv_python() -> PathBuf {
    let python = venv::venv_python()
        .expect("LIBTORCH is not set or not <venv>/lib/pythonX.Y/site-packages/torch: source scripts/env.sh (after scripts/setup.sh)");
    assert!(
        python.exists(),
        "no python at {} (run scripts/setup.sh)",
        python.display()
    );
    python
}

fn randomise(net: &CenterField, seed: i64) {
    tch::manual_seed(seed);
    tch::no_grad(|| {
        for (name, mut v) in net.var_store().variables() {
            let r = Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 0.2;
            // Norm gains near 1 keep activations in a sensible range.
            let r = if name.contains("norm") && name.ends_with("weight") || name.ends_with("gamma")
            {
                r + 1.0
            } else {
                r
            };
            v.copy_(&r);
        }
    });
}

#[test]
fn forward_matches_pytorch_to_1e4() {
    for head in [FieldHead::Offset, FieldHead::GatedCentre] {
        forward_matches_pytorch(head);
    }
}

fn forward_matches_pytorch(head: FieldHead) {
    // The full layout (3 levels, 2 residual blocks each, 2 middle blocks → TRELLIS's names
    // blocks.0..7, middle_block.0..1) at reduced widths so the test stays fast.
    let config = CenterFieldConfig {
        grid: 16,
        channels: vec![8, 16, 32],
        width: 64,
        heads: 4,
        attention_blocks: 2,
        query_chunk: 50,
        head,
        ..CenterFieldConfig::full()
    };
    let net = CenterField::new(config, 11, Device::Cpu).unwrap();
    randomise(&net, 12);
    let names: Vec<String> = net.var_store().variables().into_keys().collect();
    for n in [
        "input_layer.weight",
        "blocks.2.conv.weight",
        "blocks.7.norm2.bias",
        "middle_block.1.conv2.weight",
    ] {
        assert!(names.iter().any(|m| m == n), "missing {n}");
    }
    let dir = tempfile::tempdir().unwrap();
    let weights = dir.path().join("weights.safetensors");
    net.save(&weights).unwrap();
    let occ = Tensor::rand([3, 1, 16, 16, 16], (Kind::Float, Device::Cpu))
        .gt(0.7)
        .to_kind(Kind::Float);
    let queries = Tensor::rand([3, 120, 3], (Kind::Float, Device::Cpu)) - 0.5;
    let inputs = dir.path().join("inputs.safetensors");
    Tensor::write_safetensors(&[("occupancy", &occ), ("queries", &queries)], &inputs).unwrap();
    let ours = tch::no_grad(|| net.forward(&occ, &queries));
    let out = dir.path().join("out.f32");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/center_field_reference.py");
    let status = Command::new(venv_python())
        .arg(&script)
        .arg(&weights)
        .arg(&inputs)
        .arg(&out)
        .status()
        .expect("running the PyTorch reference");
    assert!(status.success(), "PyTorch reference failed: {status}");
    let bytes = std::fs::read(&out).unwrap();
    let theirs: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let ours: Vec<f32> = Vec::try_from(&ours.contiguous().view([-1])).unwrap();
    assert_eq!(ours.len(), theirs.len());
    let scale = ours.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
    assert!(scale > 1e-3, "outputs are degenerate (max |c| = {scale})");
    let worst = ours
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-4,
        "{head:?}: max |ours − PyTorch| = {worst} (max |c| = {scale})"
    );
}

#[test]
fn full_loads_trellis_encoder_names_and_shapes_in_fp16() {
    let mut net = CenterField::new(CenterFieldConfig::full(), 1, Device::Cpu).unwrap();
    // A file as TRELLIS ships it: every encoder tensor in fp16, plus the out_layer the
    // network does not use.
    tch::manual_seed(2);
    let mut file: Vec<(String, Tensor)> = Vec::new();
    let vars = net.var_store().variables();
    let mut expected = Vec::new();
    for (name, v) in &vars {
        if name.starts_with("decoder.") {
            continue;
        }
        let t = (Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 0.05).to_kind(Kind::Half);
        expected.push((name.clone(), t.to_kind(Kind::Float)));
        file.push((name.clone(), t));
    }
    assert_eq!(
        file.len(),
        2 + 6 * 8 + 2 * 2 + 2 * 8,
        "TRELLIS's encoder has 70 tensors"
    );
    let shapes: std::collections::HashMap<&str, Vec<i64>> =
        file.iter().map(|(n, t)| (n.as_str(), t.size())).collect();
    assert_eq!(shapes["input_layer.weight"], vec![32, 1, 3, 3, 3]);
    assert_eq!(shapes["blocks.2.conv.weight"], vec![128, 32, 2, 2, 2]);
    assert_eq!(shapes["blocks.5.conv.weight"], vec![512, 128, 2, 2, 2]);
    assert_eq!(shapes["blocks.6.norm1.weight"], vec![512]);
    assert_eq!(
        shapes["middle_block.1.conv2.weight"],
        vec![512, 512, 3, 3, 3]
    );
    file.push((
        "out_layer.0.weight".into(),
        Tensor::ones([512], (Kind::Half, Device::Cpu)),
    ));
    file.push((
        "out_layer.0.bias".into(),
        Tensor::zeros([512], (Kind::Half, Device::Cpu)),
    ));
    file.push((
        "out_layer.2.weight".into(),
        Tensor::zeros([16, 512, 3, 3, 3], (Kind::Half, Device::Cpu)),
    ));
    file.push((
        "out_layer.2.bias".into(),
        Tensor::zeros([16], (Kind::Half, Device::Cpu)),
    ));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ss_enc_conv3d_16l8_fp16.safetensors");
    Tensor::write_safetensors(&file, &path).unwrap();
    net.load_encoder(&path).unwrap();
    let vars = net.var_store().variables();
    for (name, want) in expected {
        assert_eq!(vars[&name].kind(), Kind::Float);
        let diff = f64::try_from((&vars[&name] - want).abs().max()).unwrap();
        assert_eq!(diff, 0.0, "{name} not loaded");
    }
    // A file lacking a tensor, or with a wrong shape, is refused with the tensor's name.
    let short: Vec<(String, Tensor)> = file
        .iter()
        .filter(|(n, _)| n != "blocks.3.conv1.weight")
        .map(|(n, t)| (n.clone(), t.shallow_clone()))
        .collect();
    Tensor::write_safetensors(&short, &path).unwrap();
    let err = net.load_encoder(&path).unwrap_err().to_string();
    assert!(err.contains("blocks.3.conv1.weight"), "{err}");
}
