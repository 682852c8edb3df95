//! gRPC server reflection for both servers, in both protocol versions: `grpc.reflection.v1`
//! (current grpcurl, Postman) and `grpc.reflection.v1alpha` (grpcio-reflection's descriptor
//! database, older grpcurl builds). Each server puts both behind its [`crate::Guard`].

use tonic_reflection::server::{Builder, Error, v1, v1alpha};

/// The reflection services (v1, v1alpha) describing `descriptor_sets` (encoded
/// `FileDescriptorSet`s: the server's own package, `grpc.health.v1`, …).
#[allow(clippy::type_complexity)]
pub fn services(
    descriptor_sets: &[&'static [u8]],
) -> Result<
    (
        v1::ServerReflectionServer<impl v1::ServerReflection>,
        v1alpha::ServerReflectionServer<impl v1alpha::ServerReflection>,
    ),
    Error,
> {
    let builder = || {
        descriptor_sets.iter().fold(Builder::configure(), |b, set| {
            b.register_encoded_file_descriptor_set(set)
        })
    };
    Ok((builder().build_v1()?, builder().build_v1alpha()?))
}
