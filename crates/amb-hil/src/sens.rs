//! The sensitivity function of ISO 14839-3, measured through the real loop
//! and computed from the linearised closed-loop model.
//!
//! # Measurement
//!
//! A disturbance `d` is added at the controller's output to the control
//! current of one axis `k`: the coils get `i+- = i0 +- (ic + d)` (the
//! [`Injection`], run as the controller loop's [`CommandHook`] by
//! [`InjectionHook`], applied to the [`CurrentCommand`] after
//! [`Controller::step`]). `e = ic + d` is the
//! signal after the summing point, what the plant receives: it is taken
//! from the coil counts the plant actually applied, `(i+ - i-) / 2` in A.
//! `S_kk = E / D` at the injection frequency, with `E` and `D` the
//! single-frequency DFTs of `e` and `d` over an integer number of periods
//! of a stepped sine (each tone settles first). Plant loop and controller
//! loop run over the in-process link in lockstep
//! ([`crate::sim::run_inproc_with_hook`]).
//!
//! # Model
//!
//! The rig linearised about the centred, levitated operating point (the
//! static control currents that carry gravity included): rotor (rigid, or
//! the finite-element rotor reduced as the plant reduces it, with its modal
//! damping and the gyroscopic terms at a constant spin), the force law's
//! `ki` and `ks` (and the cross stiffness of the geometric coupling) at the
//! operating currents, the first-order amplifiers and sensors, the actuator
//! and sensor planes. The continuous state space is discretised exactly
//! for the DAC's zero-order hold (matrix exponential); the command
//! computed from sample `k` is applied over `[t_{k+1}, t_{k+2})`, so
//! `G(z) = C (zI - Phi)^-1 Gamma z^-1` from `e` to the ADC reading. The
//! controller `K(z)` per axis is the discrete PID as implemented
//! (backward-Euler integral, Tustin-filtered derivative on the
//! measurement) times its measurement filters, diagonal in the bearing
//! coordinates; `ic = -K y`, so `e = (I + K G)^-1 d` and `S = (I + K G)^-1`.
use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::{Complex, DMatrix};

use amb_control::{Biquad, Controller, ControllerParams, StartMode};
use amb_plant::force::MagnetAxis;
use amb_plant::{Plant, RigParams};
use amb_signals::{command_flags, CurrentCommand, AXES, AXIS_NAMES};

use crate::ctrl_loop::{CommandHook, CtrlLoopConfig};
use crate::plant_loop::PlantLoopConfig;
use crate::trace::RecordTx;

type C64 = Complex<f64>;

/// One tone of the stepped sine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// First sample tick whose command carries this tone.
    pub start_tick: u64,
    /// Ticks of the tone in all (settling, then the DFT window).
    pub len_ticks: u64,
    /// The DFT window: the last this many ticks of the tone, an integer
    /// number of its periods.
    pub measure_ticks: u64,
    /// Tone frequency, Hz; > 0 and below the Nyquist frequency.
    pub freq_hz: f64,
    /// Amplitude of `d`, A; > 0.
    pub amplitude_a: f64,
}

impl Segment {
    /// `d` at sample `tick` (inside the tone), A:
    /// `amplitude_a sin(2 pi freq_hz (tick - start_tick) T)`.
    #[inline]
    pub fn value_a(&self, tick: u64, period_s: f64) -> f64 {
        self.amplitude_a * (self.phase_rad(tick, period_s)).sin()
    }

    /// Phase of the tone at `tick`, rad.
    #[inline]
    pub fn phase_rad(&self, tick: u64, period_s: f64) -> f64 {
        2.0 * PI * self.freq_hz * (tick - self.start_tick) as f64 * period_s
    }

    /// First tick of the DFT window.
    pub fn measure_start(&self) -> u64 {
        self.start_tick + self.len_ticks - self.measure_ticks
    }

    /// One past the last tick of the tone.
    pub fn end_tick(&self) -> u64 {
        self.start_tick + self.len_ticks
    }
}

/// The disturbance hook of the controller loop: a stepped sine on the
/// control current of one axis. Per sample it costs a segment look-up
/// (a cursor, no search), one `sin` and two count conversions; it
/// allocates nothing.
#[derive(Clone, Debug)]
pub struct Injection {
    /// Axis index, order `x1 y1 x2 y2 z`.
    pub axis: usize,
    /// The tones, in tick order, not overlapping.
    pub segments: Vec<Segment>,
    /// Exchange period, s.
    pub period_s: f64,
}

impl Injection {
    /// `d` for the command answering sample `tick`, A (0 outside every
    /// tone). `cursor` (start at 0) remembers the tone for the next call;
    /// ticks must not decrease between calls.
    #[inline]
    pub fn disturbance_a(&self, tick: u64, cursor: &mut usize) -> f64 {
        while let Some(s) = self.segments.get(*cursor) {
            if tick >= s.end_tick() {
                *cursor += 1;
            } else {
                break;
            }
        }
        match self.segments.get(*cursor) {
            Some(s) if tick >= s.start_tick => s.value_a(tick, self.period_s),
            _ => 0.0,
        }
    }

    /// The tone (index into `segments`) whose DFT window holds `tick`.
    pub fn window_of(&self, tick: u64) -> Option<usize> {
        let i = self.segments.partition_point(|s| s.end_tick() <= tick);
        let s = self.segments.get(i)?;
        (tick >= s.measure_start() && tick < s.end_tick()).then_some(i)
    }

    /// Adds `d` to the control current of the command `cmd` the controller
    /// just computed (only with ENABLE): `i+- = clamp(i0 +- (ic + d))` to
    /// `[0, max_coil_current_a]`, quantised like [`Controller::step`].
    /// Counts in `clamped` the commands where the controller's `ic` was at
    /// its limit or a coil reference had to be clamped.
    #[inline]
    pub fn apply(
        &self,
        ctrl: &Controller,
        cmd: &mut CurrentCommand,
        cursor: &mut usize,
        clamped: &mut u64,
    ) {
        if cmd.flags & command_flags::ENABLE == 0 || self.axis >= AXES {
            return;
        }
        let d = self.disturbance_a(cmd.answers_tick as u64, cursor);
        let p = &ctrl.params().axes[self.axis];
        let ic = ctrl.control_current_a()[self.axis];
        let e = ic + d;
        // The bias the controller runs with now (it may have been changed
        // at run time), not the configured one.
        let i0 = ctrl.bias_current_a()[self.axis];
        let (ip, im) = (i0 + e, i0 - e);
        let lim = p.max_coil_current_a;
        if ic.abs() >= p.max_control_current_a || ip < 0.0 || ip > lim || im < 0.0 || im > lim {
            *clamped += 1;
        }
        let sc = ctrl.params().scaling;
        cmd.coil_counts[2 * self.axis] = sc.current_to_counts(ip.clamp(0.0, lim));
        cmd.coil_counts[2 * self.axis + 1] = sc.current_to_counts(im.clamp(0.0, lim));
    }
}

