//! The report of `amb sensitivity`: per axis, the sensitivity function
//! measured through the real loop ([`crate::sens::measure_axis`]) next to
//! the linearised closed-loop model's ([`crate::sens::model`]), their peaks,
//! the ISO 14839-3 zones and the largest difference.
//!
//! A [`SensReport`] is plain serde data; serialised through
//! `serde_json::to_value` it is the JSON `amb sensitivity --json` prints.
use std::time::Instant;

use serde::Serialize;

use amb_control::ControllerParams;
use amb_plant::RigParams;
use amb_signals::{AXES, AXIS_NAMES};

use crate::sens::{self, MeasureConfig};

/// What kind of [`SensReportError`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensReportErrorKind {
    /// A request value out of range or a rig/controller pair without a
    /// linearised model (bad input; `amb` exits with 2).
    Input,
    /// The measurement failed.
    Failed,
}

/// Why no sensitivity report.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SensReportError {
    /// A request value is out of range; the message names its flag, the
    /// value and the allowed range.
    #[error("{0}")]
    OutOfRange(String),
    /// No linearised model of the rig with the controller.
    #[error("{rig} with {ctrl}: no linearised model: {reason}")]
    NoModel {
        /// The rig file's name.
        rig: String,
        /// The controller file's name.
        ctrl: String,
        /// The model's reason.
        reason: String,
    },
    /// The measurement through the loop failed.
    #[error("{0}")]
    Measure(String),
}

impl SensReportError {
    /// Bad input or failed measurement.
    pub fn kind(&self) -> SensReportErrorKind {
        match self {
            SensReportError::OutOfRange(_) | SensReportError::NoModel { .. } => {
                SensReportErrorKind::Input
            }
            SensReportError::Measure(_) => SensReportErrorKind::Failed,
        }
    }
}

/// What to measure. Errors name each field by its `amb sensitivity` flag.
#[derive(Clone, Debug, PartialEq)]
pub struct SensRequest {
    /// Axes to measure (indices into `x1 y1 x2 y2 z`), in order.
    pub axes: Vec<usize>,
    /// Lowest frequency, Hz; 0.1 ..< `f_max_hz` (`--f-min-hz`).
    pub f_min_hz: f64,
    /// Highest frequency, Hz; up to 0.45 times the exchange rate
    /// (`--f-max-hz`).
    pub f_max_hz: f64,
    /// Log-spaced tones per decade; 1 ..= 100 (`--points-per-decade`).
    pub points_per_decade: f64,
    /// Amplitude of the injected current up to 100 Hz, A; 0.001 ..= a
    /// third of the smallest `max_control_current_a` of the measured axes
    /// (`--amplitude-a`).
    pub amplitude_a: f64,
    /// Settling time of each tone before its DFT window, s; 0.01 ..= 10
    /// (`--settle-s`).
    pub settle_s: f64,
}

/// The linearised magnet of one axis at the operating point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OperatingPoint {
    /// Axis name.
    pub axis: &'static str,
    /// Force per control current, N/A.
    pub ki_n_per_a: f64,
    /// Negative stiffness (positive: destabilising), N/m.
    pub ks_n_per_m: f64,
    /// Control current holding the rotor at rest, A.
    pub static_control_current_a: f64,
}

/// One axis: measured and model sensitivity per tone, peaks and zones.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisReport {
    /// Axis name.
    pub axis: &'static str,
    /// Tone frequencies, Hz (4 decimals).
    pub freq_hz: Vec<f64>,
    /// Tone amplitudes, A (5 decimals).
    pub amplitude_a: Vec<f64>,
    /// Measured `|S|`, dB (3 decimals).
    pub measured_db: Vec<f64>,
    /// Measured phase of `S`, degrees (2 decimals).
    pub measured_phase_deg: Vec<f64>,
    /// Model `|S|`, dB (3 decimals).
    pub model_db: Vec<f64>,
    /// Model phase of `S`, degrees (2 decimals).
    pub model_phase_deg: Vec<f64>,
    /// Largest measured `|S|`, dB.
    pub peak_db_measured: f64,
    /// Its frequency, Hz.
    pub peak_hz_measured: f64,
    /// Largest measured `|S|` (linear).
    pub peak_abs_measured: f64,
    /// Largest model `|S|` at the tones, dB.
    pub peak_db_model: f64,
    /// Its frequency, Hz.
    pub peak_hz_model: f64,
    /// Largest model `|S|` on a fine grid (200 per decade), dB.
    pub peak_db_model_fine: f64,
    /// Its frequency, Hz (measured too, as one more tone).
    pub peak_hz_model_fine: f64,
    /// Largest `|measured - model|`, dB.
    pub max_abs_diff_db: f64,
    /// ISO 14839-3 zone of the measured peak.
    pub zone: &'static str,
    /// ISO 14839-3 zone of the model's fine-grid peak.
    pub zone_model: &'static str,
    /// The run's counts ([`sens::AxisCounts`]), as keys of the axis.
    #[serde(flatten)]
    pub counts: sens::AxisCounts,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall-clock time of the axis, s.
    pub wall_s: f64,
}

