//! Superpoint graphs (REFERENCE §1.3): contact neighbours, which the agent merges along, and
//! the distance adjacency, which the semantic affinity and NCut are restricted to.
//!
//! - A point is a *boundary* point if one of its `boundary_knn` nearest points (itself included)
//!   lies in another superpoint; a superpoint without boundary points uses all of its points.
//! - Superpoint B is a contact neighbour of A iff at least `min_contact_pairs` pairs
//!   (boundary point of A, any point of B) lie within `contact_radius`. Rows are ordered by
//!   pair count descending, then id, and the relation is not symmetrised (as the reference).
//! - A and B are adjacent iff some point of A and some point of B lie within
//!   `adjacency_radius` (single linkage). Rows are sorted ascending; the diagonal is left out.

use std::collections::HashMap;
use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::csr::Csr;
use crate::{Error, Result};

/// The radius of the distance adjacency (REFERENCE §1.3), metres: what prepared scenes carry.
pub const ADJACENCY_RADIUS: f32 = 0.05;

/// Parameters of the superpoint graphs; defaults are the reference constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NeighbourParams {
    /// Nearest points inspected to decide whether a point is on a superpoint boundary (30).
    pub boundary_knn: usize,
    /// Radius of a contact pair, metres (0.1).
    pub contact_radius: f32,
    /// Pairs needed for a contact neighbour (30).
    pub min_contact_pairs: u32,
    /// Radius of the distance adjacency, metres (0.05).
    pub adjacency_radius: f32,
}

impl Default for NeighbourParams {
    fn default() -> Self {
        NeighbourParams {
            boundary_knn: 30,
            contact_radius: 0.1,
            min_contact_pairs: 30,
            adjacency_radius: ADJACENCY_RADIUS,
        }
    }
}

/// Both superpoint graphs of a scene.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SuperpointGraphs {
    /// Contact neighbours, one row per superpoint.
    pub neighbours: Csr,
    /// Distance adjacency, one row per superpoint.
    pub adjacency: Csr,
}

/// Points, their superpoints and a kd-tree over them, shared by both graph constructions.
struct Cloud<'a> {
    xyz: &'a [[f32; 3]],
    superpoint: &'a [u32],
    tree: ImmutableKdTree<f32, 3>,
    members: Csr,
}

impl<'a> Cloud<'a> {
    fn new(xyz: &'a [[f32; 3]], superpoint: &'a [u32], k: usize) -> Result<Self> {
        if xyz.len() != superpoint.len() {
            return Err(Error::invalid(format!(
                "{} points but {} superpoint ids",
                xyz.len(),
                superpoint.len()
            )));
        }
        if xyz.is_empty() {
            return Err(Error::invalid("no points"));
        }
        if let Some(i) = superpoint.iter().position(|&s| s as usize >= k) {
            return Err(Error::invalid(format!(
                "point {i} has superpoint id {}, out of range 0..{k}",
                superpoint[i]
            )));
        }
        if let Some(i) = xyz.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(Error::invalid(format!(
                "point {i} has a non-finite coordinate"
            )));
        }
        let tree = ImmutableKdTree::new_from_slice(xyz)
            .map_err(|e| Error::invalid(format!("kd-tree construction failed: {e:?}")))?;
        let rows: Vec<Vec<u32>> = {
            let mut rows = vec![Vec::new(); k];
            for (p, &s) in superpoint.iter().enumerate() {
                rows[s as usize].push(p as u32);
            }
            rows
        };
        Ok(Cloud {
            xyz,
            superpoint,
            tree,
            members: Csr::from_rows(&rows),
        })
    }

    /// For every point: whether it is a boundary point, and whether its `knn`-th nearest point
    /// is within `radius` (so that a radius query can find points beyond its k nearest).
    fn boundary(&self, knn: usize, radius: f32) -> Vec<(bool, bool)> {
        let knn = NonZeroUsize::new(knn.min(self.xyz.len())).unwrap_or(NonZeroUsize::MIN);
        let r2 = radius * radius;
        (0..self.xyz.len())
            .into_par_iter()
            .map(|p| {
                let own = self.superpoint[p];
                let near = self
                    .tree
                    .query(&self.xyz[p])
                    .nearest_n::<SquaredEuclidean<f32>>(knn)
                    .execute();
                let boundary = near.iter().any(|q| self.superpoint[q.item as usize] != own);
                let dense = near.last().is_some_and(|q| q.distance <= r2);
                (boundary, dense)
            })
            .collect()
    }

    /// Calls `visit(q)` for every point `q` within `radius` of `p`.
    fn within(&self, p: usize, radius: f32, mut visit: impl FnMut(usize)) {
        for q in self
            .tree
            .query(&self.xyz[p])
            .within::<SquaredEuclidean<f32>>(radius * radius)
            .unsorted()
            .execute()
        {
            visit(q.item as usize);
        }
    }
}