/// One run of an [`Injection`] as the controller loop's [`CommandHook`]
/// (`ctrl_loop::run_with_hook`): the tone cursor and the clamp count.
#[derive(Clone, Debug)]
pub struct InjectionHook<'a> {
    /// The disturbance.
    pub injection: &'a Injection,
    /// The tone of the last command (see [`Injection::disturbance_a`]).
    cursor: usize,
    /// Commands where the controller's own control current was at its
    /// limit or a coil reference with the disturbance had to be clamped to
    /// `[0, max_coil_current_a]` (the loop was not linear there).
    pub clamped: u64,
}

impl<'a> InjectionHook<'a> {
    /// A hook at the start of a run (no command seen yet).
    pub fn new(injection: &'a Injection) -> Self {
        Self {
            injection,
            cursor: 0,
            clamped: 0,
        }
    }
}

impl CommandHook for InjectionHook<'_> {
    #[inline]
    fn on_command(&mut self, ctrl: &Controller, cmd: &mut CurrentCommand) {
        self.injection
            .apply(ctrl, cmd, &mut self.cursor, &mut self.clamped);
    }
}

/// Settings of the stepped-sine measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasureConfig {
    /// Lowest frequency, Hz; > 0, below `f_max_hz`.
    pub f_min_hz: f64,
    /// Highest frequency, Hz; below the Nyquist frequency.
    pub f_max_hz: f64,
    /// Log-spaced points per decade; 1..=100.
    pub points_per_decade: f64,
    /// Amplitude of `d`, A; > 0 (small enough for no clamping, large
    /// against the 1-count quantisation: at high frequency the rotor
    /// moves little and the loop's part of `e` is read through a few ADC
    /// counts).
    pub amplitude_a: f64,
    /// Largest rate of `d`, A/s: a tone's amplitude is at most this over
    /// `2 pi f` (keeps the coil currents clear of the supply's slew
    /// limit); `f64::INFINITY`: no cap. [`measure_axis`] sets 50 % of the
    /// slowest coil's slew limit `(V - R i_max) / L` when this is infinite.
    pub max_rate_a_per_s: f64,
    /// Above this frequency, Hz, the amplitude rises in proportion to `f`
    /// up to `boost_max` times `amplitude_a`: the rotor moves as `1/f^2`
    /// there and the loop's part of `e` is read through a few ADC counts,
    /// while at low frequency it moves tens of micrometres and a loaded
    /// axis (unequal coil currents) shows the force law's quadratic term.
    /// `f64::INFINITY`: constant amplitude.
    pub boost_knee_hz: f64,
    /// Largest boost factor; >= 1.
    pub boost_max: f64,
    /// Before the first tone (the rotor settles after its start), s; >= 0.
    pub lead_in_s: f64,
    /// Settling time of each tone before its DFT window, s; >= 0.
    pub settle_s: f64,
    /// Shortest DFT window, s (rounded up to whole periods, at least one);
    /// > 0.
    pub min_window_s: f64,
    /// One more tone at this frequency, Hz, in order among the others
    /// (`amb sensitivity` puts it at the model's fine-grid peak, which
    /// the log-spaced tones may straddle); ignored outside
    /// `f_min_hz..=f_max_hz` or within 1 % of a grid tone. `None`: none.
    pub extra_tone_hz: Option<f64>,
}

impl Default for MeasureConfig {
    /// 1 Hz .. 2 kHz, 10 points per decade, 0.1 A up to 100 Hz rising to
    /// 0.3 A at 300 Hz (capped by the slew rule, 50 % of the slew limit,
    /// above 1.9 kHz on the seed rigs), 0.3 s lead-in (longer for a slow integrator), 0.2 s
    /// settling per tone (over ten times the slowest closed-loop time
    /// constant of the seed designs, ~17 ms), windows of 0.1 s at least.
    fn default() -> Self {
        Self {
            f_min_hz: 1.0,
            f_max_hz: 2000.0,
            points_per_decade: 10.0,
            amplitude_a: 0.1,
            max_rate_a_per_s: f64::INFINITY,
            boost_knee_hz: 100.0,
            boost_max: 3.0,
            lead_in_s: 0.3,
            settle_s: 0.2,
            min_window_s: 0.1,
            extra_tone_hz: None,
        }
    }
}

/// The tones of a measurement: log-spaced from `f_min_hz` to `f_max_hz`
/// (both included), each frequency moved to the nearest one with a whole
/// number of periods in a whole number of samples of its window.
pub fn plan(cfg: &MeasureConfig, period_s: f64) -> Vec<Segment> {
    let decades = (cfg.f_max_hz / cfg.f_min_hz).log10();
    let n = ((decades * cfg.points_per_decade).ceil() as usize).max(1) + 1;
    let lead = (cfg.lead_in_s / period_s).round() as u64;
    let settle = (cfg.settle_s / period_s).round() as u64;
    let mut t = lead;
    let mut freqs: Vec<f64> = (0..n)
        .map(|i| cfg.f_min_hz * 10f64.powf(decades * i as f64 / (n - 1) as f64))
        .collect();
    if let Some(fx) = cfg.extra_tone_hz {
        if fx >= cfg.f_min_hz
            && fx <= cfg.f_max_hz
            && freqs.iter().all(|f| (f / fx - 1.0).abs() > 0.01)
        {
            let at = freqs.partition_point(|f| *f < fx);
            freqs.insert(at, fx);
        }
    }
    let mut out = Vec::with_capacity(freqs.len());
    for f in freqs {
        let cycles = (f * cfg.min_window_s).ceil().max(1.0);
        let samples = (cycles / (f * period_s)).round().max(2.0);
        let freq_hz = cycles / (samples * period_s);
        let measure = samples as u64;
        out.push(Segment {
            start_tick: t,
            len_ticks: settle + measure,
            measure_ticks: measure,
            freq_hz,
            amplitude_a: (cfg.amplitude_a
                * (freq_hz / cfg.boost_knee_hz).clamp(1.0, cfg.boost_max))
            .min(cfg.max_rate_a_per_s / (2.0 * PI * freq_hz)),
        });
        t += settle + measure;
    }
    out
}

/// Three integral time constants `kp / ki` of the slowest axis (at most
/// 5 s), s: the static load moves from the proportional to the integral
/// term with that time constant after the start, so the rotor is centred
/// (the model's operating point) to a few per cent by then.
pub fn lead_in_s(cp: &ControllerParams) -> f64 {
    cp.axes
        .iter()
        .filter(|a| a.ki_a_per_m_s > 0.0)
        .map(|a| 3.0 * a.kp_a_per_m / a.ki_a_per_m_s)
        .fold(0.0, f64::max)
        .min(5.0)
}

