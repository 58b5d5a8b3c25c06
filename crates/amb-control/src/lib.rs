//! AMB controller core: decentralised PID with filtered derivative and
//! anti-windup, bias current, supervisor. `no_std`, allocation-free.
//!
//! One [`Controller`] turns one [`SensorSample`] into one [`CurrentCommand`]
//! per exchange period. Everything is fixed-size; `step` neither allocates
//! nor panics.
//!
//! # Control law (per axis, decentralised)
//!
//! With the measured displacement `y` (m), setpoint `r` and error
//! `e = r - y`:
//!
//! ```text
//! ic = clamp( Kp e + I + D , -ic_max, +ic_max )        control current, A
//! I_k = I_{k-1} + Ki T e_k                             backward Euler (rectangle at the new sample)
//! D(s) = -Kd s / (1 + tau s) y,   tau = 1 / (2 pi f_d)  derivative on the measurement, filtered
//! D_k = p D_{k-1} - c (y_k - y_{k-1}),  p = (2 tau - T)/(2 tau + T),  c = 2 Kd/(2 tau + T)   (Tustin)
//! i+ = clamp(i0 + ic, 0, i_max),  i- = clamp(i0 - ic, 0, i_max)   differential driving mode
//! ```
//!
//! Sign: a positive displacement gives a negative `ic`, so the `-` coil
//! (which pulls towards the negative axis) carries more current than the `+`
//! coil: the force points back to the centre.
//!
//! *Discretisation.* The derivative filter uses Tustin (bilinear): it keeps
//! the phase of the filtered derivative close to the continuous one up to a
//! few kHz, which matters for the phase margin; its pole `p` is positive (no
//! ringing) as long as `f_d < fs / pi`, which [`Controller::new`] enforces.
//! The integral uses backward Euler (the new error is integrated at once),
//! which is exact for the ramp test and needs no extra state.
//!
//! *Derivative on the measurement*, not on the error: a setpoint step does
//! not kick the coils. The first sample after [`Controller::reset`] (or after
//! entering Run) primes the previous measurement, so there is no derivative
//! kick from an unknown past either.
//!
//! *Anti-windup: conditional integration (clamping).* At each sample the
//! candidate integral `I + Ki T e` is accepted unless the unclamped output
//! with it exceeds the limit `ic_max` **and** the error pushes further into
//! that saturation (`e > 0` at the upper limit, `e < 0` at the lower); then
//! the integral only grows up to the headroom `ic_max - P - D` left by the
//! other terms (and never moves against the error). The integral itself is
//! also bounded to `|I| <= ic_max`. So while the output is
//! saturated the integrator does not grow, and as soon as the error reverses
//! the integrator starts unwinding from a value that was useful, not from a
//! wound-up one: no overshoot from windup. (Back-calculation would need a
//! tracking time constant as one more tuning knob; clamping needs none.)
//!
//! # Supervisor
//!
//! ```text
//! Idle --levitate()--> Levitate --ramp done--> Run --land()--> Land --ramp, settle_s--> Idle
//! Idle --enable()--> Run          Levitate | Run | Land --disable()--> Idle
//! any --FAULT flag, or a trip in Levitate | Run | Land--> Fault (latched until reset())
//! ```
//!
//! - `Idle`: zero currents, no ENABLE. The rotor rests on its touchdown
//!   bearings (TDBs), vertically at about minus the TDB clearance (x is up).
//!   Idle does not trip.
//! - `Levitate` (from `Idle` by [`Controller::levitate`], or at start with
//!   [`StartMode::Levitate`]): on the first sample after entering it, the
//!   measured displacement `y0_k` of every axis is recorded as the resting
//!   position and the PID is reset (bumpless: no integral, no derivative
//!   history). One jerk-limited [`Ramp`] is built for the largest
//!   `|setpoint_k - y0_k|` with [`LevitationParams`]' limits, so every axis
//!   arrives together and none exceeds the limits. At sample `n` (0 on the
//!   recording sample, time `t = n T`) the PID runs with the setpoint
//!   `r_k = y0_k + (setpoint_k - y0_k) * s(t)`, `s` = [`Ramp::fraction`],
//!   for `n < N = ceil(duration / T)`, and with exactly `setpoint_k` at
//!   `n = N`; after that sample the state is `Run`. ENABLE is set.
//! - `Run`: PID at the working setpoints, ENABLE set.
//! - `Land` (from `Run` by [`Controller::land`]): the same kind of ramp from
//!   the working setpoints to the resting position recorded by the last
//!   levitation, or to [`LevitationParams::landing_target_m`] when none was
//!   recorded (the controller started in, or was enabled into, `Run`).
//!   After the ramp (sample `N` is the first at the target) the currents stay
//!   on for `M = ceil(settle_s / T)` more samples, so the rotor settles onto
//!   the TDBs under control; after sample `N + M` the state is `Idle`.
//!   ENABLE is set until then.
//! - `Fault`: zero currents, FAULT flag; latched until [`Controller::reset`].
//!   Entered from any state on a sample carrying [`sample_flags::FAULT`],
//!   and from `Levitate`, `Run` and `Land` when any measured displacement
//!   exceeds its axis' trip limit.
//!
//! The state after `step` is the state for the next sample. The controller
//! starts (and [`Controller::reset`] returns) in the state
//! [`ControllerParams::start`] names; `Idle` is left with
//! [`Controller::levitate`] (the ramp) or [`Controller::enable`] (straight to
//! `Run`, a setpoint step); [`Controller::disable`] drops to `Idle` from
//! `Levitate`, `Run` or `Land` at once.
#![no_std]
#![forbid(unsafe_code)]
// Per-axis loops index several parallel fixed-size arrays at once.
#![allow(clippy::needless_range_loop)]

