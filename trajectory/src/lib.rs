//! foundobj-trajectory: the trajectories an actor submits and the learner learns from
//! ([`trajectory`]), and their records on the wire with the checks a learner applies before
//! trusting one ([`record`]), and the phase timings reported beside them ([`timing`]). Plain data, no tensors: the fuzz target of the trajectory
//! decoder, and anything else that only reads records, builds without libtorch.

pub mod record;
pub mod timing;
pub mod trajectory;

pub use record::{RecordError, RecordLimits};
pub use trajectory::{MergeStep, RolloutBatch, SeedStep, Trajectory};
