//! `foundobj-torch`: the `foundobj` commands that need libtorch — training, the centre field,
//! the feature projection, segmentation, run configurations, `bench quality`. `foundobj`
//! parses the command line and hands these commands here with the same arguments; run
//! directly, this binary takes every `foundobj` command line.

mod bench_quality;
mod center_field;
mod config;
mod features;
mod segment;
mod train;
mod train_center_field;

use clap::Parser;
use foundobj_cli::app::{Cli, Command, run};
use foundobj_cli::commands::bench;

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    foundobj_process::init_tracing(cli.log_format);
    let _failpoints = foundobj_process::failpoints();
    match cli.command {
        Command::CenterField(command) => center_field::run(command),
        Command::Features(command) => features::run(command),
        Command::TrainCenterField(args) => train_center_field::run(*args),
        Command::Train(args) => train::run(*args),
        Command::Config(command) => config::run(command),
        Command::Segment(args) => segment::run(args),
        Command::Bench(bench::Command::Quality(args)) => bench_quality::run(args),
        light => run(light),
    }
}