use amb_signals::{
    command_flags, sample_flags, CurrentCommand, Scaling, SensorSample, AXES, COILS,
};
use core::f64::consts::PI;
use core::fmt;

mod ramp;
pub use ramp::Ramp;

/// Most filters in one axis' measurement path.
pub const MAX_FILTERS: usize = 4;

/// A second-order filter section in the measurement path (before the PID),
/// designed as the analog prototype below and discretised by the bilinear
/// transform pre-warped at its characteristic frequency, so the discrete
/// filter has exactly the prototype's response there (the notch's null lands
/// on the mode).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Filter {
    /// No filter (a pass-through slot).
    #[default]
    None,
    /// Notch for a flexible mode:
    /// `(s^2 + 2 depth zeta w s + w^2) / (s^2 + 2 zeta w s + w^2)`,
    /// `w = 2 pi freq_hz`: unity gain far from `freq_hz`, gain `depth` at it.
    Notch {
        /// Centre frequency, Hz; 1 ..< Nyquist.
        freq_hz: f64,
        /// Width: damping of the poles, 0.01..=2 (0.2: about +-20 % wide).
        damping: f64,
        /// Gain at the centre, 0..=1 (0: a full null).
        depth: f64,
    },
    /// Second-order low-pass `w^2 / (s^2 + 2 zeta w s + w^2)` (gain
    /// roll-off of the high modes).
    LowPass2 {
        /// Corner frequency, Hz; 1 ..< Nyquist.
        freq_hz: f64,
        /// Damping, 0.05..=2 (0.707: Butterworth).
        damping: f64,
    },
}

/// A discrete biquad (direct form II transposed).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
    active: bool,
}

impl Biquad {
    /// Discretise `f` for sampling period `period_s` (bilinear transform
    /// pre-warped at the filter's frequency).
    pub fn new(f: &Filter, period_s: f64) -> Self {
        // Prototype num/den as (s^2, s, 1) coefficients.
        let (num, den, w) = match *f {
            Filter::None => return Self::default(),
            Filter::Notch {
                freq_hz,
                damping,
                depth,
            } => {
                let w = 2.0 * PI * freq_hz;
                (
                    [1.0, 2.0 * depth * damping * w, w * w],
                    [1.0, 2.0 * damping * w, w * w],
                    w,
                )
            }
            Filter::LowPass2 { freq_hz, damping } => {
                let w = 2.0 * PI * freq_hz;
                ([0.0, 0.0, w * w], [1.0, 2.0 * damping * w, w * w], w)
            }
        };
        let k = w / libm::tan(0.5 * w * period_s);
        let bil = |c: [f64; 3]| {
            [
                c[0] * k * k + c[1] * k + c[2],
                -2.0 * c[0] * k * k + 2.0 * c[2],
                c[0] * k * k - c[1] * k + c[2],
            ]
        };
        let (n, d) = (bil(num), bil(den));
        Self {
            b: [n[0] / d[0], n[1] / d[0], n[2] / d[0]],
            a: [d[1] / d[0], d[2] / d[0]],
            z: [0.0; 2],
            active: true,
        }
    }

    /// Start from steady state at input `x` (no transient on the first sample).
    pub fn prime(&mut self, x: f64) {
        if self.active {
            // Steady state of DF-II-T with constant input x and output g x.
            let g = (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[0] + self.a[1]);
            let y = g * x;
            self.z[1] = self.b[2] * x - self.a[1] * y;
            self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        }
    }

    /// One sample.
    #[inline]
    pub fn update(&mut self, x: f64) -> f64 {
        if !self.active {
            return x;
        }
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }

    /// Frequency response at `freq_hz` as (magnitude, phase in rad).
    pub fn response(&self, freq_hz: f64, period_s: f64) -> (f64, f64) {
        if !self.active {
            return (1.0, 0.0);
        }
        let th = 2.0 * PI * freq_hz * period_s;
        // z^-1 = e^{-j th}
        let (c1, s1) = (libm::cos(th), -libm::sin(th));
        let (c2, s2) = (libm::cos(2.0 * th), -libm::sin(2.0 * th));
        let nr = self.b[0] + self.b[1] * c1 + self.b[2] * c2;
        let ni = self.b[1] * s1 + self.b[2] * s2;
        let dr = 1.0 + self.a[0] * c1 + self.a[1] * c2;
        let di = self.a[0] * s1 + self.a[1] * s2;
        let mag = libm::sqrt((nr * nr + ni * ni) / (dr * dr + di * di));
        (mag, libm::atan2(ni, nr) - libm::atan2(di, dr))
    }
}

/// Tuning and limits of one axis. Units in every name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisParams {
    /// Proportional gain, A/m (control current per metre of error); 0..=1e7.
    pub kp_a_per_m: f64,
    /// Integral gain, A/(m s); 0..=1e10.
    pub ki_a_per_m_s: f64,
    /// Derivative gain, A s/m; 0..=1e4.
    pub kd_a_s_per_m: f64,
    /// Cut-off of the first-order derivative filter, Hz; > 0 and below
    /// `1 / (pi * period_s)` (the Tustin pole stays positive).
    pub d_filter_hz: f64,
    /// Bias current of both coils of the axis, A; 0..=`max_coil_current_a`.
    pub bias_current_a: f64,
    /// Limit of the control current `|ic|`, A; > 0.
    pub max_control_current_a: f64,
    /// Limit of each coil current reference, A; > 0.
    pub max_coil_current_a: f64,
    /// Position setpoint, m; |setpoint| below the trip limit.
    pub setpoint_m: f64,
    /// Supervisor trip limit on the measured displacement `|y|`, m; > 0.
    pub trip_displacement_m: f64,
    /// Filters on the measurement before the PID (notches for flexible
    /// modes, roll-off), applied in order; unused slots are
    /// [`Filter::None`].
    pub filters: [Filter; MAX_FILTERS],
}