/// The report of `amb sensitivity` (field names are the JSON keys).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SensReport {
    /// The rig's name.
    pub rig: String,
    /// The controller file's name.
    pub ctrl: String,
    /// The link measured over (`inproc`).
    pub link: &'static str,
    /// The loop's mode (`lockstep`).
    pub mode: &'static str,
    /// Where the disturbance is injected.
    pub injection: &'static str,
    /// Lowest frequency, Hz.
    pub f_min_hz: f64,
    /// Highest frequency, Hz.
    pub f_max_hz: f64,
    /// Tones per decade.
    pub points_per_decade: f64,
    /// Injected current up to 100 Hz, A.
    pub amplitude_a: f64,
    /// Settling time per tone, s.
    pub settle_s: f64,
    /// The linearised magnets, per axis.
    pub operating_point: Vec<OperatingPoint>,
    /// The measured axes.
    pub axes: Vec<AxisReport>,
    /// Wall-clock time of all axes, s.
    pub wall_s: f64,
}

/// The largest `|S|` (dB) of a list and its frequency.
fn peak(freq_hz: &[f64], db: &[f64]) -> (f64, f64) {
    let mut best = (f64::NEG_INFINITY, f64::NAN);
    for (f, d) in freq_hz.iter().zip(db) {
        if *d > best.0 {
            best = (*d, *f);
        }
    }
    best
}

impl SensRequest {
    /// Checks the ranges against the rig's exchange rate and the
    /// controller's current limits.
    pub fn validate(&self, rig: &RigParams, cp: &ControllerParams) -> Result<(), SensReportError> {
        let bad = |m: String| Err(SensReportError::OutOfRange(m));
        let nyq = 0.45 * rig.exchange_rate_hz;
        if !(self.f_max_hz.is_finite() && self.f_max_hz > 0.0 && self.f_max_hz <= nyq) {
            return bad(format!(
                "--f-max-hz {} is out of range (allowed > 0 ..= {} Hz, 0.45 times the exchange rate)",
                self.f_max_hz, nyq
            ));
        }
        if !(self.f_min_hz.is_finite() && self.f_min_hz >= 0.1 && self.f_min_hz < self.f_max_hz) {
            return bad(format!(
                "--f-min-hz {} is out of range (allowed 0.1 ..< --f-max-hz {} Hz)",
                self.f_min_hz, self.f_max_hz
            ));
        }
        if !(1.0..=100.0).contains(&self.points_per_decade) {
            return bad(format!(
                "--points-per-decade {} is out of range (allowed 1 ..= 100)",
                self.points_per_decade
            ));
        }
        let max_amp = self
            .axes
            .iter()
            .map(|&k| cp.axes[k].max_control_current_a)
            .fold(f64::INFINITY, f64::min)
            / 3.0;
        if !(self.amplitude_a >= 1e-3 && self.amplitude_a <= max_amp) {
            return bad(format!(
                "--amplitude-a {} is out of range (allowed 0.001 ..= {} A, a third of the measured axes' max_control_current_a)",
                self.amplitude_a,
                amb_plant::round_significant(max_amp, 3, false)
            ));
        }
        if !(0.01..=10.0).contains(&self.settle_s) {
            return bad(format!(
                "--settle-s {} is out of range (allowed 0.01 ..= 10 s)",
                self.settle_s
            ));
        }
        Ok(())
    }
}

