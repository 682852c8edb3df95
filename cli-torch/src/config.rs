//! `foundobj config`: a run's configuration as the processes see it. `config show` prints
//! the effective config.toml with every default filled in (of a run, of a file, or of
//! `foundobj train` with no flags); `config check FILE` validates a file and names what is
//! wrong. Both use the one reader of every process ([`foundobj_training::run_config`]).

use std::path::PathBuf;

use anyhow::Context;
use foundobj_training::RunDir;
use foundobj_training::run_config::{self, ConfigFile, RunConfig, Section};

use foundobj_cli::commands::config::{Bare, Command};
use foundobj_cli::commands::train::DEFAULT_DATASET;

/// The reader's section for `--bare`.
fn section(b: Bare) -> Section {
    match b {
        Bare::Train => Section::Train,
        Bare::Reward => Section::Reward,
    }
}

/// Runs the command.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Show(args) => {
            let config = match (&args.run, &args.config) {
                (Some(run), _) => RunConfig::read(&RunDir { root: run.clone() })?,
                (None, Some(file)) => {
                    let file = run_config::read(file, section(args.bare))?;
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
            let config = run_config::check(&args.file, section(args.bare))?;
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
