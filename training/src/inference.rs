//! Inference with a trained agent (`foundobj segment`, issue 8): the last checkpoint's
//! backbone and policies segment a whole scene without any reward.
//!
//! For one scene: the scene prepared without augmentation, its superpoint features without
//! gradient, every label-free "possible" superpoint as an anchor (not a random subset), one
//! greedy trajectory per anchor (seed step argmax, merge step `p > 0.5`) for up to
//! `max_steps`, and (with `best_of > 1`) further sampled trajectories of which the most
//! confident is kept per anchor. The rollout asks a [`RewardScorer`]; [`NeverAccept`] is the
//! scorer of inference without a reward server, so every trajectory runs to `max_steps` or
//! until its frontier is empty. The final regions are scored by the policy's own confidence
//! ([`MaskScore`]) and deduplicated as the pseudo-label store does (NMS at IoU `nms_iou`, then
//! inclusion `inclusion`, areas in voxels; [`crate::dedup`]).
//!
//! With [`SegmentOptions::with_ncut`] the scene's NCut masks (REFERENCE §5, label-free) join
//! the candidates ranked above the agent's, exactly as the pseudo-label store combines them
//! during training: the masks are then the NCut masks plus the agent's masks that no NCut mask
//! duplicates — the training targets of the reference, made for a scene never trained on.
//!
//! Nothing here reads ground truth.

use std::str::FromStr;
use std::time::Instant;

use foundobj_agent::augment::AugmentConfig;
use foundobj_agent::rollout::{Sampled, run_task};
use foundobj_agent::trajectory::Trajectory;
use foundobj_agent::{PrepareConfig, PreparedScene};
use foundobj_core::Scene;
use foundobj_core::eval::ScenePred;
use foundobj_core::ncut::ncut_masks;
use foundobj_models::backbone::Backbone;
use foundobj_models::policy::PolicyNet;
use foundobj_scoring::{Candidate, RewardScorer, RewardVerdict, SceneBank, ScoreError};
use tch::{Device, nn};

use crate::checkpoint::Checkpoints;
use crate::config::{TrainConfig, mix};
use crate::dedup::{MaskRef, remove_duplications};
use crate::error::{Result, TrainingError};
use crate::run_dir::RunDir;

/// How a trajectory's final region is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskScore {
    /// The mean, over the trajectory's merge steps and neighbour slots, of the merge policy's
    /// probability of the action it took (`p` for a merge, `1 − p` for a refusal): how sure
    /// the policy was of every decision that made the region.
    Confidence,
    /// The critic's value at the last merge step: the return the agent expected from the
    /// state the final region was made from (high when the merge was expected to succeed).
    Value,
    /// The reward's pseudo-label score of an accepted final region (REFERENCE §2.8); needs a
    /// scorer that accepts regions (a reward server), and no other region gets a score.
    Reward,
}

impl FromStr for MaskScore {
    type Err = TrainingError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "confidence" => Ok(MaskScore::Confidence),
            "value" => Ok(MaskScore::Value),
            "reward" => Ok(MaskScore::Reward),
            other => Err(TrainingError::Config(format!(
                "mask score {other:?}: expected confidence, value or reward"
            ))),
        }
    }
}

impl MaskScore {
    /// The name `from_str` reads.
    pub fn name(self) -> &'static str {
        match self {
            MaskScore::Confidence => "confidence",
            MaskScore::Value => "value",
            MaskScore::Reward => "reward",
        }
    }

    /// The score of `t`'s final region (`None` when it took no merge step: a lone seed is
    /// never a mask, as in training, where such a trajectory is never scored).
    pub fn of(self, t: &Trajectory) -> Option<f64> {
        self.after_step(t, t.merges.len().checked_sub(1)?)
    }

    /// The score of the region `t` had after merge step `step` (0-based), from the steps up
    /// to it.
    pub fn after_step(self, t: &Trajectory, step: usize) -> Option<f64> {
        let merges = t.merges.get(..=step)?;
        Some(match self {
            MaskScore::Confidence => {
                let (sum, n) = merges
                    .iter()
                    .flat_map(|m| m.log_probs.iter().skip(1))
                    .fold((0.0, 0usize), |(s, n), &lp| {
                        (s + f64::from(lp).exp(), n + 1)
                    });
                if n == 0 { 0.0 } else { sum / n as f64 }
            }
            MaskScore::Value => f64::from(merges[step].value),
            MaskScore::Reward => {
                if step + 1 != t.merges.len() {
                    return None;
                }
                t.verdict?.pseudo_score()?
            }
        })
    }
}

