//! Multi-view feature projection against known geometry: RGB-D frames of a synthetic wall and
//! box rendered from known poses (the synthetic-object ray caster), projected with small
//! TorchScript extractors made here by the setup venv's torch. Checked: visible points get the
//! features of the pixels they project to, occluded points do not, superpoint features are the
//! mean over observed points, the unobserved superpoint is zero and flagged, and a coarse
//! feature map is sampled exactly as libtorch's bicubic upsampling.

#[path = "support/venv.rs"]
mod venv;

#[path = "support/rgbd_scene.rs"]
mod rgbd_scene;

use std::path::{Path, PathBuf};
use std::process::Command;

use foundobj_core::features::SceneFrames;
use foundobj_models::extractor::{Extractor, Preprocess};
use foundobj_models::feature_projection::{ProjectOptions, SceneFeatures, project_scene};
use nalgebra::Vector4;
use rgbd_scene::{COLORS, HIDDEN_SUPERPOINT, RgbdScene};
use tch::{Device, Tensor};

fn venv_python() -> PathBuf {
    venv::venv_python()
        .expect("LIBTORCH is not set or not <venv>/lib/pythonX.Y/site-packages/torch: source scripts/env.sh (after scripts/setup.sh)")
}

/// Two extractors: `[rgb, u, v]` per pixel at full resolution, and the same averaged over
/// 4×4 cells (a coarse map, sampled bicubically).
const EXTRACTORS: &str = r#"
import sys, torch
import torch.nn.functional as F

class PixelCoords(torch.nn.Module):
    def forward(self, x):
        b, _, h, w = x.shape
        u = torch.arange(w, dtype=x.dtype).view(1, 1, 1, w).expand(b, 1, h, w)
        v = torch.arange(h, dtype=x.dtype).view(1, 1, h, 1).expand(b, 1, h, w)
        return torch.cat([x, u, v], 1)

