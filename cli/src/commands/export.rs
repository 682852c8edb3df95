//! `foundobj export`: a run's pseudo masks as ScanNet benchmark prediction files (and, with
//! `--ply`, coloured PLY files of the masks per scene).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_core::eval::ScenePred;
use foundobj_core::export::{write_coloured_ply, write_prediction_files};
use foundobj_core::mesh::Mesh;
use foundobj_store::RunDir;
use foundobj_store::predictions::{MaskSet, scene_predictions};
use foundobj_store::pseudo::PseudoStore;
use foundobj_store::training_scenes;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder (written by `foundobj train`).
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Prediction folder to write (PRED_DIR/<scene>.txt + PRED_DIR/pred_mask/).
    #[arg(long, value_name = "PRED_DIR")]
    pub out: PathBuf,
    /// Also write PRED_DIR/ply/<scene>.ply, every vertex coloured by its mask.
    #[arg(long)]
    pub ply: bool,
    /// Only the agent's masks (default: the agent's and the NCut masks, the training targets).
    #[arg(long)]
    pub agent_only: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let run = RunDir {
        root: args.run.clone(),
    };
    let config = run.outline()?;
    if !run.pseudo().is_dir() {
        bail!(
            "{}: the run has no pseudo-label store",
            run.pseudo().display()
        );
    }
    let dataset = Dataset::open(&config.dataset)
        .with_context(|| format!("opening dataset {}", config.dataset.display()))?;
    let store = PseudoStore::open(&run.pseudo(), config.pseudo)?;
    let set = if args.agent_only {
        MaskSet::Agent
    } else {
        MaskSet::AgentAndNcut
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut total = 0;
    let scenes = training_scenes(&dataset, &config.split)?;
    for name in &scenes {
        let scene = dataset.load_scene(name)?;
        let pred = scene_predictions(&store, &scene, set, config.pseudo.ncut_score);
        write_prediction_files(&args.out, name, scene.num_points(), &pred)?;
        if args.ply {
            write_mask_ply(&args.out, &scene, &pred)?;
        }
        total += pred.instances.len();
    }
    eprintln!(
        "wrote {total} masks for {} scenes to {}",
        scenes.len(),
        args.out.display()
    );
    Ok(())
}

/// Writes `OUT/ply/<scene>.ply`: the scene's mesh with every vertex coloured by its mask in
/// `pred` (shared by `export --ply` and `segment --ply`).
pub fn write_mask_ply(out: &Path, scene: &Scene, pred: &ScenePred) -> anyhow::Result<()> {
    let dir = out.join("ply");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mesh = Mesh {
        vertices: scene.xyz.clone(),
        colors: Some(scene.rgb.clone()),
        alpha: None,
        normals: Some(scene.normal.clone()),
        faces: scene.faces.clone().unwrap_or_default(),
    };
    write_coloured_ply(&dir.join(format!("{}.ply", scene.name)), &mesh, pred)?;
    Ok(())
}
