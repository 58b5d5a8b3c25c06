//! Base motion for the plant (physics.md section 1).
//!
//! A [`Motion`] gives, at any time, the pose of the base frame B in the
//! inertial frame I and, analytically, everything the rotor equations need
//! expressed in B: angular velocity, angular acceleration, acceleration of
//! B's origin and gravity. Pure functions of time: no state, no
//! allocation in [`Motion::state`], bit-identical results for the same
//! input.
//!
//! A motion is a composition of rigid [`Component`]s (rotations about a
//! fixed centre, translations), each driven by a scalar [`Profile`]
//! (harmonic, shock pulse, jerk-limited plan, replayed spline), applied to
//! the rest pose of B. See the crate README for the motion file format
//! (read by `amb_config::motion`, as the platform file by
//! `amb_config::platform`: this crate parses no files), [`plan`] for the
//! jerk-limited planner and [`platform`] for the 6-UPS robot.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod math;
pub mod plan;
pub mod platform;
pub mod profile;
pub mod replay;

pub use plan::{plan_command, PlanCommandError, PlanCommandErrorKind};
pub use platform::{check_report, CheckReport};
pub use profile::Profile;

use math::{add, cross, mul_m, mul_tv, mul_v, rot, scale, sub, IDENTITY, M3, V3};

/// Gravity in the inertial frame, m/s^2: x is up (physics.md section 1).
pub const GRAVITY_I_M_S2: [f64; 3] = [-9.81, 0.0, 0.0];

/// Exchange periods a harmonic motion's period must span at least (half
/// as many for a half-sine pulse's duration, half a sine period): the plant
/// takes the base state once per exchange period and interpolates it
/// linearly, with a relative error of about `(2 pi / N)^2 / 8`, 5 % at 10.
pub const MIN_EXCHANGE_PERIODS_PER_MOTION_PERIOD: f64 = 10.0;

/// The base's kinematic state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseState {
    /// Time, s.
    pub t_s: f64,
    /// Rotation `R` from B to I (columns are B's axes in I), row-major.
    pub rotation_b_to_i: [[f64; 3]; 3],
    /// Position of B's origin in I, m.
    pub origin_i_m: [f64; 3],
    /// Angular velocity of B relative to I, expressed in B, rad/s.
    pub omega_b_rad_s: [f64; 3],
    /// Angular acceleration of B, expressed in B (`d/dt` of the line above,
    /// which for body-frame components equals the inertial derivative
    /// expressed in B), rad/s^2.
    pub omega_dot_b_rad_s2: [f64; 3],
    /// Acceleration of B's origin relative to I, expressed in B
    /// (`R^T p''`), m/s^2.
    pub accel_b_m_s2: [f64; 3],
    /// Gravity expressed in B (`R^T g_I`), m/s^2.
    pub gravity_b_m_s2: [f64; 3],
}

impl BaseState {
    /// The base at rest, level: identity pose, zero rates, gravity `g_I`.
    pub fn at_rest(t_s: f64) -> Self {
        Self {
            t_s,
            rotation_b_to_i: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            origin_i_m: [0.0; 3],
            omega_b_rad_s: [0.0; 3],
            omega_dot_b_rad_s2: [0.0; 3],
            accel_b_m_s2: [0.0; 3],
            gravity_b_m_s2: GRAVITY_I_M_S2,
        }
    }
}

/// One rigid motion of the composition, expressed in I.
#[derive(Clone, Debug, PartialEq)]
pub enum Component {
    /// Rotation by `angle(t)` (rad, right-handed) about the fixed unit axis
    /// `axis_i` through the fixed point `centre_i_m` (m, in I).
    Rotation {
        /// Unit axis in I.
        axis_i: [f64; 3],
        /// Centre of rotation in I, m.
        centre_i_m: [f64; 3],
        /// Angle, rad.
        angle: Profile,
    },
    /// Translation by `displacement(t)` (m) along the fixed unit axis
    /// `axis_i`.
    Translation {
        /// Unit axis in I.
        axis_i: [f64; 3],
        /// Displacement, m.
        displacement: Profile,
    },
}

/// Pose and its derivatives: rotation `r`, spatial angular velocity `w`
/// and acceleration `wd` (in I), position `p` and its derivatives (in I).
#[derive(Clone, Copy)]
struct Kin {
    r: M3,
    w: V3,
    wd: V3,
    p: V3,
    pd: V3,
    pdd: V3,
}

impl Component {
    #[inline]
    fn kin(&self, t_s: f64) -> Kin {
        match self {
            Component::Rotation {
                axis_i,
                centre_i_m,
                angle,
            } => {
                let [th, thd, thdd] = angle.eval(t_s);
                let r = rot(*axis_i, th);
                let w = scale(thd, *axis_i);
                let wd = scale(thdd, *axis_i);
                let rc = mul_v(&r, *centre_i_m);
                let wrc = cross(w, rc);
                Kin {
                    r,
                    w,
                    wd,
                    p: sub(*centre_i_m, rc),
                    pd: scale(-1.0, wrc),
                    pdd: scale(-1.0, add(cross(wd, rc), cross(w, wrc))),
                }
            }
            Component::Translation {
                axis_i,
                displacement,
            } => {
                let [s, sd, sdd] = displacement.eval(t_s);
                Kin {
                    r: IDENTITY,
                    w: [0.0; 3],
                    wd: [0.0; 3],
                    p: scale(s, *axis_i),
                    pd: scale(sd, *axis_i),
                    pdd: scale(sdd, *axis_i),
                }
            }
        }
    }
}

