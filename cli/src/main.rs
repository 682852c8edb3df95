//! The `foundobj` command: prepares data, synthesises scenes, evaluates, and runs training.

mod commands;

use clap::{Parser, Subcommand};

/// foundobj: label-free 3D object discovery in indoor point clouds.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    /// Log format of this process (and of the processes `train` starts).
    #[arg(long, global = true, value_enum, default_value_t = foundobj_process::LogFormat::Text)]
    log_format: foundobj_process::LogFormat,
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
    /// Geometric verification with the centre field: `verify` PLY candidates, `eval` pass
    /// rates per sample kind.
    #[command(subcommand)]
    CenterField(commands::center_field::Command),
    /// Semantic features: `features project` projects a 2-D model's features of RGB-D frames.
    #[command(subcommand)]
    Features(commands::features::Command),
    /// Train the centre-field network on `synth objects` samples.
    TrainCenterField(Box<commands::train_center_field::Args>),
    /// Ask a reward server whether a superpoint set is an object, and why.
    Score(commands::score::Args),
    /// Whole-system benchmarks (`bench reward --transport shm|grpc`).
    #[command(subcommand)]
    Bench(commands::bench::Command),
    /// Train the agent (seed and merge policies, backbone) and collect pseudo labels.
    Train(Box<commands::train::Args>),
    /// A run's configuration: `config show` prints it with every default filled in,
    /// `config check FILE` validates a file.
    #[command(subcommand)]
    Config(commands::config::Command),
    /// A run's pseudo masks as ScanNet prediction files (and coloured PLYs).
    Export(commands::export::Args),
    /// Segment scenes with a trained agent (no reward server), as ScanNet prediction files.
    Segment(commands::segment::Args),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    foundobj_process::init_tracing(cli.log_format);
    let _failpoints = foundobj_process::failpoints();
    match cli.command {
        Command::Synth(command) => commands::synth::run(command),
        Command::Prepare(args) => commands::prepare::run(*args),
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Baseline(command) => commands::baseline::run(command),
        Command::Superpoints(args) => commands::superpoints::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Dbscan(args) => commands::dbscan::run(args),
        Command::CenterField(command) => commands::center_field::run(command),
        Command::Features(command) => commands::features::run(command),
        Command::TrainCenterField(args) => commands::train_center_field::run(*args),
        Command::Score(args) => commands::score::run(args),
        Command::Bench(command) => commands::bench::run(command),
        Command::Train(args) => commands::train::run(*args),
        Command::Config(command) => commands::config::run(command),
        Command::Export(args) => commands::export::run(args),
        Command::Segment(args) => commands::segment::run(args),
    }
}
