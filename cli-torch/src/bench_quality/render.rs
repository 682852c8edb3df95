//! Top-down renderings of a scene: its points splatted from above, coloured by a labelling
//! (predicted masks, or GT instances), panels side by side in one PNG.

use std::path::Path;

use anyhow::Context;
use foundobj_core::Scene;
use foundobj_core::eval::ScenePred;
use foundobj_core::gt::is_valid_class;
use image::{Rgb, RgbImage};

/// Pixels of a panel's longer side.
const PANEL: u32 = 480;
/// White margin around and between panels, pixels.
const GAP: u32 = 12;
/// Colour of points without a label.
const UNLABELLED: Rgb<u8> = Rgb([205, 205, 205]);

/// The label of every point under `pred`: the index of the best-scored mask holding it
/// (masks are painted in ascending score order, so the best one wins an overlap).
pub fn mask_labels(num_points: usize, pred: &ScenePred) -> Vec<Option<u32>> {
    let mut labels = vec![None; num_points];
    let mut order: Vec<usize> = (0..pred.instances.len()).collect();
    order.sort_by(|&a, &b| pred.instances[a].score.total_cmp(&pred.instances[b].score));
    for i in order {
        for &v in &pred.instances[i].vertices {
            if let Some(l) = labels.get_mut(v as usize) {
                *l = Some(i as u32);
            }
        }
    }
    labels
}

/// The label of every point under GT values (`label * 1000 + instance`): the instance when
/// its class is evaluated (not floor, wall or unannotated).
pub fn gt_labels(gt: &[u32]) -> Vec<Option<u32>> {
    gt.iter()
        .map(|&v| is_valid_class(v / 1000).then_some(v))
        .collect()
}

/// The instance palette's colour for `label`.
fn colour(label: u32) -> Rgb<u8> {
    Rgb(foundobj_core::colour::instance_colour(u64::from(label)))
}

/// Writes `path`: one top-down panel of `scene` per labelling in `panels`, left to right.
pub fn write_top_down(
    path: &Path,
    scene: &Scene,
    panels: &[Vec<Option<u32>>],
) -> anyhow::Result<()> {
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in &scene.xyz {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let extent = (x1 - x0).max(y1 - y0).max(1e-6);
    let scale = (PANEL - 1) as f32 / extent;
    let (w, h) = (
        ((x1 - x0) * scale) as u32 + 1,
        ((y1 - y0) * scale) as u32 + 1,
    );
    let count = panels.len() as u32;
    let mut img = RgbImage::from_pixel(GAP + count * (w + GAP), 2 * GAP + h, Rgb([255, 255, 255]));
    // Lowest first, so that what is on top is what is seen.
    let mut order: Vec<usize> = (0..scene.xyz.len()).collect();
    order.sort_by(|&a, &b| scene.xyz[a][2].total_cmp(&scene.xyz[b][2]));
    for (k, labels) in panels.iter().enumerate() {
        let left = GAP + k as u32 * (w + GAP);
        for &i in &order {
            let p = scene.xyz[i];
            let px = left + ((p[0] - x0) * scale) as u32;
            // Image rows grow downwards; y grows up.
            let py = GAP + h - 1 - ((p[1] - y0) * scale) as u32;
            let c = labels.get(i).copied().flatten().map_or(UNLABELLED, colour);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (x, y) = (px + dx, py + dy);
                if x < left + w && y < GAP + h {
                    img.put_pixel(x, y, c);
                }
            }
        }
    }
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_core::eval::PredInstance;

    #[test]
    fn the_best_scored_mask_owns_an_overlap() {
        let pred = ScenePred {
            instances: vec![
                PredInstance {
                    vertices: vec![0, 1, 2],
                    label: 1,
                    score: 0.9,
                },
                PredInstance {
                    vertices: vec![2, 3],
                    label: 1,
                    score: 0.1,
                },
            ],
        };
        assert_eq!(
            mask_labels(5, &pred),
            vec![Some(0), Some(0), Some(0), Some(1), None]
        );
        assert_eq!(
            gt_labels(&[0, 5001, 5002]),
            vec![None, Some(5001), Some(5002)]
        );
        assert_ne!(colour(5001), colour(5002));
    }
}
