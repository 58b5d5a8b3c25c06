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
//!
//! # Float type, `no_std`, no allocation
//!
//! The core is generic over [`Real`] (`f64`, the default, and `f32`):
//! `Controller::new(&params)` is the `f64` controller,
//! `Controller::<f32>::build(&params)` the single-precision one for a
//! firmware FPU. The parameters stay `f64` (the configuration domain); every
//! coefficient is computed in `f64` once in `new` (and in
//! [`Controller::set_speed_rpm`]) and rounded to `R`; the per-sample
//! arithmetic (filters, PID, coordinate transform, differential currents,
//! count conversion in [`Controller::step`]) is in `R`. The one `f64`
//! evaluation per sample left is the ramp fraction during a lift or a
//! landing ([`Ramp::fraction`], a cubic in `t`). The crate is `no_std`
//! without `extern crate std` (its dependency amb-signals with its `std`
//! feature off, `libm` for the functions `core` lacks); all state is
//! fixed-size, nothing allocates.
//!
//! The filters are realised in the state-variable (trapezoidal) form, not
//! direct form: see [`filter`](crate::Filter) and the module docs of
//! `filter.rs` for why (single-precision low-frequency biquads).
//!
//! # Centre-of-gravity coordinates
//!
//! With [`Coordinates::Cog`] the radial pairs (x1, x2) and (y1, y2) are
//! controlled in translation at the centre of gravity and tilt instead of
//! per bearing. With the sensor planes at `s1`, `s2`, the COG at `zc` and
//! the bearings (AMB1, AMB2) at `b1`, `b2` (m, along the rotor axis),
//! `l = (zc - s1)/(s2 - s1)`, `a_i = b_i - zc`:
//!
//! ```text
//! q_t = (1 - l) y1 + l y2          translation at the COG, m
//! q_r = (y2 - y1) / 2              tilt as displacement at the lever h = (s2 - s1)/2, m
//!                                  (the tilt angle is q_r / h rad)
//! u_t = PID_t(q_t), u_r = PID_r(q_r)   A (the setpoints go through the same transform)
//! ic1 = 2 a2/(a2 - a1) u_t - u_r,   ic2 = -2 a1/(a2 - a1) u_t + u_r
//! ```
//!
//! so `ic1 + ic2 = 2 u_t` (the net force demand, with equal current gains of
//! the two AMBs) and `a1 ic1 + a2 ic2 = u_r (a2 - a1)` (the moment demand
//! about the COG): a pure translation (`q_r = 0`) has no moment demand, a
//! pure tilt (`q_t = 0`) no net force. `u_t` is the mean control current of
//! the two bearings, `u_r` half their difference (for symmetric bearings);
//! gains in A/m of `q_t` and of `q_r`. With the sensors at the bearings,
//! symmetric about the COG, and the translation and tilt gains equal to the
//! bearing gains, this is the bearing-coordinate controller (to rounding,
//! while no output limit is reached). Each coordinate PID is limited to the
//! smaller `max_control_current_a` of its pair, each bearing's `ic` to its
//! own. The measurement filters act per sensor axis before the transform;
//! the supervisor's ramps are in the sensor axes' setpoints and are
//! transformed like the measurement. The axial axis z stays as it is.
//!
//! # Gain scheduling
//!
//! [`GainSchedule`]: up to [`MAX_SCHEDULE_POINTS`] points of spin speed
//! (r/min, `|speed|` is used) with multipliers of `kp`, `ki`, `kd` for the
//! radial group (x1..y2, or both COG coordinates) and the axial one (z);
//! linear interpolation between points, the end values outside.
//! [`Controller::set_speed_rpm`] recomputes the gains (allocation-free).
//! The integrator stores `I` in amperes (the sum of `Ki T e`), the
//! derivative filter its output in amperes: a gain change changes what is
//! added from the next sample on, never the stored terms, so the output
//! moves at the change only by `dKp e + dKi T e + d(c) dy` (`c` the
//! derivative's input gain, `dy` the measurement's change of that sample).
//!
//! # Bias current
//!
//! [`Controller::set_bias_current_a`] changes an axis' bias at run time
//! (0..=`max_coil_current_a`) as a step, [`Controller::ramp_bias_current_a`]
//! as a rate-limited ramp; either acts from the next sample on, both coil
//! references still clamped to `0..=max_coil_current_a`.
//!
//! # Online tuning
//!
//! [`tunable`] is the table of what may change while the loop runs, named
//! by the controller file's keys (`axis.x1.kp_a_per_m`,
//! `radial.filter[0].freq_hz`, `cog.tilt.kd_a_s_per_m`, ...), with units
//! and the ranges [`validate`] enforces (one source for both).
//! [`Controller::retune`] applies a whole new validated set at a tick
//! boundary, bumpless: gain changes are absorbed by the integrator (the
//! next output for an unchanged measurement is the old gains' one),
//! retuned filter sections are re-primed at steady state on their last
//! input, bias changes ramp at [`RETUNE_BIAS_RATE_A_PER_S`], setpoint
//! changes are a step of the reference (the supervisor's lift and landing
//! ramps are left alone). Anything else is refused and changes nothing.
#![no_std]
#![forbid(unsafe_code)]
// Per-axis loops index several parallel fixed-size arrays at once.
#![allow(clippy::needless_range_loop)]

use amb_signals::{
    command_flags, sample_flags, CurrentCommand, Scaling, SensorSample, AXES, COILS,
};
use core::f64::consts::PI;
use core::fmt;

mod filter;
mod ramp;
mod real;
pub mod tunable;
pub use filter::{Biquad, BiquadOf, Filter};
pub use ramp::Ramp;
pub use real::Real;
use tunable::{AxisField, FilterField, GainField};

/// Most filters in one axis' measurement path.
pub const MAX_FILTERS: usize = 4;

/// Most points of a [`GainSchedule`].
pub const MAX_SCHEDULE_POINTS: usize = 8;

/// Tuning and limits of one axis. Units in every name.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    /// modes, roll-off, lead-lag), applied in order; unused slots are
    /// [`Filter::None`].
    pub filters: [Filter; MAX_FILTERS],
}

/// The PID gains of one coordinate of the centre-of-gravity controller
/// ([`CogParams`]). Units: the coordinate is a displacement in metres (the
/// translation at the COG, or the tilt as displacement at the lever
/// `h = (s2 - s1)/2`), the output a current in amperes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PidGains {
    /// Proportional gain, A/m; 0..=1e7.
    pub kp_a_per_m: f64,
    /// Integral gain, A/(m s); 0..=1e10.
    pub ki_a_per_m_s: f64,
    /// Derivative gain, A s/m; 0..=1e4.
    pub kd_a_s_per_m: f64,
    /// Cut-off of the derivative filter, Hz; as [`AxisParams::d_filter_hz`].
    pub d_filter_hz: f64,
}

