//! `amb-plant`: the plant process. Stands in for amplifier board, coils,
//! sensors and rotor; owns time; prints its summary as one JSON line.
//!
//! Exit codes: 0 success, 1 run failed (message on stderr), 2 usage error.
use clap::Parser;

use amb_cli::{exit_with, run_plant_process, PlantArgs};

/// The AMB plant process.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    plant: PlantArgs,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    exit_with("amb-plant", run_plant_process(&cli.plant), cli.pretty)
}
