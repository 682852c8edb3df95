//! Running one row: the baselines' masks, or a training run in this process (its pseudo masks
//! on the train scenes) followed by `segment`'s greedy inference on the held-out scenes. No
//! ground truth is read here.

use std::cell::Cell;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use foundobj_core::Scene;
use foundobj_core::baseline::{ncut_predictions, superpoint_masks};
use foundobj_core::eval::ScenePred;
use foundobj_core::ncut::NcutConfig;
use foundobj_scoring::RewardScorer;
use foundobj_training::inference::{NeverAccept, SegmentOptions, Segmenter};
use foundobj_training::predictions::{MaskSet, scene_predictions};
use foundobj_training::{RunDir, Trainer};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use super::Scenes;
use super::rows::{RowKind, RowSpec, run_key};
use foundobj_training::RunConfig;
use foundobj_training::scorer::in_process_scorer;

/// The smallest superpoint (points) that is a mask of the superpoint floor (as `foundobj
/// baseline superpoints`).
const SUPERPOINT_MIN_POINTS: usize = 100;

/// What every row run shares.
pub struct Options<'a> {
    /// The report folder (`runs/<row>/` go under it).
    pub out: &'a Path,
    /// The centre field of the geometric rows.
    pub center_field: Option<&'a Path>,
    /// How the held-out scenes are segmented.
    pub segment: SegmentOptions,
    /// Whether the row's reward (read-only banks) judges the held-out regions.
    pub heldout_reward: bool,
}

/// One point of a run's training curves.
#[derive(Clone, Debug, Serialize)]
pub struct CurvePoint {
    /// Iteration.
    pub iteration: f64,
    /// Trajectory success rate.
    pub success_rate: Option<f64>,
    /// Mean trajectory return.
    pub mean_return: Option<f64>,
    /// Pseudo-mask AP50 on the train scenes (at evaluation iterations).
    pub pseudo_ap50: Option<f64>,
}

/// A finished row: its masks, before evaluation.
#[derive(Clone, Debug)]
pub struct RowOutcome {
    /// The row.
    pub spec: RowSpec,
    /// Masks of every train scene (trained rows: the pseudo masks, agent and NCut).
    pub train: Vec<ScenePred>,
    /// Trained rows: the agent's pseudo masks only.
    pub train_agent: Option<Vec<ScenePred>>,
    /// Masks of every held-out scene.
    pub heldout: Vec<ScenePred>,
    /// Seconds of training (trained rows).
    pub training_s: Option<f64>,
    /// Iterations trained.
    pub iterations: Option<u64>,
    /// Seconds per held-out scene of the masks' computation (inference or baseline).
    pub heldout_s_per_scene: f64,
    /// The row whose run this row shares (same configuration and iterations).
    pub reuses: Option<String>,
    /// The run's training curves.
    pub curves: Vec<CurvePoint>,
}

/// Runs `spec` (or reuses the run of an earlier row in `done` with the same configuration).
pub fn run_row(
    spec: &RowSpec,
    scenes: &Scenes,
    done: &[RowOutcome],
    options: &Options,
) -> anyhow::Result<RowOutcome> {
    match (spec.kind, &spec.config) {
        (RowKind::Superpoints, _) => {
            let start = Instant::now();
            let heldout: Vec<ScenePred> = scenes
                .heldout
                .iter()
                .map(|s| superpoint_masks(s, SUPERPOINT_MIN_POINTS))
                .collect();
            let seconds = start.elapsed().as_secs_f64();
            let train = scenes
                .train
                .iter()
                .map(|s| superpoint_masks(s, SUPERPOINT_MIN_POINTS))
                .collect();
            Ok(baseline(
                spec,
                train,
                heldout,
                seconds / scenes.heldout.len() as f64,
            ))
        }
        (RowKind::Ncut, _) => {
            let config = NcutConfig::default();
            let bar = bar(
                (scenes.train.len() + scenes.heldout.len()) as u64,
                "NCut: {bar:30} {pos}/{len} scenes {elapsed_precise}",
            );
            let ncut = |list: &[Scene]| -> anyhow::Result<Vec<ScenePred>> {
                list.par_iter()
                    .map(|s| {
                        let p = ncut_predictions(s, &config)
                            .with_context(|| format!("NCut of scene {}", s.name));
                        bar.inc(1);
                        p
                    })
                    .collect()
            };
            let start = Instant::now();
            let heldout = ncut(&scenes.heldout)?;
            let seconds = start.elapsed().as_secs_f64();
            let train = ncut(&scenes.train)?;
            bar.finish_and_clear();
            Ok(baseline(
                spec,
                train,
                heldout,
                seconds / scenes.heldout.len() as f64,
            ))
        }
        (RowKind::Trained, Some(config)) => {
            let key = run_key(config)?;
            for earlier in done {
                if let Some(c) = &earlier.spec.config
                    && run_key(c)? == key
                {
                    eprintln!(
                        "  same configuration and iterations as {}: its run is reused",
                        earlier.spec.name
                    );
                    return Ok(RowOutcome {
                        spec: spec.clone(),
                        reuses: Some(
                            earlier
                                .reuses
                                .clone()
                                .unwrap_or_else(|| earlier.spec.name.to_string()),
                        ),
                        ..earlier.clone()
                    });
                }
            }
            train_row(spec, config, scenes, options)
        }
        (RowKind::Trained, None) => {
            anyhow::bail!("row {}: a trained row without a configuration", spec.name)
        }
    }
}

