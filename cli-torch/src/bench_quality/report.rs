//! The report: every row evaluated (`report.json`), the table (`report.md`), its figures and
//! the rendered held-out scenes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::Serialize;

use super::Scenes;
use super::measure::{GroundTruth, SplitScore};
use super::plots::{Line, pr_line, write_panels};
use super::render::{gt_labels, mask_labels, write_top_down};
use super::rows::RowKind;
use super::runs::{CurvePoint, RowOutcome};
use foundobj_training::RunConfig;

/// One evaluated row of `report.json`.
#[derive(Debug, Serialize)]
pub struct RowResult {
    /// Row name (`--rows`, `runs/<name>/`).
    pub name: String,
    /// What the table calls it.
    pub label: String,
    /// What it measures.
    pub kind: RowKind,
    /// Its masks on the train scenes (trained rows: pseudo masks, agent and NCut).
    pub train: SplitScore,
    /// Trained rows: the agent's pseudo masks only, on the train scenes.
    pub train_agent_only: Option<SplitScore>,
    /// Its masks on the held-out scenes (trained rows: `segment`'s greedy inference).
    pub heldout: SplitScore,
    /// Seconds of training.
    pub training_s: Option<f64>,
    /// Iterations trained.
    pub iterations: Option<u64>,
    /// Seconds per held-out scene of the masks (inference or baseline).
    pub heldout_s_per_scene: f64,
    /// The run folder, relative to the report (trained rows).
    pub run: Option<PathBuf>,
    /// The row whose run this row shares.
    pub reuses: Option<String>,
    /// The run's configuration (as its config.toml; trained rows).
    pub config: Option<RunConfig>,
    /// The run's training curves.
    pub curves: Vec<CurvePoint>,
}

impl RowResult {
    /// Evaluates `outcome` against the GT.
    pub fn evaluate(
        outcome: &RowOutcome,
        scenes: &Scenes,
        gt: &GroundTruth,
    ) -> anyhow::Result<Self> {
        let spec = &outcome.spec;
        Ok(RowResult {
            name: spec.name.to_string(),
            label: spec.label.clone(),
            kind: spec.kind,
            train: gt.score(&scenes.train, &outcome.train)?,
            train_agent_only: outcome
                .train_agent
                .as_ref()
                .map(|p| gt.score(&scenes.train, p))
                .transpose()?,
            heldout: gt.score(&scenes.heldout, &outcome.heldout)?,
            training_s: outcome.training_s,
            iterations: outcome.iterations,
            heldout_s_per_scene: outcome.heldout_s_per_scene,
            run: (spec.kind == RowKind::Trained).then(|| {
                PathBuf::from("runs").join(outcome.reuses.as_deref().unwrap_or(spec.name))
            }),
            reuses: outcome.reuses.clone(),
            config: spec.config.clone(),
            curves: outcome.curves.clone(),
        })
    }
}

/// What the report says about the whole table.
#[derive(Debug, Serialize)]
pub struct Context {
    /// The dataset.
    pub dataset: PathBuf,
    /// Its train scenes.
    pub train_scenes: Vec<String>,
    /// Its held-out scenes.
    pub heldout_scenes: Vec<String>,
    /// `--budget`.
    pub budget: f64,
    /// `--seed`.
    pub seed: u64,
    /// Iterations of the full method at this budget.
    pub full_iterations: u64,
    /// Iterations of every ablation at this budget.
    pub ablation_iterations: u64,
    /// Held-out inference (`--heldout`).
    pub heldout: super::Heldout,
    /// Held-out inference: trajectories per anchor (`--best-of`).
    pub best_of: usize,
    /// Held-out inference: every step's region is a candidate (`--every-step`).
    pub every_step: bool,
    /// Seconds the whole command took.
    pub wall_s: f64,
}

/// `report.json`.
#[derive(Serialize)]
struct Report<'a> {
    #[serde(flatten)]
    context: &'a Context,
    figures: Figures<'a>,
    rows: &'a [RowResult],
}

#[derive(Serialize)]
struct Figures<'a> {
    pr_curves: &'static str,
    training_curves: &'static str,
    scenes: &'a [String],
}

const PR_PNG: &str = "pr_curves.png";
const CURVES_PNG: &str = "training_curves.png";

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}", 100.0 * v)
    } else {
        "–".into()
    }
}

/// The table in Markdown (AP in percent).
pub fn table(rows: &[RowResult]) -> String {
    let mut md = String::from(
        "| row | train AP | train AP50 | train AP25 | held-out AP | held-out AP50 | held-out \
         AP25 | masks train / held-out | training s | iterations | held-out s/scene | notes |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let mut notes = Vec::new();
        if let Some(a) = &r.train_agent_only {
            notes.push(format!("agent-only train AP50 {}", num(a.ap50)));
        }
        if let Some(other) = &r.reuses {
            notes.push(format!("same run as `{other}`"));
        }
        let _ = writeln!(
            md,
            "| {} (`{}`) | {} | {} | {} | {} | {} | {} | {} / {} | {} | {} | {:.2} | {} |",
            r.label,
            r.name,
            num(r.train.ap),
            num(r.train.ap50),
            num(r.train.ap25),
            num(r.heldout.ap),
            num(r.heldout.ap50),
            num(r.heldout.ap25),
            r.train.masks,
            r.heldout.masks,
            r.training_s.map_or("–".into(), |s| format!("{s:.0}")),
            r.iterations.map_or("–".into(), |i| i.to_string()),
            r.heldout_s_per_scene,
            notes.join("; ")
        );
    }
    md
}

