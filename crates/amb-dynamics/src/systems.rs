//! Built-in systems with known answers, for tests and for checking the
//! analyses: [`Lorenz`] (chaotic, lambda ~ 0.9056), [`Rossler`] (chaotic,
//! lambda ~ 0.0714), [`ForcedOscillator`] (damped and periodically forced;
//! linear: period 1 with lambda = -zeta omega_n exactly; Duffing with a
//! cubic term), [`TwoFrequencyTorus`] (quasi-periodic, lambda = 0) and
//! [`LogisticMap`] (period 2 at r = 3.2, chaotic with lambda = ln 2 at r = 4).
use std::f64::consts::PI;

use crate::flow::{rk4_step, Flow};

/// Sets the field of parameter `name` to `value`: `fields` in the order of
/// `names` (a system's `PARAMS`); an unknown name is refused, naming
/// `system` and the allowed names.
fn set_named<const N: usize>(
    system: &str,
    names: &[&str],
    fields: [&mut f64; N],
    name: &str,
    value: f64,
) -> Result<(), String> {
    debug_assert_eq!(names.len(), N);
    match names.iter().position(|n| *n == name) {
        Some(k) => {
            if let Some(f) = fields.into_iter().nth(k) {
                *f = value;
            }
            Ok(())
        }
        None => Err(format!(
            "{system} has no parameter {name:?} (allowed: {})",
            names.join(", ")
        )),
    }
}

/// The Lorenz system `x' = sigma (y - x)`, `y' = x (rho - z) - y`,
/// `z' = x y - beta z` (dimensionless time), RK4 with a fixed step.
///
/// Scaled state: `(x, y, z) / 20` (the attractor at the classical
/// parameters spans about ±20 in x and y, 0..50 in z).
#[derive(Clone, Debug, PartialEq)]
pub struct Lorenz {
    /// Prandtl number sigma (classical 10), > 0.
    pub sigma: f64,
    /// Rayleigh-number ratio rho (classical 28; chaotic from ~24.74), > 0.
    pub rho: f64,
    /// Geometric factor beta (classical 8/3), > 0.
    pub beta: f64,
    /// RK4 step (dimensionless time), default 0.01.
    pub dt: f64,
    /// RK4 steps per interval (>= 1), default 10: an interval of 0.1.
    pub steps_per_interval: usize,
    /// Current state (x, y, z), unscaled; default (1, 1, 1).
    pub xyz: [f64; 3],
}

/// Scale of [`Lorenz`]'s state: scaled = unscaled / this.
pub const LORENZ_SCALE: f64 = 20.0;

impl Lorenz {
    /// The system at (sigma, rho, beta), step 0.01, 10 steps per interval,
    /// starting at (1, 1, 1).
    pub fn new(sigma: f64, rho: f64, beta: f64) -> Self {
        Lorenz {
            sigma,
            rho,
            beta,
            dt: 0.01,
            steps_per_interval: 10,
            xyz: [1.0, 1.0, 1.0],
        }
    }

    /// The classical chaotic case sigma = 10, rho = 28, beta = 8/3.
    pub fn classical() -> Self {
        Lorenz::new(10.0, 28.0, 8.0 / 3.0)
    }

    /// Names accepted by [`Lorenz::set_param`].
    pub const PARAMS: &'static [&'static str] = &["sigma", "rho", "beta"];

    /// Sets parameter `name` (one of [`Lorenz::PARAMS`]) to `value`.
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<(), String> {
        let fields = [&mut self.sigma, &mut self.rho, &mut self.beta];
        set_named("the Lorenz system", Self::PARAMS, fields, name, value)
    }

    fn rhs(&self, _t: f64, s: &[f64; 3]) -> [f64; 3] {
        let [x, y, z] = *s;
        [
            self.sigma * (y - x),
            x * (self.rho - z) - y,
            x * y - self.beta * z,
        ]
    }
}

/// [`Flow`] for an autonomous three-dimensional system with fields `xyz`
/// (unscaled state), `dt` (RK4 step) and `steps_per_interval`, and a method
/// `rhs(t, &[f64; 3])`: one interval is `steps_per_interval` RK4 steps, the
/// scaled state is `xyz / $scale`.
macro_rules! xyz_rk4_flow {
    ($ty:ty, $scale:expr) => {
        impl Flow for $ty {
            fn dim(&self) -> usize {
                3
            }
            fn state(&self, out: &mut [f64]) {
                for (o, v) in out.iter_mut().zip(self.xyz) {
                    *o = v / $scale;
                }
            }
            fn advance(&mut self) {
                let me = self.clone();
                for _ in 0..self.steps_per_interval {
                    rk4_step(&mut self.xyz, 0.0, self.dt, |t, s| me.rhs(t, s));
                }
            }
            fn interval(&self) -> f64 {
                self.dt * self.steps_per_interval as f64
            }
            fn displace_from(&mut self, reference: &Self, delta: &[f64]) {
                *self = reference.clone();
                for (v, d) in self.xyz.iter_mut().zip(delta) {
                    *v += d * $scale;
                }
            }
        }
    };
}

xyz_rk4_flow!(Lorenz, LORENZ_SCALE);

