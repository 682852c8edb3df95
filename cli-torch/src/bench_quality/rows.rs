//! The rows of the quality table: what each one runs, its configuration, and how `--budget`
//! turns into training iterations.

use anyhow::bail;
use foundobj_core::cutcost::CutCostVariant;
use foundobj_scoring::RewardRule;
use serde::Serialize;

use foundobj_training::RunConfig;

/// Training iterations of the full method at `--budget 1`.
pub const FULL_ITERATIONS: f64 = 200.0;

/// Training iterations of every ablation at `--budget 1`.
pub const ABLATION_ITERATIONS: f64 = 25.0;

/// What a row measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RowKind {
    /// Every superpoint of at least 100 points is a mask (the floor).
    Superpoints,
    /// The NCut baseline (REFERENCE §5).
    Ncut,
    /// A trained agent: pseudo masks on the train scenes, `segment` on the held-out ones.
    Trained,
}

/// One row of the table, before it runs.
#[derive(Clone, Debug)]
pub struct RowSpec {
    /// The row's name (`--rows` value, folder under `runs/`).
    pub name: &'static str,
    /// What the table calls it.
    pub label: String,
    /// What it measures.
    pub kind: RowKind,
    /// The run's configuration (trained rows).
    pub config: Option<RunConfig>,
}

/// Every row name, in table order.
pub const ROW_NAMES: [&str; 13] = [
    "superpoints",
    "ncut",
    "full",
    "geometric-only",
    "semantic-only",
    "cut-cost-official",
    "cut-cost-paper",
    "bank-10",
    "bank-20",
    "bank-40",
    "eps-0.02",
    "eps-0.05",
    "eps-0.1",
];

/// Iterations of a run of `base` iterations at budget 1, scaled by `budget` (at least 1).
pub fn iterations(budget: f64, base: f64) -> u64 {
    (budget * base).round().max(1.0) as u64
}

/// The rows named in `names` (every row when empty), in table order. `base` is the full
/// method's configuration; every ablation changes one thing of it and trains for the
/// ablation budget. An ablation of a reward path that `base`'s rule does not run switches to
/// the rule that runs only that path (and says so in its label): the DBSCAN eps only matters
/// to the geometric reward, the cut cost and its bank only to the semantic one.
pub fn rows(names: &[String], base: &RunConfig, budget: f64) -> anyhow::Result<Vec<RowSpec>> {
    if let Some(unknown) = names.iter().find(|n| !ROW_NAMES.contains(&n.as_str())) {
        bail!(
            "--rows: unknown row {unknown:?} (known: {})",
            ROW_NAMES.join(", ")
        );
    }
    let full_iterations = iterations(budget, FULL_ITERATIONS);
    let ablation_iterations = iterations(budget, ABLATION_ITERATIONS);
    let trained = |name: &'static str, label: String, change: &dyn Fn(&mut RunConfig)| {
        let mut config = base.clone();
        config.train.iterations = ablation_iterations;
        change(&mut config);
        RowSpec {
            name,
            label,
            kind: RowKind::Trained,
            config: Some(config),
        }
    };
    let rule_of = |c: &RunConfig| c.reward.rule;
    let semantic = |c: &mut RunConfig| {
        if !c.reward.rule.uses_semantic() {
            c.reward.rule = RewardRule::SemanticOnly;
        }
    };
    let geometric = |c: &mut RunConfig| {
        if !c.reward.rule.uses_geometric() {
            c.reward.rule = RewardRule::GeometricOnly;
        }
    };
    // The label suffix of a path ablation run under a rule other than the base's.
    let under = |c: &RowSpec| match &c.config {
        Some(config) if rule_of(config) != base.reward.rule => {
            format!(" ({})", rule_of(config))
        }
        _ => String::new(),
    };
    let mut all = Vec::new();
    for &name in ROW_NAMES.iter() {
        if !names.is_empty() && !names.iter().any(|n| n == name) {
            continue;
        }
        let spec = match name {
            "superpoints" => RowSpec {
                name,
                label: "superpoints as masks (floor)".into(),
                kind: RowKind::Superpoints,
                config: None,
            },
            "ncut" => RowSpec {
                name,
                label: "NCut baseline".into(),
                kind: RowKind::Ncut,
                config: None,
            },
            "full" => {
                let mut config = base.clone();
                config.train.iterations = full_iterations;
                RowSpec {
                    name,
                    label: format!("full method (reward {})", base.reward.rule),
                    kind: RowKind::Trained,
                    config: Some(config),
                }
            }
            "geometric-only" => trained(name, "geometric reward only".into(), &|c| {
                c.reward.rule = RewardRule::GeometricOnly
            }),
            "semantic-only" => trained(name, "semantic reward only".into(), &|c| {
                c.reward.rule = RewardRule::SemanticOnly
            }),
            "cut-cost-official" | "cut-cost-paper" => {
                let variant = if name == "cut-cost-official" {
                    CutCostVariant::Official
                } else {
                    CutCostVariant::Paper
                };
                let mut spec = trained(name, String::new(), &|c| {
                    semantic(c);
                    c.reward.cut_cost.variant = variant;
                });
                spec.label = format!(
                    "cut cost {}{}",
                    if variant == CutCostVariant::Official {
                        "official"
                    } else {
                        "paper"
                    },
                    under(&spec)
                );
                spec
            }
            "bank-10" | "bank-20" | "bank-40" => {
                let size: usize = name["bank-".len()..].parse().expect("a row name");
                let mut spec = trained(name, String::new(), &|c| {
                    semantic(c);
                    // The reference's --topk is both the bank size and the store's top-k.
                    c.reward.cut_cost.bank_size = size;
                    c.train.pseudo.top_k = size;
                });
                spec.label = format!("bank size {size}{}", under(&spec));
                spec
            }
            _ => {
                let eps: f64 = name["eps-".len()..].parse().expect("a row name");
                let mut spec = trained(name, String::new(), &|c| {
                    geometric(c);
                    c.reward.verify.eps = eps;
                });
                spec.label = format!("DBSCAN eps {eps}{}", under(&spec));
                spec
            }
        };
        all.push(spec);
    }
    Ok(all)
}