/// Writes `pr_curves.png` (held-out and train panels, one line per run) and
/// `training_curves.png`.
pub fn write_figures(
    out: &Path,
    rows: &[RowResult],
    outcomes: &[RowOutcome],
) -> anyhow::Result<()> {
    // One line per method: a row that reuses another's run has the same curve.
    let pr = |train: bool| -> Vec<Line> {
        rows.iter()
            .filter(|r| r.reuses.is_none())
            .map(|r| {
                let split = if train { &r.train } else { &r.heldout };
                (r.name.clone(), pr_line(&split.pr50))
            })
            .collect()
    };
    write_panels(
        &out.join(PR_PNG),
        520,
        &[
            (
                "held-out scenes: precision vs recall at IoU 0.5",
                "recall",
                pr(false),
            ),
            (
                "train scenes: precision vs recall at IoU 0.5",
                "recall",
                pr(true),
            ),
        ],
    )?;
    // One line per run (rows that reuse a run add none).
    let runs: Vec<&RowOutcome> = outcomes
        .iter()
        .filter(|o| o.spec.kind == RowKind::Trained && o.reuses.is_none())
        .collect();
    let curve = |f: fn(&CurvePoint) -> Option<f64>| -> Vec<Line> {
        runs.iter()
            .map(|o| {
                let points = o
                    .curves
                    .iter()
                    .filter_map(|c| Some((c.iteration, f(c)?)))
                    .filter(|(_, y)| y.is_finite())
                    .collect();
                (o.spec.name.to_string(), points)
            })
            .collect()
    };
    write_panels(
        &out.join(CURVES_PNG),
        420,
        &[
            (
                "trajectory success rate",
                "iteration",
                curve(|c| c.success_rate),
            ),
            ("mean return", "iteration", curve(|c| c.mean_return)),
            (
                "pseudo-mask AP50 (train scenes)",
                "iteration",
                curve(|c| c.pseudo_ap50),
            ),
        ],
    )
}

/// Renders up to `count` held-out scenes (`scenes/<scene>.png`: the full method's masks, or
/// the first trained row's, the NCut masks, and GT); the paths written, relative to `out`.
pub fn render_scenes(
    out: &Path,
    scenes: &Scenes,
    outcomes: &[RowOutcome],
    gt: &GroundTruth,
    count: usize,
) -> anyhow::Result<Vec<String>> {
    let method = outcomes
        .iter()
        .find(|o| o.spec.name == "full")
        .or_else(|| outcomes.iter().find(|o| o.spec.kind == RowKind::Trained));
    let ncut = outcomes.iter().find(|o| o.spec.kind == RowKind::Ncut);
    let dir = out.join("scenes");
    let mut written = Vec::new();
    for (i, scene) in scenes.heldout.iter().enumerate().take(count) {
        let mut panels = Vec::new();
        for o in [method, ncut].into_iter().flatten() {
            panels.push(mask_labels(scene.num_points(), &o.heldout[i]));
        }
        let values = gt
            .of(&scene.name)
            .with_context(|| format!("no ground truth read for {}", scene.name))?;
        panels.push(gt_labels(values));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let name = format!("scenes/{}.png", scene.name);
        write_top_down(&out.join(&name), scene, &panels)?;
        written.push(name);
    }
    Ok(written)
}

/// Writes `report.json` and `report.md`.
pub fn write(
    out: &Path,
    context: &Context,
    rows: &[RowResult],
    scenes: &[String],
) -> anyhow::Result<()> {
    let report = Report {
        context,
        figures: Figures {
            pr_curves: PR_PNG,
            training_curves: CURVES_PNG,
            scenes,
        },
        rows,
    };
    let path = out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    let mut md = String::from("# Segmentation quality (`foundobj bench quality`)\n\n");
    let _ = writeln!(
        md,
        "Dataset `{}`: {} train scenes, {} held-out scenes (split `val`). Budget {} (full \
         method {} iterations, ablations {}), seed {}; {:.0} s in all.\n",
        context.dataset.display(),
        context.train_scenes.len(),
        context.heldout_scenes.len(),
        context.budget,
        context.full_iterations,
        context.ablation_iterations,
        context.seed,
        context.wall_s
    );
    md.push_str(
        "Class-agnostic AP (ScanNet protocol, percent). Train scenes: a trained row's pseudo \
         masks (agent and NCut, the training targets); held-out scenes: `segment`'s \
         inference with the run's last checkpoint (see below). Baselines are computed on \
         both. Ablations change one setting of the full method and train for the ablation \
         budget; rows with the same configuration and iterations share one run. Training \
         and inference never read gt/; only this evaluation does.\n\n",
    );
    let _ = writeln!(
        md,
        "Held-out inference: {}; best of {} trajectories per anchor (1 = greedy only); {}.\n",
        match context.heldout {
            super::Heldout::Greedy => "the policy alone, no reward (`greedy`)",
            super::Heldout::Reward =>
                "the row's reward judges every region with read-only banks (the default \
                 threshold), only accepted regions are masks, scored by the reward (`reward`)",
            super::Heldout::RewardNcut =>
                "the row's reward judges every region with read-only banks (the default \
                 threshold), only accepted regions are masks, scored by the reward, and the \
                 scene's NCut masks join them as in the pseudo-label store (`reward-ncut`)",
        },
        context.best_of,
        if context.every_step {
            "every step's region is a candidate mask"
        } else {
            "final regions only"
        }
    );
    md.push_str(&table(rows));
    let _ = write!(
        md,
        "\n![PR curves at IoU 0.5]({PR_PNG})\n\n![training curves]({CURVES_PNG})\n\n\
         Held-out scenes from above (left to right: the full method's masks, the NCut masks, \
         GT instances of the evaluated classes; grey = no mask):\n\n"
    );
    for s in scenes {
        let _ = writeln!(md, "![{s}]({s})\n");
    }
    let path = out.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))
}
