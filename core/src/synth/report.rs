//! How much a dataset looks like a real scan to the method (evaluation side: it reads the
//! ground truth): superpoints straddling instances, the cosine similarity of adjacent
//! superpoints' features by how their objects relate, and what the NCut baseline makes of it.

use std::collections::HashMap;

use serde::Serialize;

use super::features::related_family;
use crate::eval::{EvalMode, EvalResult, MIN_REGION_SIZE, ScenePred, class_index, evaluate};
use crate::{Result, Scene};

/// The semantic affinity's cosine threshold (REFERENCE §3.3): pairs above it look alike.
pub const AFFINITY_THRESHOLD: f32 = 0.8;

/// How the objects under two adjacent superpoints relate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PairKind {
    /// Both superpoints mostly on one instance.
    SameInstance,
    /// Two instances of one class (two chairs).
    SameClass,
    /// Two classes of one furniture family (table, desk and counter; cabinet, shelf,
    /// refrigerator and other furniture; chair, sofa and bed; door, window, picture and
    /// curtain; toilet, sink and bathtub). Wall, floor and ceiling are unrelated to each other.
    RelatedClass,
    /// Anything else.
    Unrelated,
}

impl PairKind {
    /// Every kind, in report order.
    pub const ALL: [PairKind; 4] = [
        PairKind::SameInstance,
        PairKind::SameClass,
        PairKind::RelatedClass,
        PairKind::Unrelated,
    ];

    /// The kind's name in the report.
    pub fn name(self) -> &'static str {
        match self {
            PairKind::SameInstance => "same instance",
            PairKind::SameClass => "same class, other instance",
            PairKind::RelatedClass => "related class",
            PairKind::Unrelated => "unrelated class",
        }
    }
}

/// The cosine distribution of one kind of adjacent pair.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CosineStats {
    /// Pairs with features on both sides.
    pub pairs: usize,
    /// Mean cosine.
    pub mean: f64,
    /// 10th, 50th and 90th percentile.
    pub p10: f64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Share of pairs above [`AFFINITY_THRESHOLD`].
    pub above_threshold: f64,
}

impl CosineStats {
    fn of(mut v: Vec<f32>) -> CosineStats {
        if v.is_empty() {
            return CosineStats::default();
        }
        v.sort_by(f32::total_cmp);
        let q = |p: f64| f64::from(v[((v.len() - 1) as f64 * p).round() as usize]);
        CosineStats {
            pairs: v.len(),
            mean: v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64,
            p10: q(0.1),
            p50: q(0.5),
            p90: q(0.9),
            above_threshold: v.iter().filter(|&&x| x > AFFINITY_THRESHOLD).count() as f64
                / v.len() as f64,
        }
    }
}

/// The cosines of one kind of pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KindCosines {
    /// The kind.
    pub kind: PairKind,
    /// Its distribution.
    #[serde(flatten)]
    pub stats: CosineStats,
}

/// Why the NCut baseline missed the GT instances it did not find at IoU 0.5.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Misses {
    /// Evaluated GT instances (valid class, at least 100 points).
    pub instances: usize,
    /// Found: some NCut mask overlaps them at IoU ≥ 0.5.
    pub found: usize,
    /// Merged: the mask overlapping most covers at least half of the instance but also much
    /// else (touching objects or structure taken together).
    pub merged: usize,
    /// Split: no mask covers half of the instance, and at least two cover 15 % or more.
    pub split: usize,
    /// The rest (mostly not covered by any mask).
    pub other: usize,
}

/// The realism report of a set of scenes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealismReport {
    /// Scenes measured.
    pub scenes: usize,
    /// Mean points per scene.
    pub mean_points: f64,
    /// Mean superpoints per scene.
    pub mean_superpoints: f64,
    /// Share of superpoints with at least 10 % of their points on each of two instances.
    pub straddling_superpoints: f64,
    /// Cosines of adjacent superpoint pairs, by kind (empty without features).
    pub cosine: Vec<KindCosines>,
    /// The NCut baseline, class-agnostic (`None` without semantic features: NCut needs them).
    pub ncut: Option<EvalResult>,
    /// The superpoint floor, class-agnostic.
    pub superpoints: EvalResult,
    /// How NCut's misses split (`None` without semantic features).
    pub ncut_misses: Option<Misses>,
}

