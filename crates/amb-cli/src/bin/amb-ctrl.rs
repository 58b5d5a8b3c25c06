//! `amb-ctrl`: the controller process, the part that will later run on
//! real AMB drive electronics. Answers every sample until the plant's last
//! one; prints its summary as one JSON line.
//!
//! Exit codes: 0 success, 1 run failed (message on stderr), 2 usage error.
use clap::Parser;

use amb_cli::{exit_with, run_ctrl_process, CtrlArgs};

/// The AMB controller process.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    ctrl: CtrlArgs,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    exit_with("amb-ctrl", run_ctrl_process(&cli.ctrl), cli.pretty)
}