/// The slowest coil's slew limit at the amplifier's current limit,
/// `(V - R i_max) / L`, A/s.
pub fn slew_limit_a_per_s(rig: &RigParams) -> f64 {
    (0..AXES)
        .map(|k| coil_slew_a_per_s(rig, k, rig.amplifier.max_current_a))
        .fold(f64::INFINITY, f64::min)
}

/// The fastest a coil of `axis` can change its current at `current_a`,
/// A/s: the supply voltage left over the coil's resistive drop, over its
/// inductance.
fn coil_slew_a_per_s(rig: &RigParams, axis: usize, current_a: f64) -> f64 {
    let (r_ohm, l_h) = if axis < 4 {
        let a = &rig.radial_amb[axis / 2];
        (a.coil_resistance_ohm, a.coil_inductance_h)
    } else {
        (
            rig.axial_amb.coil_resistance_ohm,
            rig.axial_amb.coil_inductance_h,
        )
    };
    (rig.amplifier.supply_voltage_v - r_ohm * current_a) / l_h
}

/// Least-squares fit of one tone's window: `e` and `d` on
/// `[cos th, sin th, 1, u, u^2]` (`u` the time in the window, -0.5..0.5):
/// the single-frequency DFT over whole periods, with the offset and a slow
/// drift (the tail of a slow closed-loop pole, e.g. an integrator's
/// recovery from the tone switch) fitted out instead of leaking into it.
#[derive(Clone, Copy, Debug, Default)]
struct ToneFit {
    xtx: [[f64; 5]; 5],
    xte: [f64; 5],
    xtd: [f64; 5],
}

impl ToneFit {
    fn add(&mut self, phase_rad: f64, u: f64, e: f64, d: f64) {
        let x = [phase_rad.cos(), phase_rad.sin(), 1.0, u, u * u];
        for i in 0..5 {
            for j in 0..5 {
                self.xtx[i][j] += x[i] * x[j];
            }
            self.xte[i] += x[i] * e;
            self.xtd[i] += x[i] * d;
        }
    }

    /// `E / D`, the phasors `a - j b` of `a cos + b sin`.
    fn ratio(&self) -> C64 {
        let m = nalgebra::Matrix5::from_fn(|i, j| self.xtx[i][j]);
        let lu = m.lu();
        let fit = |v: &[f64; 5]| {
            lu.solve(&nalgebra::Vector5::from_column_slice(v))
                .map_or(C64::new(f64::NAN, f64::NAN), |b| C64::new(b[0], -b[1]))
        };
        fit(&self.xte) / fit(&self.xtd)
    }
}

/// What the loop counted in the measurement of one axis: clamps, limits
/// and command faults (0 each in a clean measurement).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct AxisCounts {
    /// Commands where `ic` was at its limit or a coil reference with the
    /// disturbance was clamped.
    pub injection_clamped: u64,
    /// Rows (after the lead-in) where a coil current of the axis was at 0
    /// or at the amplifier's limit.
    pub coil_limit_rows: u64,
    /// Rows (after the lead-in) where a coil current of the axis changed
    /// by at least 90 % of the supply's slew limit in one period.
    pub slew_limited_rows: u64,
    /// Gaps clamped by the force law over the run.
    pub gap_clamped: u64,
    /// Commands the plant rejected or found late (duplicates answering a
    /// sample the plant resent in lockstep are not faults: the trace is
    /// the same).
    pub command_faults: u64,
}

/// What the measurement of one axis found.
#[derive(Clone, Debug, Default)]
pub struct AxisMeasurement {
    /// Axis index, order `x1 y1 x2 y2 z`.
    pub axis: usize,
    /// Tone frequencies, Hz.
    pub freq_hz: Vec<f64>,
    /// Tone amplitudes, A.
    pub amplitude_a: Vec<f64>,
    /// `S_kk = E / D` per tone.
    pub s: Vec<C64>,
    /// What the run counted (the report's JSON has these keys flattened
    /// into each axis).
    pub counts: AxisCounts,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
}

/// The controller parameters the measurement runs with: `Run` at start
/// (the plant starts the rotor centred), everything else as given.
fn run_params(cp: &ControllerParams) -> ControllerParams {
    let mut p = *cp;
    p.start = StartMode::Run;
    p
}

