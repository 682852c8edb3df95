//! `foundobj inspect`: per-scene statistics and validation of a dataset.

use std::collections::BTreeSet;
use std::path::PathBuf;

use anyhow::Context;
use foundobj_core::dataset::Dataset;
use foundobj_core::gt::{is_valid_class, read_gt};
use serde::Serialize;

/// Arguments of `foundobj inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// Print one JSON object (`scenes`: a list of per-scene statistics) instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct SceneStats {
    scene: String,
    split: String,
    points: usize,
    superpoints: usize,
    /// GT instances of the 18 evaluated classes (null without gt/).
    objects: Option<usize>,
    neighbour_degree_mean: f64,
    neighbour_degree_max: usize,
    adjacency_degree_mean: f64,
    feature_dim: usize,
    faces: usize,
}

/// Runs `foundobj inspect`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.dataset)
        .with_context(|| format!("opening {}", args.dataset.display()))?;
    let mut stats = Vec::new();
    for name in dataset.scene_names() {
        let scene = dataset.load_scene(&name)?;
        let split = dataset
            .manifest()
            .splits
            .iter()
            .filter(|(_, scenes)| scenes.contains(&name))
            .map(|(s, _)| s.as_str())
            .collect::<Vec<_>>()
            .join(",");
        // Statistics only: GT is read for the object count and never leaves this command.
        let objects = match dataset.gt_path(&name) {
            Some(path) => {
                let gt = read_gt(&path)?;
                let ids: BTreeSet<u32> = gt
                    .into_iter()
                    .filter(|&v| v > 0 && is_valid_class(v / 1000))
                    .collect();
                Some(ids.len())
            }
            None => None,
        };
        let k = scene.num_superpoints().max(1) as f64;
        stats.push(SceneStats {
            scene: name.clone(),
            split,
            points: scene.num_points(),
            superpoints: scene.num_superpoints(),
            objects,
            neighbour_degree_mean: scene.neighbours.id.len() as f64 / k,
            neighbour_degree_max: scene.neighbours.iter().map(|r| r.len()).max().unwrap_or(0),
            adjacency_degree_mean: scene.adjacency.id.len() as f64 / k,
            feature_dim: scene.sp_feature.as_ref().map_or(0, |f| f.dim),
            faces: scene.faces.as_ref().map_or(0, |f| f.len()),
        });
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "dataset": dataset.manifest().name, "scenes": stats })
        );
        return Ok(());
    }
    let m = dataset.manifest();
    println!(
        "dataset {} ({}), feature dim {}, {} scenes",
        m.name,
        args.dataset.display(),
        m.feature_dim,
        stats.len()
    );
    if !m.provenance.is_empty() {
        println!("provenance: {}", m.provenance);
    }
    println!(
        "{:<16} {:<6} {:>8} {:>6} {:>7} {:>9} {:>8} {:>8} {:>5}",
        "scene", "split", "points", "sp", "objects", "nbr mean", "nbr max", "adj mean", "feat"
    );
    for s in &stats {
        println!(
            "{:<16} {:<6} {:>8} {:>6} {:>7} {:>9.2} {:>8} {:>8.2} {:>5}",
            s.scene,
            s.split,
            s.points,
            s.superpoints,
            s.objects.map_or("-".to_string(), |o| o.to_string()),
            s.neighbour_degree_mean,
            s.neighbour_degree_max,
            s.adjacency_degree_mean,
            s.feature_dim
        );
    }
    let total_points: usize = stats.iter().map(|s| s.points).sum();
    let total_sp: usize = stats.iter().map(|s| s.superpoints).sum();
    let total_obj: usize = stats.iter().filter_map(|s| s.objects).sum();
    println!(
        "total: {total_points} points, {total_sp} superpoints, {total_obj} objects; all scenes valid"
    );
    Ok(())
}