/// Majority instance (GT value) of every superpoint and whether it straddles two instances.
fn superpoint_instances(scene: &Scene, gt: &[u32]) -> (Vec<u32>, Vec<bool>) {
    let k = scene.num_superpoints();
    let mut hist: Vec<HashMap<u32, u32>> = vec![HashMap::new(); k];
    for (p, &s) in scene.superpoint.iter().enumerate() {
        *hist[s as usize].entry(gt[p]).or_insert(0) += 1;
    }
    hist.iter()
        .map(|h| {
            let total: u32 = h.values().sum();
            let mut counts: Vec<(u32, u32)> = h.iter().map(|(&g, &n)| (n, g)).collect();
            counts.sort_unstable_by(|a, b| b.cmp(a));
            let major = counts.first().map_or(0, |c| c.1);
            let straddles =
                counts.len() >= 2 && total > 0 && counts[1].0 as f64 >= 0.1 * total as f64;
            (major, straddles)
        })
        .unzip()
}

fn cosine(a: &[f32], b: &[f32]) -> Option<f32> {
    let (mut ab, mut aa, mut bb) = (0.0f32, 0.0f32, 0.0f32);
    for (x, y) in a.iter().zip(b) {
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    (aa > 0.0 && bb > 0.0).then(|| ab / (aa.sqrt() * bb.sqrt()))
}

fn pair_kind(a: u32, b: u32) -> PairKind {
    if a == b {
        PairKind::SameInstance
    } else if a / 1000 == b / 1000 {
        PairKind::SameClass
    } else if related_family(a / 1000).is_some()
        && related_family(a / 1000) == related_family(b / 1000)
    {
        PairKind::RelatedClass
    } else {
        PairKind::Unrelated
    }
}

fn classify_misses(gt: &[u32], pred: &ScenePred, misses: &mut Misses) {
    let mut sizes: HashMap<u32, usize> = HashMap::new();
    for &g in gt {
        *sizes.entry(g).or_insert(0) += 1;
    }
    for (&g, &size) in &sizes {
        if class_index(g / 1000).is_none() || size < MIN_REGION_SIZE as usize {
            continue;
        }
        misses.instances += 1;
        let mut best_iou = 0.0f64;
        let mut best_cover = 0.0f64;
        let mut covering = 0;
        for m in &pred.instances {
            let inter = m.vertices.iter().filter(|&&v| gt[v as usize] == g).count();
            let union = size + m.vertices.len() - inter;
            best_iou = best_iou.max(inter as f64 / union as f64);
            let cover = inter as f64 / size as f64;
            best_cover = best_cover.max(cover);
            if cover >= 0.15 {
                covering += 1;
            }
        }
        if best_iou >= 0.5 {
            misses.found += 1;
        } else if best_cover >= 0.5 {
            misses.merged += 1;
        } else if covering >= 2 {
            misses.split += 1;
        } else {
            misses.other += 1;
        }
    }
}

/// One scene of a [`realism_report`]: the scene, its GT values, its NCut predictions (`None`
/// for a scene without semantic features) and its superpoint-floor predictions, made by the
/// caller so that the report uses the baselines as shipped.
pub type ReportScene<'a> = (&'a Scene, &'a [u32], Option<&'a ScenePred>, &'a ScenePred);

/// The report over `scenes`. NCut is reported only when every scene has its predictions.
pub fn realism_report(scenes: &[ReportScene<'_>]) -> Result<RealismReport> {
    let mut straddling = (0usize, 0usize);
    let mut cos: HashMap<PairKind, Vec<f32>> = HashMap::new();
    let mut misses = Misses::default();
    for (scene, gt, ncut, _) in scenes {
        let (major, straddles) = superpoint_instances(scene, gt);
        straddling.0 += straddles.iter().filter(|&&s| s).count();
        straddling.1 += straddles.len();
        if let Some(f) = &scene.sp_feature {
            for (i, row) in scene.adjacency.iter().enumerate() {
                for &j in row {
                    let j = j as usize;
                    if j <= i {
                        continue;
                    }
                    if let Some(c) = cosine(f.row(i), f.row(j)) {
                        cos.entry(pair_kind(major[i], major[j]))
                            .or_default()
                            .push(c);
                    }
                }
            }
        }
        if let Some(ncut) = ncut {
            classify_misses(gt, ncut, &mut misses);
        }
    }
    let n = scenes.len().max(1) as f64;
    let ncut_in: Option<Vec<(&[u32], &ScenePred)>> =
        scenes.iter().map(|s| s.2.map(|p| (s.1, p))).collect();
    let sp_in: Vec<(&[u32], &ScenePred)> = scenes.iter().map(|s| (s.1, s.3)).collect();
    Ok(RealismReport {
        scenes: scenes.len(),
        mean_points: scenes.iter().map(|s| s.0.num_points() as f64).sum::<f64>() / n,
        mean_superpoints: scenes
            .iter()
            .map(|s| s.0.num_superpoints() as f64)
            .sum::<f64>()
            / n,
        straddling_superpoints: straddling.0 as f64 / straddling.1.max(1) as f64,
        cosine: PairKind::ALL
            .iter()
            .filter_map(|&kind| {
                cos.remove(&kind).map(|v| KindCosines {
                    kind,
                    stats: CosineStats::of(v),
                })
            })
            .collect(),
        ncut: match &ncut_in {
            Some(v) => Some(evaluate(v, EvalMode::ClassAgnostic)?),
            None => None,
        },
        superpoints: evaluate(&sp_in, EvalMode::ClassAgnostic)?,
        ncut_misses: ncut_in.is_some().then_some(misses),
    })
}

impl std::fmt::Display for RealismReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} scenes, {:.0} points and {:.0} superpoints per scene",
            self.scenes, self.mean_points, self.mean_superpoints
        )?;
        writeln!(
            f,
            "superpoints straddling two instances (≥ 10 % each): {:.1} %",
            100.0 * self.straddling_superpoints
        )?;
        if self.cosine.is_empty() {
            writeln!(f, "no semantic features")?;
        } else {
            writeln!(
                f,
                "{:<28} {:>7} {:>6} {:>6} {:>6} {:>6} {:>7}",
                "adjacent pairs", "pairs", "mean", "p10", "p50", "p90", "> 0.8"
            )?;
            for KindCosines { kind: k, stats: s } in &self.cosine {
                writeln!(
                    f,
                    "{:<28} {:>7} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>6.1}%",
                    k.name(),
                    s.pairs,
                    s.mean,
                    s.p10,
                    s.p50,
                    s.p90,
                    100.0 * s.above_threshold
                )?;
            }
        }
        let pct = |x: f64| 100.0 * x;
        match &self.ncut {
            Some(ncut) => writeln!(
                f,
                "NCut baseline: AP {:.1}  AP50 {:.1}  AP25 {:.1}",
                pct(ncut.ap),
                pct(ncut.ap50),
                pct(ncut.ap25)
            )?,
            None => writeln!(f, "NCut baseline: needs semantic features (none here)")?,
        }
        writeln!(
            f,
            "superpoint floor: AP {:.1}  AP50 {:.1}  AP25 {:.1}",
            pct(self.superpoints.ap),
            pct(self.superpoints.ap50),
            pct(self.superpoints.ap25)
        )?;
        match &self.ncut_misses {
            Some(m) => write!(
                f,
                "NCut on {} GT instances: {} found, {} merged with touching surfaces, {} split, {} other",
                m.instances, m.found, m.merged, m.split, m.other
            ),
            None => Ok(()),
        }
    }
}