/// The region `t` had after merge step `step` (0-based): the next step's starting region, or
/// the final one.
fn region_after(t: &Trajectory, step: usize) -> &[u32] {
    t.merges.get(step + 1).map_or(&t.region, |m| &m.region)
}

/// How a scene is segmented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// The mask score.
    pub score: MaskScore,
    /// Trajectories per anchor: the greedy one, then `best_of − 1` sampled ones; the best
    /// scored is kept (1 = greedy only).
    pub best_of: usize,
    /// Seed of the voxel subsample and of the rollouts' draws (candidate and neighbour slots,
    /// sampled actions).
    pub seed: u64,
    /// Every region a trajectory passes through after a merge step is a candidate mask (scored
    /// from the steps up to it), not only its final region: without a reward nothing stops a
    /// trajectory when it has found an object, so the object may be an earlier region.
    pub every_step: bool,
    /// Only regions the scorer accepted are masks (with a reward server; trajectories then
    /// stop on success, as in training).
    pub accepted_only: bool,
    /// Add the scene's NCut masks (the run's `[train.ncut]` settings), scored `ncut_score`
    /// plus `10⁻⁶ ×` their voxels so that they rank first and by size. As in the pseudo-label
    /// store, every NCut mask is kept and only agent masks that duplicate none of them stay.
    /// Needs the scene's semantic features.
    pub with_ncut: bool,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions {
            score: MaskScore::Value,
            best_of: 1,
            seed: 0,
            every_step: false,
            accepted_only: false,
            with_ncut: false,
        }
    }
}

/// A scorer that never accepts a region: inference without reward servers.
#[derive(Debug, Clone, Copy, Default)]
pub struct NeverAccept;

impl RewardScorer for NeverAccept {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        _banks: &[SceneBank],
    ) -> Vec<std::result::Result<RewardVerdict, ScoreError>> {
        let verdict = RewardVerdict {
            success: false,
            semantic_ok: false,
            geometric_ok: false,
            cost: 1.0,
            s3d: 0.0,
            success_at_default: false,
        };
        vec![Ok(verdict); candidates.len()]
    }
}

/// One mask of a segmentation.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMask {
    /// Superpoints, ascending and distinct.
    pub superpoints: Vec<u32>,
    /// The mask score ([`MaskScore`]).
    pub score: f64,
}

/// A scene's segmentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Scene id.
    pub scene: String,
    /// The deduplicated masks, best score first.
    pub masks: Vec<SegmentMask>,
    /// Anchors (possible superpoints).
    pub anchors: usize,
    /// Trajectories kept (one per anchor whose environment was large enough).
    pub trajectories: usize,
    /// The agent's masks before deduplication.
    pub candidates: usize,
    /// NCut masks of the scene (all of them are among `masks`; 0 without
    /// [`SegmentOptions::with_ncut`]).
    pub ncut_candidates: usize,
}

/// A trained agent loaded for inference.
pub struct Segmenter {
    config: TrainConfig,
    device: Device,
    backbone: Backbone,
    policy: PolicyNet,
    iteration: u64,
    // Owns the parameters the networks use.
    _vars: nn::VarStore,
}

impl std::fmt::Debug for Segmenter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Segmenter")
            .field("iteration", &self.iteration)
            .field("device", &self.device)
            .finish_non_exhaustive()
    }
}

impl Segmenter {
    /// The networks of `config` with the weights of `run`'s last checkpoint (the same var
    /// paths as the learner's: `backbone`, `policy`).
    pub fn load(run: &RunDir, config: TrainConfig) -> Result<Self> {
        config.validate()?;
        let dir = run.checkpoints();
        if !dir.join("state.json").is_file() {
            return Err(TrainingError::MissingCheckpoint(format!(
                "{}: the run has no checkpoint (no state.json; train it first)",
                dir.display()
            )));
        }
        let device = config.compute_device()?;
        let mut vars = nn::VarStore::new(device);
        let backbone = Backbone::new(&(vars.root() / "backbone"), config.backbone);
        let policy = PolicyNet::new(&(vars.root() / "policy"), config.policy);
        let state = Checkpoints::new(&dir)?.load(&mut vars).map_err(|e| {
            TrainingError::Corrupt(format!(
                "{}: the checkpoint does not fit the run's config.toml: {e}",
                dir.display()
            ))
        })?;
        Ok(Segmenter {
            config,
            device,
            backbone,
            policy,
            iteration: state.iteration,
            _vars: vars,
        })
    }

