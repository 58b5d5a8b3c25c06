//! `amb-ctrl`: the controller process, the part that will later run on
//! real AMB drive electronics. Answers every sample until the plant's last
//! one; prints its summary as one JSON line.
//! Exit codes: the table of [`amb_launch::ExitKind`] (`--help` lists it).
fn main() -> std::process::ExitCode {
    amb_cli::process_main(
        "amb-ctrl",
        "The AMB controller process.",
        amb_launch::process::run_ctrl_process,
    )
}