/// Measures `S_kk` of one axis through the real loop: the plant loop and
/// the controller loop over the in-process link, lockstep.
pub fn measure_axis(
    rig: &RigParams,
    cp: &ControllerParams,
    axis: usize,
    cfg: &MeasureConfig,
) -> Result<AxisMeasurement, String> {
    let period_s = rig.period_s();
    let mut cfg = *cfg;
    cfg.lead_in_s = cfg.lead_in_s.max(lead_in_s(cp));
    if cfg.max_rate_a_per_s.is_infinite() {
        cfg.max_rate_a_per_s = 0.5 * slew_limit_a_per_s(rig);
    }
    let segments = plan(&cfg, period_s);
    let steps = segments.last().map_or(1, |s| s.end_tick() + 1);
    let inj = Injection {
        axis,
        segments,
        period_s,
    };
    let mut plant = Plant::new(rig).map_err(|e| e.to_string())?;
    let ctrl = Controller::new(&run_params(cp)).map_err(|e| e.to_string())?;
    let pcfg = PlantLoopConfig {
        steps,
        ..Default::default()
    }
    .with_rig_limits(rig);
    let mut hook = InjectionHook::new(&inj);
    let ccfg = CtrlLoopConfig {
        // As `amb hil` runs it: the gain schedule follows the rig's spin.
        speed_from_spin: Some((rig.spin, rig.period_s())),
        ..Default::default()
    };
    let (tx, rx) = RecordTx::queue(1 << 15);
    let done = AtomicBool::new(false);
    let a_per_count = rig.scaling.current_a_per_count;
    let lead = inj.segments.first().map_or(0, |s| s.start_tick);
    let amp = &rig.amplifier;
    let t0 = Instant::now();
    let (res, acc) = std::thread::scope(|s| {
        let consumer = s.spawn(|| {
            let n = inj.segments.len();
            let mut fits = vec![ToneFit::default(); n];
            let (mut limit_rows, mut slew_rows, mut gap_clamped) = (0u64, 0u64, 0u64);
            let mut prev: Option<[f64; 2]> = None;
            loop {
                let finished = done.load(Ordering::Acquire);
                let mut got = false;
                while let Some(r) = rx.pop() {
                    got = true;
                    gap_clamped = r.obs.gap_clamped;
                    let cur = [
                        r.obs.coil_current_a[2 * axis],
                        r.obs.coil_current_a[2 * axis + 1],
                    ];
                    if r.tick as u64 >= lead {
                        if cur
                            .iter()
                            .any(|&i| i <= 1e-9 || i >= amp.max_current_a - 1e-9)
                        {
                            limit_rows += 1;
                        }
                        if let Some(p) = prev {
                            for k in 0..2 {
                                let slew = coil_slew_a_per_s(rig, axis, p[k]);
                                if (cur[k] - p[k]).abs() >= 0.9 * slew * period_s {
                                    slew_rows += 1;
                                }
                            }
                        }
                    }
                    prev = Some(cur);
                    let n_ans = r.applied_answers_tick;
                    if n_ans == u32::MAX {
                        continue;
                    }
                    let tick = n_ans as u64;
                    if let Some(i) = inj.window_of(tick) {
                        let sg = &inj.segments[i];
                        let e = (r.applied_coil_counts[2 * axis] as f64
                            - r.applied_coil_counts[2 * axis + 1] as f64)
                            * 0.5
                            * a_per_count;
                        let d = sg.value_a(tick, period_s);
                        let ph = sg.phase_rad(tick, period_s);
                        let u = (tick - sg.measure_start()) as f64 / sg.measure_ticks as f64 - 0.5;
                        fits[i].add(ph, u, e, d);
                    }
                }
                if finished && !got {
                    break;
                }
                if !got {
                    std::thread::sleep(std::time::Duration::from_micros(500));
                }
            }
            (fits, limit_rows, slew_rows, gap_clamped)
        });
        let r =
            crate::sim::run_inproc_with_hook(&mut plant, ctrl, &pcfg, &ccfg, None, &tx, &mut hook);
        done.store(true, Ordering::Release);
        let acc = consumer
            .join()
            .map_err(|_| "DFT thread panicked".to_string());
        (r, acc)
    });
    let wall_s = t0.elapsed().as_secs_f64();
    let (prep, _crep, _) = res?;
    let (fits, limit_rows, slew_rows, gap_clamped) = acc?;
    if let Some(b) = prep.blow_up {
        return Err(format!(
            "axis {}: the run stopped on a blow-up at t = {} s (amplitude too large?)",
            AXIS_NAMES[axis], b.time_s
        ));
    }
    if prep.records_dropped > 0 {
        return Err(format!(
            "axis {}: {} trace rows lost (the DFT thread fell behind)",
            AXIS_NAMES[axis], prep.records_dropped
        ));
    }
    Ok(AxisMeasurement {
        axis,
        freq_hz: inj.segments.iter().map(|s| s.freq_hz).collect(),
        amplitude_a: inj.segments.iter().map(|s| s.amplitude_a).collect(),
        s: fits.iter().map(ToneFit::ratio).collect(),
        counts: AxisCounts {
            injection_clamped: hook.clamped,
            coil_limit_rows: limit_rows,
            slew_limited_rows: slew_rows,
            gap_clamped,
            command_faults: prep.late_commands + prep.rejected_range,
        },
        simulated_s: prep.steps as f64 * period_s,
        wall_s,
    })
}

/// The linearised rotor: `M q'' + D q' + K q = Ta^T F + e_z Fz`, with the
/// actuator-plane displacements `(x1, y1, x2, y2) = Ta q`, the
/// sensor-plane ones `Ts q` (base axes) and the axial coordinate `q[iz]`.
struct Mechanics {
    m: DMatrix<f64>,
    d: DMatrix<f64>,
    k: DMatrix<f64>,
    ta: DMatrix<f64>,
    ts: DMatrix<f64>,
    iz: usize,
    /// The static operating point with the sensors at the centre: the
    /// actuator-plane displacements (x1, y1, x2, y2) in base axes, m, and
    /// the plane forces carrying gravity, N.
    static_disp_m: [f64; 4],
    static_force_n: [f64; 4],
}

/// Plane forces carrying gravity on a rigid body (force and moment balance
/// about the centre of mass), order (x1, y1, x2, y2), N.
fn rigid_static_forces(rig: &RigParams) -> [f64; 4] {
    let g = rig.gravity_b_m_s2;
    let mass = rig.rotor.mass_kg;
    let zc = rig.rotor.center_of_mass_z_m;
    let (l1, l2) = (rig.radial_amb[0].z_m - zc, rig.radial_amb[1].z_m - zc);
    let share = [l2 / (l2 - l1), -l1 / (l2 - l1)];
    [
        -mass * g[0] * share[0],
        -mass * g[1] * share[0],
        -mass * g[0] * share[1],
        -mass * g[1] * share[1],
    ]
}

fn spin_rad_s(rig: &RigParams) -> Result<f64, String> {
    let s = &rig.spin;
    if s.ramp_s > 0.0 && s.end_rpm != s.start_rpm {
        return Err(
            "the rig's spin speed ramps ([spin]): the linearised model needs a constant speed"
                .into(),
        );
    }
    Ok(s.start_rpm * PI / 30.0)
}

fn rigid_mechanics(rig: &RigParams) -> Mechanics {
    let r = &rig.rotor;
    let zc = r.center_of_mass_z_m;
    let mut m = DMatrix::zeros(5, 5);
    for (i, v) in [
        r.mass_kg,
        r.mass_kg,
        r.transverse_inertia_kg_m2,
        r.transverse_inertia_kg_m2,
        r.mass_kg,
    ]
    .iter()
    .enumerate()
    {
        m[(i, i)] = *v;
    }
    // The rigid plant spins only when told (never from the rig file).
    let d = DMatrix::zeros(5, 5);
    let plane = |z: [f64; 2]| {
        let mut t = DMatrix::zeros(4, 5);
        for j in 0..2 {
            let l = z[j] - zc;
            t[(2 * j, 0)] = 1.0;
            t[(2 * j, 3)] = l;
            t[(2 * j + 1, 1)] = 1.0;
            t[(2 * j + 1, 2)] = -l;
        }
        t
    };
    Mechanics {
        m,
        d,
        k: DMatrix::zeros(5, 5),
        ta: plane([rig.radial_amb[0].z_m, rig.radial_amb[1].z_m]),
        ts: plane(rig.sensors.plane_z_m),
        iz: 4,
        // Sensors centred: a rigid rotor is centred everywhere.
        static_disp_m: [0.0; 4],
        static_force_n: rigid_static_forces(rig),
    }
}

