//! Synthetic training and evaluation samples for the centre field (REFERENCE §3.5), made
//! without any scene ground truth: a procedural furniture object (or a given mesh) on a floor,
//! often before a wall and among clutter ([`scene`]); depth views from a small ray caster
//! ([`raycast`]) merged into a partial scan ([`scan`]); and five sample kinds cut from it
//! ([`samples`]), each point with its target: the offset to its own object's centre, or zero.
//!
//! On disk a sample is `<dir>/<kind>.ply` (points) beside `<kind>.json`
//! ([`SampleLabels`]: kind, class, per-point object index, object centres).

pub mod raycast;
pub(crate) mod samples;
pub(crate) mod scan;
pub(crate) mod scene;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::ply::{PlyEncoding, read_ply, write_ply};
use crate::{Error, Mesh, Result};

/// The five sample kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleKind {
    /// The main object's points only (should pass).
    Object,
    /// The main object's bounding-box crop with background (should pass).
    Box,
    /// A sphere or cylinder fragment of the object (non-object: should fail).
    Fragment,
    /// A crop holding no object well (non-object: should fail).
    Crop,
    /// The bounding box of two or more objects (should fail).
    Multi,
}

impl SampleKind {
    /// Every kind, in file order.
    pub const ALL: [SampleKind; 5] = [
        SampleKind::Object,
        SampleKind::Box,
        SampleKind::Fragment,
        SampleKind::Crop,
        SampleKind::Multi,
    ];

    /// The file stem (`object`, `box`, `fragment`, `crop`, `multi`).
    pub fn name(self) -> &'static str {
        match self {
            SampleKind::Object => "object",
            SampleKind::Box => "box",
            SampleKind::Fragment => "fragment",
            SampleKind::Crop => "crop",
            SampleKind::Multi => "multi",
        }
    }

    /// Whether a correct verification passes a sample of this kind.
    pub fn expected_pass(self) -> bool {
        matches!(self, SampleKind::Object | SampleKind::Box)
    }
}

/// Parameters of the object scenes, scans and samples; defaults follow REFERENCE §3.5, sizes
/// relative to the main object's longest side where the reference uses unit-size objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ObjectDataParams {
    /// Floor square side, × object size (1.4–1.5).
    pub floor_side: (f32, f32),
    /// Probability of a wall behind the objects (0.8).
    pub wall_probability: f64,
    /// Wall height, × object size (1.2–1.5).
    pub wall_height: (f32, f32),
    /// Wall width, × object size (0.5–1.5).
    pub wall_width: (f32, f32),
    /// Probability of clutter (0.7).
    pub clutter_probability: f64,
    /// Most clutter objects (5).
    pub max_clutter: usize,
    /// Depth views per scene (12).
    pub views: usize,
    /// Camera distance, × object size (2).
    pub radius: f32,
    /// Largest |elevation| of a camera, degrees (30).
    pub elevation_deg: f32,
    /// Lowest camera height, × object size (keeps cameras above the floor).
    pub min_camera_height: f32,
    /// Field of view, degrees.
    pub fov_deg: f32,
    /// Image pixel pitch at the camera distance, metres (sets the image size).
    pub pixel_pitch: f32,
    /// Smallest image side, pixels.
    pub min_image: usize,
    /// Largest image side, pixels.
    pub max_image: usize,
    /// Fewest views merged (2).
    pub min_views: usize,
    /// Most views merged (4).
    pub max_views: usize,
    /// Visible-overlap threshold on the object's 32³ grid (0.2).
    pub visible_overlap: f32,
    /// Grid of the visible-overlap test (32).
    pub overlap_grid: usize,
    /// Depth noise σ along each ray, metres.
    pub depth_noise: f32,
    /// Voxel size of the scans, metres (0.02, the scenes' voxel size).
    pub voxel: f32,
    /// Points within this distance of the floor or the wall are background (0.01 m).
    pub contact_distance: f32,
    /// Box-crop growth factor range (1–1.2).
    pub box_scale: (f32, f32),
    /// Fewest points a sample must have.
    pub min_points: usize,
    /// Tessellation spacing of procedural parts, metres.
    pub tessellation: f32,
    /// Probability that the main object is one of the given meshes (when any are given).
    pub mesh_probability: f64,
}

impl Default for ObjectDataParams {
    fn default() -> Self {
        ObjectDataParams {
            floor_side: (1.4, 1.5),
            wall_probability: 0.8,
            wall_height: (1.2, 1.5),
            wall_width: (0.5, 1.5),
            clutter_probability: 0.7,
            max_clutter: 5,
            views: 12,
            radius: 2.0,
            elevation_deg: 30.0,
            min_camera_height: 0.15,
            fov_deg: 50.0,
            pixel_pitch: 0.012,
            min_image: 96,
            max_image: 320,
            min_views: 2,
            max_views: 4,
            visible_overlap: 0.2,
            overlap_grid: 32,
            depth_noise: 0.002,
            voxel: 0.02,
            contact_distance: 0.01,
            box_scale: (1.0, 1.2),
            min_points: 100,
            tessellation: 0.08,
            mesh_probability: 0.3,
        }
    }
}

