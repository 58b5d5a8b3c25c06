//! `amb sim`: plant and controller interleaved in one thread as fast as it
//! goes (the delay rule written out directly), with drops, lift-offs,
//! per-axis figures and plots.
use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};

use amb_control::{ControllerOf, Real};
use serde_json::{json, Value};

use amb_hil::series::{Series, SeriesError};
use amb_hil::trace::TraceSink;
use amb_hil::{sim, summary, Mode};

use crate::args::{CommonArgs, LinkKind, RigFiles};
use crate::{refuse, setup, LaunchError, Result};

/// What `amb sim` runs.
#[derive(Args, Clone, Debug)]
pub struct SimSpec {
    /// The rig and controller files.
    #[command(flatten)]
    pub files: RigFiles,
    /// Plant time to run, s.
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// Exchange rate in Hz; overrides the rig file.
    #[arg(long = "rate")]
    pub rate_hz: Option<f64>,
    /// Trace CSV to write (every tick, every signal, with units); none if
    /// not given (the digest covers every row either way).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Base motion file (TOML); needs a finite-element rig.
    #[arg(long)]
    pub motion: Option<PathBuf>,
    /// Zero-phase low-pass of the displacement records before the
    /// peak-to-peak figures, Hz (the seed paper filtered at 5 Hz).
    #[arg(long = "lowpass-hz")]
    pub lowpass_hz: Option<f64>,
    /// Analyse the records from this time on, s (the paper's figures skip
    /// the start-up); default 2 s, or 0 for runs of 4 s or less.
    #[arg(long = "analyse-from-s")]
    pub analyse_from_s: Option<f64>,
    /// Write PNG plots (time traces, orbits) into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Switch the amplifiers off at this plant time, s (the controller goes
    /// Idle: zero coil references, no ENABLE): the rotor drops onto the
    /// touchdown bearings.
    #[arg(long = "drop-at")]
    pub drop_at_s: Option<f64>,
    /// Levitate from rest on the touchdown bearings at this plant time, s
    /// (the controller's jerk-limited lift-off ramp from where the rotor
    /// sits).
    #[arg(long = "liftoff-at")]
    pub liftoff_at_s: Option<f64>,
    /// Constant spin speed, r/min; overrides the rig file's `[spin]`.
    #[arg(long = "speed-rpm")]
    pub speed_rpm: Option<f64>,
    /// The controller's arithmetic: `f64` (the host's), or `f32`, the
    /// single-precision core the firmware runs (`amb hil --link pil` gives
    /// the same trace digest as `--ctrl-float f32`).
    #[arg(long = "ctrl-float", value_enum, default_value_t = CtrlFloat::F64)]
    pub ctrl_float: CtrlFloat,
}

/// The float type of the controller's per-sample arithmetic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CtrlFloat {
    /// Double precision (the host controller).
    F64,
    /// Single precision (the firmware's core on a Cortex-M4F/M7 FPU).
    F32,
}

impl SimSpec {
    /// The files and rate as the pair's common arguments (link inproc).
    fn common(&self) -> CommonArgs {
        CommonArgs {
            files: self.files.clone(),
            link: LinkKind::Inproc,
            rate_hz: self.rate_hz,
            rt_priority: 0,
            motion: self.motion.clone(),
            ..Default::default()
        }
    }

    /// Checks the flags against each other; returns the analysis start, s.
    fn check(&self) -> Result<f64> {
        setup::check_duration(self.duration)?;
        if let Some(f) = self.lowpass_hz {
            if !(f.is_finite() && f > 0.0) {
                refuse!(
                    "--lowpass-hz {f} is out of range (allowed: > 0 Hz, below half the exchange rate)"
                );
            }
        }
        let from_s = self
            .analyse_from_s
            .unwrap_or(if self.duration > 4.0 { 2.0 } else { 0.0 });
        if !(from_s.is_finite() && from_s >= 0.0 && from_s < self.duration) {
            refuse!(
                "--analyse-from-s {from_s} is out of range (allowed 0 ..< --duration {})",
                self.duration
            );
        }
        for (flag, v) in [
            ("--drop-at", self.drop_at_s),
            ("--liftoff-at", self.liftoff_at_s),
        ] {
            if let Some(t) = v {
                if !(t.is_finite() && t >= 0.0 && t < self.duration) {
                    refuse!(
                        "{flag} {t} is out of range (allowed 0 ..< --duration {})",
                        self.duration
                    );
                }
            }
        }
        if let (Some(d), Some(l)) = (self.drop_at_s, self.liftoff_at_s) {
            if l <= d {
                refuse!("--liftoff-at {l} must come after --drop-at {d}");
            }
        }
        Ok(from_s)
    }
}

