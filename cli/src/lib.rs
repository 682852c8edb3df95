//! The `foundobj` command as a library, shared by two binaries: `foundobj`, which parses
//! every command line and runs the commands that need no network (data preparation,
//! synthesis, evaluation, the reward server's clients) without loading libtorch, and
//! `foundobj-torch` (`cli-torch/`), which runs the tensor commands that `foundobj` hands it
//! ([`siblings`]).
//!
//! Nothing here may use a crate that links libtorch: `foundobj`'s start-up, and the test that
//! checks its dynamic dependencies, depend on it.

pub mod app;
pub mod commands;
pub mod siblings;
