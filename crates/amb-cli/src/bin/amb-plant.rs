//! `amb-plant`: the plant process. Stands in for amplifier board, coils,
//! sensors and rotor; owns time; prints its summary as one JSON line.
//!
//! Exit codes: 0 success, 1 run failed (message on stderr), 2 usage error.
use std::path::PathBuf;

use clap::Parser;

use amb_cli::{print_json, run_plant_process, CommonArgs};
use amb_hil::Mode;

/// The AMB plant process.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// lockstep (deterministic) or realtime (absolute-deadline clock).
    #[arg(long, default_value = "lockstep")]
    mode: Mode,
    /// Plant time to run, s.
    #[arg(long, default_value_t = 2.0)]
    duration: f64,
    /// Write the trace as CSV to this file.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run_plant_process(&cli.common, cli.mode, cli.duration, cli.trace.as_deref()) {
        Ok(v) => {
            print_json(&v, cli.pretty);
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("amb-plant: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
