//! Generates the `foundobj.v1` messages (and, with the `grpc` feature, the services) with a vendored protoc, and the file
//! descriptor set that server reflection serves.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // tonic-prost-build does not declare its inputs: without this, edits to the .proto files
    // would be silently ignored.
    println!("cargo:rerun-if-changed=proto");
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    let protoc = protoc_bin_vendored::protoc_bin_path()?;
    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(protoc);
    // Bulk arrays travel as `bytes`; decode them into `bytes::Bytes` (no copy out of the frame).
    config.bytes(["."]);
    // The services only with the `grpc` feature: the messages alone need neither tonic nor tokio.
    let grpc = std::env::var_os("CARGO_FEATURE_GRPC").is_some();
    tonic_prost_build::configure()
        .build_client(grpc)
        .build_server(grpc)
        .file_descriptor_set_path(out.join("foundobj_v1_descriptor.bin"))
        .compile_with_config(
            config,
            &[
                "proto/foundobj/v1/scene.proto",
                "proto/foundobj/v1/reward.proto",
                "proto/foundobj/v1/learner.proto",
            ],
            &["proto"],
        )?;
    Ok(())
}