fn flex_mechanics(rig: &RigParams) -> Result<Mechanics, String> {
    let w = spin_rad_s(rig)?;
    let plant = amb_plant::FlexPlant::new(rig).map_err(|e| e.to_string())?;
    let red = plant.reduced();
    let pm = &red.model;
    let n = pm.n();
    let nq = 2 * n + 1;
    let mut m = DMatrix::identity(nq, nq);
    m[(2 * n, 2 * n)] = rig.rotor.mass_kg;
    let mut d = DMatrix::zeros(nq, nq);
    let mut k = DMatrix::zeros(nq, nq);
    for i in 0..n {
        for p in 0..2 {
            d[(p * n + i, p * n + i)] = pm.damping_per_s[i];
            k[(p * n + i, p * n + i)] = pm.omega_rad_s[i] * pm.omega_rad_s[i];
        }
        // Gyroscopic: eta_x'' + .. + W Pm eta_y' = .., eta_y'' + .. - W Pm eta_x' = ..
        for j in 0..n {
            d[(i, n + j)] += w * pm.pm[(i, j)];
            d[(n + i, j)] -= w * pm.pm[(i, j)];
        }
    }
    let rows = |nodes: [usize; 2]| {
        let mut t = DMatrix::zeros(4, nq);
        for (j, &node) in nodes.iter().enumerate() {
            let row = pm.translation_row(node);
            for i in 0..n {
                t[(2 * j, i)] = row[i];
                t[(2 * j + 1, n + i)] = row[i];
            }
        }
        t
    };
    // Static equilibrium per plane with both sensors at the centre: the
    // modal stiffness against the two AMB forces and gravity,
    // `w^2 eta = Phi_a^T F + g l_t`, `Phi_s eta = 0` (n + 2 unknowns).
    let (ra, rs) = (
        red.amb_nodes.map(|k| pm.translation_row(k)),
        red.sensor_nodes.map(|k| pm.translation_row(k)),
    );
    let mut static_disp_m = [0.0; 4];
    let mut static_force_n = [0.0; 4];
    for p in 0..2 {
        let mut a = DMatrix::zeros(n + 2, n + 2);
        let mut b = nalgebra::DVector::zeros(n + 2);
        for i in 0..n {
            a[(i, i)] = pm.omega_rad_s[i] * pm.omega_rad_s[i];
            a[(i, n)] = -ra[0][i];
            a[(i, n + 1)] = -ra[1][i];
            b[i] = rig.gravity_b_m_s2[p] * pm.load_translation[i];
            a[(n, i)] = rs[0][i];
            a[(n + 1, i)] = rs[1][i];
        }
        let x = a
            .lu()
            .solve(&b)
            .ok_or("no static equilibrium of the FE rotor with the sensors centred")?;
        for j in 0..2 {
            static_force_n[2 * j + p] = x[n + j];
            static_disp_m[2 * j + p] = (0..n).map(|i| ra[j][i] * x[i]).sum();
        }
    }
    Ok(Mechanics {
        m,
        d,
        k,
        ta: rows(red.amb_nodes),
        ts: rows(red.sensor_nodes),
        iz: 2 * n,
        static_disp_m,
        static_force_n,
    })
}

/// Linearised force of one magnet axis at its operating currents: along
/// the axis `f = ki x_amp + kss s + kst t`, across `fc = kts s + ktt t`
/// (`s` along, `t` across the axis; the cross terms only with the
/// geometric coupling).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MagnetLinear {
    /// Force per differential current `(i+ - i-) / 2`, N/A.
    pub ki_n_per_a: f64,
    /// `df/ds` (positive: destabilising), N/m.
    pub kss_n_per_m: f64,
    /// `df/dt`, N/m.
    pub kst_n_per_m: f64,
    /// `dfc/ds`, N/m.
    pub kts_n_per_m: f64,
    /// `dfc/dt`, N/m.
    pub ktt_n_per_m: f64,
    /// Static control current that carries the magnet's share of gravity, A.
    pub ic0_a: f64,
}

/// Linearises one magnet about the displacement `s0_m` along and `t0_m`
/// across its axis, with the control current that makes its force
/// `force_n` (found by Newton's method on the force law itself).
fn linearise_magnet(
    mag: &MagnetAxis,
    geometric: bool,
    bias_a: f64,
    force_n: f64,
    s0_m: f64,
    t0_m: f64,
    gap_m: f64,
) -> MagnetLinear {
    let force = |s: f64, t: f64, ip: f64, im: f64| -> (f64, f64) {
        if geometric {
            let (a, c, _) = mag.force_per_pole_n(s, t, ip, im);
            (a, c)
        } else {
            (mag.force_n(s, ip, im).0, 0.0)
        }
    };
    let hi = 1e-3;
    let (s0, t0) = (s0_m, t0_m);
    let mut ic0_a = 0.0;
    for _ in 0..50 {
        let f = |ic: f64| force(s0, t0, bias_a + ic, bias_a - ic).0;
        let slope = (f(ic0_a + hi) - f(ic0_a - hi)) / (2.0 * hi);
        let step = (f(ic0_a) - force_n) / slope;
        ic0_a -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    let (ip, im) = (bias_a + ic0_a, bias_a - ic0_a);
    // Quadratic in the currents: the central difference is exact.
    let ki = (force(s0, t0, ip + hi, im - hi).0 - force(s0, t0, ip - hi, im + hi).0) / (2.0 * hi);
    let hs = 1e-6 * gap_m;
    let ds = |k: usize| {
        let a = force(s0 + hs, t0, ip, im);
        let b = force(s0 - hs, t0, ip, im);
        [(a.0 - b.0) / (2.0 * hs), (a.1 - b.1) / (2.0 * hs)][k]
    };
    let dt = |k: usize| {
        let a = force(s0, t0 + hs, ip, im);
        let b = force(s0, t0 - hs, ip, im);
        [(a.0 - b.0) / (2.0 * hs), (a.1 - b.1) / (2.0 * hs)][k]
    };
    MagnetLinear {
        ki_n_per_a: ki,
        kss_n_per_m: ds(0),
        kst_n_per_m: dt(0),
        kts_n_per_m: ds(1),
        ktt_n_per_m: dt(1),
        ic0_a,
    }
}

/// The discrete controller of one axis, `ic = -K(z) y`.
#[derive(Clone, Copy, Debug)]
pub struct AxisController {
    kp_a_per_m: f64,
    ki_t_a_per_m: f64,
    d_pole: f64,
    d_gain_a_per_m: f64,
    filters: [Biquad; amb_control::MAX_FILTERS],
}

impl AxisController {
    /// From the axis' parameters and the period, s.
    pub fn new(a: &amb_control::AxisParams, period_s: f64) -> Self {
        let tau = 1.0 / (2.0 * PI * a.d_filter_hz);
        Self {
            kp_a_per_m: a.kp_a_per_m,
            ki_t_a_per_m: a.ki_a_per_m_s * period_s,
            d_pole: (2.0 * tau - period_s) / (2.0 * tau + period_s),
            d_gain_a_per_m: 2.0 * a.kd_a_s_per_m / (2.0 * tau + period_s),
            filters: a.filters.map(|f| Biquad::new(&f, period_s)),
        }
    }

    /// `K(z)` at `freq_hz`, A/m: `[kp + ki T / (1 - z^-1) + d_gain (1 -
    /// z^-1) / (1 - d_pole z^-1)] F(z)`, `F` the measurement filters.
    pub fn response(&self, freq_hz: f64, period_s: f64) -> C64 {
        let th = 2.0 * PI * freq_hz * period_s;
        let zi = C64::new(th.cos(), -th.sin());
        let one = C64::new(1.0, 0.0);
        let pid = one * self.kp_a_per_m
            + one * self.ki_t_a_per_m / (one - zi)
            + (one - zi) * self.d_gain_a_per_m / (one - zi * self.d_pole);
        let mut f = one;
        for b in &self.filters {
            let (mag, ph) = b.response(freq_hz, period_s);
            f *= C64::from_polar(mag, ph);
        }
        pid * f
    }
}

/// The linearised closed loop of a rig and controller.
#[derive(Clone, Debug)]
pub struct LoopModel {
    /// Exchange period, s.
    pub period_s: f64,
    /// ZOH-discretised plant `x+ = Phi x + Gamma u`, `y = C x`, input the
    /// five differential current references (A), output the five ADC
    /// readings (m).
    pub phi: DMatrix<f64>,
    /// Input matrix of the discrete plant.
    pub gamma: DMatrix<f64>,
    /// Output matrix.
    pub c: DMatrix<f64>,
    /// Controller per axis.
    pub ctrl: [AxisController; AXES],
    /// The magnets linearised, order `x1 y1 x2 y2 z`.
    pub magnets: [MagnetLinear; AXES],
}

/// `(Phi, Gamma)`: the exact zero-order-hold equivalent of `x' = A x + B u`
/// over `period_s` (the exponential of `[[A, B], [0, 0]] T`).
pub fn discretise_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    period_s: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, m)).copy_from(b);
    let e = (aug * period_s).exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// `S(z) = (I + K G)^-1` with `G(z) = C (zI - Phi)^-1 Gamma z^-1` and the
