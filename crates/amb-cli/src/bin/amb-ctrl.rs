//! `amb-ctrl`: the controller process, the part that will later run on
//! real AMB drive electronics. Answers every sample until the plant's last
//! one; prints its summary as one JSON line.
//! Exit codes: the table of [`amb_launch::ExitKind`] (`--help` lists it).
use clap::Parser;

use amb_cli::{exit_with, CtrlArgs};

/// The AMB controller process.
#[derive(Parser, Debug)]
#[command(version, about, after_help = amb_launch::exit_code_table())]
struct Cli {
    #[command(flatten)]
    ctrl: CtrlArgs,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let r = amb_launch::process::run_ctrl_process(&cli.ctrl);
    exit_with("amb-ctrl", r, cli.pretty)
}
