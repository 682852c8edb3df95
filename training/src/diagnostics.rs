//! How right the reward was — evaluation only. Per iteration, the regions the reward accepted
//! (what becomes pseudo labels) are matched against the GT objects of their scenes: the
//! precision of the reward (share of accepted regions that match an object at IoU ≥ 0.5, and
//! ≥ 0.25), the recall of the batch's GT objects by accepted regions (IoU ≥ 0.5), each split by
//! the path that accepted the region (geometric alone, semantic alone, both). This shows which
//! prior feeds the agent wrong targets.
//!
//! Reads ground truth, so it runs only when the dataset has `gt/`, and nothing it computes
//! reaches training: it draws no random numbers and its numbers only go to `metrics.csv`.
//! Objects are GT instances of the 18 benchmark classes with at least
//! [`MIN_REGION_SIZE`](foundobj_core::eval::MIN_REGION_SIZE) points, as the evaluation counts
//! them; IoU is over points, class-agnostic.

use std::collections::HashMap;

use foundobj_agent::Trajectory;
use foundobj_core::Scene;
use foundobj_core::eval::{MIN_REGION_SIZE, class_index};
use foundobj_scoring::RewardVerdict;

/// Which test accepted a region.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// The geometric test alone.
    Geometric = 0,
    /// The semantic test alone.
    Semantic = 1,
    /// Both tests.
    Both = 2,
}

impl Path {
    /// The path of an accepted verdict (`None` when the region was not accepted).
    pub fn of(v: &RewardVerdict) -> Option<Path> {
        if !v.success {
            return None;
        }
        match (v.geometric_ok, v.semantic_ok) {
            (true, true) => Some(Path::Both),
            (true, false) => Some(Path::Geometric),
            (false, true) => Some(Path::Semantic),
            (false, false) => None,
        }
    }

    /// The metrics column suffix (`geometric`, `semantic`, `both`).
    pub fn name(self) -> &'static str {
        match self {
            Path::Geometric => "geometric",
            Path::Semantic => "semantic",
            Path::Both => "both",
        }
    }
}

/// The GT objects of one scene: per point its object (index into `sizes`), or none.
#[derive(Debug, Clone)]
pub struct SceneObjects {
    object_of: Vec<Option<u32>>,
    sizes: Vec<u32>,
}

impl SceneObjects {
    /// The objects of per-point GT values (`nyu40 * 1000 + instance`, ScanNet's format).
    pub fn new(gt: &[u32]) -> Self {
        let mut counts: HashMap<u32, u32> = HashMap::new();
        for &v in gt {
            if v != 0 && class_index(v / 1000).is_some() {
                *counts.entry(v).or_default() += 1;
            }
        }
        let mut kept: Vec<u32> = counts
            .iter()
            .filter(|&(_, &n)| n >= MIN_REGION_SIZE)
            .map(|(&v, _)| v)
            .collect();
        kept.sort_unstable();
        let index: HashMap<u32, u32> = kept
            .iter()
            .enumerate()
            .map(|(i, &v)| (v, i as u32))
            .collect();
        SceneObjects {
            object_of: gt.iter().map(|v| index.get(v).copied()).collect(),
            sizes: kept.iter().map(|v| counts[v]).collect(),
        }
    }

    /// Objects in the scene.
    pub fn len(&self) -> usize {
        self.sizes.len()
    }

    /// Whether the scene has none.
    pub fn is_empty(&self) -> bool {
        self.sizes.is_empty()
    }