/// diagonal controller `k`, at `z = exp(j 2 pi freq_hz T)`.
pub fn loop_sensitivity(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c: &DMatrix<f64>,
    k: &[C64],
    freq_hz: f64,
    period_s: f64,
) -> DMatrix<C64> {
    let n = phi.nrows();
    let p = k.len();
    let th = 2.0 * PI * freq_hz * period_s;
    let z = C64::new(th.cos(), th.sin());
    let zi = C64::new(th.cos(), -th.sin());
    let cx = |m: &DMatrix<f64>| m.map(|v| C64::new(v, 0.0));
    let mut zi_phi = -cx(phi);
    for i in 0..n {
        zi_phi[(i, i)] += z;
    }
    let x = zi_phi
        .lu()
        .solve(&cx(gamma))
        .unwrap_or_else(|| DMatrix::from_element(n, p, C64::new(f64::NAN, 0.0)));
    let g = cx(c) * x * zi;
    let mut ikg = DMatrix::<C64>::identity(p, p);
    for i in 0..p {
        for j in 0..p {
            ikg[(i, j)] += k[i] * g[(i, j)];
        }
    }
    ikg.try_inverse()
        .unwrap_or_else(|| DMatrix::from_element(p, p, C64::new(f64::NAN, 0.0)))
}

