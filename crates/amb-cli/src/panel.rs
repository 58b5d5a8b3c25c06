//! `amb panel` and `amb tune`: arguments, the library call, the exit code.
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use amb_launch::ExitKind;
use amb_panel::{PanelConfig, PanelError, Source};

use crate::{print_json, say};

/// `amb panel`.
#[derive(clap::Args, Debug)]
pub struct PanelArgs {
    /// The instance of the running rig (`amb hil --instance NAME`).
    #[arg(long, conflicts_with = "file")]
    pub instance: Option<String>,
    /// Play this recording (MDF4, `amb hil --record`, or a drop log)
    /// instead of a live run.
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Address to serve the page on (port 0: any free port; the address
    /// is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
}

/// `amb tune`.
#[derive(clap::Args, Debug)]
pub struct TuneArgs {
    /// The instance of the running rig.
    #[arg(long)]
    pub instance: String,
    /// Parameters to set, KEY=VALUE (controller-file keys and units).
    #[arg(value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Write the live parameter set (after the changes) as a controller
    /// file.
    #[arg(long, value_name = "FILE")]
    pub save: Option<PathBuf>,
}

/// The exit code of a panel error: a recording that does not read 2, an
/// address that cannot be bound or services that cannot be opened 6.
pub fn panel_exit(e: &PanelError) -> ExitKind {
    match e {
        PanelError::File(_) => ExitKind::BadInput,
        PanelError::Bind { .. } | PanelError::Tap(_) | PanelError::Serve(_) => ExitKind::System,
    }
}

/// Runs `amb panel` until SIGINT or SIGTERM.
pub fn panel_main(a: &PanelArgs) -> ExitCode {
    let source = match (&a.instance, &a.file) {
        (_, Some(f)) => Source::File {
            path: crate::resolve(f),
        },
        (Some(i), None) => {
            if let Err(e) = amb_launch::claim::check_instance(i) {
                say!("amb panel: error: {e}");
                return ExitCode::from(e.kind().code());
            }
            Source::Live {
                instance: i.clone(),
            }
        }
        (None, None) => {
            say!("amb panel: error: give --instance NAME (a running rig) or --file REC.mf4 (a recording)");
            return ExitCode::from(ExitKind::BadInput.code());
        }
    };
    let cfg = PanelConfig {
        listen: a.listen,
        source,
    };
    match amb_panel::serve(cfg, |addr| {
        say!("amb panel: serving http://{addr}/ (metrics at /metrics)");
    }) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("amb panel: error: {e}");
            ExitCode::from(panel_exit(&e).code())
        }
    }
}

/// Runs `amb tune`; prints what was done as JSON.
pub fn tune_main(a: &TuneArgs) -> ExitCode {
    match amb_launch::live::tune(&a.instance, &a.set, a.save.as_deref()) {
        Ok(v) => {
            print_json(&v, false);
            ExitCode::SUCCESS
        }
        Err(e) => {
            say!("amb tune: error: {e}");
            ExitCode::from(e.kind().code())
        }
    }
}