/// Runs `spec`; the summary (`steps`, `trace_digest`, `levitated`, per-axis
/// figures, touchdown, `realtime_factor`, ...).
pub fn run(spec: &SimSpec) -> Result<Value> {
    let from_s = spec.check()?;
    let common = spec.common();
    let mut rig = setup::load_rig(&common)?;
    if let Some(rpm) = spec.speed_rpm {
        if !(rpm.is_finite() && rpm.abs() <= 1e6) {
            refuse!("--speed-rpm {rpm} is out of range (allowed -1e6 ..= 1e6 r/min)");
        }
        rig.spin = amb_plant::SpinProfile {
            start_rpm: rpm,
            end_rpm: rpm,
            ramp_s: 0.0,
        };
    }
    if let Some(f) = spec.lowpass_hz {
        if f >= 0.5 * rig.exchange_rate_hz {
            refuse!(
                "--lowpass-hz {f} is out of range (allowed: below half the exchange rate, {} Hz)",
                0.5 * rig.exchange_rate_hz
            );
        }
    }
    let params = setup::load_ctrl_params(&common, &rig)?;
    let refused = |e| LaunchError::Refused(format!("{}: {e}", spec.files.ctrl.display()));
    match spec.ctrl_float {
        CtrlFloat::F64 => simulate(
            spec,
            &common,
            &rig,
            from_s,
            ControllerOf::<f64>::build(&params).map_err(refused)?,
        ),
        CtrlFloat::F32 => simulate(
            spec,
            &common,
            &rig,
            from_s,
            ControllerOf::<f32>::build(&params).map_err(refused)?,
        ),
    }
}

/// [`run`] with the controller built.
fn simulate<R: Real>(
    spec: &SimSpec,
    common: &CommonArgs,
    rig: &amb_plant::RigParams,
    from_s: f64,
    mut ctrl: ControllerOf<R>,
) -> Result<Value> {
    let mut plant = setup::build_plant(common, rig)?;
    let steps = setup::plant_loop_config(Mode::Lockstep, rig, spec.duration, 0)?.steps;
    let mut sink = TraceSink::new(setup::levitation_check(rig), spec.out.as_deref())
        .map_err(|e| LaunchError::io("opening the trace", e))?;
    let mut series = Series::with_capacity(steps as usize);
    let tick_of = |t: Option<f64>| t.map(|t| (t * rig.exchange_rate_hz).round() as u64);
    let (drop_tick, lift_tick) = (tick_of(spec.drop_at_s), tick_of(spec.liftoff_at_s));
    let t0 = Instant::now();
    // The recording (digest, checks, CSV, the series) on a second thread.
    sim::run_direct_pipelined(
        &mut plant,
        &mut ctrl,
        steps,
        &mut sink,
        |row| series.push(row),
        |k, c| {
            c.set_speed_rpm(amb_hil::ctrl_loop::spin_rpm(
                &rig.spin,
                k as u32,
                rig.period_s(),
            ));
            if Some(k) == drop_tick {
                c.disable();
            }
            if Some(k) == lift_tick {
                c.levitate();
            }
        },
    )
    .map_err(|e| LaunchError::io("writing the trace", e))?;
    let wall = t0.elapsed().as_secs_f64();
    let touchdown = summary::touchdown(rig, &plant.touchdown());
    // Levitated again: back in Run and, over the last 0.1 s, within the
    // levitation band (half the TDB clearances) on every axis.
    let relevitated = spec.liftoff_at_s.map(|_| {
        let band = setup::levitation_check(rig).band_m;
        let tail = ((0.1 * rig.exchange_rate_hz) as usize).min(series.t_s.len());
        ctrl.state() == amb_control::SupervisorState::Run
            && (0..amb_signals::AXES).all(|k| {
                let d = &series.disp_m[k];
                d[d.len() - tail..].iter().all(|x| x.abs() <= band[k])
            })
    });
    let t = sink
        .finish()
        .map_err(|e| LaunchError::io("writing the trace", e))?;
    let axes = series
        .axes(rig.period_s(), from_s, spec.lowpass_hz)
        .map_err(series_error)?;
    let plots = match &spec.plot {
        Some(dir) => series
            .plot(dir, rig.period_s(), from_s, spec.lowpass_hz, &rig.name)
            .map_err(series_error)?,
        None => Vec::new(),
    };
    Ok(json!({
        "rig": rig.name,
        "motion": spec.motion,
        "steps": t.rows,
        "duration_s": steps as f64 * rig.period_s(),
        "trace": spec.out,
        "trace_digest": t.digest,
        "levitated": t.levitated,
        "max_abs_displacement_um": summary::per_axis(&t.max_abs_displacement_um),
        "lowpass_hz": spec.lowpass_hz,
        "analysed_from_s": from_s,
        "axes": axes,
        "plots": plots,
        "drop_at_s": spec.drop_at_s,
        "liftoff_at_s": spec.liftoff_at_s,
        "touchdown": touchdown,
        "relevitated": relevitated,
        "controller_state": format!("{:?}", ctrl.state()),
        "ctrl_float": format!("{:?}", spec.ctrl_float).to_lowercase(),
        "wall_s": wall,
        "realtime_factor": steps as f64 / rig.exchange_rate_hz / wall,
    }))
}

/// A refused `--lowpass-hz` is bad input; a plot not written, the machine's.
fn series_error(e: SeriesError) -> LaunchError {
    match e {
        SeriesError::LowpassOutOfRange { .. } => LaunchError::Refused(e.to_string()),
        SeriesError::Write { what, message } => {
            LaunchError::io(what, std::io::Error::other(message))
        }
    }
}