/// One sample: points (metric), each with its object (`labels[i] = k + 1` for `centres[k]`,
/// 0 for background).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSample {
    /// Which kind.
    pub kind: SampleKind,
    /// Class of the scene's main object.
    pub class: String,
    /// Points.
    pub points: Vec<[f32; 3]>,
    /// Object of every point (0 = background).
    pub labels: Vec<u32>,
    /// Centres of the objects the labels refer to.
    pub centres: Vec<[f32; 3]>,
    /// Visible overlap of the scene's main object within this sample's points: the fraction
    /// of its surface cells (on its own `overlap_grid³` cube) that the points cover. `None`
    /// for samples written before it was recorded.
    pub main_overlap: Option<f32>,
}

impl ObjectSample {
    /// The training target of every point: `p − centre` of its object, zero for background.
    pub fn targets(&self) -> Vec<[f32; 3]> {
        self.points
            .iter()
            .zip(&self.labels)
            .map(|(p, &l)| match l {
                0 => [0.0; 3],
                k => {
                    let c = self.centres[k as usize - 1];
                    [p[0] - c[0], p[1] - c[1], p[2] - c[2]]
                }
            })
            .collect()
    }
}

/// The JSON beside a sample's PLY.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleLabels {
    /// Which kind.
    pub kind: SampleKind,
    /// Class of the scene's main object.
    pub class: String,
    /// Object of every point (0 = background, `k` = `centres[k-1]`).
    pub labels: Vec<u32>,
    /// Object centres.
    pub centres: Vec<[f32; 3]>,
    /// Visible overlap of the main object within the sample ([`ObjectSample::main_overlap`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub main_overlap: Option<f32>,
}

/// The samples of one scene drawn from `seed`: a main object of a random procedural class or,
/// with `params.mesh_probability`, one of `meshes` (name, triangle mesh). Scenes whose main
/// object is never seen well enough give no samples.
pub fn generate_object_samples(
    seed: u64,
    params: &ObjectDataParams,
    meshes: &[(String, Mesh)],
) -> Vec<ObjectSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let given = !meshes.is_empty() && rng.random_bool(params.mesh_probability);
    let (class, mesh) = if given {
        let (name, m) = &meshes[rng.random_range(0..meshes.len())];
        (name.clone(), Some(m))
    } else {
        let c = scene::MAIN_CLASSES[rng.random_range(0..scene::MAIN_CLASSES.len())];
        (c.to_string(), None)
    };
    let s = scene::build_scene(&mut rng, params, &class, mesh);
    let sc = scan::scan(&mut rng, &s, params);
    samples::cut_samples(&mut rng, &s, &sc, params)
}

/// Writes `sample` as `<dir>/<kind>.ply` and `<dir>/<kind>.json`.
pub fn write_sample(dir: &Path, sample: &ObjectSample) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let ply = dir.join(format!("{}.ply", sample.kind.name()));
    let mesh = Mesh {
        vertices: sample.points.clone(),
        ..Mesh::default()
    };
    write_ply(&ply, &mesh, PlyEncoding::BinaryLittleEndian)?;
    let json = dir.join(format!("{}.json", sample.kind.name()));
    let labels = SampleLabels {
        kind: sample.kind,
        class: sample.class.clone(),
        labels: sample.labels.clone(),
        centres: sample.centres.clone(),
        main_overlap: sample.main_overlap,
    };
    let text = serde_json::to_string(&labels).expect("labels serialise");
    std::fs::write(&json, text).map_err(|e| Error::io(&json, e))
}

/// Reads the sample whose points are in `ply` (its labels from the `.json` beside it).
pub fn read_sample(ply: &Path) -> Result<ObjectSample> {
    let mesh = read_ply(ply)?;
    let json = ply.with_extension("json");
    let text = std::fs::read_to_string(&json).map_err(|e| Error::io(&json, e))?;
    let l: SampleLabels =
        serde_json::from_str(&text).map_err(|e| Error::format(&json, e.to_string()))?;
    if l.labels.len() != mesh.vertices.len() {
        return Err(Error::format(
            &json,
            format!(
                "{} labels for {} points",
                l.labels.len(),
                mesh.vertices.len()
            ),
        ));
    }
    if let Some(bad) = l.labels.iter().find(|&&k| k as usize > l.centres.len()) {
        return Err(Error::format(
            &json,
            format!("label {bad} refers past the {} centres", l.centres.len()),
        ));
    }
    Ok(ObjectSample {
        kind: l.kind,
        class: l.class,
        points: mesh.vertices,
        labels: l.labels,
        centres: l.centres,
        main_overlap: l.main_overlap,
    })
}

/// Every sample PLY under `root` (`root/<scene>/<kind>.ply` with its `.json`), sorted; a PLY
/// without its labels (an interrupted write) is not a sample.
pub fn list_samples(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(root).map_err(|e| Error::io(root, e))?;
    for e in entries {
        let dir = e.map_err(|e| Error::io(root, e))?.path();
        if !dir.is_dir() {
            continue;
        }
        for kind in SampleKind::ALL {
            let p = dir.join(format!("{}.ply", kind.name()));
            if p.is_file() && p.with_extension("json").is_file() {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}
