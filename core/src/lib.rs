//! foundobj-core: the scene model and its files, geometry, superpoints, synthetic data,
//! evaluation and the scoring kernels. Free of libtorch and tokio, so every process reuses it.

pub mod atomic;
pub mod baseline;
pub mod colour;
pub mod config_file;
pub mod csr;
pub mod cutcost;
pub mod dataset;
pub mod dbscan;
pub mod device;
pub mod error;
pub mod eval;
pub mod export;
pub mod features;
pub mod field_verdict;
pub mod gt;
pub mod import;
pub mod mesh;
pub mod ncut;
pub mod neighbours;
pub mod normals;
pub mod npy;
pub mod ply;
pub mod point_mask;
pub mod prepare;
pub mod scene;
pub mod scene_file;
pub mod superpoint_stats;
pub mod superpoints;
pub mod synth;
mod union_find;

pub use csr::Csr;
pub use error::{Error, Result};
pub use mesh::Mesh;
pub use scene::{Features, Scene};
