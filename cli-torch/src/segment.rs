//! `foundobj segment`: inference with a trained agent (issue 8). The run's last checkpoint
//! segments every scene asked for — greedy trajectories from every label-free anchor, masks
//! scored by the policy's confidence and deduplicated (NMS, inclusion) — with no reward
//! server; the masks are written as ScanNet prediction files (score them with `foundobj
//! eval`), optionally as coloured PLYs, and `PRED_DIR/segment.json` records masks and seconds
//! per scene.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use foundobj_core::dataset::Dataset;
use foundobj_core::export::write_prediction_files;
use foundobj_reward_client::RemoteScorer;
use foundobj_reward_client::pool::RewardPool;
use foundobj_scoring::RewardScorer;
use foundobj_training::RunDir;
use foundobj_training::inference::{
    MaskScore, NeverAccept, SegmentOptions, Segmenter, scene_predictions,
};
use serde::Serialize;

use foundobj_cli::commands::export::write_mask_ply;
use foundobj_cli::commands::segment::Args;
use foundobj_training::RunConfig;

/// `segment.json`.
#[derive(Debug, Serialize)]
struct Report {
    run: PathBuf,
    checkpoint_iteration: u64,
    score: &'static str,
    best_of: usize,
    every_step: bool,
    with_ncut: bool,
    reward: Vec<String>,
    scenes: Vec<SceneReport>,
    mean_seconds: f64,
}

/// One scene of `segment.json`.
#[derive(Debug, Serialize)]
struct SceneReport {
    scene: String,
    masks: usize,
    seconds: f64,
    anchors: usize,
    trajectories: usize,
    candidates: usize,
    ncut_candidates: usize,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let score: MaskScore = args.score.parse()?;
    if args.best_of == 0 {
        bail!("--best-of must be at least 1");
    }
    let run = RunDir {
        root: args.run.clone(),
    };
    let config = RunConfig::read(&run)?;
    let segmenter = Segmenter::load(&run, config.train)?;
    let dataset = Dataset::open(&args.dataset)
        .with_context(|| format!("opening dataset {}", args.dataset.display()))?;
    let scenes = if !args.scenes.is_empty() {
        let known = dataset.scene_names();
        if let Some(missing) = args.scenes.iter().find(|s| !known.contains(s)) {
            bail!(
                "dataset {} has no scene {missing:?}",
                args.dataset.display()
            );
        }
        args.scenes.clone()
    } else if let Some(split) = &args.split {
        dataset.split(split)?.to_vec()
    } else {
        dataset.scene_names()
    };
    if scenes.is_empty() {
        bail!("no scenes to segment in {}", args.dataset.display());
    }
    // Preflight: every scene loads before the first is segmented.
    dataset.validate_scenes(&scenes)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let options = SegmentOptions {
        score,
        best_of: args.best_of,
        seed: args.seed,
        every_step: args.every_step,
        with_ncut: args.with_ncut,
        accepted_only: !args.reward.is_empty(),
    };
    if score == MaskScore::Reward && args.reward.is_empty() {
        bail!("--score reward needs --reward ADDR");
    }
    // With --reward: the reward servers behind the rollout's scorer, on a runtime of their own.
    let remote = if args.reward.is_empty() {
        None
    } else {
        let security = args.security.load()?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .context("starting the async runtime")?;
        let pool = runtime
            .block_on(RewardPool::connect(
                &args.reward,
                Duration::from_secs(60),
                1 << 30,
                &security,
            ))
            .with_context(|| format!("connecting to the reward servers {:?}", args.reward))?;
        let scorer = RemoteScorer::new(pool, runtime.handle().clone());
        Some((runtime, scorer))
    };
    let scorer: &dyn RewardScorer = match &remote {
        Some((_, s)) => s,
        None => &NeverAccept,
    };
    let mut reports = Vec::with_capacity(scenes.len());
    for name in &scenes {
        let scene = dataset.load_scene(name)?;
        let start = Instant::now();
        let seg = segmenter
            .segment(&scene, scorer, &options)
            .with_context(|| format!("segmenting {name}"))?;
        let seconds = start.elapsed().as_secs_f64();
        let pred = scene_predictions(&scene, &seg.masks);
        write_prediction_files(&args.out, name, scene.num_points(), &pred)?;
        if args.ply {
            write_mask_ply(&args.out, &scene, &pred)?;
        }
        println!(
            "{name}: {} masks ({} candidates from {} trajectories) in {seconds:.2} s",
            seg.masks.len(),
            seg.candidates,
            seg.trajectories
        );
        reports.push(SceneReport {
            scene: name.clone(),
            masks: seg.masks.len(),
            seconds,
            anchors: seg.anchors,
            trajectories: seg.trajectories,
            candidates: seg.candidates,
            ncut_candidates: seg.ncut_candidates,
        });
    }
    let mean_seconds = reports.iter().map(|r| r.seconds).sum::<f64>() / reports.len() as f64;
    println!(
        "{} scenes, {mean_seconds:.2} s per scene (checkpoint of iteration {})",
        reports.len(),
        segmenter.iteration()
    );
    let report = Report {
        run: args.run,
        checkpoint_iteration: segmenter.iteration(),
        score: score.name(),
        best_of: args.best_of,
        every_step: args.every_step,
        with_ncut: args.with_ncut,
        reward: args.reward,
        scenes: reports,
        mean_seconds,
    };
    let path = args.out.join("segment.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
