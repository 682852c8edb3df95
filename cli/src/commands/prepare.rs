//! `foundobj prepare`: import real data into a dataset folder.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use foundobj_core::import::scannet::{ScanSuperpoints, import_scan, read_label_map};
use foundobj_core::import::{foundobj, open_or_create, plain};
use foundobj_core::prepare::PrepareConfig;
use foundobj_core::superpoints::{EdgeWeight, SegmentParams};
use indicatif::ProgressBar;

const LAYOUTS: &str = "\
Input layouts (exactly one of --scannet-scan, --foundobj, --ply):

  --scannet-scan DIR   A raw ScanNet scan folder DIR = .../<scene> holding
                         <scene>_vh_clean_2.ply                  the mesh (vertex order is kept)
                         <scene>_vh_clean_2.0.010000.segs.json   ScanNet's segments (optional)
                         <scene>.aggregation.json                instance annotation (optional;
                                                                 also <scene>_vh_clean.aggregation.json)
                         <scene>.txt                             scan metadata; its axisAlignment is applied
                       or a folder of such scan folders (e.g. ScanNet's scans/). Ground truth
                       (gt/<scene>.txt, nyu40*1000 + instance + 1) is written when --labels-tsv
                       gives scannetv2-labels.combined.tsv. Superpoints: --superpoints official uses
                       the segs.json, compute (default) runs FoundObj's Felzenszwalb.

  --foundobj DIR       FoundObj's processed data root:
                         processed_aligns/{train,validation,test}/SSSS_ss.npy  float32 [N,12]
                             (x y z r g b nx ny nz segment semantic instance; test has 10 columns)
                         superpoints/sceneSSSS_ss_sp.npy           int [N]   (else computed)
                         superpoint_neighbors/SSSS_ss.npz          FoundObj's neighbour binary (else computed)
                         dinov2b14_spfeats/sceneSSSS_ss.npy|.safetensors   float [M,C] DINOv2 features,
                             converted from the .pth files (also dinov2b14_unscene3dspfeats/)
                       Splits follow the folders (validation -> val). GT comes from the last two columns.

  --ply FILE           A plain PLY mesh or point cloud (ASCII or binary). Normals, superpoints
                       (kNN graph when there are no faces), neighbours and adjacency are computed.

Scenes without semantic features are listed in dataset.toml's without_features, so that the
semantic reward can refuse them by name. Importing into an existing dataset adds scenes.";

/// Felzenszwalb edge weight.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Weight {
    /// ScanNet's normal-only weight (defaults 0.01 / 20).
    Scannet,
    /// FoundObj's normal × colour weight (defaults 0.005 / 50).
    Foundobj,
}

/// Which superpoints a ScanNet scan gets.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Superpoints {
    /// ScanNet's official segments (`_vh_clean_2.0.010000.segs.json`).
    Official,
    /// Felzenszwalb with --weight / --k-thresh / --seg-min-verts.
    Compute,
}

/// Arguments of `foundobj prepare`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = LAYOUTS)]
pub struct Args {
    /// A ScanNet scan folder, or a folder of scan folders.
    #[arg(long, group = "input")]
    pub scannet_scan: Option<PathBuf>,
    /// A FoundObj processed data root.
    #[arg(long, group = "input")]
    pub foundobj: Option<PathBuf>,
    /// A PLY mesh or point cloud.
    #[arg(long, group = "input")]
    pub ply: Option<PathBuf>,
    /// The dataset folder to create or add to.
    #[arg(long)]
    pub out: PathBuf,
    /// Split for --scannet-scan and --ply scenes.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Scene name for --ply (default: the file stem).
    #[arg(long)]
    pub scene: Option<String>,
    /// scannetv2-labels.combined.tsv, to write ScanNet GT for --scannet-scan.
    #[arg(long)]
    pub labels_tsv: Option<PathBuf>,
    /// Superpoints of --scannet-scan scenes.
    #[arg(long, value_enum, default_value_t = Superpoints::Compute)]
    pub superpoints: Superpoints,
    /// Felzenszwalb edge weight for computed superpoints.
    #[arg(long, value_enum, default_value_t = Weight::Foundobj)]
    pub weight: Weight,
    /// Felzenszwalb kThresh (default by --weight: 0.01 scannet, 0.005 foundobj).
    #[arg(long)]
    pub k_thresh: Option<f32>,
    /// Felzenszwalb segMinVerts (default by --weight: 20 scannet, 50 foundobj).
    #[arg(long)]
    pub seg_min_verts: Option<u32>,
    /// Keep computed superpoints per vertex instead of collapsing them onto the 2 cm grid.
    #[arg(long)]
    pub no_voxel_collapse: bool,
}