/// Everything the controller needs. `period_s` and `scaling` come from the
/// rig (its exchange rate and interface resolution).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerParams {
    /// Exchange period T, s; 1e-6..=0.1.
    pub period_s: f64,
    /// ADC and amplifier command resolution (shared with the plant).
    pub scaling: Scaling,
    /// Per-axis parameters, order `x1, y1, x2, y2, z`.
    pub axes: [AxisParams; AXES],
    /// Supervisor state at start and after [`Controller::reset`].
    pub start: StartMode,
    /// Lift-off and landing ramps.
    pub levitation: LevitationParams,
    /// The loop's plant watchdog (real time): with no sample for this many
    /// periods the controller enters its safe state
    /// ([`Controller::plant_silent`]) and says so; 1..=100000. Default 20 (2 ms at 10 kHz: shorter stalls of a shared machine are ridden through).
    pub plant_timeout_periods: u32,
}

/// The supervisor state a controller starts in (and returns to on
/// [`Controller::reset`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StartMode {
    /// `Idle`: zero currents until [`Controller::levitate`] or
    /// [`Controller::enable`].
    Idle,
    /// `Run` at once (the rotor is assumed centred, e.g. a plant without
    /// touchdown contact that starts the rotor at the centre).
    #[default]
    Run,
    /// `Levitate`: record the resting position on the first sample and ramp
    /// up from it.
    Levitate,
}

/// Lift-off from the touchdown bearings and landing back on them: the
/// limits of the jerk-limited setpoint [`Ramp`] and what happens after the
/// landing ramp. Units in every name.
///
/// Defaults ([`LevitationParams::DEFAULT`]), for a lift of 0.1-0.5 mm (a
/// TDB clearance of 0.125 mm on the seed rig; the trip limits are 0.2-0.3
/// mm):
/// - `ramp_jerk_m_s3 = 2` and `ramp_accel_m_s2 = 0.05`: the acceleration
///   builds up in `Tj = a/j = 25 ms`, 2-4 periods of the seed
///   controller's crossovers (81-155 Hz, periods 6-12 ms): the force
///   demand of the move rises smoothly and slowly against the loop, where
///   a velocity-limited ramp alone would step it. The peak acceleration
///   needs `m a = 2.6 kg * 0.05 m/s^2 = 0.13 N` per radial AMB, 0.2 % of
///   its 63 N: no current headroom is spent on the move.
/// - `ramp_velocity_m_s = 2e-3`: a PID with one integrator follows a
///   setpoint ramp on the unstable magnet with the lag `ks v / (ki Ki)`,
///   8 um for the rigid seed controller (`ks = 1.93e5 N/m`,
///   `ki = 48.3 N/A`, `Ki = 9.6e5 A/(m s)`), small against the 0.2 mm trip
///   limit; the lift of the seed rig (0.125 mm) takes 0.13 s, 0.1 mm 0.12
///   s, 0.5 mm 0.32 s. With these limits `v_max` is reached only for moves
///   longer than `v (v/a + a/j) = 0.13 mm`.
/// - `settle_s = 0.1`: after the landing ramp the currents stay on for
///   0.1 s, about 6 integral time constants of the rigid seed controller
///   (`kp / Ki = 17 ms`) and 8-15 periods of its crossovers, meant to let
///   the rotor come to rest on the TDBs before the currents go to zero (not
///   yet simulated: the plant has no touchdown contact in this version).
/// - `landing_target_m = 0` on every axis (the centre): the controller does
///   not know the touchdown geometry. Set it to the resting position (x1, x2:
///   minus the radial TDB clearance; amb-config defaults it from the rig
///   file); it is used only for a landing without a recorded levitation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevitationParams {
    /// Velocity limit of the lift and landing ramps, m/s; 1e-6..=1.
    /// Default 2e-3.
    pub ramp_velocity_m_s: f64,
    /// Acceleration limit, m/s^2; 1e-6..=1e3. Default 0.05.
    pub ramp_accel_m_s2: f64,
    /// Jerk limit, m/s^3; 1e-6..=1e6. Default 2.
    pub ramp_jerk_m_s3: f64,
    /// Time the currents stay on after the landing ramp has reached its
    /// target, s; 0..=60. Default 0.1.
    pub settle_s: f64,
    /// Landing target per axis (order `x1, y1, x2, y2, z`) when no resting
    /// position was recorded, m; `|target| <=` the axis' trip limit.
    /// Default 0.
    pub landing_target_m: [f64; AXES],
    /// How long the board may report its amplifiers off
    /// ([`sample_flags::AMP_OFF`]) in `Run`, `Land` or a started lift before
    /// the controller gives the rotor up for landed and levitates it again
    /// from where it lies, s; 0..=60. Default 0.005: a watchdog trip of a
    /// few periods (a stalled command) costs the rotor microns and is ridden
    /// through; after 5 ms with the coils decaying on their own the rotor
    /// has fallen some 0.1 mm and is lifted again on the ramp.
    pub relevitate_after_amp_off_s: f64,
}

