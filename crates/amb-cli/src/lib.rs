//! What the binaries `amb`, `amb-plant` and `amb-ctrl` share: printing
//! summaries and mapping errors to the one exit-code table
//! ([`amb_launch::ExitKind`]). Everything they run is in the libraries;
//! the run specification is [`amb_launch::args`].
use serde_json::Value;

use amb_launch::{ExitKind, LaunchError};

pub use amb_launch::setup::resolve;
pub use amb_launch::{CommonArgs, CtrlArgs, LinkKind, PlantArgs};

pub mod board_cmd;
pub mod can;
pub mod dynamics;
pub mod panel;
pub mod sensitivity;
pub mod usage;

/// The exit code of an error, from the typed errors in its chain: a
/// [`LaunchError`] by its kind, a refused configuration
/// ([`usage::is_refusal`]) or a bad `--fault` 2; anything else 6 (a
/// failure outside the run's own meaning: I/O, an internal error).
pub fn exit_code_of(e: &anyhow::Error) -> u8 {
    if let Some(l) = e.chain().find_map(|c| c.downcast_ref::<LaunchError>()) {
        return l.kind().code();
    }
    if usage::is_refusal(e) || e.chain().any(|c| c.is::<amb_hil::faults::FaultSpecError>()) {
        ExitKind::BadInput.code()
    } else {
        ExitKind::System.code()
    }
}

/// `eprintln!` that never panics on a closed stderr.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Prints a process body's summary and maps it to an exit code
/// ([`ExitKind`]): 0, or 3 for a run stopped on a blow-up (the summary is
/// still printed), or the error's code with the message on stderr as
/// `<who>: error: ...`.
pub fn exit_with(who: &str, r: Result<Value, LaunchError>, pretty: bool) -> std::process::ExitCode {
    match r {
        Ok(v) => {
            print_json(&v, pretty);
            if v.get("blow_up").is_some_and(|b| !b.is_null()) {
                say!(
                    "{who}: error: the run stopped on a numerical blow-up at t = {} s; the state is in the summary's blow_up",
                    v["blow_up"]["time_s"]
                );
                return std::process::ExitCode::from(ExitKind::BlowUp.code());
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            say!("{who}: error: {e}");
            std::process::ExitCode::from(e.kind().code())
        }
    }
}

/// Prints a JSON value on one line (the last line of stdout is the summary).
/// A closed stdout (the reader gone: a killed launcher, `| head`) loses
/// the line but never panics: the exit code still tells the outcome.
pub fn print_json(v: &Value, pretty: bool) {
    use std::io::Write;
    let text = if pretty {
        serde_json::to_string_pretty(v).unwrap_or_default()
    } else {
        v.to_string()
    };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}").and_then(|_| out.flush());
}

/// The command line of a process binary (`amb-plant`, `amb-ctrl`): its
/// run arguments and `--pretty`.
#[derive(clap::Parser, Debug)]
#[command(version, after_help = amb_launch::exit_code_table())]
struct ProcessCli<A: clap::Args> {
    #[command(flatten)]
    args: A,
    /// Pretty-print the JSON summary.
    #[arg(long)]
    pretty: bool,
}

/// The whole `main` of a process binary named `who`: parses its arguments,
/// runs `body`, prints the summary, returns the exit code.
pub fn process_main<A: clap::Args>(
    who: &'static str,
    about: &'static str,
    body: impl FnOnce(&A) -> Result<Value, LaunchError>,
) -> std::process::ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    let matches = ProcessCli::<A>::command()
        .name(who)
        .about(about)
        .get_matches();
    let cli = ProcessCli::<A>::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    exit_with(who, body(&cli.args), cli.pretty)
}