/// The Rössler system `x' = -y - z`, `y' = x + a y`, `z' = b + z (x - c)`
/// (dimensionless time), RK4 with a fixed step. Scaled state: `(x, y, z) / 10`.
#[derive(Clone, Debug, PartialEq)]
pub struct Rossler {
    /// a (classical 0.2).
    pub a: f64,
    /// b (classical 0.2).
    pub b: f64,
    /// c (classical 5.7).
    pub c: f64,
    /// RK4 step, default 0.01.
    pub dt: f64,
    /// Steps per interval (>= 1), default 100: an interval of 1.
    pub steps_per_interval: usize,
    /// Current state, unscaled; default (1, 1, 1).
    pub xyz: [f64; 3],
}

impl Rossler {
    /// The classical chaotic case a = b = 0.2, c = 5.7 (lambda ~ 0.0714).
    pub fn classical() -> Self {
        Rossler {
            a: 0.2,
            b: 0.2,
            c: 5.7,
            dt: 0.01,
            steps_per_interval: 100,
            xyz: [1.0, 1.0, 1.0],
        }
    }
    fn rhs(&self, _t: f64, s: &[f64; 3]) -> [f64; 3] {
        let [x, y, z] = *s;
        [-y - z, x + self.a * y, self.b + z * (x - self.c)]
    }
}

xyz_rk4_flow!(Rossler, 10.0);

/// A damped, periodically forced oscillator (linear, or Duffing with
/// `cubic != 0`):
///
/// `x'' + 2 zeta omega_n x' + omega_n^2 x + cubic x^3 = accel cos(omega t)`
///
/// RK4 with `steps_per_period` fixed steps per forcing period; one interval
/// is one forcing period `2 pi / omega`, so the samples after each interval
/// are the stroboscopic Poincaré section. Units: x in m, t in s (any
/// consistent units work). Scaled state: `(x / x_scale, x' / (omega_n x_scale))`.
#[derive(Clone, Debug, PartialEq)]
pub struct ForcedOscillator {
    /// Damping ratio zeta, >= 0.
    pub zeta: f64,
    /// Undamped natural frequency omega_n, rad/s, > 0.
    pub omega_n_rad_s: f64,
    /// Cubic stiffness per unit mass, 1/(m^2 s^2); 0 for the linear oscillator.
    pub cubic: f64,
    /// Forcing amplitude per unit mass, m/s^2.
    pub accel_m_s2: f64,
    /// Forcing frequency omega, rad/s, > 0.
    pub omega_rad_s: f64,
    /// RK4 steps per forcing period (>= 1), default 256.
    pub steps_per_period: usize,
    /// Length scale of the scaled state, m, > 0.
    pub x_scale_m: f64,
    /// Displacement, m.
    pub x_m: f64,
    /// Velocity, m/s.
    pub v_m_s: f64,
}

impl ForcedOscillator {
    /// A linear oscillator at rest, 256 steps per period, length scale the
    /// static deflection `accel / omega_n^2` (1 m if that is 0).
    pub fn linear(zeta: f64, omega_n_rad_s: f64, accel_m_s2: f64, omega_rad_s: f64) -> Self {
        let st = (accel_m_s2 / (omega_n_rad_s * omega_n_rad_s)).abs();
        ForcedOscillator {
            zeta,
            omega_n_rad_s,
            cubic: 0.0,
            accel_m_s2,
            omega_rad_s,
            steps_per_period: 256,
            x_scale_m: if st > 0.0 && st.is_finite() { st } else { 1.0 },
            x_m: 0.0,
            v_m_s: 0.0,
        }
    }

    /// Names accepted by [`ForcedOscillator::set_param`].
    pub const PARAMS: &'static [&'static str] = &["zeta", "omega_n", "cubic", "accel", "omega"];

    /// Sets parameter `name` (one of [`ForcedOscillator::PARAMS`]: zeta,
    /// omega_n rad/s, cubic 1/(m^2 s^2), accel m/s^2, omega rad/s).
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<(), String> {
        let fields = [
            &mut self.zeta,
            &mut self.omega_n_rad_s,
            &mut self.cubic,
            &mut self.accel_m_s2,
            &mut self.omega_rad_s,
        ];
        set_named("the forced oscillator", Self::PARAMS, fields, name, value)
    }

    /// The exact largest Lyapunov exponent of the linear oscillator, 1/s:
    /// the largest real part of the eigenvalues of `s^2 + 2 zeta w s + w^2`,
    /// `-zeta w` for `zeta <= 1`, `-w (zeta - sqrt(zeta^2 - 1))` above.
    /// `None` for a Duffing oscillator (`cubic != 0`).
    pub fn closed_form_lambda(&self) -> Option<f64> {
        if self.cubic != 0.0 {
            return None;
        }
        let (z, w) = (self.zeta, self.omega_n_rad_s);
        Some(if z <= 1.0 {
            -z * w
        } else {
            -w * (z - (z * z - 1.0).sqrt())
        })
    }

    fn rhs(&self, t: f64, s: &[f64; 2]) -> [f64; 2] {
        let [x, v] = *s;
        let w = self.omega_n_rad_s;
        [
            v,
            self.accel_m_s2 * (self.omega_rad_s * t).cos()
                - 2.0 * self.zeta * w * v
                - w * w * x
                - self.cubic * x * x * x,
        ]
    }
}

