//! `foundobj`: prepares data, synthesises scenes, evaluates, queries the reward server, and
//! hands training and the other tensor commands to `foundobj-torch`.

use clap::Parser;
use foundobj_cli::app::{Cli, run};

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    foundobj_process::init_tracing(cli.log_format);
    let _failpoints = foundobj_process::failpoints();
    run(cli.command)
}