impl LevitationParams {
    /// The defaults documented on [`LevitationParams`].
    pub const DEFAULT: Self = Self {
        ramp_velocity_m_s: 2e-3,
        ramp_accel_m_s2: 0.05,
        ramp_jerk_m_s3: 2.0,
        settle_s: 0.1,
        landing_target_m: [0.0; AXES],
        relevitate_after_amp_off_s: 0.005,
    };
}

impl Default for LevitationParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The controller for the seed rig (seed 000 as a rigid rotor), the same
/// values as `configs/controllers/zhang2023-rigid.toml`; see that file for
/// the design rationale. `period_s` and `scaling` come from the rig.
pub fn seed_controller(period_s: f64, scaling: Scaling) -> ControllerParams {
    let radial = AxisParams {
        kp_a_per_m: 16_000.0,
        ki_a_per_m_s: 9.6e5,
        kd_a_s_per_m: 40.0,
        d_filter_hz: 1500.0,
        bias_current_a: 1.3,
        max_control_current_a: 1.3,
        max_coil_current_a: 2.6,
        setpoint_m: 0.0,
        trip_displacement_m: 0.2e-3,
        filters: [Filter::None; MAX_FILTERS],
    };
    let axial = AxisParams {
        kp_a_per_m: 14_000.0,
        ki_a_per_m_s: 8.4e5,
        kd_a_s_per_m: 60.0,
        d_filter_hz: 1500.0,
        bias_current_a: 1.5,
        max_control_current_a: 1.5,
        max_coil_current_a: 3.0,
        setpoint_m: 0.0,
        trip_displacement_m: 0.3e-3,
        filters: [Filter::None; MAX_FILTERS],
    };
    ControllerParams {
        period_s,
        scaling,
        axes: [radial, radial, radial, radial, axial],
        start: StartMode::Run,
        // Rests on the TDBs at -0.125 mm (the radial clearance) vertically.
        levitation: LevitationParams {
            landing_target_m: [-0.125e-3, 0.0, -0.125e-3, 0.0, 0.0],
            ..LevitationParams::DEFAULT
        },
        plant_timeout_periods: 20,
    }
}

/// Why a [`ControllerParams`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlError {
    /// A parameter is not finite or outside its allowed range.
    OutOfRange {
        /// Axis index (order `x1, y1, x2, y2, z`), `None` for a global field.
        axis: Option<usize>,
        /// Field name, e.g. `kp_a_per_m`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ControlError::OutOfRange {
                axis,
                field,
                value,
                min,
                max,
            } => {
                match axis {
                    Some(a) => write!(f, "controller axis {} ", amb_signals::AXIS_NAMES[a])?,
                    None => write!(f, "controller ")?,
                }
                write!(
                    f,
                    "{field} = {value:e} is out of range (allowed {min:e} ..= {max:e})"
                )
            }
        }
    }
}

impl core::error::Error for ControlError {}

fn check(
    axis: Option<usize>,
    field: &'static str,
    value: f64,
    min: f64,
    max: f64,
) -> Result<(), ControlError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(ControlError::OutOfRange {
            axis,
            field,
            value,
            min,
            max,
        })
    }
}

/// Validate a parameter set (ranges as documented on the fields).
pub fn validate(p: &ControllerParams) -> Result<(), ControlError> {
    check(None, "period_s", p.period_s, 1e-6, 0.1)?;
    check(
        None,
        "scaling.sensor_m_per_count",
        p.scaling.sensor_m_per_count,
        1e-12,
        1e-2,
    )?;
    check(
        None,
        "scaling.current_a_per_count",
        p.scaling.current_a_per_count,
        1e-7,
        1.0,
    )?;
    let f_d_max = 1.0 / (PI * p.period_s) * (1.0 - 1e-9);
    for (k, a) in p.axes.iter().enumerate() {
        let ax = Some(k);
        check(ax, "kp_a_per_m", a.kp_a_per_m, 0.0, 1e7)?;
        check(ax, "ki_a_per_m_s", a.ki_a_per_m_s, 0.0, 1e10)?;
        check(ax, "kd_a_s_per_m", a.kd_a_s_per_m, 0.0, 1e4)?;
        check(ax, "d_filter_hz", a.d_filter_hz, 1e-3, f_d_max)?;
        check(ax, "max_coil_current_a", a.max_coil_current_a, 1e-6, 1e3)?;
        check(
            ax,
            "bias_current_a",
            a.bias_current_a,
            0.0,
            a.max_coil_current_a,
        )?;
        check(
            ax,
            "max_control_current_a",
            a.max_control_current_a,
            1e-6,
            1e3,
        )?;
        check(ax, "trip_displacement_m", a.trip_displacement_m, 1e-9, 1.0)?;
        check(
            ax,
            "setpoint_m",
            a.setpoint_m,
            -a.trip_displacement_m,
            a.trip_displacement_m,
        )?;
        check(
            ax,
            "levitation.landing_target_m",
            p.levitation.landing_target_m[k],
            -a.trip_displacement_m,
            a.trip_displacement_m,
        )?;
        let nyquist = 0.5 / p.period_s * (1.0 - 1e-9);
        for f in &a.filters {
            match *f {
                Filter::None => {}
                Filter::Notch {
                    freq_hz,
                    damping,
                    depth,
                } => {
                    check(ax, "filter.freq_hz", freq_hz, 1.0, nyquist)?;
                    check(ax, "filter.damping", damping, 0.01, 2.0)?;
                    check(ax, "filter.depth", depth, 0.0, 1.0)?;
                }
                Filter::LowPass2 { freq_hz, damping } => {
                    check(ax, "filter.freq_hz", freq_hz, 1.0, nyquist)?;
                    check(ax, "filter.damping", damping, 0.05, 2.0)?;
                }
            }
        }
    }
    let l = &p.levitation;
    check(
        None,
        "levitation.ramp_velocity_m_s",
        l.ramp_velocity_m_s,
        1e-6,
        1.0,
    )?;
    check(
        None,
        "levitation.ramp_accel_m_s2",
        l.ramp_accel_m_s2,
        1e-6,
        1e3,
    )?;
    check(
        None,
        "levitation.ramp_jerk_m_s3",
        l.ramp_jerk_m_s3,
        1e-6,
        1e6,
    )?;
    check(None, "levitation.settle_s", l.settle_s, 0.0, 60.0)?;
    check(
        None,
        "plant_timeout_periods",
        p.plant_timeout_periods as f64,
        1.0,
        1e5,
    )?;
    check(
        None,
        "levitation.relevitate_after_amp_off_s",
        l.relevitate_after_amp_off_s,
        0.0,
        60.0,
    )?;
    Ok(())
}