    /// The training iteration of the loaded checkpoint.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The run's configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Segments `scene` (see the module documentation); `scorer` is [`NeverAccept`] for
    /// inference without rewards.
    pub fn segment(
        &self,
        scene: &Scene,
        scorer: &dyn RewardScorer,
        options: &SegmentOptions,
    ) -> Result<Segmentation> {
        if options.best_of == 0 {
            return Err(TrainingError::Config("best_of must be ≥ 1".into()));
        }
        let prepare = PrepareConfig {
            augment: AugmentConfig {
                enabled: false,
                ..self.config.prepare.augment
            },
            ..self.config.prepare
        };
        let start = Instant::now();
        let prepared = PreparedScene::new(scene, options.seed, &prepare)?;
        let prepare_s = start.elapsed().as_secs_f64();
        let input = prepared.backbone_input(self.device)?;
        let features = tch::no_grad(|| self.backbone.forward(&input));
        let features_s = start.elapsed().as_secs_f64() - prepare_s;
        let anchors = prepared.possible_ids();
        let mut best: Option<(Sampled, Vec<Option<f64>>)> = None;
        for k in 0..options.best_of {
            let rollout = foundobj_agent::RolloutConfig {
                greedy: k == 0,
                ..self.config.rollout
            };
            let sampled = run_task(
                &self.policy,
                &prepared,
                &features,
                &anchors,
                mix(options.seed, 0x5e9_0000 + k as u64),
                scorer,
                &rollout,
            )?;
            let scores: Vec<Option<f64>> = sampled
                .trajectories
                .iter()
                .map(|t| options.score.of(t))
                .collect();
            best = Some(match best {
                None => (sampled, scores),
                Some((mut kept, mut kept_scores)) => {
                    // The same anchors give the same skips, so trajectories pair up in order.
                    for (i, t) in sampled.trajectories.into_iter().enumerate() {
                        if scores[i].unwrap_or(f64::NEG_INFINITY)
                            > kept_scores[i].unwrap_or(f64::NEG_INFINITY)
                        {
                            kept.trajectories[i] = t;
                            kept_scores[i] = scores[i];
                        }
                    }
                    (kept, kept_scores)
                }
            });
        }
        let (sampled, _) = best.expect("best_of ≥ 1");
        let rollout_s = start.elapsed().as_secs_f64() - prepare_s - features_s;
        let min_voxels = self.config.pseudo.min_voxels;
        let sp_voxels = &prepared.sp_voxels;
        let candidates: Vec<SegmentMask> = sampled
            .trajectories
            .iter()
            .filter(|t| !options.accepted_only || t.success())
            .flat_map(|t| {
                let last = t.merges.len();
                let first = if options.every_step && !options.accepted_only {
                    0
                } else {
                    last.saturating_sub(1)
                };
                (first..last).filter_map(move |step| {
                    let score = options.score.after_step(t, step)?;
                    let region = region_after(t, step);
                    let voxels: u32 = region.iter().map(|&s| sp_voxels[s as usize]).sum();
                    (voxels > min_voxels).then(|| SegmentMask {
                        superpoints: region.to_vec(),
                        score,
                    })
                })
            })
            .collect();
        let count = candidates.len();
        let mut masks = self.deduplicated(candidates, &[], sp_voxels);
        let mut ncut_candidates = 0;
        if options.with_ncut {
            // As the pseudo-label store does: the agent's survivors are deduplicated once
            // more together with the NCut masks (which outrank them), and every NCut mask is
            // kept.
            let ncut_score = self.config.pseudo.ncut_score;
            let ncut: Vec<SegmentMask> = ncut_masks(scene, &self.config.ncut)?
                .into_iter()
                .map(|m| SegmentMask {
                    score: ncut_score + f64::from(m.voxels) * 1e-6,
                    superpoints: m.superpoints,
                })
                .collect();
            ncut_candidates = ncut.len();
            masks = self.deduplicated(masks, &ncut, sp_voxels);
            masks.extend(ncut);
        }
        masks.sort_by(|a, b| b.score.total_cmp(&a.score));
        tracing::debug!(
            scene = %scene.name,
            prepare_s,
            features_s,
            rollout_s,
            dedup_s = start.elapsed().as_secs_f64() - prepare_s - features_s - rollout_s,
            "segmented"
        );
        Ok(Segmentation {
            scene: scene.name.clone(),
            masks,
            anchors: anchors.len(),
            trajectories: sampled.trajectories.len(),
            candidates: count,
            ncut_candidates,
        })
    }

