//! The `foundobj` command: prepares data, synthesises scenes, evaluates, and runs training.

mod commands;

use clap::{Parser, Subcommand};

/// foundobj: label-free 3D object discovery in indoor point clouds.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Synthetic data: `synth scenes` writes a complete prepared dataset with GT.
    #[command(subcommand)]
    Synth(commands::synth::Command),
    /// Import real data (ScanNet scans, FoundObj's processed layout, PLY) into a dataset.
    Prepare(Box<commands::prepare::Args>),
    /// Reference baselines written as ScanNet prediction files (score them with `eval`).
    #[command(subcommand)]
    Baseline(commands::baseline::Command),
    /// Per-scene statistics of a dataset (and a full validation of every scene file).
    Inspect(commands::inspect::Args),
    /// Felzenszwalb superpoints of a mesh, written as ScanNet's segs.json.
    Superpoints(commands::superpoints::Args),
    /// ScanNet instance-segmentation AP of prediction files against GT files.
    Eval(commands::eval::Args),
    /// DBSCAN (scikit-learn semantics) of a point file, for inspection.
    Dbscan(commands::dbscan::Args),
    /// Train the agent (seed and merge policies, backbone) and collect pseudo labels.
    Train(Box<commands::train::Args>),
    /// A run's pseudo masks as ScanNet prediction files (and coloured PLYs).
    Export(commands::export::Args),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Synth(command) => commands::synth::run(command),
        Command::Prepare(args) => commands::prepare::run(*args),
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Baseline(command) => commands::baseline::run(command),
        Command::Superpoints(args) => commands::superpoints::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Dbscan(args) => commands::dbscan::run(args),
        Command::Train(args) => commands::train::run(*args),
        Command::Export(args) => commands::export::run(args),
    }
}
