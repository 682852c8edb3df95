//! `foundobj config`: a run's configuration as the processes see it. `config show` prints
//! the effective config.toml with every default filled in (of a run, of a file, or of
//! `foundobj train` with no flags); `config check FILE` validates a file and names what is
//! wrong. Both use the one reader of every process ([`foundobj_training::run_config`]).

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use foundobj_training::RunDir;
use foundobj_training::run_config::{self, ConfigFile, RunConfig, Section};

use super::train::DEFAULT_DATASET;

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

impl From<Bare> for Section {
    fn from(b: Bare) -> Self {
        match b {
            Bare::Train => Section::Train,
            Bare::Reward => Section::Reward,
        }
    }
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

/// Runs the command.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Show(args) => {
            let config = match (&args.run, &args.config) {
                (Some(run), _) => RunConfig::read(&RunDir { root: run.clone() })?,
                (None, Some(file)) => {
                    let file = run_config::read(file, args.bare.into())?;
                    let dataset = file
                        .dataset
                        .clone()
                        .unwrap_or_else(|| PathBuf::from(DEFAULT_DATASET));
                    file.into_config(dataset)
                }
                (None, None) => ConfigFile::default().into_config(PathBuf::from(DEFAULT_DATASET)),
            };
            config
                .validate()
                .map_err(anyhow::Error::msg)
                .context("the effective configuration is invalid")?;
            print!("{}", config.to_toml());
            Ok(())
        }
        Command::Check(args) => {
            let config = run_config::check(&args.file, args.bare.into())?;
            println!(
                "{}: ok (rule {}, {} iterations, seed {})",
                args.file.display(),
                config.reward.rule,
                config.train.iterations,
                config.train.seed
            );
            Ok(())
        }
    }
}