impl PidGains {
    /// The gains of an axis.
    pub fn of_axis(a: &AxisParams) -> Self {
        Self {
            kp_a_per_m: a.kp_a_per_m,
            ki_a_per_m_s: a.ki_a_per_m_s,
            kd_a_s_per_m: a.kd_a_s_per_m,
            d_filter_hz: a.d_filter_hz,
        }
    }
}

/// Geometry and gains of the centre-of-gravity controller (see the crate
/// docs). Positions along the rotor axis `z` in the rig's frame, m,
/// -20..=20 (amb-config takes them from the rig file).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CogParams {
    /// Sensor planes of x1/y1 and x2/y2, m; at least 1 mm apart.
    pub sensor_z_m: [f64; 2],
    /// AMB1 (drives x1/y1) and AMB2 (x2/y2), m; at least 1 mm apart.
    pub bearing_z_m: [f64; 2],
    /// Centre of gravity, m.
    pub cog_z_m: f64,
    /// Translation at the COG (x and y alike).
    pub translation: PidGains,
    /// Tilt, as displacement at the lever `h = (s2 - s1)/2` (x and y
    /// alike); `kp` in A/m there is `kp h` in A/rad.
    pub tilt: PidGains,
}

/// Which coordinates the radial axes are controlled in.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Coordinates {
    /// Per bearing axis x1, y1, x2, y2 (decentralised).
    #[default]
    Bearing,
    /// Translation at the centre of gravity and tilt ([`CogParams`]).
    Cog(CogParams),
}

/// Multipliers of a group's gains at one speed; dimensionless, 0..=10.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GainScale {
    /// Multiplier of `kp`.
    pub kp: f64,
    /// Multiplier of `ki`.
    pub ki: f64,
    /// Multiplier of `kd`.
    pub kd: f64,
}

impl GainScale {
    /// All gains as given.
    pub const ONE: Self = Self {
        kp: 1.0,
        ki: 1.0,
        kd: 1.0,
    };

    fn lerp(a: &Self, b: &Self, t: f64) -> Self {
        let l = |x: f64, y: f64| x + (y - x) * t;
        Self {
            kp: l(a.kp, b.kp),
            ki: l(a.ki, b.ki),
            kd: l(a.kd, b.kd),
        }
    }
}

impl Default for GainScale {
    fn default() -> Self {
        Self::ONE
    }
}

/// One point of a [`GainSchedule`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SchedulePoint {
    /// Spin speed, r/min; 0..=1e6, strictly increasing along the schedule.
    pub speed_rpm: f64,
    /// Multipliers of the radial gains (x1..y2, or both COG coordinates).
    pub radial: GainScale,
    /// Multipliers of the axial gains (z).
    pub axial: GainScale,
}

impl SchedulePoint {
    /// A point with every multiplier 1.
    pub const ONE: Self = Self {
        speed_rpm: 0.0,
        radial: GainScale::ONE,
        axial: GainScale::ONE,
    };
}

/// Gains against spin speed: the first `len` of `points` (see the crate
/// docs). `len = 0`: no schedule (the gains as given at every speed).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GainSchedule {
    /// The points, by increasing speed; slots from `len` on are unused.
    pub points: [SchedulePoint; MAX_SCHEDULE_POINTS],
    /// Points in use, 0..=[`MAX_SCHEDULE_POINTS`].
    pub len: usize,
}

impl GainSchedule {
    /// No schedule.
    pub const NONE: Self = Self {
        points: [SchedulePoint::ONE; MAX_SCHEDULE_POINTS],
        len: 0,
    };

    /// The multipliers `(radial, axial)` at `speed_rpm` (its magnitude):
    /// linear between points, the end points' outside, 1 without points
    /// (and for a NaN speed).
    pub fn scales_at(&self, speed_rpm: f64) -> (GainScale, GainScale) {
        let n = self.len.min(MAX_SCHEDULE_POINTS);
        if n == 0 || speed_rpm.is_nan() {
            return (GainScale::ONE, GainScale::ONE);
        }
        let w = libm::fabs(speed_rpm);
        let p = &self.points[..n];
        if w <= p[0].speed_rpm {
            return (p[0].radial, p[0].axial);
        }
        for i in 1..n {
            if w <= p[i].speed_rpm {
                let (a, b) = (&p[i - 1], &p[i]);
                let span = b.speed_rpm - a.speed_rpm;
                let t = if span > 0.0 {
                    (w - a.speed_rpm) / span
                } else {
                    1.0
                };
                return (
                    GainScale::lerp(&a.radial, &b.radial, t),
                    GainScale::lerp(&a.axial, &b.axial, t),
                );
            }
        }
        (p[n - 1].radial, p[n - 1].axial)
    }
}

impl Default for GainSchedule {
    fn default() -> Self {
        Self::NONE
    }
}

/// Everything the controller needs. `period_s` and `scaling` come from the
/// rig (its exchange rate and interface resolution).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    /// Coordinates of the radial control: per bearing (default) or at the
    /// centre of gravity.
    pub coordinates: Coordinates,
    /// Gains against spin speed ([`GainSchedule::NONE`]: none).
    pub schedule: GainSchedule,
}

/// The supervisor state a controller starts in (and returns to on
/// [`Controller::reset`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
        coordinates: Coordinates::Bearing,
        schedule: GainSchedule::NONE,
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

/// Why [`Controller::retune`] refused a parameter set (nothing changed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RetuneError {
    /// The new set fails [`validate`].
    Invalid(ControlError),
    /// A field that cannot change while the loop runs differs from the
    /// parameters in use (see [`Controller::retune`] for what may change).
    NotTunable {
        /// Axis index (order `x1, y1, x2, y2, z`), `None` for a global
        /// field.
        axis: Option<usize>,
        /// The field, e.g. `period_s`, `max_control_current_a`,
        /// `filter.kind`, `coordinates`.
        field: &'static str,
    },
}

impl From<ControlError> for RetuneError {
    fn from(e: ControlError) -> Self {
        RetuneError::Invalid(e)
    }
}

impl fmt::Display for RetuneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            RetuneError::Invalid(e) => e.fmt(f),
            RetuneError::NotTunable { axis, field } => {
                match axis {
                    Some(a) => write!(f, "controller axis {} ", amb_signals::AXIS_NAMES[a])?,
                    None => write!(f, "controller ")?,
                }
                write!(
                    f,
                    "{field} cannot change while the loop runs (only the tunable parameters may: gains, derivative filters, bias currents, setpoints, measurement filter values)"
                )
            }
        }
    }
}

impl core::error::Error for RetuneError {}

/// The rate at which [`Controller::retune`] moves a changed bias current to
/// its new value, A/s (with [`Controller::ramp_bias_current_a`]'s ramp).
///
/// Why 10 A/s: the bias sets the magnet's current gain (`~ i0`) and
/// negative stiffness (`~ i0^2`); at 10 A/s a 1 % change of the seed rig's
/// 1.3 A bias (13 mA) takes 1.3 ms, a fifth of the period of its fastest
/// crossover (155 Hz, 6.5 ms), so the loop sees its plant change
/// quasi-statically and the integrator keeps up with the force balance,
/// where a step would kick every coil by the whole change at once. A
/// typical retune of 0.1 A takes 10 ms, the whole 0 ..= 2.6 A range 0.26 s:
/// still immediate for a hand on a knob. At 10 kHz: 1 mA (one command
/// count of the project interface) per sample.
pub const RETUNE_BIAS_RATE_A_PER_S: f64 = 10.0;

