//! gRPC server reflection for both servers, in both protocol versions: `grpc.reflection.v1`
//! (current grpcurl, Postman) and `grpc.reflection.v1alpha` (grpcio-reflection's descriptor
//! database, older grpcurl builds). Each server puts both behind its [`crate::Guard`].

use tonic_reflection::pb::{v1 as pb_v1, v1alpha as pb_v1alpha};
use tonic_reflection::server::{Builder, Error, v1, v1alpha};

/// The two reflection services' own names.
const REFLECTION: [&str; 2] = [
    "grpc.reflection.v1.ServerReflection",
    "grpc.reflection.v1alpha.ServerReflection",
];

/// The reflection services (v1, v1alpha) describing `descriptor_sets` (encoded
/// `FileDescriptorSet`s: the server's own package, `grpc.health.v1`, …) and listing the
/// services of `services` and both reflection services (a package's descriptor set may describe
/// services this server does not serve).
#[allow(clippy::type_complexity)]
pub fn services(
    descriptor_sets: &[&'static [u8]],
    services: &[&str],
) -> Result<
    (
        v1::ServerReflectionServer<impl v1::ServerReflection>,
        v1alpha::ServerReflectionServer<impl v1alpha::ServerReflection>,
    ),
    Error,
> {
    let builder = || {
        let sets = descriptor_sets
            .iter()
            .chain(&[pb_v1::FILE_DESCRIPTOR_SET, pb_v1alpha::FILE_DESCRIPTOR_SET]);
        let names = services.iter().chain(&REFLECTION);
        let b = sets.fold(
            Builder::configure().include_reflection_service(false),
            |b, set| b.register_encoded_file_descriptor_set(set),
        );
        names.fold(b, |b, name| b.with_service_name(*name))
    };
    Ok((builder().build_v1()?, builder().build_v1alpha()?))
}
