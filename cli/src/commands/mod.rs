//! One module per subcommand: each has its arguments (clap), and those that need no
//! libtorch their `run`; the tensor commands' `run` is in `foundobj-torch` (`cli-torch/`).

pub mod baseline;
pub mod bench;
pub mod center_field;
pub mod config;
pub mod dbscan;
pub mod eval;
pub mod export;
pub mod features;
pub mod inspect;
pub mod prepare;
pub mod score;
pub mod segment;
pub mod superpoints;
pub mod synth;
pub mod train;
pub mod train_center_field;