/// The first field that differs between `old` and `new` and is not
/// tunable online (`None`: only tunable fields differ).
fn untunable_difference(
    old: &ControllerParams,
    new: &ControllerParams,
) -> Option<(Option<usize>, &'static str)> {
    use core::mem::discriminant;
    let global = |f: &'static str| Some((None, f));
    if old.period_s != new.period_s {
        return global("period_s");
    }
    if old.scaling != new.scaling {
        return global("scaling");
    }
    if old.start != new.start {
        return global("start");
    }
    if old.levitation != new.levitation {
        return global("levitation");
    }
    if old.plant_timeout_periods != new.plant_timeout_periods {
        return global("plant_timeout_periods");
    }
    if old.schedule != new.schedule {
        return global("schedule");
    }
    match (&old.coordinates, &new.coordinates) {
        (Coordinates::Bearing, Coordinates::Bearing) => {}
        (Coordinates::Cog(a), Coordinates::Cog(b)) => {
            if a.sensor_z_m != b.sensor_z_m {
                return global("cog.sensor_z_m");
            }
            if a.bearing_z_m != b.bearing_z_m {
                return global("cog.bearing_z_m");
            }
            if a.cog_z_m != b.cog_z_m {
                return global("cog.cog_z_m");
            }
        }
        _ => return global("coordinates"),
    }
    for (k, (a, b)) in old.axes.iter().zip(&new.axes).enumerate() {
        let at = |f: &'static str| Some((Some(k), f));
        if a.max_control_current_a != b.max_control_current_a {
            return at("max_control_current_a");
        }
        if a.max_coil_current_a != b.max_coil_current_a {
            return at("max_coil_current_a");
        }
        if a.trip_displacement_m != b.trip_displacement_m {
            return at("trip_displacement_m");
        }
        if a.filters
            .iter()
            .zip(&b.filters)
            .any(|(f, g)| discriminant(f) != discriminant(g))
        {
            return at("filter.kind");
        }
    }
    // Whatever the list above misses (a field added later) is not tunable
    // either: `old` with `new`'s tunable values must be `new`.
    let mut merged = *old;
    for (m, b) in merged.axes.iter_mut().zip(&new.axes) {
        for f in AxisField::ALL {
            f.set(m, f.get(b));
        }
        m.filters = b.filters;
    }
    if let (Coordinates::Cog(m), Coordinates::Cog(b)) = (&mut merged.coordinates, &new.coordinates)
    {
        m.translation = b.translation;
        m.tilt = b.tilt;
    }
    if merged != *new {
        return global("params");
    }
    None
}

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