/// One axis' PID: filtered derivative on the measurement, conditional
/// integration, output limit. See the crate docs for the equations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPid {
    kp: f64,
    ki_t: f64,
    d_pole: f64,
    d_gain: f64,
    limit: f64,
    setpoint: f64,
    integral_a: f64,
    derivative_a: f64,
    prev_meas_m: f64,
    primed: bool,
    chain: [Biquad; MAX_FILTERS],
}

impl AxisPid {
    /// Precompute the discrete coefficients for period `period_s`.
    /// Parameters are assumed validated ([`validate`]).
    pub fn new(a: &AxisParams, period_s: f64) -> Self {
        let tau = 1.0 / (2.0 * PI * a.d_filter_hz);
        Self {
            kp: a.kp_a_per_m,
            ki_t: a.ki_a_per_m_s * period_s,
            d_pole: (2.0 * tau - period_s) / (2.0 * tau + period_s),
            d_gain: 2.0 * a.kd_a_s_per_m / (2.0 * tau + period_s),
            limit: a.max_control_current_a,
            setpoint: a.setpoint_m,
            integral_a: 0.0,
            derivative_a: 0.0,
            prev_meas_m: 0.0,
            primed: false,
            chain: a.filters.map(|f| Biquad::new(&f, period_s)),
        }
    }

    /// Clear the integral, the derivative filter and the previous sample.
    pub fn reset(&mut self) {
        self.integral_a = 0.0;
        self.derivative_a = 0.0;
        self.prev_meas_m = 0.0;
        self.primed = false;
    }

    /// One sample: measured displacement in metres to control current `ic`
    /// in amperes, `|ic| <= max_control_current_a`.
    pub fn update(&mut self, raw_measurement_m: f64) -> f64 {
        if !self.primed {
            // Every section has unit DC gain: each starts in steady state at
            // the first measurement.
            for f in &mut self.chain {
                f.prime(raw_measurement_m);
            }
        }
        let mut measurement_m = raw_measurement_m;
        for f in &mut self.chain {
            measurement_m = f.update(measurement_m);
        }
        if !self.primed {
            self.prev_meas_m = measurement_m;
            self.primed = true;
        }
        let e = self.setpoint - measurement_m;
        let p = self.kp * e;
        self.derivative_a =
            self.d_pole * self.derivative_a - self.d_gain * (measurement_m - self.prev_meas_m);
        self.prev_meas_m = measurement_m;
        let candidate = self.integral_a + self.ki_t * e;
        let unclamped = p + candidate + self.derivative_a;
        if unclamped > self.limit && e > 0.0 {
            // Pushing further into the upper limit: integrate only up to the
            // headroom left by P + D, never downwards on a positive error.
            self.integral_a = self.integral_a.max(self.limit - p - self.derivative_a);
        } else if unclamped < -self.limit && e < 0.0 {
            self.integral_a = self.integral_a.min(-self.limit - p - self.derivative_a);
        } else {
            self.integral_a = candidate;
        }
        self.integral_a = self.integral_a.max(-self.limit).min(self.limit);
        (p + self.integral_a + self.derivative_a)
            .max(-self.limit)
            .min(self.limit)
    }

    /// Current integral term, A.
    pub fn integral_a(&self) -> f64 {
        self.integral_a
    }

    /// Current (filtered) derivative term, A.
    pub fn derivative_a(&self) -> f64 {
        self.derivative_a
    }
}

/// Coil references of one axis in the differential driving mode:
/// `(i+, i-) = (clamp(i0 + ic), clamp(i0 - ic))`, each to `[0, i_max]`.
pub fn differential_currents(bias_a: f64, control_a: f64, max_coil_a: f64) -> (f64, f64) {
    let clamp = |i: f64| i.max(0.0).min(max_coil_a);
    (clamp(bias_a + control_a), clamp(bias_a - control_a))
}

/// Why the supervisor is in `Fault`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultCause {
    /// A sample carried [`sample_flags::FAULT`].
    PlantFault,
    /// The measured displacement of this axis (index, order `x1..z`)
    /// exceeded its trip limit.
    Trip {
        /// Axis index.
        axis: u8,
    },
}

