//! Feature projection throughput on rendered 320×240 RGB-D frames of the synthetic wall-and-box
//! scene: points/s of the geometric projection of one frame, and frames/s of whole-scene
//! projection with the `rgb` extractor and with a TorchScript extractor of DINOv2's output
//! shape (768 channels on a 90×68 grid from a 1260×952 input; the model itself is a cheap
//! pooling + 1×1 convolution, so the figure is the pipeline's cost without the ViT).
#![allow(missing_docs)] // `criterion_group!` generates an undocumented function

#[path = "../tests/support/venv.rs"]
mod venv;

#[path = "../tests/support/rgbd_scene.rs"]
mod rgbd_scene;

use std::path::{Path, PathBuf};
use std::process::Command;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use foundobj_core::features::image_io::read_depth;
use foundobj_core::features::projection::project;
use foundobj_core::features::{FrameView, ProjectionConfig, SceneFrames};
use foundobj_models::extractor::{Extractor, Preprocess};
use foundobj_models::feature_projection::{ProjectOptions, project_scene};
use tch::Device;

/// Copies of the three rendered frames under more stems, for a longer sequence.
const REPEAT: usize = 4;

fn venv_python() -> PathBuf {
    venv::venv_python()
        .expect("LIBTORCH is not set or not <venv>/lib/pythonX.Y/site-packages/torch: source scripts/env.sh (after scripts/setup.sh)")
}

const DINO_SHAPED: &str = r#"
import sys, torch
import torch.nn.functional as F
class DinoShaped(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.proj = torch.nn.Conv2d(3, 768, 1)
    def forward(self, x):
        return self.proj(F.avg_pool2d(x, 14))
torch.jit.script(DinoShaped()).save(sys.argv[1])
"#;

fn dino_shaped(dir: &Path) -> PathBuf {
    let script = dir.join("dino_shaped.py");
    std::fs::write(&script, DINO_SHAPED).unwrap();
    let out = dir.join("dino_shaped.pt");
    let status = Command::new(venv_python())
        .arg(&script)
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    out
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let s = rgbd_scene::build(0.01, (320, 240));
    let frames_root = dir.path().join("frames");
    rgbd_scene::write_frames(&frames_root, &s);
    let scene_dir = frames_root.join(&s.scene.name);
    for r in 1..REPEAT {
        for i in 0..s.frames.len() {
            let j = r * s.frames.len() + i;
            for (sub, ext) in [("color", "png"), ("depth", "png"), ("pose", "txt")] {
                std::fs::copy(
                    scene_dir.join(sub).join(format!("{i}.{ext}")),
                    scene_dir.join(sub).join(format!("{j}.{ext}")),
                )
                .unwrap();
            }
        }
    }
    let frames = SceneFrames::locate(&frames_root, &s.scene.name, None)
        .unwrap()
        .unwrap();
    let n_frames = frames.frames.len() as u64;
    let config = ProjectionConfig::default();
    let mut group = c.benchmark_group("feature_projection");

    let depth = read_depth(&frames.frames[0].depth, 1000.0).unwrap();
    let view = FrameView {
        world_to_camera: s.frames[0].1.world_to_camera().unwrap(),
        depth_intrinsics: s.k,
        depth_size: s.size,
        color_intrinsics: s.k,
        color_size: s.size,
    };
    group.throughput(Throughput::Elements(s.scene.num_points() as u64));
    group.bench_function(
        format!("project_one_frame_{}_points", s.scene.num_points()),
        |b| b.iter(|| project(&s.scene.xyz, &view, &depth, &config)),
    );

    let options = ProjectOptions::default();
    group.sample_size(10);
    group.throughput(Throughput::Elements(n_frames));
    let rgb = Extractor::rgb(14, Device::Cpu).unwrap();
    group.bench_function(format!("scene_rgb_{n_frames}_frames"), |b| {
        b.iter(|| project_scene(&s.scene, &frames, &rgb, &options, &|_| {}).unwrap())
    });
    let model = dino_shaped(dir.path());
    let dino = Extractor::torchscript(&model, Preprocess::default(), Device::Cpu).unwrap();
    group.bench_function(format!("scene_768ch_90x68_{n_frames}_frames"), |b| {
        b.iter(|| project_scene(&s.scene, &frames, &dino, &options, &|_| {}).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