    /// The best-matching object of a region of `scene` (its superpoints) and the IoU.
    pub fn best_match(&self, scene: &Scene, superpoints: &[u32]) -> Option<(u32, f64)> {
        let mut in_region = vec![false; scene.num_superpoints()];
        for &s in superpoints {
            if let Some(slot) = in_region.get_mut(s as usize) {
                *slot = true;
            }
        }
        let mut size = 0u32;
        let mut inter: HashMap<u32, u32> = HashMap::new();
        for (p, &s) in scene.superpoint.iter().enumerate() {
            if !in_region[s as usize] {
                continue;
            }
            size += 1;
            if let Some(o) = self.object_of.get(p).copied().flatten() {
                *inter.entry(o).or_default() += 1;
            }
        }
        inter
            .into_iter()
            .map(|(o, i)| {
                let union = size + self.sizes[o as usize] - i;
                (o, f64::from(i) / f64::from(union))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
    }
}

/// One iteration's reward diagnostics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RewardDiagnostics {
    /// Accepted regions per path ([`Path`] order).
    pub accepted: [usize; 3],
    /// Of those, the ones matching an object at IoU ≥ 0.5.
    pub hits50: [usize; 3],
    /// Of those, the ones matching an object at IoU ≥ 0.25.
    pub hits25: [usize; 3],
    /// GT objects of the iteration's scenes.
    pub objects: usize,
    /// Of those, the ones some accepted region matches at IoU ≥ 0.5.
    pub recalled50: usize,
}

impl RewardDiagnostics {
    /// Of `trajectories` (batch index `b` is `scenes[b]`, whose objects are `objects[b]`;
    /// scenes without GT are `None` and left out), the accepted regions' diagnostics.
    pub fn of(
        trajectories: &[Trajectory],
        scenes: &[&Scene],
        objects: &[Option<&SceneObjects>],
    ) -> Self {
        let mut d = RewardDiagnostics {
            objects: objects.iter().flatten().map(|o| o.len()).sum(),
            ..RewardDiagnostics::default()
        };
        let mut recalled: Vec<Vec<bool>> = objects
            .iter()
            .map(|o| vec![false; o.map_or(0, |o| o.len())])
            .collect();
        for t in trajectories {
            let (Some(v), Some(Some(obj))) = (t.verdict.as_ref(), objects.get(t.scene)) else {
                continue;
            };
            let Some(path) = Path::of(v) else {
                continue;
            };
            let p = path as usize;
            d.accepted[p] += 1;
            if let Some((o, iou)) = obj.best_match(scenes[t.scene], &t.region) {
                if iou >= 0.5 {
                    d.hits50[p] += 1;
                    recalled[t.scene][o as usize] = true;
                }
                if iou >= 0.25 {
                    d.hits25[p] += 1;
                }
            }
        }
        d.recalled50 = recalled.iter().flatten().filter(|&&r| r).count();
        d
    }

    /// The metrics columns and their values (precisions only where something was accepted).
    pub fn columns(&self) -> Vec<(String, f64)> {
        let sum = |a: &[usize; 3]| a.iter().sum::<usize>();
        let share = |n: usize, of: usize| (of > 0).then(|| n as f64 / of as f64);
        let mut out = Vec::new();
        let accepted = sum(&self.accepted);
        if let Some(p) = share(sum(&self.hits50), accepted) {
            out.push(("reward_precision50".to_string(), p));
        }
        if let Some(p) = share(sum(&self.hits25), accepted) {
            out.push(("reward_precision25".to_string(), p));
        }
        if let Some(r) = share(self.recalled50, self.objects) {
            out.push(("reward_recall50".to_string(), r));
        }
        for path in [Path::Geometric, Path::Semantic, Path::Both] {
            let p = path as usize;
            out.push((format!("accepted_{}", path.name()), self.accepted[p] as f64));
            if let Some(v) = share(self.hits50[p], self.accepted[p]) {
                out.push((format!("precision50_{}", path.name()), v));
            }
        }
        out
    }
}

/// The reward's diagnostics over a whole run, from the rows of `metrics.csv` (what `eval.json`
/// and a supervised run's `summary.json` report).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RewardSummary {
    /// Iterations with diagnostics.
    pub iterations: usize,
    /// Accepted regions per path over the run.
    pub accepted: PathCounts,
    /// Share of them matching a GT object at IoU ≥ 0.5, per path and over all paths.
    pub precision50: PathShares,
    /// Share matching at IoU ≥ 0.25 over all paths.
    pub precision25: Option<f64>,
    /// Precision at IoU ≥ 0.5 of the first and of the last iteration with accepted regions:
    /// whether the targets got better as training went on.
    pub precision50_first: Option<f64>,
    /// See [`RewardSummary::precision50_first`].
    pub precision50_last: Option<f64>,
}