/// Supervisor state (see the crate docs for the transitions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SupervisorState {
    /// Zero currents, amplifiers not enabled.
    Idle,
    /// Lift-off: PID active on the setpoint ramp from the resting position
    /// to the working setpoints, ENABLE set.
    Levitate,
    /// PID active at the working setpoints, ENABLE set.
    Run,
    /// Landing: PID active on the setpoint ramp to the resting position,
    /// then for `settle_s` at it; ENABLE set.
    Land,
    /// Zero currents, FAULT flag; latched until [`Controller::reset`].
    Fault(FaultCause),
}

/// A setpoint move in progress (lift or landing): sample counter and where
/// it goes.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Move {
    /// `false` until the first sample of a levitation (which records the
    /// resting position and builds the ramp).
    started: bool,
    from_m: [f64; AXES],
    to_m: [f64; AXES],
    ramp: Ramp,
    /// Samples of the ramp, `ceil(duration / T)`.
    ramp_samples: u64,
    /// Samples at the target before the move is over (landing: `settle_s`).
    hold_samples: u64,
    /// Index of the next sample of the move (0 = the first).
    n: u64,
}

impl Move {
    const NONE: Self = Self {
        started: false,
        from_m: [0.0; AXES],
        to_m: [0.0; AXES],
        ramp: Ramp::ZERO,
        ramp_samples: 0,
        hold_samples: 0,
        n: 0,
    };
}

/// `ceil(time / period)` as a sample count (saturating, 0 for 0).
fn samples(time_s: f64, period_s: f64) -> u64 {
    // Float-to-integer `as` saturates (and maps NaN to 0): no panic.
    libm::ceil(time_s / period_s) as u64
}

/// Decentralised PID controller with bias currents and supervisor.
#[derive(Clone, Debug)]
pub struct Controller {
    params: ControllerParams,
    pid: [AxisPid; AXES],
    state: SupervisorState,
    last_control_a: [f64; AXES],
    setpoint_m: [f64; AXES],
    rest_m: Option<[f64; AXES]>,
    mv: Move,
    /// No sample answered since the last reset.
    fresh: bool,
    /// The plant was silent ([`Controller::plant_silent`]) while in this
    /// state: where to go when it is back.
    resume: Option<SupervisorState>,
    /// Consecutive samples with [`sample_flags::AMP_OFF`].
    amp_off_samples: u64,
    /// Levitations started by the supervisor itself (after a restart onto a
    /// board with its amplifiers off, an amplifier-off spell, a silent
    /// plant).
    recoveries: u64,
}

impl Controller {
    /// Validate the parameters and build the controller (state reset).
    pub fn new(p: &ControllerParams) -> Result<Self, ControlError> {
        validate(p)?;
        let mut pid = [AxisPid::new(&p.axes[0], p.period_s); AXES];
        for (k, a) in p.axes.iter().enumerate() {
            pid[k] = AxisPid::new(a, p.period_s);
        }
        let mut c = Self {
            params: *p,
            pid,
            state: SupervisorState::Idle,
            last_control_a: [0.0; AXES],
            setpoint_m: [0.0; AXES],
            rest_m: None,
            mv: Move::NONE,
            fresh: true,
            resume: None,
            amp_off_samples: 0,
            recoveries: 0,
        };
        c.reset();
        Ok(c)
    }

    /// The working setpoints of the parameters, m.
    fn working_setpoints(&self) -> [f64; AXES] {
        let mut r = [0.0; AXES];
        for (rk, a) in r.iter_mut().zip(&self.params.axes) {
            *rk = a.setpoint_m;
        }
        r
    }

    /// Set the PID setpoints (and the reported ones).
    fn apply_setpoints(&mut self, r: [f64; AXES]) {
        self.setpoint_m = r;
        for (pid, rk) in self.pid.iter_mut().zip(r) {
            pid.setpoint = rk;
        }
    }

    /// Back to the initial state: filters and integrators cleared, no
    /// recorded resting position, setpoints at the working setpoints,
    /// supervisor as [`ControllerParams::start`] says (clears a fault).
    pub fn reset(&mut self) {
        for pid in &mut self.pid {
            pid.reset();
        }
        self.last_control_a = [0.0; AXES];
        self.rest_m = None;
        self.mv = Move::NONE;
        self.fresh = true;
        self.resume = None;
        self.amp_off_samples = 0;
        self.apply_setpoints(self.working_setpoints());
        self.state = match self.params.start {
            StartMode::Idle => SupervisorState::Idle,
            StartMode::Run => SupervisorState::Run,
            StartMode::Levitate => SupervisorState::Levitate,
        };
    }

    /// `Idle` -> `Run` at the working setpoints (PID state cleared first:
    /// bumpless start; the setpoint steps there, use
    /// [`Controller::levitate`] for a ramp). No effect in other states.
    pub fn enable(&mut self) {
        if self.state == SupervisorState::Idle {
            for pid in &mut self.pid {
                pid.reset();
            }
            self.apply_setpoints(self.working_setpoints());
            self.state = SupervisorState::Run;
        }
    }

    /// `Idle` -> `Levitate`: the next sample records the resting position
    /// and starts the lift ramp (see the crate docs). No effect in other
    /// states.
    pub fn levitate(&mut self) {
        if self.state == SupervisorState::Idle {
            self.mv = Move::NONE;
            self.state = SupervisorState::Levitate;
        }
    }

