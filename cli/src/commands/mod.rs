//! One module per subcommand; each has `Args` (clap) and `run`.

pub mod dbscan;
pub mod eval;
pub mod superpoints;
