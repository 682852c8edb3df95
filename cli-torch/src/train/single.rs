//! `foundobj train --single-process`: the learner, its rollouts and the reward scoring core
//! in this one process.

use std::path::Path;

use foundobj_core::dataset::Dataset;
use foundobj_training::Trainer;
use foundobj_training::scorer::in_process_scorer;

use super::{Args, RunConfig};

/// Trains in this process.
pub fn run(args: &Args, out: &Path, config: &RunConfig, dataset: Dataset) -> anyhow::Result<()> {
    let scorer = in_process_scorer(config, &dataset, args.center_field.as_deref())?;
    let mut trainer = Trainer::new(
        dataset,
        out,
        config.train.clone(),
        &scorer,
        Some(&scorer),
        args.resume,
    )?;
    eprintln!(
        "training {} → {} from iteration {} to {}",
        config.dataset.display(),
        out.display(),
        trainer.iteration(),
        config.train.iterations
    );
    let result = trainer.run(&|| false)?;
    let rows = trainer.metrics().rows();
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        let f = |r: &foundobj_training::metrics::MetricsRow, c: &str| {
            r.get(c).map_or("-".to_string(), |v| format!("{v:.3}"))
        };
        eprintln!(
            "success rate {} → {} (at the default threshold {} → {}); pseudo masks {}; {} it/s \
             (last)",
            f(first, "success_rate"),
            f(last, "success_rate"),
            f(first, "success_rate_at_default"),
            f(last, "success_rate_at_default"),
            f(last, "pseudo_masks"),
            f(last, "iter_per_s")
        );
    }
    if let Some(r) = result {
        println!(
            "pseudo masks (agent + NCut) on {} scenes: AP {:.3} AP50 {:.3} AP25 {:.3}; agent only: AP {:.3} AP50 {:.3} AP25 {:.3}",
            r.scenes,
            r.pseudo.ap,
            r.pseudo.ap50,
            r.pseudo.ap25,
            r.agent.ap,
            r.agent.ap50,
            r.agent.ap25
        );
    }
    if let Some(history) = super::agent_ap50_history(trainer.metrics().rows()) {
        println!("{history}");
    }
    Ok(())
}
