//! Evaluation of a row's predictions against the dataset's ground truth (the only place
//! `bench quality` reads `gt/`).

use std::collections::BTreeMap;

use anyhow::Context;
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_core::eval::{EvalMode, PrPoint, ScenePred, evaluate, precision_recall};
use serde::Serialize;

/// The IoU threshold of the PR curves (the one behind AP50).
pub const PR_IOU: f64 = 0.5;

/// The GT values of every evaluated scene.
pub struct GroundTruth(BTreeMap<String, Vec<u32>>);

impl GroundTruth {
    /// Reads `gt/<scene>.txt` of every scene in `scenes`; a scene without GT is an error (the
    /// table cannot be made without it).
    pub fn read(dataset: &Dataset, scenes: &[Scene]) -> anyhow::Result<Self> {
        let mut gt = BTreeMap::new();
        for scene in scenes {
            let values = dataset
                .read_gt(&scene.name, scene.num_points())?
                .with_context(|| {
                    format!(
                        "scene {} has no ground truth in {}/gt/: bench quality evaluates against it",
                        scene.name,
                        dataset.root().display()
                    )
                })?;
            gt.insert(scene.name.clone(), values);
        }
        Ok(GroundTruth(gt))
    }

    /// The GT instance id (`label * 1000 + instance`, 0 = none) of every point of `scene`.
    pub fn of(&self, scene: &str) -> Option<&[u32]> {
        self.0.get(scene).map(Vec::as_slice)
    }

    /// Class-agnostic AP, AP50, AP25 and the PR curve at [`PR_IOU`] of `preds` (one per scene
    /// of `scenes`, same order).
    pub fn score(&self, scenes: &[Scene], preds: &[ScenePred]) -> anyhow::Result<SplitScore> {
        let pairs: Vec<(&[u32], &ScenePred)> = scenes
            .iter()
            .zip(preds)
            .map(|(s, p)| {
                self.of(&s.name)
                    .map(|gt| (gt, p))
                    .with_context(|| format!("no ground truth read for scene {}", s.name))
            })
            .collect::<anyhow::Result<_>>()?;
        let result = evaluate(&pairs, EvalMode::ClassAgnostic)?;
        Ok(SplitScore {
            ap: result.ap,
            ap50: result.ap50,
            ap25: result.ap25,
            masks: preds.iter().map(|p| p.instances.len()).sum(),
            scenes: scenes.len(),
            pr50: precision_recall(&pairs, PR_IOU)?,
        })
    }
}

/// A row's numbers on one split.
#[derive(Clone, Debug, Serialize)]
pub struct SplitScore {
    /// Class-agnostic AP (mean over IoU 0.50…0.90).
    pub ap: f64,
    /// AP at IoU 0.5.
    pub ap50: f64,
    /// AP at IoU 0.25.
    pub ap25: f64,
    /// Predicted masks over all scenes of the split.
    pub masks: usize,
    /// Scenes evaluated.
    pub scenes: usize,
    /// The PR curve at IoU 0.5 (ascending score).
    pub pr50: Vec<PrPoint>,
}
