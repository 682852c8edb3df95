//! The `foundobj.v1` schema: one definition of every message that crosses a process boundary
//! (gRPC between machines, the same prost-encoded bytes over iceoryx2 on one machine).
//!
//! * `proto/foundobj/v1/scene.proto`: scene data uploaded inline (bulk arrays as `bytes`).
//! * `proto/foundobj/v1/reward.proto`: `RewardService` and the shared-memory envelope.
//! * `proto/foundobj/v1/learner.proto`: `LearnerService`, the rollout task and trajectory
//!   records, and its shared-memory envelope.
//!
//! The tonic clients and servers come with the `grpc` feature; without it the crate is the
//! messages alone. [`arrays`] holds the little-endian encoding of the bulk `bytes` fields.

pub mod arrays;

/// Generated messages of package `foundobj.v1`, and its clients and servers with the `grpc`
/// feature.
#[allow(missing_docs, clippy::all)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/foundobj.v1.rs"));

    /// The encoded `FileDescriptorSet` of the package, for gRPC server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/foundobj_v1_descriptor.bin"));
}