fn baseline(
    spec: &RowSpec,
    train: Vec<ScenePred>,
    heldout: Vec<ScenePred>,
    heldout_s_per_scene: f64,
) -> RowOutcome {
    RowOutcome {
        spec: spec.clone(),
        train,
        train_agent: None,
        heldout,
        training_s: None,
        iterations: None,
        heldout_s_per_scene,
        reuses: None,
        curves: Vec::new(),
    }
}

fn bar(len: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}

/// One held-out scene's masks in `heldout.json`.
#[derive(Serialize)]
struct HeldoutScene<'a> {
    scene: &'a str,
    seconds: f64,
    masks: Vec<HeldoutMask<'a>>,
}

#[derive(Serialize)]
struct HeldoutMask<'a> {
    superpoints: &'a [u32],
    score: f64,
}

/// Trains `config` into `runs/<row>/` and segments the held-out scenes with its last
/// checkpoint.
fn train_row(
    spec: &RowSpec,
    config: &RunConfig,
    scenes: &Scenes,
    options: &Options,
) -> anyhow::Result<RowOutcome> {
    let dir = options.out.join("runs").join(spec.name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut config = config.clone();
    config.train.eval_every = (config.train.iterations / 10).max(1);
    let text = toml::to_string(&config).context("encoding config.toml")?;
    foundobj_core::atomic::write_atomic_bytes(&dir.join("config.toml"), text.as_bytes())?;
    let scorer = in_process_scorer(&config, &scenes.dataset, options.center_field)?;
    let mut trainer = Trainer::new(
        scenes.dataset.clone(),
        &dir,
        config.train.clone(),
        &scorer,
        Some(&scorer),
        false,
    )?;
    let bar = bar(
        config.train.iterations,
        "  training {bar:30} {pos}/{len} iterations {elapsed_precise} (eta {eta})",
    );
    let calls = Cell::new(0u64);
    let start = Instant::now();
    trainer.run(&|| {
        bar.set_position(calls.get());
        calls.set(calls.get() + 1);
        false
    })?;
    let training_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let ncut_score = config.train.pseudo.ncut_score;
    let store = trainer.store();
    let pseudo = |set: MaskSet| -> Vec<ScenePred> {
        scenes
            .train
            .iter()
            .map(|s| scene_predictions(store, s, set, ncut_score))
            .collect()
    };
    let train = pseudo(MaskSet::AgentAndNcut);
    let train_agent = pseudo(MaskSet::Agent);
    let curves = trainer
        .metrics()
        .rows()
        .iter()
        .filter_map(|r| {
            Some(CurvePoint {
                iteration: r.get("iteration")?,
                success_rate: r.get("success_rate"),
                mean_return: r.get("mean_return"),
                pseudo_ap50: r.get("pseudo_ap50"),
            })
        })
        .collect();
    let iterations = trainer.iteration();
    drop(trainer);
    drop(scorer);
    eprintln!(
        "  trained {iterations} iterations in {training_s:.0} s; segmenting the held-out scenes"
    );
    let segmenter = Segmenter::load(&RunDir { root: dir.clone() }, config.train.clone())?;
    let segment = options.segment;
    // The row's reward over the held-out scenes, judging only: with read-only banks every
    // region is judged at the default threshold, whatever the order of the anchors.
    let heldout_scorer = if options.heldout_reward {
        let mut judge = config.clone();
        judge.train.split = super::HELDOUT_SPLIT.into();
        judge.reward.update_banks = false;
        Some(in_process_scorer(
            &judge,
            &scenes.dataset,
            options.center_field,
        )?)
    } else {
        None
    };
    let scorer: &dyn RewardScorer = match &heldout_scorer {
        Some(s) => s,
        None => &NeverAccept,
    };
    let mut heldout = Vec::with_capacity(scenes.heldout.len());
    let mut segmentations = Vec::with_capacity(scenes.heldout.len());
    let start = Instant::now();
    for scene in &scenes.heldout {
        let t = Instant::now();
        let seg = segmenter
            .segment(scene, scorer, &segment)
            .with_context(|| format!("segmenting {}", scene.name))?;
        heldout.push(foundobj_training::inference::scene_predictions(
            scene, &seg.masks,
        ));
        segmentations.push((t.elapsed().as_secs_f64(), seg));
    }
    let heldout_s_per_scene = start.elapsed().as_secs_f64() / scenes.heldout.len() as f64;
    let json: Vec<HeldoutScene> = scenes
        .heldout
        .iter()
        .zip(&segmentations)
        .map(|(scene, (seconds, seg))| HeldoutScene {
            scene: &scene.name,
            seconds: *seconds,
            masks: seg
                .masks
                .iter()
                .map(|m| HeldoutMask {
                    superpoints: &m.superpoints,
                    score: m.score,
                })
                .collect(),
        })
        .collect();
    let path = dir.join("heldout.json");
    std::fs::write(&path, serde_json::to_string(&json)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(RowOutcome {
        spec: spec.clone(),
        train,
        train_agent: Some(train_agent),
        heldout,
        training_s: Some(training_s),
        iterations: Some(iterations),
        heldout_s_per_scene,
        reuses: None,
        curves,
    })
}