impl Flow for ForcedOscillator {
    fn dim(&self) -> usize {
        2
    }
    fn state(&self, out: &mut [f64]) {
        out[0] = self.x_m / self.x_scale_m;
        out[1] = self.v_m_s / (self.omega_n_rad_s * self.x_scale_m);
    }
    fn advance(&mut self) {
        let n = self.steps_per_period.max(1);
        let dt = self.interval() / n as f64;
        let me = self.clone();
        let mut y = [self.x_m, self.v_m_s];
        // The forcing phase restarts every period: time is k dt within it,
        // so no time variable grows and every period is integrated alike.
        for k in 0..n {
            rk4_step(&mut y, k as f64 * dt, dt, |t, s| me.rhs(t, s));
        }
        [self.x_m, self.v_m_s] = y;
    }
    fn interval(&self) -> f64 {
        2.0 * PI / self.omega_rad_s
    }
    fn displace_from(&mut self, reference: &Self, delta: &[f64]) {
        *self = reference.clone();
        self.x_m += delta[0] * self.x_scale_m;
        self.v_m_s += delta[1] * self.omega_n_rad_s * self.x_scale_m;
    }
}

/// Two uncoupled Stuart-Landau (Hopf) oscillators with frequencies
/// `omega1`, `omega2` (rad per time unit), each attracted to its unit
/// circle: `z' = z (1 - |z|^2) + i omega z`. The attractor is a 2-torus;
/// with `omega2 / omega1` irrational the motion is quasi-periodic, its
/// largest Lyapunov exponent is exactly 0 (the phase directions) and the
/// others are -2. One interval is one period of the first oscillator,
/// `2 pi / omega1`, so the Poincaré samples of the second fill a circle.
/// State `(x1, y1, x2, y2)`, already O(1) (scale 1).
#[derive(Clone, Debug, PartialEq)]
pub struct TwoFrequencyTorus {
    /// First frequency, > 0.
    pub omega1: f64,
    /// Second frequency, > 0.
    pub omega2: f64,
    /// RK4 steps per interval (>= 1), default 200.
    pub steps_per_interval: usize,
    /// Current state.
    pub state: [f64; 4],
}

impl TwoFrequencyTorus {
    /// Frequencies 1 and the golden ratio, starting off the torus at
    /// (0.5, 0, 0, 1.5).
    pub fn golden() -> Self {
        TwoFrequencyTorus {
            omega1: 1.0,
            omega2: (1.0 + 5f64.sqrt()) / 2.0,
            steps_per_interval: 200,
            state: [0.5, 0.0, 0.0, 1.5],
        }
    }
    fn rhs(&self, _t: f64, s: &[f64; 4]) -> [f64; 4] {
        let hopf = |x: f64, y: f64, w: f64| {
            let g = 1.0 - x * x - y * y;
            (x * g - w * y, y * g + w * x)
        };
        let (a, b) = hopf(s[0], s[1], self.omega1);
        let (c, d) = hopf(s[2], s[3], self.omega2);
        [a, b, c, d]
    }
}

impl Flow for TwoFrequencyTorus {
    fn dim(&self) -> usize {
        4
    }
    fn state(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.state);
    }
    fn advance(&mut self) {
        let n = self.steps_per_interval.max(1);
        let dt = self.interval() / n as f64;
        let me = self.clone();
        for _ in 0..n {
            rk4_step(&mut self.state, 0.0, dt, |t, s| me.rhs(t, s));
        }
    }
    fn interval(&self) -> f64 {
        2.0 * PI / self.omega1
    }
    fn displace_from(&mut self, reference: &Self, delta: &[f64]) {
        *self = reference.clone();
        for (v, d) in self.state.iter_mut().zip(delta) {
            *v += d;
        }
    }
}

/// The logistic map `x -> r x (1 - x)` as a flow: one interval is one
/// iteration (interval 1). Period 2 at r = 3.2 (lambda = -0.9163 per
/// iteration, from the cycle's multiplier), chaotic at r = 4 (lambda = ln 2).
#[derive(Clone, Debug, PartialEq)]
pub struct LogisticMap {
    /// r, 0 ..= 4.
    pub r: f64,
    /// Current x, 0 ..= 1; default 0.3.
    pub x: f64,
}

impl LogisticMap {
    /// The map at `r` from x = 0.3.
    pub fn new(r: f64) -> Self {
        LogisticMap { r, x: 0.3 }
    }
}

impl Flow for LogisticMap {
    fn dim(&self) -> usize {
        1
    }
    fn state(&self, out: &mut [f64]) {
        out[0] = self.x;
    }
    fn advance(&mut self) {
        self.x = self.r * self.x * (1.0 - self.x);
    }
    fn interval(&self) -> f64 {
        1.0
    }
    fn displace_from(&mut self, reference: &Self, delta: &[f64]) {
        *self = reference.clone();
        self.x += delta[0];
    }
}
