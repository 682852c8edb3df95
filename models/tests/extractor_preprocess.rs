//! The extractor's input preparation against a PyTorch statement of torchvision's
//! `Resize(952)` + `CenterCrop((952, 1260))` + ImageNet normalisation (REFERENCE §1.4) on a
//! 320×240 frame, run by the setup venv's torch as a TorchScript module; and the `rgb`
//! extractor's cell statistics.

#[path = "support/venv.rs"]
mod venv;

use std::path::PathBuf;
use std::process::Command;

use foundobj_core::features::ColorImage;
use foundobj_models::extractor::{Extractor, Preprocess};
use tch::{CModule, Device, Kind, Tensor};

fn venv_python() -> PathBuf {
    venv::venv_python()
        .expect("LIBTORCH is not set or not <venv>/lib/pythonX.Y/site-packages/torch: source scripts/env.sh (after scripts/setup.sh)")
}

/// torchvision's tensor path: resize the short side to 952 (long side truncated), bilinear
/// with antialiasing; centre crop with `int(round((size - crop) / 2))` offsets.
const REFERENCE: &str = r#"
import sys, torch
import torch.nn.functional as F

class Reference(torch.nn.Module):
    def forward(self, x):
        h, w = x.shape[2], x.shape[3]
        short, long = min(h, w), max(h, w)
        new_long = int(952 * long / short)
        size = [952, new_long] if h <= w else [new_long, 952]
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True)
        top = int(round((size[0] - 952) / 2.0))
        left = int(round((size[1] - 1260) / 2.0))
        x = x[:, :, top:top + 952, left:left + 1260]
        mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
        std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
        return (x - mean) / std

torch.jit.script(Reference()).save(sys.argv[1])
"#;

fn frame(w: u32, h: u32) -> ColorImage {
    let data = (0..w * h * 3)
        .map(|i| ((i * 7919 + (i / 3) * 31) % 256) as u8)
        .collect();
    ColorImage {
        width: w,
        height: h,
        data,
    }
}

#[test]
fn preprocessing_matches_torchvision_resize_and_centre_crop() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("reference.py");
    std::fs::write(&script, REFERENCE).unwrap();
    let model = dir.path().join("reference.pt");
    let out = Command::new(venv_python())
        .arg(&script)
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reference = CModule::load(&model).unwrap();
    let img = frame(320, 240);
    let raw = Tensor::from_slice(&img.data)
        .view([1, 240, 320, 3])
        .permute([0, 3, 1, 2])
        .to_kind(Kind::Float)
        / 255.0;
    let expected = reference.forward_ts(&[raw]).unwrap();
    let got = Preprocess::default().apply(&[&img], Device::Cpu).unwrap();
    assert_eq!(got.size(), vec![1, 3, 952, 1260]);
    let diff = (got - expected).abs().max().double_value(&[]);
    assert!(diff < 1e-5, "max difference {diff}");
}

#[test]
fn rgb_extractor_gives_cell_means_and_deviations() {
    let img = frame(28, 14);
    let rgb = Extractor::rgb(14, Device::Cpu).unwrap();
    let map = rgb.extract(&[&img]).unwrap();
    assert_eq!(map.size(), vec![1, 6, 1, 2]);
    // Cell (0, 1), red channel: pixels x in 14..28 of every row, normalised.
    let values: Vec<f64> = (0..14)
        .flat_map(|y| (14..28).map(move |x| (y, x)))
        .map(|(y, x)| {
            let v = img.data[((y * 28 + x) * 3) as usize] as f64 / 255.0;
            (v - 0.485) / 0.229
        })
        .collect();
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64;
    assert!((map.double_value(&[0, 0, 0, 1]) - mean).abs() < 1e-4);
    assert!((map.double_value(&[0, 3, 0, 1]) - var.sqrt()).abs() < 1e-3);
}