    /// `Run` -> `Land`: ramp from the working setpoints to the resting
    /// position recorded by the last levitation (else to
    /// [`LevitationParams::landing_target_m`]), hold `settle_s`, then
    /// `Idle`. The PID keeps running (no reset). No effect in other states.
    pub fn land(&mut self) {
        if self.state == SupervisorState::Run {
            let from = self.setpoint_m;
            let to = self
                .rest_m
                .unwrap_or(self.params.levitation.landing_target_m);
            self.mv = self.plan(from, to, self.params.levitation.settle_s);
            self.state = SupervisorState::Land;
        }
    }

    /// `Levitate`, `Run` or `Land` -> `Idle` at once (currents off). No
    /// effect in `Fault` (only [`Controller::reset`] leaves it).
    pub fn disable(&mut self) {
        if matches!(
            self.state,
            SupervisorState::Levitate | SupervisorState::Run | SupervisorState::Land
        ) {
            self.state = SupervisorState::Idle;
        }
    }

    /// The plant (or the bus) went silent: the loop calls this when no
    /// sample came for its timeout. `Levitate`, `Run` and `Land` drop to
    /// `Idle` at once (the safe state: no ENABLE, zero currents). On the
    /// next sample, the plant being back: if it reports its amplifiers off
    /// ([`sample_flags::AMP_OFF`]: its watchdog dropped the rotor) the
    /// controller levitates from where the rotor lies; if not (the board
    /// held the last command, the rotor is still carried) it goes back to
    /// the state it left, PID state kept. No effect in `Idle` and `Fault`.
    pub fn plant_silent(&mut self) {
        if matches!(
            self.state,
            SupervisorState::Levitate | SupervisorState::Run | SupervisorState::Land
        ) {
            self.resume = Some(self.state);
            self.state = SupervisorState::Idle;
        }
    }

    /// The command of the safe state, answering `tick`: no ENABLE, zero
    /// currents, FAULT set (the controller says it is not in control).
    pub fn safe_command(&self, tick: u32) -> CurrentCommand {
        CurrentCommand {
            answers_tick: tick,
            flags: command_flags::FAULT,
            coil_counts: [0; COILS],
        }
    }

    /// Levitations the supervisor started by itself since construction:
    /// a start onto a board with its amplifiers off, an amplifier-off spell
    /// longer than [`LevitationParams::relevitate_after_amp_off_s`], the
    /// plant back after [`Controller::plant_silent`].
    pub fn recoveries(&self) -> u64 {
        self.recoveries
    }

    /// Levitate again from where the rotor is (bumpless: the first sample of
    /// the lift records it and resets the PID).
    fn recover(&mut self) {
        self.state = SupervisorState::Levitate;
        self.mv = Move::NONE;
        self.recoveries += 1;
    }

    /// One ramp for the largest per-axis distance, so that all axes arrive
    /// together.
    fn plan(&self, from_m: [f64; AXES], to_m: [f64; AXES], hold_s: f64) -> Move {
        let mut d = 0.0_f64;
        for k in 0..AXES {
            d = d.max(libm::fabs(to_m[k] - from_m[k]));
        }
        let l = &self.params.levitation;
        let ramp = Ramp::new(d, l.ramp_velocity_m_s, l.ramp_accel_m_s2, l.ramp_jerk_m_s3);
        Move {
            started: true,
            from_m,
            to_m,
            ramp,
            ramp_samples: samples(ramp.duration_s(), self.params.period_s),
            hold_samples: samples(hold_s, self.params.period_s),
            n: 0,
        }
    }

    /// The setpoints of the move's next sample; `true` when it was the
    /// move's last sample.
    fn advance(&mut self) -> ([f64; AXES], bool) {
        let m = &mut self.mv;
        let mut r = m.to_m;
        if m.n < m.ramp_samples {
            let s = m.ramp.fraction(m.n as f64 * self.params.period_s);
            for k in 0..AXES {
                r[k] = m.from_m[k] + (m.to_m[k] - m.from_m[k]) * s;
            }
        }
        let done = m.n >= m.ramp_samples.saturating_add(m.hold_samples);
        m.n = m.n.saturating_add(1);
        (r, done)
    }

    /// Supervisor state.
    pub fn state(&self) -> SupervisorState {
        self.state
    }

    /// Parameters in use.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// Per-axis PID state (for tests and telemetry).
    pub fn axis(&self, k: usize) -> &AxisPid {
        &self.pid[k]
    }

    /// Control currents `ic` of the last sample, A (0 outside `Levitate`,
    /// `Run` and `Land`).
    pub fn control_current_a(&self) -> [f64; AXES] {
        self.last_control_a
    }

    /// Position setpoints of the last sample, m: ramped in `Levitate` and
    /// `Land`, the working setpoints in `Run`; in `Idle` and `Fault` the
    /// last ones used (the working setpoints after [`Controller::new`] and
    /// [`Controller::reset`]).
    pub fn setpoint_m(&self) -> [f64; AXES] {
        self.setpoint_m
    }

    /// Resting position recorded by the last levitation, m (`None` before
    /// one, and after [`Controller::reset`]).
    pub fn resting_position_m(&self) -> Option<[f64; AXES]> {
        self.rest_m
    }