/// `a o b` (apply b, then a) with derivatives.
#[inline]
fn compose(a: &Kin, b: &Kin) -> Kin {
    let rw = mul_v(&a.r, b.w);
    let rp = mul_v(&a.r, b.p);
    let rpd = mul_v(&a.r, b.pd);
    let w_rp = cross(a.w, rp);
    Kin {
        r: mul_m(&a.r, &b.r),
        w: add(a.w, rw),
        wd: add(add(a.wd, cross(a.w, rw)), mul_v(&a.r, b.wd)),
        p: add(rp, a.p),
        pd: add(add(w_rp, rpd), a.pd),
        pdd: add(
            add(
                add(cross(a.wd, rp), cross(a.w, w_rp)),
                scale(2.0, cross(a.w, rpd)),
            ),
            add(mul_v(&a.r, b.pdd), a.pdd),
        ),
    }
}

/// A base motion, as described by a motion file (`configs/motion/*.toml`).
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Name, for reports.
    pub name: String,
    /// Position of B's origin in I when every component is at zero, m.
    pub rest_origin_i_m: [f64; 3],
    /// The components, composed in order: the pose is `C_1 o C_2 o ... o
    /// C_n` applied to the rest pose (the first listed is applied last, in
    /// I; so a translation listed first carries the rotation centres of the
    /// components after it).
    pub components: Vec<Component>,
    /// Where the robot's platform centre O0 is at rest, in I, m (used by
    /// [`platform::check`]: the platform moves rigidly with B).
    pub platform_centre_i_m: [f64; 3],
    /// Suggested duration of the motion for reports and checks, s (a
    /// period or the end of a move; 0 if none applies).
    pub duration_hint_s: f64,
}

impl Motion {
    /// Whether an exchange rate resolves this motion: every harmonic period
    /// spans at least [`MIN_EXCHANGE_PERIODS_PER_MOTION_PERIOD`] exchange
    /// periods, every half-sine pulse half as many. The error names the
    /// component (`component[i]`, in the order of the file), its value and
    /// the allowed range.
    pub fn check_sampling(&self, exchange_rate_hz: f64) -> Result<(), SamplingError> {
        let t = 1.0 / exchange_rate_hz;
        let n = MIN_EXCHANGE_PERIODS_PER_MOTION_PERIOD;
        for (i, c) in self.components.iter().enumerate() {
            let p = match c {
                Component::Rotation { angle: p, .. } => p,
                Component::Translation {
                    displacement: p, ..
                } => p,
            };
            let (what, value, need) = match *p {
                Profile::Harmonic { omega_rad_s, .. } => {
                    ("period", 2.0 * std::f64::consts::PI / omega_rad_s, n)
                }
                Profile::HalfSine { duration_s, .. } => ("pulse duration", duration_s, n / 2.0),
                _ => continue,
            };
            if value < need * t * (1.0 - 1e-12) {
                return Err(SamplingError {
                    component: i,
                    what,
                    value_s: value,
                    periods: need,
                    exchange_rate_hz,
                });
            }
        }
        Ok(())
    }

    /// The base never moves.
    pub fn stationary() -> Self {
        Self {
            name: "stationary".into(),
            rest_origin_i_m: [0.0; 3],
            platform_centre_i_m: [0.0; 3],
            components: Vec::new(),
            duration_hint_s: 0.0,
        }
    }

    /// The base state at time `t_s` (s, >= 0). No allocation.
    pub fn state(&self, t_s: f64) -> BaseState {
        let k = self.kin(t_s);
        BaseState {
            t_s,
            rotation_b_to_i: k.r,
            origin_i_m: k.p,
            omega_b_rad_s: mul_tv(&k.r, k.w),
            omega_dot_b_rad_s2: mul_tv(&k.r, k.wd),
            accel_b_m_s2: mul_tv(&k.r, k.pdd),
            gravity_b_m_s2: mul_tv(&k.r, GRAVITY_I_M_S2),
        }
    }

    /// Velocity of B's origin in I at `t_s`, m/s (analytic).
    pub fn velocity_i_m_s(&self, t_s: f64) -> [f64; 3] {
        self.kin(t_s).pd
    }

    #[inline]
    fn kin(&self, t_s: f64) -> Kin {
        let mut acc = Kin {
            r: IDENTITY,
            w: [0.0; 3],
            wd: [0.0; 3],
            p: self.rest_origin_i_m,
            pd: [0.0; 3],
            pdd: [0.0; 3],
        };
        for c in self.components.iter().rev() {
            acc = compose(&c.kin(t_s), &acc);
        }
        acc
    }
}

/// A motion too fast for an exchange rate ([`Motion::check_sampling`]):
/// `component[i] period = 0.0005 s must be at least 0.001 s, 10 exchange
/// periods at 10000 Hz (...)`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "component[{component}] {what} = {value_s} s must be at least {} s, {periods} exchange periods at {exchange_rate_hz} Hz (the rig's interface.exchange_rate_hz or --rate): the plant takes the base state once per period and interpolates it linearly",
    self.min_s()
)]
pub struct SamplingError {
    /// The component, in the order of the motion file.
    pub component: usize,
    /// `"period"` (harmonic) or `"pulse duration"` (half-sine).
    pub what: &'static str,
    /// Its period or pulse duration, s.
    pub value_s: f64,
    /// Exchange periods it must span at least.
    pub periods: f64,
    /// The exchange rate, Hz.
    pub exchange_rate_hz: f64,
}

impl SamplingError {
    /// The shortest period or pulse duration allowed, s.
    pub fn min_s(&self) -> f64 {
        self.periods * (1.0 / self.exchange_rate_hz)
    }
}