/// Computes both graphs for points `xyz` with superpoint ids `superpoint` in `0..k`.
pub fn superpoint_graphs(
    xyz: &[[f32; 3]],
    superpoint: &[u32],
    k: usize,
    params: &NeighbourParams,
) -> Result<SuperpointGraphs> {
    if params.boundary_knn == 0
        || params.contact_radius.is_nan()
        || params.contact_radius <= 0.0
        || params.adjacency_radius.is_nan()
        || params.adjacency_radius <= 0.0
    {
        return Err(Error::invalid(format!(
            "neighbour parameters out of range: {params:?}"
        )));
    }
    let cloud = Cloud::new(xyz, superpoint, k)?;
    let flags = cloud.boundary(params.boundary_knn, params.adjacency_radius);
    let neighbours = contact_rows(&cloud, &flags, params);
    let adjacency = adjacency_rows(&cloud, &flags, params.adjacency_radius);
    Ok(SuperpointGraphs {
        neighbours: Csr::from_rows(&neighbours),
        adjacency: Csr::from_rows(&adjacency),
    })
}

/// The distance adjacency alone, at `radius` (the paper variant's cut cost uses 0.1 m, the
/// prepared scenes carry 0.05 m): superpoints `A ~ B` iff some point of A and some point of B
/// lie within `radius`. Rows sorted ascending, no diagonal, symmetric.
pub fn distance_adjacency(
    xyz: &[[f32; 3]],
    superpoint: &[u32],
    k: usize,
    radius: f32,
    boundary_knn: usize,
) -> Result<Csr> {
    if boundary_knn == 0 || radius.is_nan() || radius <= 0.0 {
        return Err(Error::invalid(format!(
            "distance adjacency: radius {radius} and boundary_knn {boundary_knn} must be positive"
        )));
    }
    let cloud = Cloud::new(xyz, superpoint, k)?;
    let flags = cloud.boundary(boundary_knn, radius);
    Ok(Csr::from_rows(&adjacency_rows(&cloud, &flags, radius)))
}

fn contact_rows(
    cloud: &Cloud<'_>,
    flags: &[(bool, bool)],
    params: &NeighbourParams,
) -> Vec<Vec<u32>> {
    (0..cloud.members.rows())
        .into_par_iter()
        .map(|a| {
            let points = cloud.members.row(a);
            let has_boundary = points.iter().any(|&p| flags[p as usize].0);
            let mut counts: HashMap<u32, u32> = HashMap::new();
            for &p in points {
                if has_boundary && !flags[p as usize].0 {
                    continue;
                }
                cloud.within(p as usize, params.contact_radius, |q| {
                    let b = cloud.superpoint[q];
                    if b as usize != a {
                        *counts.entry(b).or_insert(0) += 1;
                    }
                });
            }
            let mut row: Vec<(u32, u32)> = counts
                .into_iter()
                .filter(|&(_, c)| c >= params.min_contact_pairs)
                .collect();
            row.sort_unstable_by(|x, y| y.1.cmp(&x.1).then(x.0.cmp(&y.0)));
            row.into_iter().map(|(b, _)| b).collect()
        })
        .collect()
}

fn adjacency_rows(cloud: &Cloud<'_>, flags: &[(bool, bool)], radius: f32) -> Vec<Vec<u32>> {
    let rows: Vec<Vec<u32>> = (0..cloud.members.rows())
        .into_par_iter()
        .map(|a| {
            let mut row = Vec::new();
            for &p in cloud.members.row(a) {
                // A point that is not on a boundary and whose k nearest all lie beyond the
                // radius cannot reach another superpoint within it: skip the radius query.
                let (boundary, dense) = flags[p as usize];
                if !boundary && !dense {
                    continue;
                }
                cloud.within(p as usize, radius, |q| {
                    let b = cloud.superpoint[q];
                    if b as usize != a {
                        row.push(b);
                    }
                });
            }
            row.sort_unstable();
            row.dedup();
            row
        })
        .collect();
    symmetrise(rows)
}

