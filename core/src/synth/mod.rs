//! Synthetic indoor scenes with ScanNet-format ground truth and DINOv2-like superpoint features
//! (DESIGN §4, the embedded default dataset).
//!
//! [`generate_room`] builds a room — floor, four walls, sometimes a ceiling — furnished with
//! parametric objects of the 18 ScanNet benchmark classes, including the cases FoundObj is
//! about: a group of touching same-class objects (chairs side by side or around a table,
//! cabinets in a row) and flat objects against a wall (pictures, windows, doors, curtains).
//! Every surface is a tessellated triangle grid, so the result is a real mesh (shared
//! vertices, faces between them) on which the mesh-based superpoint segmentation runs. Faces
//! hidden by contact (object bottoms on the floor, backs against walls, faces pressed against
//! other parts) are dropped, as are a few random holes and sometimes an unobserved region;
//! vertices are jittered along the normal and colours carry noise.
//!
//! [`simulate_sp_features`] turns a superpoint partition of such a room into semantic features:
//! a random unit prototype per class (drawn from a dataset-wide seed), a small perturbation per
//! instance (so that same-class objects look alike), the point-count-weighted mix of the
//! instances each superpoint covers, a smooth spatial drift and per-superpoint noise.

mod features;
mod furniture;
mod geometry;
pub mod objects;
pub mod report;
mod room;
pub mod scan;
mod tessellate;
mod wall_items;

use crate::{Error, Features, Mesh, Result};

/// Parameters of [`generate_room`].
#[derive(Debug, Clone, PartialEq)]
pub struct RoomParams {
    /// Fewest mesh vertices a room may have (≥ 10 000).
    pub min_points: usize,
    /// Most mesh vertices a room may have (at least 1.25 × `min_points`).
    pub max_points: usize,
    /// Fewest furniture objects (structural surfaces not counted; ≥ 1).
    pub min_objects: usize,
    /// Most furniture objects (≤ 40).
    pub max_objects: usize,
    /// Probability that the room has a (partially observed) ceiling.
    pub ceiling_probability: f64,
    /// Standard deviation of the vertex jitter along the surface normal, metres.
    pub noise_sigma: f32,
    /// Standard deviation of the per-channel colour noise, in 0..255 units. FoundObj's
    /// superpoint weight is normal × colour distance, so colours that round to the same byte
    /// give weight-0 edges: at 2.5 a room fell into ~100 superpoints, at 6 it gives the several
    /// hundred of a real scan (REFERENCE §7) with superpoints still ≥ 99 % pure.
    pub color_noise: f32,
    /// Probability that the room holds a group of 2–4 touching same-class objects.
    pub touching_group_probability: f64,
    /// Probability that the room also holds a group of 2–3 touching objects of related
    /// classes (desk and table, cabinet and bookshelf, …); 0 for the parts generator.
    pub related_group_probability: f64,
    /// Most random holes (spheres of 8–30 cm whose faces are dropped) per room.
    pub max_holes: usize,
    /// Probability of an unobserved region (upper part of a wall section and nearby ceiling).
    pub unobserved_probability: f64,
    /// Smallest room side, metres.
    pub min_room_size: f32,
    /// Largest room side, metres (a room may grow past it when its objects do not fit).
    pub max_room_size: f32,
    /// Lowest room height, metres.
    pub min_height: f32,
    /// Highest room height, metres.
    pub max_height: f32,
}

impl Default for RoomParams {
    fn default() -> Self {
        RoomParams {
            min_points: 20_000,
            max_points: 150_000,
            min_objects: 4,
            max_objects: 15,
            ceiling_probability: 0.3,
            noise_sigma: 0.003,
            color_noise: 6.0,
            touching_group_probability: 0.9,
            related_group_probability: 0.0,
            max_holes: 4,
            unobserved_probability: 0.5,
            min_room_size: 3.0,
            max_room_size: 8.0,
            min_height: 2.5,
            max_height: 3.0,
        }
    }
}

impl RoomParams {
    /// The rooms of the scan simulator: 2.5–5 m sides, as most ScanNet rooms, so that a fused
    /// 2 cm surface stays near ScanNet's vertex counts (the point range is not used).
    pub fn scanned() -> Self {
        RoomParams {
            min_room_size: 2.5,
            max_room_size: 5.0,
            related_group_probability: 1.0,
            ..RoomParams::default()
        }
    }

    /// Checks the parameters for consistency.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid(format!("RoomParams: {m}")));
        if self.min_points < 10_000 {
            return bad(format!(
                "min_points {} is below 10000 (every object needs well over 100 vertices)",
                self.min_points
            ));
        }
        if self.max_points > 20_000_000 {
            return bad(format!("max_points {} is above 20000000", self.max_points));
        }
        if self.max_points * 4 < self.min_points * 5 {
            return bad(format!(
                "max_points {} must be at least 1.25 × min_points {}",
                self.max_points, self.min_points
            ));
        }
        if self.min_objects == 0 || self.min_objects > self.max_objects || self.max_objects > 40 {
            return bad(format!(
                "object range {}..={} must satisfy 1 ≤ min ≤ max ≤ 40",
                self.min_objects, self.max_objects
            ));
        }
        for (name, p) in [
            ("ceiling_probability", self.ceiling_probability),
            (
                "touching_group_probability",
                self.touching_group_probability,
            ),
            ("unobserved_probability", self.unobserved_probability),
            ("related_group_probability", self.related_group_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(format!("{name} {p} is not a probability"));
            }
        }
        if !(self.noise_sigma.is_finite() && (0.0..=0.05).contains(&self.noise_sigma)) {
            return bad(format!(
                "noise_sigma {} must lie in 0..=0.05 m",
                self.noise_sigma
            ));
        }
        if !(self.color_noise.is_finite() && (0.0..=64.0).contains(&self.color_noise)) {
            return bad(format!(
                "color_noise {} must lie in 0..=64",
                self.color_noise
            ));
        }
        if !(self.min_room_size >= 2.5
            && self.min_room_size <= self.max_room_size
            && self.max_room_size <= 30.0)
        {
            return bad(format!(
                "room size range {}..{} m must satisfy 2.5 ≤ min ≤ max ≤ 30",
                self.min_room_size, self.max_room_size
            ));
        }
        if !(self.min_height >= 2.3 && self.min_height <= self.max_height && self.max_height <= 6.0)
        {
            return bad(format!(
                "height range {}..{} m must satisfy 2.3 ≤ min ≤ max ≤ 6",
                self.min_height, self.max_height
            ));
        }
        Ok(())
    }
}