/// Counts per path.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PathCounts {
    /// Geometric test alone.
    pub geometric: u64,
    /// Semantic test alone.
    pub semantic: u64,
    /// Both tests.
    pub both: u64,
}

/// Shares per path and overall (`None` where nothing was accepted).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PathShares {
    /// Every accepted region.
    pub all: Option<f64>,
    /// Geometric test alone.
    pub geometric: Option<f64>,
    /// Semantic test alone.
    pub semantic: Option<f64>,
    /// Both tests.
    pub both: Option<f64>,
}

/// The run's [`RewardSummary`] from its metrics rows (`None` when no row has diagnostics).
pub fn summarise(rows: &[crate::metrics::MetricsRow]) -> Option<RewardSummary> {
    let paths = [Path::Geometric, Path::Semantic, Path::Both];
    let mut accepted = [0.0f64; 3];
    let mut hits50 = [0.0f64; 3];
    let (mut hits25, mut iterations) = (0.0f64, 0usize);
    let mut per_iteration = Vec::new();
    for row in rows {
        let Some(counts) = paths
            .iter()
            .map(|p| row.get(&format!("accepted_{}", p.name())))
            .collect::<Option<Vec<f64>>>()
        else {
            continue;
        };
        iterations += 1;
        for (i, p) in paths.iter().enumerate() {
            accepted[i] += counts[i];
            hits50[i] += counts[i] * row.get(&format!("precision50_{}", p.name())).unwrap_or(0.0);
        }
        let total: f64 = counts.iter().sum();
        hits25 += total * row.get("reward_precision25").unwrap_or(0.0);
        if let Some(p) = row.get("reward_precision50") {
            per_iteration.push(p);
        }
    }
    if iterations == 0 {
        return None;
    }
    let share = |h: f64, n: f64| (n > 0.0).then(|| h / n);
    let total: f64 = accepted.iter().sum();
    Some(RewardSummary {
        iterations,
        accepted: PathCounts {
            geometric: accepted[0] as u64,
            semantic: accepted[1] as u64,
            both: accepted[2] as u64,
        },
        precision50: PathShares {
            all: share(hits50.iter().sum(), total),
            geometric: share(hits50[0], accepted[0]),
            semantic: share(hits50[1], accepted[1]),
            both: share(hits50[2], accepted[2]),
        },
        precision25: share(hits25, total),
        precision50_first: per_iteration.first().copied(),
        precision50_last: per_iteration.last().copied(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_core::Csr;

    /// Eight superpoints of 100 points each; objects: superpoints 0–1 (chair 5001), 2–3
    /// (table 7001); 4–7 are wall (class 1, not evaluated).
    fn scene() -> (Scene, Vec<u32>) {
        let mut s = Scene {
            name: "s".into(),
            ..Scene::default()
        };
        let mut gt = Vec::new();
        for sp in 0..8u32 {
            for _ in 0..100 {
                s.xyz.push([0.0; 3]);
                s.superpoint.push(sp);
                gt.push(match sp {
                    0 | 1 => 5001,
                    2 | 3 => 7001,
                    _ => 1001,
                });
            }
        }
        s.neighbours = Csr {
            offset: (0..=8).collect(),
            id: (0..8).collect(),
        };
        (s, gt)
    }

    fn accepted(region: Vec<u32>, geometric: bool, semantic: bool) -> Trajectory {
        Trajectory {
            scene: 0,
            anchor: region[0],
            seed: foundobj_agent::SeedStep {
                candidates: vec![region[0]],
                action: 0,
                log_prob: 0.0,
                value: 0.0,
            },
            merges: Vec::new(),
            rewards: vec![-1.0, 10.0],
            dones: vec![false, true],
            region,
            verdict: Some(RewardVerdict {
                success: true,
                semantic_ok: semantic,
                geometric_ok: geometric,
                cost: 0.1,
                s3d: 0.9,
                success_at_default: true,
            }),
            success_at_default: true,
        }
    }

    #[test]
    fn precision_and_recall_by_path() {
        let (s, gt) = scene();
        let objects = SceneObjects::new(&gt);
        assert_eq!(objects.len(), 2, "the wall is not an object");
        let ts = vec![
            accepted(vec![0, 1], true, false),    // the chair: IoU 1
            accepted(vec![2], false, true),       // half the table: IoU 0.5
            accepted(vec![3, 4, 5], false, true), // a third table, two thirds wall: IoU 0.25
            accepted(vec![6, 7], true, true),     // wall only: no object
        ];
        let d = RewardDiagnostics::of(&ts, &[&s], &[Some(&objects)]);
        assert_eq!(d.accepted, [1, 2, 1]);
        assert_eq!(d.hits50, [1, 1, 0]);
        assert_eq!(d.hits25, [1, 2, 0]);
        assert_eq!((d.objects, d.recalled50), (2, 2));
        let c: HashMap<String, f64> = d.columns().into_iter().collect();
        assert_eq!(c["reward_precision50"], 0.5);
        assert_eq!(c["reward_precision25"], 0.75);
        assert_eq!(c["reward_recall50"], 1.0);
        assert_eq!(c["precision50_semantic"], 0.5);
        assert_eq!(c["accepted_both"], 1.0);
        assert!(!c.contains_key("precision50_nothing"));
        // A scene without GT counts for nothing.
        let none = RewardDiagnostics::of(&ts, &[&s], &[None]);
        assert_eq!(none, RewardDiagnostics::default());
        assert!(
            !none
                .columns()
                .iter()
                .any(|(k, _)| k == "reward_precision50")
        );
    }

    #[test]
    fn the_run_summary_weights_iterations_by_their_accepted_regions() {
        use crate::metrics::MetricsRow;
        let row = |g: f64, s: f64, pg: Option<f64>, ps: Option<f64>, p25: f64| {
            let mut r = MetricsRow::default();
            r.set("accepted_geometric", g);
            r.set("accepted_semantic", s);
            r.set("accepted_both", 0.0);
            if let Some(v) = pg {
                r.set("precision50_geometric", v);
            }
            if let Some(v) = ps {
                r.set("precision50_semantic", v);
            }
            let all = g * pg.unwrap_or(0.0) + s * ps.unwrap_or(0.0);
            r.set("reward_precision50", all / (g + s));
            r.set("reward_precision25", p25);
            r
        };
        let rows = vec![
            MetricsRow::default(),
            row(1.0, 3.0, Some(0.0), Some(1.0 / 3.0), 0.5),
            row(3.0, 1.0, Some(1.0), Some(1.0), 1.0),
        ];
        let s = summarise(&rows).unwrap();
        assert_eq!(s.iterations, 2);
        let counts = PathCounts {
            geometric: 4,
            semantic: 4,
            both: 0,
        };
        assert_eq!(s.accepted, counts);
        assert_eq!(s.precision50.all, Some(5.0 / 8.0));
        assert_eq!(s.precision50.geometric, Some(0.75));
        assert_eq!(s.precision50.semantic, Some(0.5));
        assert_eq!(s.precision50.both, None);
        assert_eq!(s.precision25, Some(0.75));
        assert_eq!(s.precision50_first, Some(0.25));
        assert_eq!(s.precision50_last, Some(1.0));
        assert_eq!(summarise(&[MetricsRow::default()]), None);
    }
}