class Coarse(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.pixel = PixelCoords()
    def forward(self, x):
        return F.avg_pool2d(self.pixel(x), 4)

torch.jit.script(PixelCoords()).save(sys.argv[1])
torch.jit.script(Coarse()).save(sys.argv[2])
"#;

fn make_extractors(dir: &Path) -> (PathBuf, PathBuf) {
    let script = dir.join("extractors.py");
    std::fs::write(&script, EXTRACTORS).unwrap();
    let (fine, coarse) = (dir.join("pixel.pt"), dir.join("coarse.pt"));
    let out = Command::new(venv_python())
        .arg(&script)
        .arg(&fine)
        .arg(&coarse)
        .output()
        .expect("run the setup venv's python");
    assert!(
        out.status.success(),
        "extractor export failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (fine, coarse)
}

/// What geometry says about point `p` in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seen {
    /// Unobstructed, inside the border, its pixel and the 8 around it show its own surface.
    Visible { u: u32, v: u32 },
    /// Out of the image, behind the camera, or hidden behind a surface well in front of it.
    NotVisible,
    /// Near a silhouette or a border: either outcome is right.
    Ambiguous,
}

fn classify(s: &RgbdScene, p: usize, frame: usize) -> Seen {
    let (eye, pose, rendered) = &s.frames[frame];
    let q = s.scene.xyz[p];
    let c =
        pose.0.try_inverse().unwrap() * Vector4::new(q[0] as f64, q[1] as f64, q[2] as f64, 1.0);
    if c.z <= 0.0 {
        return Seen::NotVisible;
    }
    let uf = (c.x * s.k.fx / c.z + s.k.cx).round_ties_even();
    let vf = (c.y * s.k.fy / c.z + s.k.cy).round_ties_even();
    let (w, h) = (s.size.0 as f64, s.size.1 as f64);
    if uf < 9.0 || vf < 9.0 || uf >= w - 9.0 || vf >= h - 9.0 {
        return Seen::NotVisible;
    }
    if uf < 11.0 || vf < 11.0 || uf >= w - 11.0 || vf >= h - 11.0 {
        return Seen::Ambiguous;
    }
    let (u, v) = (uf as u32, vf as u32);
    let d: [f64; 3] = std::array::from_fn(|i| q[i] as f64 - eye[i]);
    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let dir = d.map(|x| (x / dist) as f32);
    let hit = s
        .caster
        .cast(eye.map(|x| x as f32), dir)
        .map(|h| h.t as f64);
    let own = s.owner[p];
    let around: Vec<u32> = (-1i64..=1)
        .flat_map(|dv| (-1i64..=1).map(move |du| (dv, du)))
        .map(|(dv, du)| {
            rendered.owner[((v as i64 + dv) * s.size.0 as i64 + u as i64 + du) as usize]
        })
        .collect();
    match hit {
        // Hidden well behind another surface, which covers the pixels around.
        Some(t) if t < 0.75 * dist && around.iter().all(|&o| o != own) => Seen::NotVisible,
        Some(t) if t < dist - 1e-3 => Seen::Ambiguous,
        _ if around.iter().all(|&o| o == own) => Seen::Visible { u, v },
        _ => Seen::Ambiguous,
    }
}

fn run(extractor: &Extractor, frames: &SceneFrames, s: &RgbdScene) -> SceneFeatures {
    let options = ProjectOptions {
        batch_size: 2,
        point_features: true,
        ..ProjectOptions::default()
    };
    project_scene(&s.scene, frames, extractor, &options, &|_| {}).unwrap()
}

#[test]
fn projection_follows_visibility_and_averages_observed_points() {
    let dir = tempfile::tempdir().unwrap();
    let (fine_path, coarse_path) = make_extractors(dir.path());
    let size = (80, 60);
    let s = rgbd_scene::build(0.02, size);
    let frames_root = dir.path().join("frames");
    rgbd_scene::write_frames(&frames_root, &s);
    let frames = SceneFrames::locate(&frames_root, &s.scene.name, None)
        .unwrap()
        .expect("frames written");
    assert_eq!(frames.frames.len(), 3);

    let identity = Preprocess {
        size: Some(size),
        mean: [0.0; 3],
        std: [1.0; 3],
    };
    let fine = Extractor::torchscript(&fine_path, identity, Device::Cpu).unwrap();
    assert_eq!(fine.feature_dim(), 5);
    let out = run(&fine, &frames, &s);

    let n = s.scene.num_points();
    let c = 5;
    let pf = out.point_feature.as_ref().unwrap();
    let (mut checked, mut occluded_elsewhere_seen) = (0, 0);
    let mut seen_in: Vec<Vec<(usize, u32, u32)>> = vec![Vec::new(); n];
    for (p, seen_p) in seen_in.iter_mut().enumerate() {
        let seen: Vec<Seen> = (0..3).map(|f| classify(&s, p, f)).collect();
        if seen.contains(&Seen::Ambiguous) {
            continue;
        }
        checked += 1;
        let mut expected = vec![0f64; c];
        for (f, sn) in seen.iter().enumerate() {
            if let Seen::Visible { u, v } = *sn {
                seen_p.push((f, u, v));
                let rgb = &s.frames[f].2.color.data[((v * size.0 + u) * 3) as usize..][..3];
                for (e, x) in expected.iter_mut().zip([
                    rgb[0] as f64 / 255.0,
                    rgb[1] as f64 / 255.0,
                    rgb[2] as f64 / 255.0,
                    u as f64,
                    v as f64,
                ]) {
                    *e += x;
                }
            }
        }
        let views = seen_p.len();
        assert_eq!(out.point_views[p] as usize, views, "point {p}: {seen:?}");
        if views > 0 && seen[0] == Seen::NotVisible && s.owner[p] == 0 {
            occluded_elsewhere_seen += 1;
        }
        for (j, e) in expected.iter().enumerate() {
            let e = if views > 0 { e / views as f64 } else { 0.0 };
            let got = pf.row(p)[j] as f64;
            assert!(
                (got - e).abs() < 1e-4,
                "point {p} channel {j}: {got} vs {e} ({seen:?})"
            );
        }
    }
    // The checks above must have had something to check.
    assert!(checked > n / 3, "only {checked} of {n} points unambiguous");
    assert!(
        occluded_elsewhere_seen > 50,
        "{occluded_elsewhere_seen} wall points hidden from camera 0 and seen by another"
    );

    // Superpoints: the mean over observed points; the hidden one zero and flagged.
    let k = s.scene.num_superpoints();
    for sp in 0..k {
        let members: Vec<usize> = (0..n)
            .filter(|&p| s.scene.superpoint[p] as usize == sp && out.point_views[p] > 0)
            .collect();
        assert_eq!(out.sp_observed_points[sp] as usize, members.len());
        for j in 0..c {
            let mean = if members.is_empty() {
                0.0
            } else {
                members.iter().map(|&p| pf.row(p)[j] as f64).sum::<f64>() / members.len() as f64
            };
            let got = out.sp_feature.row(sp)[j] as f64;
            assert!(
                (got - mean).abs() < 1e-4,
                "superpoint {sp} channel {j}: {got} vs {mean}"
            );
        }
        assert_eq!(
            members.is_empty(),
            sp as u32 == HIDDEN_SUPERPOINT,
            "superpoint {sp}"
        );
    }
    let record = out.record(fine.describe());
    assert_eq!(record.unobserved_superpoints, vec![HIDDEN_SUPERPOINT]);
    assert_eq!((record.frames, record.frames_used), (3, 3));
    assert_eq!(record.feature_dim, 5);
    // The box's colour reaches only points of the box, never the wall behind it.
    for p in 0..n {
        if s.owner[p] == 0 && out.point_views[p] > 0 {
            let blue = pf.row(p)[2] as f64 * 255.0;
            assert!(
                (blue - COLORS[0][2] as f64).abs() < 1.0,
                "wall point {p} got blue {blue}"
            );
        }
    }

    // A coarse map (4×4 cells) is sampled as libtorch's bicubic upsampling to the frame size.
    let coarse = Extractor::torchscript(&coarse_path, identity, Device::Cpu).unwrap();
    let out2 = run(&coarse, &frames, &s);
    assert_eq!(out2.point_views, out.point_views);
    let up: Vec<Tensor> = s
        .frames
        .iter()
        .map(|(_, _, r)| {
            coarse.extract(&[&r.color]).unwrap().upsample_bicubic2d(
                [size.1 as i64, size.0 as i64],
                false,
                None,
                None,
            )
        })
        .collect();
    let pf2 = out2.point_feature.as_ref().unwrap();
    let mut compared = 0;
    for (p, seen_p) in seen_in.iter().enumerate() {
        if seen_p.is_empty() {
            continue;
        }
        compared += 1;
        for j in 0..c {
            let e: f64 = seen_p
                .iter()
                .map(|&(f, u, v)| up[f].double_value(&[0, j as i64, v as i64, u as i64]))
                .sum::<f64>()
                / seen_p.len() as f64;
            let got = pf2.row(p)[j] as f64;
            assert!(
                (got - e).abs() < 1e-4,
                "coarse: point {p} channel {j}: {got} vs {e}"
            );
        }
    }
    assert!(compared > n / 4, "{compared} of {n}");
}
