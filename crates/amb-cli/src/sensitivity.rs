//! `amb sensitivity`: the ISO 14839-3 sensitivity function per axis,
//! measured through the real loop (plant loop and controller loop over the
//! in-process link, lockstep) and computed from the linearised closed-loop
//! model: the report is [`amb_hil::sens_report`]; this module parses the
//! flags and prints.
use std::path::PathBuf;

use anyhow::Result;
use serde_json::json;

use amb_hil::sens_report::{self, SensReport, SensReportErrorKind, SensRequest};
use amb_signals::AXIS_NAMES;

use crate::{print_json, refuse, resolve, usage};

/// Arguments of `amb sensitivity`.
#[derive(clap::Args, Debug)]
pub struct SensitivityArgs {
    /// The rig and controller files.
    #[command(flatten)]
    pub files: amb_launch::RigFiles,
    /// Board profile (`configs/boards/NAME.toml`, or a path): measure at
    /// the board's loop rate and scaling, as the emulated board runs (the
    /// link stays in-process). `--f-max-hz` must then be within 0.45 times
    /// the board's loop rate.
    #[arg(long)]
    pub board: Option<PathBuf>,
    /// Axes to measure, comma-separated (x1, y1, x2, y2, z).
    #[arg(long, default_value = "x1,y1,x2,y2,z")]
    pub axes: String,
    /// Lowest frequency, Hz; 0.1 ..< --f-max-hz.
    #[arg(long = "f-min-hz", default_value_t = 1.0)]
    pub f_min_hz: f64,
    /// Highest frequency, Hz; up to 0.45 times the exchange rate.
    #[arg(long = "f-max-hz", default_value_t = 2000.0)]
    pub f_max_hz: f64,
    /// Log-spaced tones per decade; 1 ..= 100.
    #[arg(long = "points-per-decade", default_value_t = 10.0)]
    pub points_per_decade: f64,
    /// Amplitude of the injected current up to 100 Hz, A; 0.001 ..= a
    /// third of the smallest max_control_current_a of the measured axes.
    /// Above 100 Hz it rises as f up to 3 times this at 300 Hz (the rotor
    /// moves as 1/f^2 there: the ADC's quantisation), capped per tone at
    /// 50 % of the coils' slew limit over 2 pi f.
    #[arg(long = "amplitude-a", default_value_t = 0.1)]
    pub amplitude_a: f64,
    /// Settling time of each tone before its DFT window, s; 0.01 ..= 10.
    #[arg(long = "settle-s", default_value_t = 0.2)]
    pub settle_s: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_axes(s: &str) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim) {
        match AXIS_NAMES.iter().position(|a| *a == name) {
            Some(k) if !out.contains(&k) => out.push(k),
            Some(_) => refuse!("--axes {s}: {name} is listed twice"),
            None => refuse!(
                "--axes {s}: unknown axis {name:?} (allowed: x1, y1, x2, y2, z, comma-separated)"
            ),
        }
    }
    Ok(out)
}

/// Runs `amb sensitivity`; the report.
pub fn run(a: &SensitivityArgs) -> Result<SensReport> {
    let rig_file = resolve(&a.files.rig);
    let mut rig = amb_config::load_rig(&rig_file)?;
    if let Some(b) = &a.board {
        amb_config::board::load(b)?.apply_to_rig(&mut rig, &rig_file.display().to_string())?;
    }
    let cp = amb_config::load_controller(&resolve(&a.files.ctrl), &rig)?;
    let req = SensRequest {
        axes: parse_axes(&a.axes)?,
        f_min_hz: a.f_min_hz,
        f_max_hz: a.f_max_hz,
        points_per_decade: a.points_per_decade,
        amplitude_a: a.amplitude_a,
        settle_s: a.settle_s,
    };
    let (rig_name, ctrl_name) = (
        a.files.rig.display().to_string(),
        a.files.ctrl.display().to_string(),
    );
    sens_report::run(&rig, &cp, &req, &rig_name, &ctrl_name).map_err(|e| match e.kind() {
        SensReportErrorKind::Input => usage::refused(e),
        SensReportErrorKind::Failed => anyhow::Error::msg(e.to_string()),
    })
}

/// `amb sensitivity`: runs and prints (a table, or JSON with `--json`).
pub fn main(a: &SensitivityArgs) -> Result<()> {
    let r = run(a)?;
    if a.json {
        print_json(&serde_json::to_value(&r)?, false);
        return Ok(());
    }
    // As the JSON reads: a number that is not finite is null there, NaN here.
    let n = |x: f64| if x.is_finite() { x } else { f64::NAN };
    println!(
        "sensitivity of {} ({} link, {}), {} .. {} Hz",
        json!(r.rig),
        json!(r.link),
        json!(r.mode),
        a.f_min_hz,
        a.f_max_hz
    );
    for ax in &r.axes {
        println!(
            "\naxis {}: peak measured {:.2} dB at {:.0} Hz (zone {}), model {:.2} dB at {:.0} Hz (fine grid {:.2} dB at {:.0} Hz, zone {}), max |diff| {:.3} dB; clamped {}, coil-limit rows {}, slew-limited rows {}, gap clamps {}; {:.1} s simulated in {:.1} s",
            ax.axis,
            n(ax.peak_db_measured),
            n(ax.peak_hz_measured),
            ax.zone,
            n(ax.peak_db_model),
            n(ax.peak_hz_model),
            n(ax.peak_db_model_fine),
            n(ax.peak_hz_model_fine),
            ax.zone_model,
            n(ax.max_abs_diff_db),
            ax.counts.injection_clamped,
            ax.counts.coil_limit_rows,
            ax.counts.slew_limited_rows,
            ax.counts.gap_clamped,
            n(ax.simulated_s),
            n(ax.wall_s),
        );
        println!(
            "{:>10} {:>9} {:>11} {:>12} {:>11} {:>12} {:>9}",
            "freq_hz", "amp_a", "meas_db", "meas_deg", "model_db", "model_deg", "diff_db"
        );
        for i in 0..ax.freq_hz.len() {
            let (md, kd) = (n(ax.measured_db[i]), n(ax.model_db[i]));
            println!(
                "{:>10.2} {:>9.4} {:>11.3} {:>12.2} {:>11.3} {:>12.2} {:>+9.3}",
                n(ax.freq_hz[i]),
                n(ax.amplitude_a[i]),
                md,
                n(ax.measured_phase_deg[i]),
                kd,
                n(ax.model_phase_deg[i]),
                md - kd
            );
        }
    }
    println!("\ntotal {:.1} s", n(r.wall_s));
    Ok(())
}