/// Makes a graph symmetric (union with its transpose), rows sorted ascending.
fn symmetrise(mut rows: Vec<Vec<u32>>) -> Vec<Vec<u32>> {
    let pairs: Vec<(u32, u32)> = rows
        .iter()
        .enumerate()
        .flat_map(|(a, row)| row.iter().map(move |&b| (b, a as u32)))
        .collect();
    for (b, a) in pairs {
        rows[b as usize].push(a);
    }
    for row in &mut rows {
        row.sort_unstable();
        row.dedup();
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 1 m × 1 m grids (2 cm spacing) side by side with a gap, a third far away.
    fn three_patches(gap: f32) -> (Vec<[f32; 3]>, Vec<u32>) {
        let mut xyz = Vec::new();
        let mut sp = Vec::new();
        for (id, x0) in [(0u32, 0.0f32), (1, 1.0 + gap), (2, 5.0)] {
            for i in 0..50 {
                for j in 0..50 {
                    xyz.push([x0 + i as f32 * 0.02, j as f32 * 0.02, 0.0]);
                    sp.push(id);
                }
            }
        }
        (xyz, sp)
    }

    #[test]
    fn touching_patches_are_neighbours_and_adjacent() {
        let (xyz, sp) = three_patches(0.01);
        let g = superpoint_graphs(&xyz, &sp, 3, &NeighbourParams::default()).unwrap();
        assert_eq!(g.neighbours.row(0), &[1]);
        assert_eq!(g.neighbours.row(1), &[0]);
        assert!(g.neighbours.row(2).is_empty());
        assert_eq!(g.adjacency.row(0), &[1]);
        assert_eq!(g.adjacency.row(1), &[0]);
        assert!(g.adjacency.row(2).is_empty());
    }

    #[test]
    fn a_gap_beyond_the_radii_separates() {
        // 6 cm gap: beyond the 5 cm adjacency, within the 10 cm contact radius.
        let (xyz, sp) = three_patches(0.06 - 0.02);
        let g = superpoint_graphs(&xyz, &sp, 3, &NeighbourParams::default()).unwrap();
        assert!(g.adjacency.row(0).is_empty(), "{:?}", g.adjacency.row(0));
        assert_eq!(g.neighbours.row(0), &[1]);
        let (xyz, sp) = three_patches(0.2);
        let g = superpoint_graphs(&xyz, &sp, 3, &NeighbourParams::default()).unwrap();
        assert!(g.neighbours.row(0).is_empty());
    }

    #[test]
    fn the_distance_adjacency_reaches_as_far_as_its_radius() {
        // A 6 cm gap: not adjacent at 5 cm, adjacent at the paper's 10 cm.
        let (xyz, sp) = three_patches(0.06 - 0.02);
        let near = distance_adjacency(&xyz, &sp, 3, 0.05, 30).unwrap();
        assert!(near.row(0).is_empty());
        let far = distance_adjacency(&xyz, &sp, 3, 0.1, 30).unwrap();
        assert_eq!(far.row(0), &[1]);
        assert_eq!(far.row(1), &[0]);
        assert!(far.row(2).is_empty());
        // At the graphs' own radius it is their adjacency.
        let g = superpoint_graphs(&xyz, &sp, 3, &NeighbourParams::default()).unwrap();
        assert_eq!(near, g.adjacency);
        assert!(distance_adjacency(&xyz, &sp, 3, 0.0, 30).is_err());
    }

    #[test]
    fn neighbour_rows_are_ordered_by_pair_count() {
        // Superpoint 0 is a strip; 1 touches it along its whole length, 2 along a short stretch.
        let mut xyz = Vec::new();
        let mut sp = Vec::new();
        for i in 0..50 {
            for j in 0..10 {
                xyz.push([i as f32 * 0.02, j as f32 * 0.02, 0.0]);
                sp.push(0);
                xyz.push([i as f32 * 0.02, 0.2 + j as f32 * 0.02, 0.0]);
                sp.push(if i < 10 { 2 } else { 1 });
            }
        }
        let g = superpoint_graphs(&xyz, &sp, 3, &NeighbourParams::default()).unwrap();
        assert_eq!(g.neighbours.row(0), &[1, 2]);
    }

    #[test]
    fn bad_input_is_named() {
        let err = superpoint_graphs(&[[0.0; 3]], &[3], 2, &NeighbourParams::default()).unwrap_err();
        assert!(err.to_string().contains("out of range"), "{err}");
        let err = superpoint_graphs(
            &[[f32::NAN, 0.0, 0.0]],
            &[0],
            1,
            &NeighbourParams::default(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("non-finite"), "{err}");
    }
}
