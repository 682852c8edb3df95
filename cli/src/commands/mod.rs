//! One module per subcommand; each has `Args` (clap) and `run`.

pub mod baseline;
pub mod dbscan;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod prepare;
pub mod superpoints;
pub mod synth;
pub mod train;
