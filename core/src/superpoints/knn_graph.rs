//! The k-nearest-neighbour graph that stands in for mesh connectivity on point clouds.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::{Error, Result};

/// Undirected kNN edges: for every point `i`, an edge to each of its `k` nearest other points;
/// each unordered pair appears once, as `(min, max)`, sorted ascending by `(min, max)` — so
/// the result depends only on the neighbour sets, not on query order. Coincident duplicates
/// of `i` count as neighbours; `i` itself does not.
pub(crate) fn knn_edges(points: &[[f32; 3]], k: usize) -> Result<Vec<(u32, u32)>> {
    if points.len() < 2 || k == 0 {
        return Ok(Vec::new());
    }
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(points)
        .map_err(|e| Error::invalid(format!("kNN graph: building the k-d tree: {e:?}")))?;
    // k + 1: the query point itself is (normally) among the results.
    let q = NonZeroUsize::new((k + 1).min(points.len())).unwrap_or(NonZeroUsize::MIN);
    let mut pairs: Vec<u64> = Vec::with_capacity(points.len() * k);
    for (i, p) in points.iter().enumerate() {
        let i = i as u32;
        let mut taken = 0;
        for r in tree
            .query(p)
            .nearest_n::<SquaredEuclidean<f32>>(q)
            .execute()
        {
            if r.item == i || taken == k {
                continue;
            }
            taken += 1;
            let (a, b) = if r.item < i { (r.item, i) } else { (i, r.item) };
            pairs.push(((a as u64) << 32) | b as u64);
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    Ok(pairs
        .into_iter()
        .map(|x| ((x >> 32) as u32, x as u32))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_neighbours() {
        let pts: Vec<[f32; 3]> = (0..5).map(|i| [i as f32, 0.0, 0.0]).collect();
        let e = knn_edges(&pts, 1).unwrap();
        // every point's nearest other point; ties (equal distance both sides) are resolved by
        // the tree but always give an adjacent pair.
        assert!(e.iter().all(|&(a, b)| b == a + 1), "{e:?}");
        assert!(e.len() >= 3);
        let e2 = knn_edges(&pts, 10).unwrap();
        assert_eq!(e2.len(), 10); // complete graph on 5 points
    }
}