/// One labelled object of a synthetic room: a furniture piece, a wall, the floor or the ceiling.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthObject {
    /// Instance index, 0-based; equals the object's index in [`SynthRoom::objects`].
    pub instance: u32,
    /// NYU40 class id (wall 1, floor 2, ceiling 22, furniture one of the 18 benchmark ids).
    pub nyu40: u32,
    /// ScanNet class name (`"chair"`, `"wall"`, …).
    pub class_name: &'static str,
    /// Minimum corner of the bounding box of the object's final (noisy) vertices.
    pub bbox_min: [f32; 3],
    /// Maximum corner of that bounding box.
    pub bbox_max: [f32; 3],
}

impl SynthObject {
    /// Whether this is a wall, the floor or the ceiling.
    pub fn is_structural(&self) -> bool {
        matches!(self.nyu40, 1 | 2 | 22)
    }
}

/// A generated room: the mesh and per-vertex labels.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthRoom {
    /// Vertices in metres (z up, floor at z ≈ 0), colours, triangle faces; no normals.
    pub mesh: Mesh,
    /// NYU40 class of every vertex.
    pub nyu40: Vec<u32>,
    /// Instance index of every vertex (an index into `objects`).
    pub instance: Vec<u32>,
    /// Every labelled object: floor, walls and ceiling first, then the furniture.
    pub objects: Vec<SynthObject>,
}

impl SynthRoom {
    /// ScanNet benchmark GT values, one per vertex ([`crate::gt::gt_value`]).
    pub fn gt_values(&self) -> Vec<u32> {
        self.nyu40
            .iter()
            .zip(&self.instance)
            .map(|(&c, &i)| crate::gt::gt_value(c, i))
            .collect()
    }

    /// The furniture objects (everything but walls, floor and ceiling).
    pub fn furniture(&self) -> impl Iterator<Item = &SynthObject> + '_ {
        self.objects.iter().filter(|o| !o.is_structural())
    }
}

/// Generates one room, deterministically from `seed` (ChaCha8). Errors with
/// [`Error::InvalidArgument`] when `params` are inconsistent (see [`RoomParams::validate`]) or
/// when the objects cannot be fitted into the vertex range.
pub fn generate_room(seed: u64, params: &RoomParams) -> Result<SynthRoom> {
    params.validate()?;
    room::generate(seed, params)
}

/// Parameters of [`simulate_sp_features`].
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureParams {
    /// Feature dimension.
    pub dim: usize,
    /// Seed of the class prototypes: one per dataset, so that every scene shares them.
    pub class_seed: u64,
    /// Norm of the per-instance perturbation relative to the unit prototype.
    pub instance_sigma: f32,
    /// Norm of the per-superpoint noise relative to the unit mixed feature.
    pub noise_sigma: f32,
    /// Amplitude of the smooth spatial drift (wavelengths 2–5 m), relative.
    pub spatial_sigma: f32,
    /// Cosine similarity between prototypes of related classes (chair/sofa, table/desk, …).
    pub family_similarity: f32,
    /// Cell size of the boundary bleeding, metres (image features blur across object borders
    /// over about a patch footprint); 0 turns bleeding off.
    pub bleed_radius: f32,
    /// Share of a point's feature taken from its neighbourhood's instance mix (0 = none).
    pub bleed_weight: f32,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            dim: 32,
            class_seed: 0,
            instance_sigma: 0.1,
            noise_sigma: 0.15,
            spatial_sigma: 0.1,
            family_similarity: 0.25,
            bleed_radius: 0.08,
            bleed_weight: 0.3,
        }
    }
}

impl FeatureParams {
    /// The scan simulator's feature maps: related classes closer (DINOv2 puts a table near a
    /// desk and a cabinet near a shelf); the rest as [`FeatureParams::default`].
    pub fn scanned() -> Self {
        FeatureParams {
            family_similarity: 0.75,
            ..FeatureParams::default()
        }
    }
}

/// Simulated semantic features, one unit row per superpoint (`num_superpoints × dim`).
///
/// A superpoint's feature is the normalised point-count-weighted mix of the instance vectors of
/// the points it covers (each a class prototype plus a small perturbation; each point also
/// takes `bleed_weight` of the instance mix of its neighbourhood, so features blur across
/// object borders), plus a smooth spatial drift and per-superpoint noise, normalised again. A superpoint with no point gets a
/// zero row (as an unobserved superpoint does in FoundObj's DINOv2 files). `seed` draws the
/// instance perturbations and the noise; the prototypes depend on `params.class_seed` only.
/// Errors when `superpoint` does not have one id per vertex, an id is not below
/// `num_superpoints`, or a parameter is out of range.
pub fn simulate_sp_features(
    room: &SynthRoom,
    superpoint: &[u32],
    num_superpoints: usize,
    params: &FeatureParams,
    seed: u64,
) -> Result<Features> {
    features::simulate(room, superpoint, num_superpoints, params, seed)
}
