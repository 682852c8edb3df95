//! `foundobj superpoints`: Felzenszwalb superpoints of a mesh (or point cloud), written as
//! ScanNet's `segs.json`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use foundobj_core::ply::read_ply;
use foundobj_core::superpoints::{
    SegmentParams, relabel_consecutive, segment_mesh, segment_points, write_segs_json,
};

/// Which edge weight to use.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weight {
    /// ScanNet's normal-only weight (defaults: --k-thresh 0.01, --seg-min-verts 20).
    Scannet,
    /// FoundObj's normal × colour weight, needs vertex colours (defaults: --k-thresh 0.005,
    /// --seg-min-verts 50).
    Foundobj,
}

/// Arguments of `foundobj superpoints`.
#[derive(clap::Args, Debug)]
#[command(
    about = "Felzenszwalb superpoints of a mesh, written as ScanNet's segs.json",
    long_about = "Felzenszwalb superpoints of a PLY mesh, bit-exact with ScanNet's Segmentator \
                  (--weight scannet) or FoundObj's colour-aware variant (--weight foundobj). \
                  segIndices are union-find root vertex ids, as ScanNet writes them. A PLY \
                  without faces is segmented over its k-nearest-neighbour graph instead \
                  (normals from the file, else estimated by PCA)."
)]
pub struct Args {
    /// Input PLY file (ASCII or binary; faces optional).
    #[arg(long, value_name = "FILE.ply")]
    pub mesh: PathBuf,
    /// Felzenszwalb constant kThresh (larger: bigger segments). Default: 0.01 for
    /// --weight scannet, 0.005 for --weight foundobj.
    #[arg(long, value_name = "C")]
    pub k_thresh: Option<f32>,
    /// Segments with fewer vertices are merged into a neighbour. Default: 20 for
    /// --weight scannet, 50 for --weight foundobj.
    #[arg(long, value_name = "N")]
    pub seg_min_verts: Option<u32>,
    /// Edge weight: scannet (normals only) or foundobj (normals × colours).
    #[arg(long, value_enum, default_value_t = Weight::Scannet)]
    pub weight: Weight,
    /// Neighbours per point for the kNN graph, used only when the PLY has no faces.
    #[arg(long, value_name = "K", default_value_t = 10)]
    pub knn: usize,
    /// Output segs.json file.
    #[arg(long, value_name = "FILE.segs.json")]
    pub out: PathBuf,
}

/// Runs `foundobj superpoints`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut params = match args.weight {
        Weight::Scannet => SegmentParams::scannet(),
        Weight::Foundobj => SegmentParams::foundobj(),
    };
    if let Some(k) = args.k_thresh {
        params.k_thresh = k;
    }
    if let Some(m) = args.seg_min_verts {
        params.seg_min_verts = m;
    }
    let mesh = read_ply(&args.mesh).with_context(|| format!("reading {}", args.mesh.display()))?;
    let scene_id = args
        .mesh
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let t0 = Instant::now();
    let ids = if mesh.has_faces() {
        segment_mesh(&mesh.vertices, &mesh.faces, mesh.colors.as_deref(), &params)
    } else {
        tracing::info!(
            "{} has no faces: segmenting its {}-NN graph",
            args.mesh.display(),
            args.knn
        );
        segment_points(
            &mesh.vertices,
            mesh.normals.as_deref(),
            mesh.colors.as_deref(),
            args.knn,
            &params,
        )
    }
    .with_context(|| format!("segmenting {}", args.mesh.display()))?;
    let elapsed = t0.elapsed();
    let (_, segments) = relabel_consecutive(&ids);
    write_segs_json(
        &args.out,
        params.k_thresh,
        params.seg_min_verts,
        &scene_id,
        &ids,
    )
    .with_context(|| format!("writing {}", args.out.display()))?;
    tracing::info!(
        "{}: {} vertices, {} faces -> {segments} segments in {:.3} s (kThresh {}, segMinVerts {}, weight {:?}); wrote {}",
        args.mesh.display(),
        mesh.vertices.len(),
        mesh.faces.len(),
        elapsed.as_secs_f64(),
        params.k_thresh,
        params.seg_min_verts,
        args.weight,
        args.out.display()
    );
    Ok(())
}
