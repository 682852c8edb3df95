//! `foundobj config`: a run's configuration as the processes see it. `config show` prints
//! the effective config.toml with every default filled in (of a run, of a file, or of
//! `foundobj train` with no flags); `config check FILE` validates a file and names what is
//! wrong. Both use the one reader of every process (`foundobj_training::run_config`, in `foundobj-torch`).
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::PathBuf;

use clap::Subcommand;

/// `config` subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print the effective configuration (TOML, every default filled in): of the run folder
    /// --run, of the file --config, or what `foundobj train` uses without either.
    Show(ShowArgs),
    /// Validate a configuration file (a run's config.toml, a `--config` file, or bare
    /// `[train]`/`[reward]` fields): exit 0 when every process would accept it.
    Check(CheckArgs),
}

/// Which section a file of bare fields holds (`learner --config` takes `[train]` fields,
/// `reward-server --config` `[reward]` fields).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Bare {
    /// The fields of `[train]`.
    Train,
    /// The fields of `[reward]`.
    Reward,
}

/// Arguments of `config show`.
#[derive(clap::Args, Debug)]
pub struct ShowArgs {
    /// A run folder (written by `foundobj train`): its config.toml.
    #[arg(long, value_name = "RUN", conflicts_with = "config")]
    pub run: Option<PathBuf>,
    /// A configuration file, completed with `foundobj train`'s defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// What a file of bare fields holds.
    #[arg(long, value_enum, default_value_t = Bare::Train)]
    pub bare: Bare,
}

/// Arguments of `config check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// The file to check.
    pub file: PathBuf,
    /// What a file of bare fields holds.
    #[arg(long, value_enum, default_value_t = Bare::Train)]
    pub bare: Bare,
}