/// Builds the linearised closed loop of `rig` and controller `cp`; an
/// error names what the model does not cover.
pub fn model(rig: &RigParams, cp: &ControllerParams) -> Result<LoopModel, String> {
    let period_s = rig.period_s();
    if (cp.period_s - period_s).abs() > 1e-12 * period_s {
        return Err(format!(
            "the controller's period {} s differs from the rig's {} s",
            cp.period_s, period_s
        ));
    }
    if let amb_control::Coordinates::Cog(_) = cp.coordinates {
        return Err(
            "coordinates = \"cog\": the model is per bearing axis (diagonal K); measure with coordinates = \"bearing\""
                .to_string(),
        );
    }
    for (k, a) in cp.axes.iter().enumerate() {
        if a.setpoint_m != 0.0 {
            return Err(format!(
                "axis {}: setpoint_m = {} (the model linearises about the centred rotor; set 0)",
                AXIS_NAMES[k], a.setpoint_m
            ));
        }
    }
    let mech = if rig.flexible.is_some() {
        flex_mechanics(rig)?
    } else {
        rigid_mechanics(rig)
    };
    let nq = mech.m.nrows();
    // Operating point: the AMB forces that carry gravity and the
    // displacements at the AMB planes with the sensors centred.
    let g = rig.gravity_b_m_s2;
    let mass = rig.rotor.mass_kg;
    let e = amb_plant_electrics(rig);
    let mut magnets = [MagnetLinear::default(); AXES];
    for m in 0..AXES {
        let a = &cp.axes[m];
        let (mag, dir, geometric, gap) = &e[m];
        let (f_needed, s0, t0) = if m < 4 {
            let j = m / 2;
            let (fx, fy) = (mech.static_force_n[2 * j], mech.static_force_n[2 * j + 1]);
            let (xa, ya) = (mech.static_disp_m[2 * j], mech.static_disp_m[2 * j + 1]);
            (
                fx * dir.0 + fy * dir.1,
                xa * dir.0 + ya * dir.1,
                -xa * dir.1 + ya * dir.0,
            )
        } else {
            (-mass * g[2], 0.0, 0.0)
        };
        let lin = linearise_magnet(mag, *geometric, a.bias_current_a, f_needed, s0, t0, *gap);
        let ic0 = lin.ic0_a;
        if ic0 != 0.0 && a.ki_a_per_m_s <= 0.0 {
            return Err(format!(
                "axis {}: carries a static load ({f_needed:.1} N) without integral action (ki_a_per_m_s = 0): the rotor is not centred and the model linearises about the centre",
                AXIS_NAMES[m]
            ));
        }
        let (ip, im) = (a.bias_current_a + ic0, a.bias_current_a - ic0);
        if ic0.abs() >= a.max_control_current_a
            || ip <= 0.0
            || im <= 0.0
            || ip >= a.max_coil_current_a
            || im >= a.max_coil_current_a
        {
            return Err(format!(
                "axis {}: carrying the static load needs ic = {ic0:.3} A, at or beyond the controller's limits (no linear operating point)",
                AXIS_NAMES[m]
            ));
        }
        magnets[m] = lin;
    }
    // Plane forces F (fx1, fy1, fx2, fy2) = Kpos q + Bamp x_amp.
    let mut kpos = DMatrix::zeros(4, nq);
    let mut bamp = DMatrix::zeros(4, AXES);
    for m in 0..4 {
        let j = m / 2;
        let (c, s) = e[m].1;
        let ml = &magnets[m];
        // s_m = xa c + ya s, t_m = -xa s + ya c
        let xa = mech.ta.row(2 * j).into_owned();
        let ya = mech.ta.row(2 * j + 1).into_owned();
        let sm = &xa * c + &ya * s;
        let tm = -&xa * s + &ya * c;
        let f_q = &sm * ml.kss_n_per_m + &tm * ml.kst_n_per_m;
        let fc_q = &sm * ml.kts_n_per_m + &tm * ml.ktt_n_per_m;
        // fx += f c - fc s, fy += f s + fc c
        let fx_q = &f_q * c - &fc_q * s;
        let fy_q = &f_q * s + &fc_q * c;
        let mut r = kpos.row_mut(2 * j);
        r += fx_q;
        let mut r = kpos.row_mut(2 * j + 1);
        r += fy_q;
        bamp[(2 * j, m)] += ml.ki_n_per_a * c;
        bamp[(2 * j + 1, m)] += ml.ki_n_per_a * s;
    }
    // Generalised forces.
    let mut kq = mech.ta.transpose() * &kpos;
    kq[(mech.iz, mech.iz)] += magnets[4].kss_n_per_m;
    let mut bq = mech.ta.transpose() * &bamp;
    bq[(mech.iz, 4)] += magnets[4].ki_n_per_a;
    let minv = mech.m.clone().try_inverse().ok_or("singular mass matrix")?;
    let wa = 2.0 * PI * rig.amplifier.cutoff_hz;
    let ws = 2.0 * PI * rig.sensors.cutoff_hz;
    // Sensor truth (x1 y1 x2 y2 z) along the sensor axes.
    let sa = rig.sensors.axis_angle_deg.to_radians();
    let sdir = [(sa.cos(), sa.sin()), (-sa.sin(), sa.cos())];
    let mut tr = DMatrix::zeros(AXES, nq);
    for j in 0..2 {
        for (k, d) in sdir.iter().enumerate() {
            let row = mech.ts.row(2 * j) * d.0 + mech.ts.row(2 * j + 1) * d.1;
            tr.row_mut(2 * j + k).copy_from(&row);
        }
    }
    tr[(4, mech.iz)] = 1.0;
    let ns = 2 * nq + 2 * AXES;
    let (iv, ia, is) = (nq, 2 * nq, 2 * nq + AXES);
    let mut a = DMatrix::zeros(ns, ns);
    let mut b = DMatrix::zeros(ns, AXES);
    for i in 0..nq {
        a[(i, iv + i)] = 1.0;
    }
    let acc_q = &minv * (kq - &mech.k);
    let acc_v = -(&minv * &mech.d);
    let acc_a = &minv * bq;
    a.view_mut((iv, 0), (nq, nq)).copy_from(&acc_q);
    a.view_mut((iv, iv), (nq, nq)).copy_from(&acc_v);
    a.view_mut((iv, ia), (nq, AXES)).copy_from(&acc_a);
    for k in 0..AXES {
        a[(ia + k, ia + k)] = -wa;
        b[(ia + k, k)] = wa;
        a[(is + k, is + k)] = -ws;
    }
    a.view_mut((is, 0), (AXES, nq)).copy_from(&(tr * ws));
    let mut c = DMatrix::zeros(AXES, ns);
    for k in 0..AXES {
        c[(k, is + k)] = 1.0;
    }
    let (phi, gamma) = discretise_zoh(&a, &b, period_s);
    Ok(LoopModel {
        period_s,
        phi,
        gamma,
        c,
        ctrl: {
            // The gain schedule at the speed the measurement runs at (the
            // rig's constant spin, fed to the controller by its loop).
            let rpm = rig.spin.start_rpm;
            let (radial, axial) = cp.schedule.scales_at(rpm);
            std::array::from_fn(|k| {
                let s = if k < 4 { radial } else { axial };
                let mut a = cp.axes[k];
                a.kp_a_per_m *= s.kp;
                a.ki_a_per_m_s *= s.ki;
                a.kd_a_s_per_m *= s.kd;
                AxisController::new(&a, period_s)
            })
        },
        magnets,
    })
}

/// The magnets as the plants build them: magnet, unit vector of its axis
/// (base frame), geometric coupling, nominal gap (m); order `x1 y1 x2 y2 z`.
fn amb_plant_electrics(rig: &RigParams) -> [(MagnetAxis, (f64, f64), bool, f64); AXES] {
    std::array::from_fn(|m| {
        if m < 4 {
            let r = &rig.radial_amb[m / 2];
            let t = r.axis_angle_deg.to_radians();
            let dir = if m % 2 == 0 {
                (t.cos(), t.sin())
            } else {
                (-t.sin(), t.cos())
            };
            (
                MagnetAxis::new(
                    r.air_gap_m,
                    r.pole_area_m2,
                    r.turns_per_coil,
                    r.pole_angle_deg,
                ),
                dir,
                r.geometric_coupling,
                r.air_gap_m,
            )
        } else {
            let r = &rig.axial_amb;
            (
                MagnetAxis::new(r.air_gap_m, r.pole_area_m2, r.turns_per_coil, 0.0),
                (0.0, 0.0),
                false,
                r.air_gap_m,
            )
        }
    })
}

impl LoopModel {
    /// The whole `S(z)` (5 x 5) at `freq_hz`.
    pub fn sensitivity(&self, freq_hz: f64) -> DMatrix<C64> {
        let k: Vec<C64> = self
            .ctrl
            .iter()
            .map(|c| c.response(freq_hz, self.period_s))
            .collect();
        loop_sensitivity(&self.phi, &self.gamma, &self.c, &k, freq_hz, self.period_s)
    }

    /// `S_kk` at `freq_hz`.
    pub fn s_kk(&self, axis: usize, freq_hz: f64) -> C64 {
        self.sensitivity(freq_hz)[(axis, axis)]
    }
}

/// `20 log10 |s|`, dB.
pub fn db(s: C64) -> f64 {
    20.0 * s.norm().log10()
}