/// The key under which two trained rows are the same run: the whole configuration.
pub fn run_key(config: &RunConfig) -> anyhow::Result<String> {
    Ok(toml::to_string(config)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_scoring::ScoringConfig;
    use foundobj_training::TrainConfig;

    fn base() -> RunConfig {
        RunConfig {
            dataset: "d".into(),
            train: TrainConfig::default(),
            reward: ScoringConfig::default(),
        }
    }

    #[test]
    fn budget_scales_iterations_and_keeps_one() {
        assert_eq!(iterations(1.0, FULL_ITERATIONS), 200);
        assert_eq!(iterations(0.6, ABLATION_ITERATIONS), 15);
        assert_eq!(iterations(0.5, 20.0), 10);
        assert_eq!(iterations(0.26, 10.0), 3);
        assert_eq!(iterations(1e-6, 150.0), 1);
    }

    #[test]
    fn every_row_in_table_order_and_ablations_change_one_thing() {
        let rows = rows(&[], &base(), 1.0).unwrap();
        let names: Vec<&str> = rows.iter().map(|r| r.name).collect();
        assert_eq!(names, ROW_NAMES);
        let config = |name: &str| {
            rows.iter()
                .find(|r| r.name == name)
                .unwrap()
                .config
                .clone()
                .unwrap()
        };
        let full = config("full");
        assert_eq!(full.train.iterations, 200);
        assert_eq!(full.reward, base().reward);
        // The default base is the reference's `or`: the semantic-path ablations keep it, and
        // the reference values of bank size and variant are one run.
        assert_eq!(base().reward.rule, RewardRule::Or);
        let reference = run_key(&config("cut-cost-official")).unwrap();
        assert_eq!(config("cut-cost-official").reward.rule, RewardRule::Or);
        assert_eq!(config("semantic-only").train.iterations, 25);
        assert_eq!(run_key(&config("bank-20")).unwrap(), reference);
        assert_ne!(run_key(&config("semantic-only")).unwrap(), reference);
        assert_ne!(run_key(&config("bank-10")).unwrap(), reference);
        let bank40 = config("bank-40");
        assert_eq!(bank40.reward.cut_cost.bank_size, 40);
        assert_eq!(
            bank40.train.pseudo.top_k, 40,
            "the reference's --topk sets both"
        );
        assert_eq!(
            config("cut-cost-paper").reward.cut_cost.variant,
            CutCostVariant::Paper
        );
        // eps only matters to the geometric path, which `or` runs: those rows keep it, and
        // the reference eps is the reference run.
        let eps = config("eps-0.02");
        assert_eq!(eps.reward.rule, RewardRule::Or);
        assert_eq!(eps.reward.verify.eps, 0.02);
        assert_eq!(run_key(&config("eps-0.05")).unwrap(), reference);
        let label = &rows.iter().find(|r| r.name == "eps-0.1").unwrap().label;
        assert_eq!(label, "DBSCAN eps 0.1");
        // Under a base without the geometric path, they switch to the rule that runs it alone.
        let mut semantic = base();
        semantic.reward.rule = RewardRule::SemanticOnly;
        let rows = super::rows(&["eps-0.1".to_string()], &semantic, 1.0).unwrap();
        assert_eq!(
            rows[0].config.as_ref().unwrap().reward.rule,
            RewardRule::GeometricOnly
        );
        assert_eq!(rows[0].label, "DBSCAN eps 0.1 (geometric-only)");
    }

    #[test]
    fn a_row_subset_and_unknown_rows() {
        let names = vec!["full".to_string(), "ncut".to_string()];
        let rows = rows(&names, &base(), 0.01).unwrap();
        let got: Vec<&str> = rows.iter().map(|r| r.name).collect();
        assert_eq!(got, ["ncut", "full"]);
        assert_eq!(rows[1].config.as_ref().unwrap().train.iterations, 2);
        let err = super::rows(&["nope".to_string()], &base(), 1.0).unwrap_err();
        assert!(err.to_string().contains("unknown row \"nope\""), "{err}");
    }
}
