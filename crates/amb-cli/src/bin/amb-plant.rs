//! `amb-plant`: the plant process. Stands in for amplifier board, coils,
//! sensors and rotor; owns time; prints its summary as one JSON line.
//! Exit codes: the table of [`amb_launch::ExitKind`] (`--help` lists it).
fn main() -> std::process::ExitCode {
    amb_cli::process_main(
        "amb-plant",
        "The AMB plant process.",
        amb_launch::process::run_plant_process,
    )
}
