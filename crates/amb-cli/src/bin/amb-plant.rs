//! `amb-plant`: the plant process. Stands in for amplifier board, coils,
//! sensors and rotor; owns time; prints its summary as one JSON line.
//! Exit codes: the table of [`amb_launch::ExitKind`] (`--help` lists it).
use clap::Parser;

use amb_cli::{exit_with, PlantArgs};

/// The AMB plant process.
#[derive(Parser, Debug)]
#[command(version, about, after_help = amb_launch::exit_code_table())]
struct Cli {
    #[command(flatten)]
    plant: PlantArgs,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let r = amb_launch::process::run_plant_process(&cli.plant);
    exit_with("amb-plant", r, cli.pretty)
}