fn check_gains(
    axis: Option<usize>,
    prefix: [&'static str; 4],
    g: &PidGains,
    period_s: f64,
) -> Result<(), ControlError> {
    for (field, name) in GainField::ALL.into_iter().zip(prefix) {
        let (min, max) = field.range(period_s);
        check(axis, name, field.get(g), min, max)?;
    }
    Ok(())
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
    for (k, a) in p.axes.iter().enumerate() {
        let ax = Some(k);
        check_gains(
            ax,
            ["kp_a_per_m", "ki_a_per_m_s", "kd_a_s_per_m", "d_filter_hz"],
            &PidGains::of_axis(a),
            p.period_s,
        )?;
        check(ax, "max_coil_current_a", a.max_coil_current_a, 1e-6, 1e3)?;
        let (min, max) = AxisField::BiasCurrentA.range(a, p.period_s);
        check(ax, "bias_current_a", a.bias_current_a, min, max)?;
        check(
            ax,
            "max_control_current_a",
            a.max_control_current_a,
            1e-6,
            1e3,
        )?;
        check(ax, "trip_displacement_m", a.trip_displacement_m, 1e-9, 1.0)?;
        let (min, max) = AxisField::SetpointM.range(a, p.period_s);
        check(ax, "setpoint_m", a.setpoint_m, min, max)?;
        // The landing target has the setpoint's range.
        check(
            ax,
            "levitation.landing_target_m",
            p.levitation.landing_target_m[k],
            min,
            max,
        )?;
        // Slot by slot, each slot's fields in `FilterField::ALL` order.
        for f in &a.filters {
            for field in FilterField::ALL {
                if let (Some(v), Some((min, max))) = (field.get(f), field.range(f, p.period_s)) {
                    check(ax, field.error_field(), v, min, max)?;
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
    if let Coordinates::Cog(c) = &p.coordinates {
        for (field, v) in [
            ("cog.sensor_z_m", c.sensor_z_m[0]),
            ("cog.sensor_z_m", c.sensor_z_m[1]),
            ("cog.bearing_z_m", c.bearing_z_m[0]),
            ("cog.bearing_z_m", c.bearing_z_m[1]),
            ("cog.cog_z_m", c.cog_z_m),
        ] {
            check(None, field, v, -20.0, 20.0)?;
        }
        check(
            None,
            "cog.sensor_span_m",
            libm::fabs(c.sensor_z_m[1] - c.sensor_z_m[0]),
            1e-3,
            40.0,
        )?;
        check(
            None,
            "cog.bearing_span_m",
            libm::fabs(c.bearing_z_m[1] - c.bearing_z_m[0]),
            1e-3,
            40.0,
        )?;
        check_gains(
            None,
            [
                "cog.translation.kp_a_per_m",
                "cog.translation.ki_a_per_m_s",
                "cog.translation.kd_a_s_per_m",
                "cog.translation.d_filter_hz",
            ],
            &c.translation,
            p.period_s,
        )?;
        check_gains(
            None,
            [
                "cog.tilt.kp_a_per_m",
                "cog.tilt.ki_a_per_m_s",
                "cog.tilt.kd_a_s_per_m",
                "cog.tilt.d_filter_hz",
            ],
            &c.tilt,
            p.period_s,
        )?;
    }
    let s = &p.schedule;
    check(
        None,
        "schedule.len",
        s.len as f64,
        0.0,
        MAX_SCHEDULE_POINTS as f64,
    )?;
    let mut prev = -1.0;
    for pt in &s.points[..s.len.min(MAX_SCHEDULE_POINTS)] {
        // Strictly increasing: the next allowed speed is above the last.
        let min = if prev < 0.0 { 0.0 } else { prev + 1e-9 };
        check(None, "schedule.speed_rpm", pt.speed_rpm, min, 1e6)?;
        prev = pt.speed_rpm;
        for (field, v) in [
            ("schedule.radial.kp_scale", pt.radial.kp),
            ("schedule.radial.ki_scale", pt.radial.ki),
            ("schedule.radial.kd_scale", pt.radial.kd),
            ("schedule.axial.kp_scale", pt.axial.kp),
            ("schedule.axial.ki_scale", pt.axial.ki),
            ("schedule.axial.kd_scale", pt.axial.kd),
        ] {
            check(None, field, v, 0.0, 10.0)?;
        }
    }
    Ok(())
}

/// One axis' (or one COG coordinate's) PID: filtered derivative on the
/// measurement, conditional integration, output limit, in float type `R`.
/// See the crate docs for the equations. Use it as [`AxisPid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPidOf<R: Real> {
    kp: R,
    ki_t: R,
    d_pole: R,
    d_gain: R,
    limit: R,
    setpoint: R,
    integral_a: R,
    derivative_a: R,
    prev_meas_m: R,
    primed: bool,
    filters_primed: bool,
    chain: [BiquadOf<R>; MAX_FILTERS],
    /// The input of each filter section at the last sample (where a
    /// retuned section is re-primed).
    chain_in: [R; MAX_FILTERS],
    /// The unscheduled gains (f64, the design domain) and the period.
    gains: PidGains,
    /// The schedule's multipliers in use.
    scale: GainScale,
    period_s: f64,
}

/// The Tustin pole of the derivative filter, `(2 tau - T)/(2 tau + T)`,
/// `tau = 1/(2 pi f_d)`.
fn d_pole_of(d_filter_hz: f64, period_s: f64) -> f64 {
    let tau = 1.0 / (2.0 * PI * d_filter_hz);
    (2.0 * tau - period_s) / (2.0 * tau + period_s)
}

/// One axis' PID; `AxisPid` is the `f64` one.
pub type AxisPid<R = f64> = AxisPidOf<R>;

impl AxisPidOf<f64> {
    /// The `f64` PID of axis `a` for period `period_s` (see
    /// [`AxisPidOf::build`]).
    pub fn new(a: &AxisParams, period_s: f64) -> Self {
        Self::build(a, period_s)
    }
}

impl<R: Real> AxisPidOf<R> {
    /// Precompute the discrete coefficients for period `period_s`.
    /// Parameters are assumed validated ([`validate`]).
    pub fn build(a: &AxisParams, period_s: f64) -> Self {
        Self::with_gains(
            &PidGains::of_axis(a),
            a.max_control_current_a,
            a.setpoint_m,
            &a.filters,
            period_s,
        )
    }

    /// A PID with `gains`, output limit `limit_a` (A), setpoint
    /// `setpoint_m` (m) and measurement `filters`.
    pub fn with_gains(
        gains: &PidGains,
        limit_a: f64,
        setpoint_m: f64,
        filters: &[Filter; MAX_FILTERS],
        period_s: f64,
    ) -> Self {
        let mut pid = Self {
            kp: R::ZERO,
            ki_t: R::ZERO,
            d_pole: R::from_f64(d_pole_of(gains.d_filter_hz, period_s)),
            d_gain: R::ZERO,
            limit: R::from_f64(limit_a),
            setpoint: R::from_f64(setpoint_m),
            integral_a: R::ZERO,
            derivative_a: R::ZERO,
            prev_meas_m: R::ZERO,
            primed: false,
            filters_primed: false,
            chain: filters.map(|f| BiquadOf::build(&f, period_s)),
            chain_in: [R::ZERO; MAX_FILTERS],
            gains: *gains,
            scale: GainScale::ONE,
            period_s,
        };
        pid.scale_gains(&GainScale::ONE);
        pid
    }

    /// Set the gains to the unscheduled ones times `s`; the integral and
    /// derivative states (in amperes) are kept, so the output does not jump
    /// by the stored terms (see the crate docs).
    pub fn scale_gains(&mut self, s: &GainScale) {
        self.scale = *s;
        let (g, t) = (&self.gains, self.period_s);
        let tau = 1.0 / (2.0 * PI * g.d_filter_hz);
        self.kp = R::from_f64(g.kp_a_per_m * s.kp);
        self.ki_t = R::from_f64(g.ki_a_per_m_s * s.ki * t);
        self.d_gain = R::from_f64(2.0 * (g.kd_a_s_per_m * s.kd) / (2.0 * tau + t));
    }

    /// Clear the integral, the derivative filter, the previous sample and
    /// the measurement filters' priming.
    pub fn reset(&mut self) {
        self.integral_a = R::ZERO;
        self.derivative_a = R::ZERO;
        self.prev_meas_m = R::ZERO;
        self.primed = false;
        self.filters_primed = false;
    }

    /// One sample: measured displacement in metres to control current `ic`
    /// in amperes, `|ic| <= max_control_current_a`.
    pub fn update(&mut self, raw_measurement_m: R) -> R {
        let m = self.filter(raw_measurement_m);
        self.law(m)
    }

    /// The measurement filters alone (primed at steady state on their first
    /// sample after a reset).
    pub fn filter(&mut self, raw_measurement_m: R) -> R {
        if !self.filters_primed {
            // Every section has unit DC gain: each starts in steady state at
            // the first measurement.
            for f in &mut self.chain {
                f.prime(raw_measurement_m);
            }
            self.filters_primed = true;
        }
        let mut measurement_m = raw_measurement_m;
        for (f, x) in self.chain.iter_mut().zip(self.chain_in.iter_mut()) {
            *x = measurement_m;
            measurement_m = f.update(measurement_m);
        }
        measurement_m
    }

    /// New unscheduled gains, bumpless: the schedule's multipliers in use
    /// stay, and the output the next [`AxisPidOf::law`] gives for the same
    /// (filtered) measurement as the last one equals, to rounding, the one
    /// it would have given with the old gains. With `e` the last error,
    /// `D` the derivative state, `p` the derivative filter's pole, `KiT =
    /// Ki T`, every gain as scheduled, old `0` and new `1`:
    ///
    /// ```text
    /// D1 = D0 Kd1/Kd0 (0 if Kd0 = 0)
    /// I1 = clamp(I0 + (Kp0 - Kp1) e + (KiT0 - KiT1) e + p0 D0 - p1 D1, -ic_max, ic_max)
    /// ```
    ///
    /// (the next output is `Kp e + I + KiT e + p D`; the terms beyond
    /// `(Kp0 - Kp1) e + D0 - D1`, continuity of the last output, also keep
    /// the next sample's integral increment and derivative decay of the old
    /// gains). Only the clamp of `I` to the output limit can leave a bump.
    /// Before the first sample after a reset there is no history: the gains
    /// are just set. Allocation-free.
    pub fn retune(&mut self, gains: &PidGains) {
        let (kp0, kit0, pole0, d0) = (self.kp, self.ki_t, self.d_pole, self.derivative_a);
        let kd0 = self.gains.kd_a_s_per_m * self.scale.kd;
        self.gains = *gains;
        self.d_pole = R::from_f64(d_pole_of(gains.d_filter_hz, self.period_s));
        let scale = self.scale;
        self.scale_gains(&scale);
        if !self.primed {
            return;
        }
        let kd1 = gains.kd_a_s_per_m * scale.kd;
        let d1 = if kd0 == 0.0 {
            R::ZERO
        } else {
            d0 * R::from_f64(kd1 / kd0)
        };
        let e = self.setpoint - self.prev_meas_m;
        let i = self.integral_a
            + (kp0 - self.kp) * e
            + (kit0 - self.ki_t) * e
            + (pole0 * d0 - self.d_pole * d1);
        self.integral_a = i.max(-self.limit).min(self.limit);
        self.derivative_a = d1;
    }

    /// Replace the measurement filter section in `slot` (0..[`MAX_FILTERS`];
    /// another slot is ignored) by `f`: its coefficients are rebuilt and,
    /// once the filters have seen a sample, it is primed at steady state on
    /// the last input that slot saw (no kick on a quiet signal); the other
    /// sections keep their state. Parameters assumed validated.
    pub fn set_filter(&mut self, slot: usize, f: &Filter) {
        if slot >= MAX_FILTERS {
            return;
        }
        let mut b = BiquadOf::build(f, self.period_s);
        if self.filters_primed {
            b.prime(self.chain_in[slot]);
        }
        self.chain[slot] = b;
    }

    /// The unscheduled gains.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// The PID law alone on an (already filtered) measurement, m, to `ic`, A.
    pub fn law(&mut self, measurement_m: R) -> R {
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
        if unclamped > self.limit && e > R::ZERO {
            // Pushing further into the upper limit: integrate only up to the
            // headroom left by P + D, never downwards on a positive error.
            self.integral_a = self.integral_a.max(self.limit - p - self.derivative_a);
        } else if unclamped < -self.limit && e < R::ZERO {
            self.integral_a = self.integral_a.min(-self.limit - p - self.derivative_a);
        } else {
            self.integral_a = candidate;
        }
        self.integral_a = self.integral_a.max(-self.limit).min(self.limit);
        (p + self.integral_a + self.derivative_a)
            .max(-self.limit)
            .min(self.limit)
    }

    /// Setpoint, m.
    pub fn setpoint_m(&self) -> R {
        self.setpoint
    }

    /// The (filtered) measurement the law saw last, m (0 before the
    /// first): the proportional term is `kp * (setpoint - this)`.
    pub fn measurement_m(&self) -> R {
        self.prev_meas_m
    }

    /// Current integral term, A.
    pub fn integral_a(&self) -> R {
        self.integral_a
    }

    /// Current (filtered) derivative term, A.
    pub fn derivative_a(&self) -> R {
        self.derivative_a
    }

    /// Proportional gain in use (scheduled), A/m.
    pub fn kp_a_per_m(&self) -> R {
        self.kp
    }

    /// The measurement filters.
    pub fn filters(&self) -> &[BiquadOf<R>; MAX_FILTERS] {
        &self.chain
    }
}

/// Coil references of one axis in the differential driving mode:
/// `(i+, i-) = (clamp(i0 + ic), clamp(i0 - ic))`, each to `[0, i_max]`.
pub fn differential_currents<R: Real>(bias_a: R, control_a: R, max_coil_a: R) -> (R, R) {
    let clamp = |i: R| i.max(R::ZERO).min(max_coil_a);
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

impl SupervisorState {
    /// The state as one number, as heartbeats and the firmware's report
    /// carry it: 0 idle, 1 levitate, 2 run, 3 land, 4 fault.
    pub const fn code(&self) -> u8 {
        match self {
            SupervisorState::Idle => 0,
            SupervisorState::Levitate => 1,
            SupervisorState::Run => 2,
            SupervisorState::Land => 3,
            SupervisorState::Fault(_) => 4,
        }
    }
}

/// A setpoint move in progress (lift or landing): sample counter and where
/// it goes.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Move<R: Real> {
    /// `false` until the first sample of a levitation (which records the
    /// resting position and builds the ramp).
    started: bool,
    from_m: [R; AXES],
    to_m: [R; AXES],
    ramp: Ramp,
    /// Samples of the ramp, `ceil(duration / T)`.
    ramp_samples: u64,
    /// Samples at the target before the move is over (landing: `settle_s`).
    hold_samples: u64,
    /// Index of the next sample of the move (0 = the first).
    n: u64,
}

impl<R: Real> Move<R> {
    const NONE: Self = Self {
        started: false,
        from_m: [R::ZERO; AXES],
        to_m: [R::ZERO; AXES],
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

/// The COG transform's coefficients in `R` (see the crate docs).
#[derive(Clone, Copy, Debug, PartialEq)]
struct CogTransform<R: Real> {
    /// Weights of y1 and y2 in the translation at the COG: `1 - l`, `l`.
    w1: R,
    w2: R,
    /// Distribution of `u_t` to the bearings: `2 a2/(a2 - a1)`,
    /// `-2 a1/(a2 - a1)`.
    d1: R,
    d2: R,
}

impl<R: Real> CogTransform<R> {
    fn new(c: &CogParams) -> Self {
        let [s1, s2] = c.sensor_z_m;
        let l = (c.cog_z_m - s1) / (s2 - s1);
        let a1 = c.bearing_z_m[0] - c.cog_z_m;
        let a2 = c.bearing_z_m[1] - c.cog_z_m;
        Self {
            w1: R::from_f64(1.0 - l),
            w2: R::from_f64(l),
            d1: R::from_f64(2.0 * a2 / (a2 - a1)),
            d2: R::from_f64(-2.0 * a1 / (a2 - a1)),
        }
    }

    /// Sensor-axis pair to (translation at the COG, tilt at the lever), m.
    #[inline]
    fn cog_of(self, v1: R, v2: R) -> (R, R) {
        let half = R::from_f64(0.5);
        (self.w1 * v1 + self.w2 * v2, half * (v2 - v1))
    }

    /// Coordinate currents to the bearings' control currents, A.
    #[inline]
    fn bearings_of(self, u_t: R, u_r: R) -> (R, R) {
        (self.d1 * u_t - u_r, self.d2 * u_t + u_r)
    }
}

/// Decentralised (or centre-of-gravity) PID controller with bias currents
/// and supervisor, in float type `R`. Use it as [`Controller`] (`f64`) or
/// `Controller<f32>`.
#[derive(Clone, Debug)]
pub struct ControllerOf<R: Real> {
    params: ControllerParams,
    pid: [AxisPidOf<R>; AXES],
    /// COG mode: translation x, tilt x, translation y, tilt y.
    cog_pid: [AxisPidOf<R>; 4],
    cog: Option<CogTransform<R>>,
    bias_a: [R; AXES],
    /// Bias ramps in progress: target (A) and step per sample (A), `None`
    /// when the bias is at its setting.
    bias_ramp: [Option<(R, R)>; AXES],
    max_coil_a: [R; AXES],
    trip_m: [R; AXES],
    scaling: CountScaling<R>,
    speed_rpm: f64,
    state: SupervisorState,
    last_control_a: [R; AXES],
    setpoint_m: [R; AXES],
    rest_m: Option<[R; AXES]>,
    mv: Move<R>,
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
    /// A retune changed the working setpoints: the next `Run` sample
    /// applies them (in `Run` the PIDs' setpoints are the working ones
    /// otherwise, so nothing is applied per sample).
    setpoints_retuned: bool,
}

/// The controller; `Controller` (= `Controller<f64>`) is the simulation's,
/// `Controller<f32>` the firmware's single-precision core.
pub type Controller<R = f64> = ControllerOf<R>;

fn widen<R: Real, const N: usize>(x: [R; N]) -> [f64; N] {
    x.map(R::to_f64)
}

fn narrow<R: Real, const N: usize>(x: [f64; N]) -> [R; N] {
    x.map(R::from_f64)
}

/// The interface's [`Scaling`] in `R`: the count conversions of
/// [`Controller::step`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct CountScaling<R: Real> {
    sensor_m_per_count: R,
    current_a_per_count: R,
}

impl<R: Real> CountScaling<R> {
    fn new(s: &Scaling) -> Self {
        Self {
            sensor_m_per_count: R::from_f64(s.sensor_m_per_count),
            current_a_per_count: R::from_f64(s.current_a_per_count),
        }
    }

    /// Sensor ADC counts to displacement, m.
    #[inline]
    fn displacement_m(self, counts: i16) -> R {
        R::from_f64(counts as f64) * self.sensor_m_per_count
    }

    /// Coil current to command counts: round half away from zero,
    /// saturate at 0 and `u16::MAX`, NaN to 0 (as
    /// [`Scaling::current_to_counts`]).
    #[inline]
    fn current_to_counts(self, current_a: R) -> u16 {
        let c = current_a / self.current_a_per_count;
        if c.is_nan() {
            0
        } else {
            c.max(R::ZERO)
                .min(R::from_f64(u16::MAX as f64))
                .round()
                .to_f64() as u16
        }
    }
}

impl ControllerOf<f64> {
    /// Validate the parameters and build the `f64` controller (state
    /// reset; the gains at the schedule's speed 0). For another float type:
    /// [`ControllerOf::build`], e.g. `Controller::<f32>::build(&params)`.
    pub fn new(p: &ControllerParams) -> Result<Self, ControlError> {
        Self::build(p)
    }
}

impl<R: Real> ControllerOf<R> {
    /// Validate the parameters and build the controller in float type `R`
    /// (state reset; the gains at the schedule's speed 0). Coefficients are
    /// computed in `f64` and rounded to `R` once.
    pub fn build(p: &ControllerParams) -> Result<Self, ControlError> {
        validate(p)?;
        let t = p.period_s;
        let pid = p.axes.map(|a| AxisPidOf::build(&a, t));
        let none = [Filter::None; MAX_FILTERS];
        let (cog, cog_pid) = match &p.coordinates {
            Coordinates::Bearing => {
                let g = PidGains::of_axis(&p.axes[0]);
                (None, [AxisPidOf::with_gains(&g, 1.0, 0.0, &none, t); 4])
            }
            Coordinates::Cog(c) => {
                let lim_x = p.axes[0]
                    .max_control_current_a
                    .min(p.axes[2].max_control_current_a);
                let lim_y = p.axes[1]
                    .max_control_current_a
                    .min(p.axes[3].max_control_current_a);
                let mk = |g: &PidGains, lim: f64| AxisPidOf::with_gains(g, lim, 0.0, &none, t);
                (
                    Some(CogTransform::new(c)),
                    [
                        mk(&c.translation, lim_x),
                        mk(&c.tilt, lim_x),
                        mk(&c.translation, lim_y),
                        mk(&c.tilt, lim_y),
                    ],
                )
            }
        };
        let mut c = Self {
            params: *p,
            pid,
            cog_pid,
            cog,
            bias_a: narrow(p.axes.map(|a| a.bias_current_a)),
            bias_ramp: [None; AXES],
            max_coil_a: narrow(p.axes.map(|a| a.max_coil_current_a)),
            trip_m: narrow(p.axes.map(|a| a.trip_displacement_m)),
            scaling: CountScaling::new(&p.scaling),
            speed_rpm: 0.0,
            state: SupervisorState::Idle,
            last_control_a: [R::ZERO; AXES],
            setpoint_m: [R::ZERO; AXES],
            rest_m: None,
            mv: Move::NONE,
            fresh: true,
            resume: None,
            amp_off_samples: 0,
            recoveries: 0,
            setpoints_retuned: false,
        };
        c.set_speed_rpm(0.0);
        c.reset();
        Ok(c)
    }

    /// Spin speed for the gain schedule, r/min (its magnitude is used).
    /// Recomputes the gains of every PID from the schedule (linear between
    /// points, the end values outside); integral and derivative states are
    /// kept (no bump, see the crate docs). Allocation-free; a NaN or
    /// infinite speed is ignored. Without a schedule only the speed is
    /// recorded.
    pub fn set_speed_rpm(&mut self, speed_rpm: f64) {
        if !speed_rpm.is_finite() {
            return;
        }
        self.speed_rpm = speed_rpm;
        if self.params.schedule.len == 0 {
            return;
        }
        let (radial, axial) = self.params.schedule.scales_at(speed_rpm);
        for (k, pid) in self.pid.iter_mut().enumerate() {
            pid.scale_gains(if k < 4 { &radial } else { &axial });
        }
        for pid in &mut self.cog_pid {
            pid.scale_gains(&radial);
        }
    }

    /// The speed last given to [`Controller::set_speed_rpm`], r/min (0
    /// after construction).
    pub fn speed_rpm(&self) -> f64 {
        self.speed_rpm
    }

    /// Apply a new parameter set while the loop runs, at a tick boundary
    /// (between two [`Controller::step`]s): bumpless, allocation-free.
    ///
    /// `p` must pass [`validate`] and may differ from [`Controller::params`]
    /// only in the tunable values ([`tunable`]): per axis `kp_a_per_m`,
    /// `ki_a_per_m_s`, `kd_a_s_per_m`, `d_filter_hz`, `bias_current_a`,
    /// `setpoint_m`; the values (not the kinds) of the measurement filters;
    /// the `cog.translation` and `cog.tilt` gains. Anything else (period,
    /// scaling, start mode, levitation, plant timeout, schedule, the
    /// coordinates' kind and geometry, control and coil current limits,
    /// trip limits, filter kinds) is refused with
    /// [`RetuneError::NotTunable`], an invalid set with
    /// [`RetuneError::Invalid`]; refused, nothing changes. Applied:
    ///
    /// - **Gains** (every PID in use: the bearing axes', and in COG
    ///   coordinates the translation and tilt ones): at the schedule's
    ///   multipliers at the current speed ([`Controller::set_speed_rpm`] is
    ///   kept), the integrator absorbs the change ([`AxisPidOf::retune`]),
    ///   so the next sample's output for the same measurement as the last
    ///   one is the one the old gains would give, to rounding; from then on
    ///   the new gains act.
    /// - **Filters**: a changed section is rebuilt and re-primed at steady
    ///   state on the last input it saw ([`AxisPidOf::set_filter`]): a
    ///   notch moved on a quiet signal does not kick; unchanged sections
    ///   keep their state exactly.
    /// - **Bias currents**: a changed one ramps from the bias in use to the
    ///   new value at [`RETUNE_BIAS_RATE_A_PER_S`] (the ramp of
    ///   [`Controller::ramp_bias_current_a`]), not a step; an unchanged
    ///   one keeps any ramp in progress.
    /// - **Setpoints**: a step of the working setpoint (it is the
    ///   reference; the derivative acts on the measurement, so only `Kp`
    ///   and the integral see it). In `Run` it applies from the next
    ///   sample. The supervisor's moves are not changed: a lift in progress
    ///   goes on to the setpoint it was planned for, and the new one applies
    ///   (as a step) from the first `Run` sample after it; a lift not yet
    ///   started (its first sample records the resting position) plans to
    ///   the new one; a landing goes on to its target, and the next lift
    ///   goes to the new setpoint; `Idle` and `Fault` use it at the next
    ///   [`Controller::enable`] or lift.
    ///
    /// [`Controller::params`] reports `p` at once.
    pub fn retune(&mut self, p: &ControllerParams) -> Result<(), RetuneError> {
        validate(p)?;
        if let Some((axis, field)) = untunable_difference(&self.params, p) {
            return Err(RetuneError::NotTunable { axis, field });
        }
        for k in 0..AXES {
            let (old, new) = (&self.params.axes[k], &p.axes[k]);
            let g = PidGains::of_axis(new);
            if g != PidGains::of_axis(old) {
                self.pid[k].retune(&g);
            }
            for slot in 0..MAX_FILTERS {
                if new.filters[slot] != old.filters[slot] {
                    self.pid[k].set_filter(slot, &new.filters[slot]);
                }
            }
            if new.bias_current_a != old.bias_current_a {
                let per_sample = R::from_f64(RETUNE_BIAS_RATE_A_PER_S * p.period_s);
                self.bias_ramp[k] = Some((R::from_f64(new.bias_current_a), per_sample));
            }
        }
        if let (Coordinates::Cog(old), Coordinates::Cog(new)) =
            (&self.params.coordinates, &p.coordinates)
        {
            for j in 0..2 {
                if new.translation != old.translation {
                    self.cog_pid[2 * j].retune(&new.translation);
                }
                if new.tilt != old.tilt {
                    self.cog_pid[2 * j + 1].retune(&new.tilt);
                }
            }
        }
        if p.axes
            .iter()
            .zip(&self.params.axes)
            .any(|(n, o)| n.setpoint_m != o.setpoint_m)
        {
            self.setpoints_retuned = true;
        }
        self.params = *p;
        Ok(())
    }

    /// Set the bias current of axis `axis` (0..5, order `x1, y1, x2, y2,
    /// z`) to `bias_a` amperes, 0..=that axis' `max_coil_current_a`; from
    /// the next sample on (a step of both coil references by the change;
    /// both stay clamped to `0..=max_coil_current_a`). Kept over
    /// [`Controller::reset`]; [`Controller::params`] reports it. An axis or
    /// a value out of range is refused (nothing changes).
    pub fn set_bias_current_a(&mut self, axis: usize, bias_a: f64) -> Result<(), ControlError> {
        let Some(a) = self.params.axes.get_mut(axis) else {
            return Err(ControlError::OutOfRange {
                axis: None,
                field: "axis",
                value: axis as f64,
                min: 0.0,
                max: (AXES - 1) as f64,
            });
        };
        check(
            Some(axis),
            "bias_current_a",
            bias_a,
            0.0,
            a.max_coil_current_a,
        )?;
        a.bias_current_a = bias_a;
        self.bias_a[axis] = R::from_f64(bias_a);
        self.bias_ramp[axis] = None;
        Ok(())
    }

    /// [`Controller::set_bias_current_a`] as a ramp: from the next sample
    /// on the bias of `axis` moves towards `bias_a` (A, 0..=that axis'
    /// `max_coil_current_a`) by `rate_a_per_s * T` per sample (A/s,
    /// 1e-3..=1e4) and stops exactly at it (every sample, stepped or not,
    /// advances it; both coils stay within `0..=max_coil_current_a`).
    /// [`Controller::params`] reports the target at once. Refused, with no
    /// change, for an axis, target or rate out of range.
    pub fn ramp_bias_current_a(
        &mut self,
        axis: usize,
        bias_a: f64,
        rate_a_per_s: f64,
    ) -> Result<(), ControlError> {
        check(None, "bias_rate_a_per_s", rate_a_per_s, 1e-3, 1e4)?;
        let now = self.bias_a.get(axis).copied();
        self.set_bias_current_a(axis, bias_a)?;
        if let Some(now) = now {
            self.bias_a[axis] = now;
            let per_sample = R::from_f64(rate_a_per_s * self.params.period_s);
            self.bias_ramp[axis] = Some((R::from_f64(bias_a), per_sample));
        }
        Ok(())
    }

    /// Advance the bias ramps by one sample.
    fn advance_bias(&mut self) {
        for (b, ramp) in self.bias_a.iter_mut().zip(self.bias_ramp.iter_mut()) {
            if let Some((target, d)) = *ramp {
                let gap = target - *b;
                if gap.abs() <= d {
                    *b = target;
                    *ramp = None;
                } else if gap > R::ZERO {
                    *b += d;
                } else {
                    *b -= d;
                }
            }
        }
    }

    /// Bias currents in use, A (order `x1..z`).
    pub fn bias_current_a(&self) -> [f64; AXES] {
        widen(self.bias_a)
    }

    /// The working setpoints of the parameters, m.
    fn working_setpoints(&self) -> [R; AXES] {
        narrow(self.params.axes.map(|a| a.setpoint_m))
    }

    /// Set the PID setpoints (and the reported ones).
    fn apply_setpoints(&mut self, r: [R; AXES]) {
        self.setpoint_m = r;
        for (pid, rk) in self.pid.iter_mut().zip(r) {
            pid.setpoint = rk;
        }
    }

    fn reset_pids(&mut self) {
        for pid in self.pid.iter_mut().chain(self.cog_pid.iter_mut()) {
            pid.reset();
        }
    }

    /// Back to the initial state: filters and integrators cleared, no
    /// recorded resting position, setpoints at the working setpoints,
    /// supervisor as [`ControllerParams::start`] says (clears a fault).
    /// Gains (speed) and bias currents stay as set.
    pub fn reset(&mut self) {
        self.reset_pids();
        self.last_control_a = [R::ZERO; AXES];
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
            self.reset_pids();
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
                .unwrap_or(narrow(self.params.levitation.landing_target_m));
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
    fn plan(&self, from_m: [R; AXES], to_m: [R; AXES], hold_s: f64) -> Move<R> {
        let mut d = 0.0_f64;
        for k in 0..AXES {
            d = d.max(libm::fabs(to_m[k].to_f64() - from_m[k].to_f64()));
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
    fn advance(&mut self) -> ([R; AXES], bool) {
        let m = &mut self.mv;
        let mut r = m.to_m;
        if m.n < m.ramp_samples {
            let s = R::from_f64(m.ramp.fraction(m.n as f64 * self.params.period_s));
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

    /// Per-axis PID state (for tests and telemetry). In COG coordinates the
    /// radial axes' PIDs only filter; see [`Controller::cog_pid`].
    pub fn axis(&self, k: usize) -> &AxisPidOf<R> {
        &self.pid[k]
    }

    /// COG coordinates: the PID of coordinate `k` (0 translation x, 1 tilt
    /// x, 2 translation y, 3 tilt y); `None` in bearing coordinates.
    pub fn cog_pid(&self, k: usize) -> Option<&AxisPidOf<R>> {
        self.cog.and(self.cog_pid.get(k))
    }

    /// Control currents `ic` of the last sample, A (0 outside `Levitate`,
    /// `Run` and `Land`).
    pub fn control_current_a(&self) -> [f64; AXES] {
        widen(self.last_control_a)
    }

    /// Position setpoints of the last sample, m: ramped in `Levitate` and
    /// `Land`, the working setpoints in `Run`; in `Idle` and `Fault` the
    /// last ones used (the working setpoints after [`Controller::new`] and
    /// [`Controller::reset`]).
    pub fn setpoint_m(&self) -> [f64; AXES] {
        widen(self.setpoint_m)
    }

    /// Resting position recorded by the last levitation, m (`None` before
    /// one, and after [`Controller::reset`]).
    pub fn resting_position_m(&self) -> Option<[f64; AXES]> {
        self.rest_m.map(widen)
    }

    /// Answer one sample. `answers_tick = s.tick`; no allocation, no panic.
    /// The count conversions are in `R`.
    pub fn step(&mut self, s: &SensorSample) -> CurrentCommand {
        let mut y = [R::ZERO; AXES];
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = self.scaling.displacement_m(s.adc_counts[k]);
        }
        let (coils_a, flags) = self.step_flags_r(&y, s.flags);
        let mut cmd = CurrentCommand {
            answers_tick: s.tick,
            flags,
            coil_counts: [0; COILS],
        };
        if flags & command_flags::ENABLE != 0 {
            for k in 0..COILS {
                cmd.coil_counts[k] = self.scaling.current_to_counts(coils_a[k]);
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

    /// [`Controller::step_flags_r`] with `f64` in and out (the values are
    /// rounded to `R` and widened back).
    pub fn step_flags(&mut self, y: &[f64; AXES], sample_flags_in: u16) -> ([f64; COILS], u16) {
        let (coils, flags) = self.step_flags_r(&narrow(*y), sample_flags_in);
        (widen(coils), flags)
    }

    /// One sample in the controller's own float type: the measured
    /// displacements in metres (order `x1..z`) and the sample's whole flag
    /// set ([`sample_flags`]) in, the coil references in amperes and the
    /// command flags out. `FAULT` enters the fault state; `AMP_OFF` (the
    /// board's amplifiers are off after its command watchdog tripped):
    /// - on the first sample after construction or [`Controller::reset`],
    ///   a controller that would start in `Run` levitates instead (it was
    ///   restarted onto a rotor that has fallen onto its TDBs);
    /// - in `Run`, `Land` or a started lift, more than
    ///   [`LevitationParams::relevitate_after_amp_off_s`] of consecutive
    ///   `AMP_OFF` samples start the lift again from where the rotor is;
    /// - a lift does not start (record the resting position, ramp) while
    ///   `AMP_OFF` lasts: it sends the bias currents with ENABLE, which turn
    ///   the amplifiers on, and starts on the first sample without the flag.
    pub fn step_flags_r(&mut self, y: &[R; AXES], sample_flags_in: u16) -> ([R; COILS], u16) {
        let y = *y;
        self.advance_bias();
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
                if yk.abs() > self.trip_m[k] {
                    self.state = SupervisorState::Fault(FaultCause::Trip { axis: k as u8 });
                    break;
                }
            }
        }
        let waiting = self.state == SupervisorState::Levitate && !self.mv.started && amp_off;
        if self.state == SupervisorState::Levitate && !self.mv.started && !amp_off {
            // The first sample of the lift: the rotor rests here.
            self.reset_pids();
            self.rest_m = Some(y);
            self.mv = self.plan(y, self.working_setpoints(), 0.0);
        }
        let mut next = self.state;
        match self.state {
            SupervisorState::Levitate if waiting => {
                // The amplifiers are off: hold the bias where the rotor is
                // (no integral, no error) until they are on again.
                self.reset_pids();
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
            // The working setpoints are in place after a lift, `enable`
            // and `reset`; a retuned one applies here, once.
            SupervisorState::Run if self.setpoints_retuned => {
                self.setpoints_retuned = false;
                self.apply_setpoints(self.working_setpoints());
            }
            _ => {}
        }
        let mut coils = [R::ZERO; COILS];
        let mut flags = 0;
        match self.state {
            SupervisorState::Levitate | SupervisorState::Run | SupervisorState::Land => {
                flags = command_flags::ENABLE;
                let ic = self.control(&y);
                self.last_control_a = ic;
                for k in 0..AXES {
                    let (ip, im) = differential_currents(self.bias_a[k], ic[k], self.max_coil_a[k]);
                    coils[2 * k] = ip;
                    coils[2 * k + 1] = im;
                }
            }
            SupervisorState::Idle => {
                self.last_control_a = [R::ZERO; AXES];
            }
            SupervisorState::Fault(_) => {
                flags = command_flags::FAULT;
                self.last_control_a = [R::ZERO; AXES];
            }
        }
        self.state = next;
        (coils, flags)
    }

    /// The control currents of one sample (PIDs at their setpoints).
    fn control(&mut self, y: &[R; AXES]) -> [R; AXES] {
        let mut ic = [R::ZERO; AXES];
        let Some(tf) = self.cog else {
            for k in 0..AXES {
                ic[k] = self.pid[k].update(y[k]);
            }
            return ic;
        };
        let mut f = [R::ZERO; AXES];
        for k in 0..AXES {
            f[k] = self.pid[k].filter(y[k]);
        }
        ic[4] = self.pid[4].law(f[4]);
        for (j, (a, b)) in [(0usize, 2usize), (1, 3)].into_iter().enumerate() {
            let (q_t, q_r) = tf.cog_of(f[a], f[b]);
            let (r_t, r_r) = tf.cog_of(self.pid[a].setpoint, self.pid[b].setpoint);
            self.cog_pid[2 * j].setpoint = r_t;
            self.cog_pid[2 * j + 1].setpoint = r_r;
            let u_t = self.cog_pid[2 * j].law(q_t);
            let u_r = self.cog_pid[2 * j + 1].law(q_r);
            let (i1, i2) = tf.bearings_of(u_t, u_r);
            let (la, lb) = (self.pid[a].limit, self.pid[b].limit);
            ic[a] = i1.max(-la).min(la);
            ic[b] = i2.max(-lb).min(lb);
        }
        ic
    }
}

#[cfg(test)]
mod tests;