    /// Answer one sample. `answers_tick = s.tick`; no allocation, no panic.
    pub fn step(&mut self, s: &SensorSample) -> CurrentCommand {
        let sc = self.params.scaling;
        let mut y = [0.0; AXES];
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = sc.counts_to_displacement_m(s.adc_counts[k]);
        }
        let (coils_a, flags) = self.step_flags(&y, s.flags);
        let mut cmd = CurrentCommand {
            answers_tick: s.tick,
            flags,
            coil_counts: [0; COILS],
        };
        if flags & command_flags::ENABLE != 0 {
            for k in 0..COILS {
                cmd.coil_counts[k] = sc.current_to_counts(coils_a[k]);
            }
        }
        cmd
    }

    /// [`Controller::step`] without the interface's quantisation: the
    /// measured displacements in metres (order `x1..z`) and the plant's
    /// fault flag in; the coil current references in amperes (order of
    /// [`CurrentCommand::coil_counts`], zero unless ENABLE) and the command
    /// flags out. `step` is exactly this between the count conversions. For
    /// offline analyses of the continuous loop (a quantised loop is a
    /// discontinuous map) and for firmware with its own converters.
    pub fn step_m(&mut self, y: &[f64; AXES], plant_fault: bool) -> ([f64; COILS], u16) {
        let flags = if plant_fault { sample_flags::FAULT } else { 0 };
        self.step_flags(y, flags)
    }

    /// [`Controller::step_m`] with the sample's whole flag set
    /// ([`sample_flags`]): `FAULT` as there, and `AMP_OFF` (the board's
    /// amplifiers are off after its command watchdog tripped):
    /// - on the first sample after construction or [`Controller::reset`],
    ///   a controller that would start in `Run` levitates instead (it was
    ///   restarted onto a rotor that has fallen onto its TDBs);
    /// - in `Run`, `Land` or a started lift, more than
    ///   [`LevitationParams::relevitate_after_amp_off_s`] of consecutive
    ///   `AMP_OFF` samples start the lift again from where the rotor is;
    /// - a lift does not start (record the resting position, ramp) while
    ///   `AMP_OFF` lasts: it sends the bias currents with ENABLE, which turn
    ///   the amplifiers on, and starts on the first sample without the flag.
    pub fn step_flags(&mut self, y: &[f64; AXES], sample_flags_in: u16) -> ([f64; COILS], u16) {
        let y = *y;
        let amp_off = sample_flags_in & sample_flags::AMP_OFF != 0;
        if sample_flags_in & sample_flags::FAULT != 0 {
            self.state = SupervisorState::Fault(FaultCause::PlantFault);
        }
        self.amp_off_samples = if amp_off {
            self.amp_off_samples.saturating_add(1)
        } else {
            0
        };
        if core::mem::take(&mut self.fresh) {
            if amp_off && self.state == SupervisorState::Run {
                self.recover();
            }
        } else if let Some(was) = self.resume.take() {
            // The plant is back. Its amplifiers still on: it held the last
            // command and the rotor is where it was: carry on. Off: the
            // rotor has fallen: lift it again from where it lies.
            if self.state == SupervisorState::Idle {
                if amp_off {
                    self.recover();
                } else {
                    self.state = was;
                }
            }
        } else if amp_off
            && self.amp_off_samples
                > samples(
                    self.params.levitation.relevitate_after_amp_off_s,
                    self.params.period_s,
                )
            && (matches!(self.state, SupervisorState::Run | SupervisorState::Land)
                || (self.state == SupervisorState::Levitate && self.mv.started))
        {
            self.recover();
        }
        if matches!(
            self.state,
            SupervisorState::Levitate | SupervisorState::Run | SupervisorState::Land
        ) {
            for (k, yk) in y.iter().enumerate() {
                if libm::fabs(*yk) > self.params.axes[k].trip_displacement_m {
                    self.state = SupervisorState::Fault(FaultCause::Trip { axis: k as u8 });
                    break;
                }
            }
        }
        let waiting = self.state == SupervisorState::Levitate && !self.mv.started && amp_off;
        if self.state == SupervisorState::Levitate && !self.mv.started && !amp_off {
            // The first sample of the lift: the rotor rests here.
            for pid in &mut self.pid {
                pid.reset();
            }
            self.rest_m = Some(y);
            self.mv = self.plan(y, self.working_setpoints(), 0.0);
        }
        let mut next = self.state;
        match self.state {
            SupervisorState::Levitate if waiting => {
                // The amplifiers are off: hold the bias where the rotor is
                // (no integral, no error) until they are on again.
                for pid in &mut self.pid {
                    pid.reset();
                }
                self.apply_setpoints(y);
            }
            SupervisorState::Levitate => {
                let (r, done) = self.advance();
                self.apply_setpoints(r);
                if done {
                    next = SupervisorState::Run;
                }
            }
            SupervisorState::Land => {
                let (r, done) = self.advance();
                self.apply_setpoints(r);
                if done {
                    next = SupervisorState::Idle;
                }
            }
            _ => {}
        }
        let mut coils = [0.0; COILS];
        let mut flags = 0;
        match self.state {
            SupervisorState::Levitate | SupervisorState::Run | SupervisorState::Land => {
                flags = command_flags::ENABLE;
                for k in 0..AXES {
                    let a = &self.params.axes[k];
                    let ic = self.pid[k].update(y[k]);
                    self.last_control_a[k] = ic;
                    let (ip, im) =
                        differential_currents(a.bias_current_a, ic, a.max_coil_current_a);
                    coils[2 * k] = ip;
                    coils[2 * k + 1] = im;
                }
            }
            SupervisorState::Idle => {
                self.last_control_a = [0.0; AXES];
            }
            SupervisorState::Fault(_) => {
                flags = command_flags::FAULT;
                self.last_control_a = [0.0; AXES];
            }
        }
        self.state = next;
        (coils, flags)
    }
}

#[cfg(test)]
mod tests;
