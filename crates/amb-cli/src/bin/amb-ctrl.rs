//! `amb-ctrl`: the controller process, the part that will later run on
//! real AMB drive electronics. Answers every sample until the plant's last
//! one; prints its summary as one JSON line.
//!
//! Exit codes: 0 success, 1 run failed (message on stderr), 2 usage error.
use clap::Parser;

use amb_cli::{print_json, run_ctrl_process, CommonArgs};
use amb_hil::Mode;

/// The AMB controller process.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// realtime applies the RT setup (SCHED_FIFO, mlockall); the controller
    /// itself is always driven by the plant's samples.
    #[arg(long, default_value = "lockstep")]
    mode: Mode,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run_ctrl_process(&cli.common, cli.mode) {
        Ok(v) => {
            print_json(&v, cli.pretty);
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("amb-ctrl: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
