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
    /// Felzenszwalb superpoints of a mesh, written as ScanNet's segs.json.
    Superpoints(commands::superpoints::Args),
    /// ScanNet instance-segmentation AP of prediction files against GT files.
    Eval(commands::eval::Args),
    /// DBSCAN (scikit-learn semantics) of a point file, for inspection.
    Dbscan(commands::dbscan::Args),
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
        Command::Superpoints(args) => commands::superpoints::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Dbscan(args) => commands::dbscan::run(args),
    }
}
