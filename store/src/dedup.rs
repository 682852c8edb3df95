//! Duplicate removal among superpoint masks (REFERENCE §2.8, TR `remove_duplications`), with
//! areas measured in voxels: every superpoint weighs its voxel count.
//!
//! (a) For every mask `i` in index order, among the still-active masks whose IoU with `i` is
//! at least `iou` (`i` itself included while active), only the highest-scoring one stays
//! active (ties keep the lowest index). (b) Then every active mask more than `inclusion` of
//! whose area lies inside another single active mask is deactivated; all such tests use the
//! active set after (a), independent of score.

/// A mask to deduplicate: ascending superpoint ids and a score.
#[derive(Debug, Clone, Copy)]
pub struct MaskRef<'a> {
    /// Superpoints, ascending and distinct.
    pub superpoints: &'a [u32],
    /// Score.
    pub score: f64,
}

fn area(mask: &[u32], weight: &[u32]) -> u64 {
    mask.iter().map(|&s| weight[s as usize] as u64).sum()
}

fn intersection(a: &[u32], b: &[u32], weight: &[u32]) -> u64 {
    let (mut i, mut j, mut sum) = (0, 0, 0u64);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                sum += weight[a[i] as usize] as u64;
                i += 1;
                j += 1;
            }
        }
    }
    sum
}

/// Which masks survive (see the module documentation); `weight[s]` is superpoint `s`'s area.
pub fn remove_duplications(
    masks: &[MaskRef<'_>],
    weight: &[u32],
    iou: f64,
    inclusion: f64,
) -> Vec<bool> {
    let n = masks.len();
    let areas: Vec<u64> = masks.iter().map(|m| area(m.superpoints, weight)).collect();
    let mut inter = vec![0u64; n * n];
    for i in 0..n {
        for j in i..n {
            let v = intersection(masks[i].superpoints, masks[j].superpoints, weight);
            inter[i * n + j] = v;
            inter[j * n + i] = v;
        }
    }
    let iou_of = |i: usize, j: usize| {
        let union = areas[i] + areas[j] - inter[i * n + j];
        if union == 0 {
            0.0
        } else {
            inter[i * n + j] as f64 / union as f64
        }
    };
    let mut active = vec![true; n];
    for i in 0..n {
        let group: Vec<usize> = (0..n)
            .filter(|&j| active[j] && iou_of(i, j) >= iou)
            .collect();
        if let Some(&best) = group.iter().reduce(|a, b| {
            if masks[*b].score > masks[*a].score {
                b
            } else {
                a
            }
        }) {
            for &j in &group {
                active[j] = j == best;
            }
        }
    }
    let after_nms = active.clone();
    for i in 0..n {
        if !after_nms[i] || areas[i] == 0 {
            continue;
        }
        let covered = (0..n).any(|j| {
            j != i && after_nms[j] && inter[i * n + j] as f64 / areas[i] as f64 > inclusion
        });
        if covered {
            active[i] = false;
        }
    }
    active
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(s: &[u32], score: f64) -> MaskRef<'_> {
        MaskRef {
            superpoints: s,
            score,
        }
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_masks_and_drops_included_ones() {
        let w = [10, 10, 10, 10, 10, 10, 10, 1];
        let a = [0u32, 1, 2, 3];
        let b = [0u32, 1, 2]; // IoU with a = 30/40 = 0.75
        let c = [4u32, 5, 6, 7];
        let d = [7u32]; // inside c entirely, IoU 1/31
        let e = [3u32, 4]; // IoU with c = 10/41; half inside a, half inside c
        let masks = [m(&a, 1.0), m(&b, 2.0), m(&c, 0.5), m(&d, 9.0), m(&e, 0.1)];
        let keep = remove_duplications(&masks, &w, 0.5, 0.8);
        assert_eq!(keep, vec![false, true, true, false, true]);
        // Inclusion is independent of score: d (score 9) is still dropped inside c.
        // A mask that is 80 % inside another is kept (strictly more is needed).
        let f = [0u32, 1, 2, 3, 4];
        let g = [0u32, 1, 2, 3, 5, 6, 7, 8, 9, 10, 11];
        let w2 = [1; 12];
        let keep = remove_duplications(&[m(&f, 1.0), m(&g, 1.0)], &w2, 0.5, 0.8);
        assert_eq!(keep, vec![true, true]);
    }
}