/// Validates `req`, builds the linearised model and measures every asked
/// axis through the loop. `rig_name` and `ctrl_name` name the files (as
/// given) in the report and in errors.
pub fn run(
    rig: &RigParams,
    cp: &ControllerParams,
    req: &SensRequest,
    rig_name: &str,
    ctrl_name: &str,
) -> Result<SensReport, SensReportError> {
    req.validate(rig, cp)?;
    let model = sens::model(rig, cp).map_err(|e| SensReportError::NoModel {
        rig: rig_name.to_string(),
        ctrl: ctrl_name.to_string(),
        reason: e.to_string(),
    })?;
    let cfg = MeasureConfig {
        f_min_hz: req.f_min_hz,
        f_max_hz: req.f_max_hz,
        points_per_decade: req.points_per_decade,
        amplitude_a: req.amplitude_a,
        settle_s: req.settle_s,
        ..Default::default()
    };
    let t0 = Instant::now();
    let mut out = Vec::with_capacity(AXES);
    for &k in &req.axes {
        // The model's peak on a fine grid (200 per decade) between the
        // same limits: the true peak the tones may straddle. It is
        // measured too, as one more tone, so the measured peak is the peak.
        let decades = (req.f_max_hz / req.f_min_hz).log10();
        let nf = (decades * 200.0).ceil() as usize + 1;
        let fine: Vec<f64> = (0..nf)
            .map(|i| req.f_min_hz * 10f64.powf(decades * i as f64 / (nf - 1) as f64))
            .collect();
        let fine_db: Vec<f64> = fine.iter().map(|f| sens::db(model.s_kk(k, *f))).collect();
        let (pk_f, pk_f_hz) = peak(&fine, &fine_db);
        let cfg = MeasureConfig {
            extra_tone_hz: Some(pk_f_hz),
            ..cfg
        };
        let m = sens::measure_axis(rig, cp, k, &cfg)
            .map_err(|e| SensReportError::Measure(e.to_string()))?;
        let sm: Vec<_> = m.freq_hz.iter().map(|f| model.s_kk(k, *f)).collect();
        let meas_db: Vec<f64> = m.s.iter().map(|s| sens::db(*s)).collect();
        let model_db: Vec<f64> = sm.iter().map(|s| sens::db(*s)).collect();
        let (pk_m, pk_m_hz) = peak(&m.freq_hz, &meas_db);
        let (pk_k, pk_k_hz) = peak(&m.freq_hz, &model_db);
        let diff = meas_db
            .iter()
            .zip(&model_db)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let lin = |db: f64| 10f64.powf(db / 20.0);
        let round = |v: &[f64], d: i32| -> Vec<f64> {
            let s = 10f64.powi(d);
            v.iter().map(|x| (x * s).round() / s).collect()
        };
        let deg = |v: &[nalgebra::Complex<f64>]| -> Vec<f64> {
            v.iter().map(|s| s.arg().to_degrees()).collect()
        };
        out.push(AxisReport {
            axis: AXIS_NAMES[k],
            freq_hz: round(&m.freq_hz, 4),
            amplitude_a: round(&m.amplitude_a, 5),
            measured_db: round(&meas_db, 3),
            measured_phase_deg: round(&deg(&m.s), 2),
            model_db: round(&model_db, 3),
            model_phase_deg: round(&deg(&sm), 2),
            peak_db_measured: pk_m,
            peak_hz_measured: pk_m_hz,
            peak_abs_measured: lin(pk_m),
            peak_db_model: pk_k,
            peak_hz_model: pk_k_hz,
            peak_db_model_fine: pk_f,
            peak_hz_model_fine: pk_f_hz,
            max_abs_diff_db: diff,
            zone: sens::zone(lin(pk_m)),
            zone_model: sens::zone(lin(pk_f)),
            counts: m.counts,
            simulated_s: m.simulated_s,
            wall_s: m.wall_s,
        });
    }
    let operating_point = model
        .magnets
        .iter()
        .zip(AXIS_NAMES)
        .map(|(m, n)| OperatingPoint {
            axis: n,
            ki_n_per_a: m.ki_n_per_a,
            ks_n_per_m: m.kss_n_per_m,
            static_control_current_a: m.ic0_a,
        })
        .collect();
    Ok(SensReport {
        rig: rig.name.clone(),
        ctrl: ctrl_name.to_string(),
        link: "inproc",
        mode: "lockstep",
        injection: "control current after the controller, e = ic + d from the applied coil counts",
        f_min_hz: req.f_min_hz,
        f_max_hz: req.f_max_hz,
        points_per_decade: req.points_per_decade,
        amplitude_a: req.amplitude_a,
        settle_s: req.settle_s,
        operating_point,
        axes: out,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}