/// The zone by the commonly cited ISO 14839-3 limits on the peak
/// sensitivity (linear): A below 3 (9.5 dB), B below 4 (12 dB), C below 5
/// (14 dB), D above.
pub fn zone(peak_abs: f64) -> &'static str {
    if peak_abs < 3.0 {
        "A"
    } else if peak_abs < 4.0 {
        "B"
    } else if peak_abs < 5.0 {
        "C"
    } else {
        "D"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A single mass on a magnet, `m x'' = ki u + ks x`, ZOH, one period of
    /// delay, a discrete PD: the model's machinery against the textbook
    /// ZOH equivalent of `1 / (s^2 - a^2)`,
    /// `(cosh aT - 1) / a^2 (z + 1) / (z^2 - 2 z cosh aT + 1)`.
    #[test]
    fn sens_single_mass_matches_the_closed_form() {
        let (m, ki, ks, t) = (2.6, 48.3, 1.93e5, 1e-4);
        let (kp, kd_gain, pole) = (16000.0, 40.0 * 2.0 / (2.0 / (2.0 * PI * 1500.0) + t), 0.5);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, ks / m, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, ki / m]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let (phi, gamma) = discretise_zoh(&a, &b, t);
        let al = (ks / m).sqrt();
        let ch = (al * t).cosh();
        for f in [1.0, 37.0, 150.0, 800.0, 2000.0, 4900.0] {
            let th = 2.0 * PI * f * t;
            let z = C64::new(th.cos(), th.sin());
            let one = C64::new(1.0, 0.0);
            let k = one * kp + (one - one / z) * kd_gain / (one - pole / z);
            let g =
                (z + 1.0) * (ki / m * (ch - 1.0) / (al * al)) / (z * z - z * 2.0 * ch + 1.0) / z;
            let s_ref = one / (one + k * g);
            let s = loop_sensitivity(&phi, &gamma, &c, &[k], f, t)[(0, 0)];
            let rel = (s - s_ref).norm() / s_ref.norm();
            assert!(rel < 1e-6, "f = {f} Hz: {s} vs {s_ref} (rel {rel:e})");
        }
    }

    /// The controller's K(z) against the real AxisPid driven by a sine
    /// (steady state, one-bin DFT).
    #[test]
    fn sens_controller_response_matches_the_pid_as_implemented() {
        let rig = amb_plant::seed_rig();
        let mut cp = amb_control::seed_controller(rig.period_s(), rig.scaling);
        cp.axes[0].filters[0] = amb_control::Filter::Notch {
            freq_hz: 451.4,
            damping: 0.1,
            depth: 0.0,
        };
        let t = rig.period_s();
        let k = AxisController::new(&cp.axes[0], t);
        for f in [5.0, 120.0, 700.0] {
            let mut pid = amb_control::AxisPid::new(&cp.axes[0], t);
            // Tiny amplitude so the output limit never acts.
            let amp = 1e-7;
            let n_per = (1.0 / (f * t)).round() as usize;
            let f = 1.0 / (n_per as f64 * t);
            let settle = 20_000;
            let mut acc_y = C64::new(0.0, 0.0);
            let mut acc_u = C64::new(0.0, 0.0);
            for i in 0..settle + 20 * n_per {
                let ph = 2.0 * PI * f * i as f64 * t;
                let y = amp * ph.sin();
                let u = pid.update(y);
                if i >= settle {
                    let w = C64::new(ph.cos(), -ph.sin());
                    acc_y += w * y;
                    acc_u += w * u;
                }
            }
            let meas = -acc_u / acc_y;
            let model = k.response(f, t);
            let rel = (meas - model).norm() / model.norm();
            assert!(rel < 1e-3, "f = {f}: {meas} vs {model}");
        }
    }

    #[test]
    fn sens_plan_has_whole_periods_and_spans_the_range() {
        let cfg = MeasureConfig::default();
        let p = plan(&cfg, 1e-4);
        assert_eq!(p.len(), 35);
        for s in &p {
            let cycles = s.freq_hz * s.measure_ticks as f64 * 1e-4;
            assert!((cycles - cycles.round()).abs() < 1e-9);
        }
        assert!((p[0].freq_hz - 1.0).abs() < 1e-3);
        assert!((p.last().unwrap().freq_hz - 2000.0).abs() < 20.0);
        // An extra tone lands in order, between its neighbours.
        let q = plan(
            &MeasureConfig {
                extra_tone_hz: Some(835.0),
                ..cfg
            },
            1e-4,
        );
        assert_eq!(q.len(), 36);
        let i = q
            .iter()
            .position(|s| (s.freq_hz - 835.0).abs() < 5.0)
            .unwrap();
        assert!(q[i - 1].freq_hz < q[i].freq_hz && q[i].freq_hz < q[i + 1].freq_hz);
        for w in q.windows(2) {
            assert_eq!(w[1].start_tick, w[0].start_tick + w[0].len_ticks);
        }
    }

    /// The model uses the gain schedule at the rig's speed (0 r/min here):
    /// a schedule halving kd there gives the model of a halved kd; COG
    /// coordinates (a non-diagonal K) are refused, not modelled wrongly.
    #[test]
    fn sens_model_follows_the_schedule_and_refuses_cog_coordinates() {
        let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let rig = amb_config::load_rig(&cfg.join("rigs/zhang2023-rigid.toml")).unwrap();
        let base = amb_config::load_controller(&cfg.join("controllers/zhang2023-rigid.toml"), &rig)
            .unwrap();
        let mut halved = base;
        for a in &mut halved.axes {
            a.kd_a_s_per_m *= 0.5;
        }
        let mut sched = base;
        let half_kd = amb_control::GainScale {
            kd: 0.5,
            ..amb_control::GainScale::ONE
        };
        sched.schedule.points[0] = amb_control::SchedulePoint {
            speed_rpm: 0.0,
            radial: half_kd,
            axial: half_kd,
        };
        sched.schedule.len = 1;
        let (a, b, c) = (
            model(&rig, &base).unwrap(),
            model(&rig, &halved).unwrap(),
            model(&rig, &sched).unwrap(),
        );
        for f in [10.0, 250.0, 1500.0] {
            let (sb, sc) = (b.s_kk(0, f), c.s_kk(0, f));
            assert!((sb - sc).norm() < 1e-12 * sb.norm(), "{f} Hz: {sb} vs {sc}");
            assert!((a.s_kk(0, f) - sb).norm() > 1e-3, "kd matters at {f} Hz");
        }
        let cog =
            amb_config::load_controller(&cfg.join("controllers/zhang2023-rigid-cog.toml"), &rig)
                .unwrap();
        let err = model(&rig, &cog).unwrap_err();
        assert!(err.contains("coordinates = \"cog\""), "{err}");
    }

    #[test]
    fn sens_zones() {
        assert_eq!(zone(2.99), "A");
        assert_eq!(zone(3.0), "B");
        assert_eq!(zone(4.5), "C");
        assert_eq!(zone(5.0), "D");
    }
}
