//! foundobj-store: what a run leaves on disk, readable without libtorch — the run folder's
//! layout ([`RunDir`]), the pseudo-label store with the reference's deduplication
//! ([`pseudo`], [`dedup`]), and its masks as ScanNet predictions ([`predictions`]). The
//! learner writes the store through `foundobj-training`, which re-exports these modules;
//! `foundobj export` reads it with nothing heavier than this crate.

pub mod dedup;
pub mod error;
pub mod predictions;
pub mod pseudo;
pub mod run_dir;

pub use error::{Result, StoreError};
pub use run_dir::{RunDir, RunOutline, training_scenes};
