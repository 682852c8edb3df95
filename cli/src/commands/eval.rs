//! `foundobj eval`: ScanNet instance-segmentation AP of benchmark prediction files against GT
//! files, class-agnostic (FoundObj's number) or per class (ScanNet's 18 classes).

use std::path::PathBuf;

use anyhow::Context;
use foundobj_core::eval::{CLASS_LABELS, EvalMode, EvalResult, GtScope, evaluate_dirs_scoped};

/// Arguments.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Every GT scene is evaluated; a GT scene without a prediction file counts as a scene without \
predictions (--predicted-only: is left out), a prediction file without a GT file is an error. AP is the mean over IoU \
0.50, 0.55, ..., 0.90; AP50 and AP25 are at IoU 0.5 and 0.25.")]
pub struct Args {
    /// Folder of ground-truth files `<scene>.txt`: one `nyu40_label*1000+instance` per vertex
    /// (0 = unannotated).
    #[arg(long, value_name = "GT_DIR")]
    pub gt: PathBuf,
    /// Folder of prediction files `<scene>.txt`, lines `<relative mask path> <label id>
    /// <confidence>`; each mask file holds one integer per vertex (non-zero = in the mask).
    #[arg(long, value_name = "PRED_DIR")]
    pub pred: PathBuf,
    /// Evaluate ScanNet's 18 classes separately (predicted labels matter) and print a row per
    /// class, instead of FoundObj's class-agnostic evaluation (all valid-class GT instances
    /// pooled, predicted labels ignored).
    #[arg(long)]
    pub per_class: bool,
    /// Print one JSON object `{"ap", "ap50", "ap25"}` (plus `"per_class": {name: {"ap", "ap50",
    /// "ap25"}}` with --per-class) instead of the table; classes without GT are null.
    #[arg(long)]
    pub json: bool,
    /// Evaluate only the GT scenes that have a prediction file, e.g. the predictions of a
    /// held-out split (`foundobj segment --split val`) against a dataset's whole `gt/`.
    #[arg(long)]
    pub predicted_only: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mode = if args.per_class {
        EvalMode::PerClass
    } else {
        EvalMode::ClassAgnostic
    };
    let scope = if args.predicted_only {
        GtScope::Predicted
    } else {
        GtScope::All
    };
    let result = evaluate_dirs_scoped(&args.gt, &args.pred, mode, scope).with_context(|| {
        format!(
            "evaluating {} against {}",
            args.pred.display(),
            args.gt.display()
        )
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", table(&result, mode));
    }
    Ok(())
}

/// The text table: per-class rows (per-class mode) and the average row.
fn table(r: &EvalResult, mode: EvalMode) -> String {
    let row = |name: &str, ap: f64, ap50: f64, ap25: f64| {
        format!("{name:<16}{ap:>9.3}{ap50:>9.3}{ap25:>9.3}\n")
    };
    let rule = "-".repeat(16 + 27) + "\n";
    let mut out = format!("{:<16}{:>9}{:>9}{:>9}\n", "class", "AP", "AP50", "AP25");
    out += &rule;
    if mode == EvalMode::PerClass {
        for name in CLASS_LABELS {
            if let Some(c) = r.per_class.get(name) {
                out += &row(name, c.ap, c.ap50, c.ap25);
            }
        }
        out += &rule;
    }
    let label = match mode {
        EvalMode::PerClass => "average",
        EvalMode::ClassAgnostic => "class-agnostic",
    };
    out += &row(label, r.ap, r.ap50, r.ap25);
    out
}
