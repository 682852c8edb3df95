//! The build script of every crate that links libtorch (models, scoring, reward-client, agent,
//! training, the three processes, cli, tests): a library's link arguments do not reach dependent binaries, so each of those crates
//! runs this one file. It gives the crate's binaries and test executables an rpath to libtorch,
//! so they run with an empty environment, and with the `cuda` feature keeps libtorch_cuda
//! linked (`--as-needed` would drop it, and CUDA would never register).
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    if std::env::var_os("CARGO_FEATURE_CUDA").is_some() {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
    }
}
