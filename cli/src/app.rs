//! The command line of `foundobj` (every subcommand, for both binaries) and the dispatch of
//! the commands that need no tensor crate.

use clap::{Parser, Subcommand};

use crate::commands;

/// foundobj: label-free 3D object discovery in indoor point clouds.
#[derive(Parser, Debug)]
#[command(name = "foundobj", version, about, long_about = None)]
pub struct Cli {
    /// Log format of this process (and of the processes `train` starts).
    #[arg(long, global = true, value_enum, default_value_t = foundobj_process::LogFormat::Text)]
    pub log_format: foundobj_process::LogFormat,
    #[command(subcommand)]
    /// The subcommand.
    pub command: Command,
}

/// The subcommands; those that need libtorch run in `foundobj-torch` ([`crate::siblings`]).
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Synthetic data: `synth scenes` writes a complete prepared dataset with GT.
    #[command(subcommand)]
    Synth(crate::commands::synth::Command),
    /// Import real data (ScanNet scans, FoundObj's processed layout, PLY) into a dataset.
    Prepare(Box<crate::commands::prepare::Args>),
    /// Reference baselines written as ScanNet prediction files (score them with `eval`).
    #[command(subcommand)]
    Baseline(crate::commands::baseline::Command),
    /// Per-scene statistics of a dataset (and a full validation of every scene file).
    Inspect(crate::commands::inspect::Args),
    /// Felzenszwalb superpoints of a mesh, written as ScanNet's segs.json.
    Superpoints(crate::commands::superpoints::Args),
    /// ScanNet instance-segmentation AP of prediction files against GT files.
    Eval(crate::commands::eval::Args),
    /// DBSCAN (scikit-learn semantics) of a point file, for inspection.
    Dbscan(crate::commands::dbscan::Args),
    /// Geometric verification with the centre field: `verify` PLY candidates, `eval` pass
    /// rates per sample kind.
    #[command(subcommand)]
    CenterField(crate::commands::center_field::Command),
    /// Semantic features: `features project` projects a 2-D model's features of RGB-D frames.
    #[command(subcommand)]
    Features(crate::commands::features::Command),
    /// Train the centre-field network on `synth objects` samples.
    TrainCenterField(Box<crate::commands::train_center_field::Args>),
    /// Ask a reward server whether a superpoint set is an object, and why.
    Score(crate::commands::score::Args),
    /// Whole-system benchmarks (`bench reward --transport shm|grpc`).
    #[command(subcommand)]
    Bench(crate::commands::bench::Command),
    /// Train the agent (seed and merge policies, backbone) and collect pseudo labels.
    Train(Box<crate::commands::train::Args>),
    /// A run's configuration: `config show` prints it with every default filled in,
    /// `config check FILE` validates a file.
    #[command(subcommand)]
    Config(crate::commands::config::Command),
    /// A run's pseudo masks as ScanNet prediction files (and coloured PLYs).
    Export(crate::commands::export::Args),
    /// Segment scenes with a trained agent (no reward server), as ScanNet prediction files.
    Segment(crate::commands::segment::Args),
}

/// Runs `command` in this process when it needs no libtorch; hands a tensor command to
/// `foundobj-torch` (which returns only if that fails).
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Synth(command) => commands::synth::run(command),
        Command::Prepare(args) => commands::prepare::run(*args),
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Baseline(command) => commands::baseline::run(command),
        Command::Superpoints(args) => commands::superpoints::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Dbscan(args) => commands::dbscan::run(args),
        Command::Score(args) => commands::score::run(args),
        Command::Bench(command) => commands::bench::run(command),
        Command::Export(args) => commands::export::run(args),
        Command::CenterField(_)
        | Command::Features(_)
        | Command::TrainCenterField(_)
        | Command::Train(_)
        | Command::Config(_)
        | Command::Segment(_) => Err(crate::siblings::exec_torch()),
    }
}
