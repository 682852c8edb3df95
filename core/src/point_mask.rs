//! A region of a scene given by a user: a mask over the scene's points, from a PLY of the
//! region's points (each marks its nearest scene point) or a text file of one number per
//! point (non-zero marks it), and the superpoints it covers. What `foundobj score --mask`
//! asks the reward server about.

use std::num::NonZeroUsize;
use std::path::Path;

use crate::{Error, Scene};

/// The points of `scene` marked by the mask file at `path` (`.ply`: nearest points of its
/// vertices; otherwise one number per line, one line per point).
pub fn read_point_mask(scene: &Scene, path: &Path) -> crate::Result<Vec<bool>> {
    let n = scene.num_points();
    let is_ply = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("ply"));
    if is_ply {
        let mesh = crate::ply::read_ply(path)?;
        if mesh.vertices.is_empty() {
            return Err(Error::format(path, "the PLY has no points"));
        }
        let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&scene.xyz).map_err(|e| {
            Error::invalid(format!(
                "indexing the points of scene {}: {e:?}",
                scene.name
            ))
        })?;
        let mut marked = vec![false; n];
        for p in &mesh.vertices {
            let nearest = tree
                .query(p)
                .nearest_n::<kiddo::SquaredEuclidean<f32>>(NonZeroUsize::MIN)
                .execute();
            if let Some(q) = nearest.first() {
                marked[q.item as usize] = true;
            }
        }
        return Ok(marked);
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut marked = Vec::with_capacity(n);
    for (i, line) in text.lines().enumerate() {
        let v: f64 = line.trim().parse().map_err(|_| {
            Error::format(path, format!("line {} is not a number: {line:?}", i + 1))
        })?;
        marked.push(v != 0.0);
    }
    if marked.len() != n {
        return Err(Error::format(
            path,
            format!(
                "{} lines, but scene {} has {n} points (one line per point)",
                marked.len(),
                scene.name
            ),
        ));
    }
    Ok(marked)
}

/// The superpoints of `scene` with at least half of their points (and at least one) marked.
pub fn superpoints_of_mask(scene: &Scene, marked: &[bool]) -> Vec<u32> {
    let k = scene.num_superpoints();
    let mut inside = vec![0usize; k];
    let mut total = vec![0usize; k];
    for (p, &s) in scene.superpoint.iter().enumerate() {
        total[s as usize] += 1;
        inside[s as usize] += usize::from(marked[p]);
    }
    (0..k as u32)
        .filter(|&s| 2 * inside[s as usize] >= total[s as usize] && inside[s as usize] > 0)
        .collect()
}