fn config(args: &Args) -> PrepareConfig {
    let mut segment = match args.weight {
        Weight::Scannet => SegmentParams::scannet(),
        Weight::Foundobj => SegmentParams::foundobj(),
    };
    segment.weight = match args.weight {
        Weight::Scannet => EdgeWeight::Scannet,
        Weight::Foundobj => EdgeWeight::Foundobj,
    };
    if let Some(k) = args.k_thresh {
        segment.k_thresh = k;
    }
    if let Some(m) = args.seg_min_verts {
        segment.seg_min_verts = m;
    }
    PrepareConfig {
        segment,
        voxel_collapse: if args.no_voxel_collapse {
            None
        } else {
            Some(0.02)
        },
        ..PrepareConfig::default()
    }
}

fn scan_dirs(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if dir.join(format!("{name}_vh_clean_2.ply")).is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            p.join(format!("{n}_vh_clean_2.ply")).is_file()
        })
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!(
            "{}: neither a ScanNet scan folder nor a folder of scan folders",
            dir.display()
        );
    }
    Ok(dirs)
}

/// Runs `foundobj prepare`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = config(&args);
    let provenance = std::env::args().collect::<Vec<_>>().join(" ");
    if let Some(dir) = &args.scannet_scan {
        let labels = args.labels_tsv.as_deref().map(read_label_map).transpose()?;
        if labels.is_none() {
            tracing::warn!("no --labels-tsv: ground truth is not written");
        }
        let superpoints = match args.superpoints {
            Superpoints::Official => ScanSuperpoints::Official,
            Superpoints::Compute => ScanSuperpoints::Compute,
        };
        let dirs = scan_dirs(dir)?;
        let mut dataset = open_or_create(&args.out, 0, &provenance)?;
        let bar = ProgressBar::new(dirs.len() as u64);
        for d in dirs {
            let name = import_scan(
                &mut dataset,
                &d,
                &args.split,
                superpoints,
                labels.as_ref(),
                &config,
            )
            .with_context(|| format!("importing {}", d.display()))?;
            bar.set_message(name);
            bar.inc(1);
        }
        bar.finish_and_clear();
    } else if let Some(root) = &args.foundobj {
        let scenes = foundobj::list_scenes(root)?;
        if scenes.is_empty() {
            bail!("{}: processed_aligns/ holds no .npy scene", root.display());
        }
        let dim = foundobj::feature_dim(root, &scenes)?;
        let mut dataset = open_or_create(&args.out, dim, &provenance)?;
        let bar = ProgressBar::new(scenes.len() as u64);
        for s in &scenes {
            foundobj::import_scene(&mut dataset, root, s, &config)
                .with_context(|| format!("importing {}", s.points.display()))?;
            bar.inc(1);
        }
        dataset.save_manifest()?;
        bar.finish_and_clear();
    } else if let Some(ply) = &args.ply {
        let mut dataset = open_or_create(&args.out, 0, &provenance)?;
        plain::import_ply(
            &mut dataset,
            ply,
            args.scene.as_deref(),
            &args.split,
            &config,
        )?;
    } else {
        bail!("give one input: --scannet-scan DIR, --foundobj DIR or --ply FILE (see --help)");
    }
    eprintln!("dataset written to {}", args.out.display());
    Ok(())
}