    /// The masks of `masks` that survive the store's duplicate removal (NMS, then inclusion)
    /// among themselves and `others` (which take part but are not returned).
    fn deduplicated(
        &self,
        masks: Vec<SegmentMask>,
        others: &[SegmentMask],
        sp_voxels: &[u32],
    ) -> Vec<SegmentMask> {
        let refs: Vec<MaskRef<'_>> = masks
            .iter()
            .chain(others)
            .map(|m| MaskRef {
                superpoints: &m.superpoints,
                score: m.score,
            })
            .collect();
        let keep = remove_duplications(
            &refs,
            sp_voxels,
            self.config.pseudo.nms_iou,
            self.config.pseudo.inclusion,
        );
        masks
            .into_iter()
            .zip(keep)
            .filter_map(|(m, k)| k.then_some(m))
            .collect()
    }
}

/// The masks as class-agnostic predictions (vertex lists, in the scene's vertex order).
pub fn scene_predictions(scene: &Scene, masks: &[SegmentMask]) -> ScenePred {
    let members = scene.superpoint_members();
    let instances = masks
        .iter()
        .map(|m| crate::predictions::instance(&members, &m.superpoints, m.score))
        .collect();
    ScenePred { instances }
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_agent::trajectory::{MergeStep, SeedStep};

    fn trajectory(merges: Vec<MergeStep>) -> Trajectory {
        Trajectory {
            scene: 0,
            anchor: 0,
            seed: SeedStep {
                candidates: vec![0],
                action: 0,
                log_prob: 0.0,
                value: 3.0,
            },
            rewards: vec![-1.0; 1 + merges.len()],
            dones: vec![false; 1 + merges.len()],
            merges,
            region: vec![0, 1],
            verdict: None,
            success_at_default: false,
        }
    }

    fn merge(log_probs: &[f32], value: f32) -> MergeStep {
        MergeStep {
            region: vec![0],
            neighbours: vec![1; log_probs.len() - 1],
            actions: vec![true; log_probs.len()],
            log_probs: log_probs.to_vec(),
            value,
        }
    }

    #[test]
    fn scores_skip_the_region_token_and_lone_seeds() {
        let (a, b) = (0.9f32.ln(), 0.6f32.ln());
        let t = trajectory(vec![merge(&[-9.0, a, b], 1.5), merge(&[-9.0, a], -0.5)]);
        let c = MaskScore::Confidence.of(&t).unwrap();
        assert!((c - (0.9 + 0.6 + 0.9) / 3.0).abs() < 1e-6, "{c}");
        assert_eq!(MaskScore::Value.of(&t), Some(-0.5));
        assert_eq!(MaskScore::Reward.of(&t), None, "not accepted");
        assert_eq!(MaskScore::Value.after_step(&t, 0), Some(1.5));
        let c0 = MaskScore::Confidence.after_step(&t, 0).unwrap();
        assert!((c0 - 0.75).abs() < 1e-6, "{c0}");
        assert_eq!(MaskScore::Value.after_step(&t, 2), None);
        assert_eq!(region_after(&t, 0), [0]);
        assert_eq!(region_after(&t, 1), [0, 1]);
        assert_eq!(MaskScore::Confidence.of(&trajectory(vec![])), None);
        assert_eq!(MaskScore::Value.of(&trajectory(vec![])), None);
        assert!("critic".parse::<MaskScore>().is_err());
        assert_eq!("value".parse::<MaskScore>().unwrap(), MaskScore::Value);
    }

    #[test]
    fn never_accept_rejects_every_candidate() {
        let c = Candidate {
            scene: "s".into(),
            superpoints: vec![1, 2],
        };
        let v = NeverAccept.score(&[c.clone(), c]);
        assert_eq!(v.len(), 2);
        assert!(v.iter().all(|r| r.as_ref().is_ok_and(|v| !v.success())));
    }
}
