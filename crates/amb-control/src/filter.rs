//! Measurement filters: second-order notch and low-pass, first-order
//! lead-lag; designed in `f64` as analog prototypes, discretised by the
//! bilinear transform pre-warped at the filter's characteristic frequency,
//! realised in the topology-preserving (trapezoidal-integrator) state
//! variable form in the controller's float type.
//!
//! # Why not direct form
//!
//! A direct-form biquad keeps `a1 = -2 + O((w T)^2)` and
//! `a2 = 1 - O(w T)`: at 1 Hz and 10 kHz sampling `(w T)^2 = 4e-7`, which is
//! about one `f32` ulp of 2 (2.4e-7), so in `f32` the pole frequency is
//! lost to rounding (and the poles can leave the unit circle). The state
//! variable form (Zavalishin, *The Art of VA Filter Design*, 2018, ch. 3
//! and 4; trapezoidal integrators) stores `g = tan(w T / 2)` directly:
//! the pole frequency has the relative precision of `g` itself (one ulp,
//! 6e-8 in `f32`); the damping is set by `b1 = 1 - a1 ~ g k`, which is
//! stored as such (not `a1 ~ 1`, whose rounding would shift the damping of
//! a 1 Hz, zeta 0.05 section by 2e-3), so it too has one ulp of relative
//! precision.
//! In exact arithmetic the two forms have the same transfer function: the
//! analog prototype with `s -> (w / g) (z - 1)/(z + 1)`.
//!
//! Second order, input `x`, states `s1` (band), `s2` (low), coefficients
//! `a1 = 1 / (1 + g (g + k))`, `b1 = 1 - a1 = g (g + k) a1`, `a2 = g a1`,
//! `a3 = g a2`, `k = 2 zeta`:
//!
//! ```text
//! v3 = x - s2;  v1 = (s1 - b1 s1) + a2 v3;  v2 = s2 + a2 s1 + a3 v3
//! s1 <- 2 v1 - s1;  s2 <- 2 v2 - s2;  y = m0 x + m1 v1 + m2 v2
//! notch:    m0 = 1, m1 = -(1 - depth) k, m2 = 0
//! low-pass: m0 = 0, m1 = 0,              m2 = 1
//! ```
//!
//! First order (lead-lag `(1 + s/wz)/(1 + s/wp)` = `(wp/wz) x + (1 - wp/wz)
//! LP(x)`, `LP = wp / (s + wp)`), with `G = wp tan(w0 T / 2) / w0` for the
//! pre-warping frequency `w0`, `c = G / (1 + G)`:
//!
//! ```text
//! v = c (x - s);  lp = v + s;  s <- lp + v;  y = m0 x + m2 lp,  m0 = wp/wz, m2 = 1 - wp/wz
//! ```
//!
//! [`BiquadOf::response`] and [`BiquadOf::poles_radius`] are computed from
//! the coefficients as stored in `R` (widened to `f64`), so for `f32` they
//! describe the filter that actually runs, rounding of its coefficients
//! included.
use crate::real::Real;
use core::f64::consts::PI;

/// A filter section in the measurement path (before the PID), designed as
/// the analog prototype below and discretised by the bilinear transform
/// pre-warped at its characteristic frequency, so the discrete filter has
/// exactly the prototype's response there (the notch's null lands on the
/// mode, the lead-lag's phase peak on its centre).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    /// First-order lead-lag `(1 + s/wz) / (1 + s/wp)`, `wz = 2 pi zero_hz`,
    /// `wp = 2 pi pole_hz`: unity gain at DC, `pole_hz / zero_hz` at high
    /// frequency; phase lead when `zero_hz < pole_hz` (lag otherwise), at
    /// most `asin((fp - fz)/(fp + fz))` at the geometric mean
    /// `sqrt(zero_hz pole_hz)`, where the bilinear transform is pre-warped
    /// (the discrete filter has exactly the prototype's gain and phase
    /// there).
    LeadLag {
        /// Zero, Hz; 1 ..< Nyquist.
        zero_hz: f64,
        /// Pole, Hz; 1 ..< Nyquist, and `sqrt(zero_hz pole_hz)` below
        /// Nyquist (both are).
        pole_hz: f64,
    },
}

impl Filter {
    /// The frequency the bilinear transform is pre-warped at, Hz (`None`
    /// for [`Filter::None`]).
    pub fn prewarp_hz(&self) -> Option<f64> {
        match *self {
            Filter::None => None,
            Filter::Notch { freq_hz, .. } | Filter::LowPass2 { freq_hz, .. } => Some(freq_hz),
            Filter::LeadLag { zero_hz, pole_hz } => Some(libm::sqrt(zero_hz * pole_hz)),
        }
    }
}

/// How a section is realised (coefficients in `R`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
enum Form<R: Real> {
    #[default]
    Pass,
    /// Second-order state-variable form.
    Svf(Svf<R>),
    /// First-order (trapezoidal one-pole) form.
    OnePole { c: R, m0: R, m2: R },
}

/// The coefficients of the second-order state-variable form: the
/// integrator gains `b1` (`1 - a1`), `a2`, `a3` and the output mix `m0`
/// (input), `m1` (band), `m2` (low).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Svf<R: Real> {
    b1: R,
    a2: R,
    a3: R,
    m0: R,
    m1: R,
    m2: R,
}

/// A discrete filter section in float type `R` (see the module docs for the
/// realisation). Use it as [`Biquad`] (`f64`) or `Biquad<f32>`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BiquadOf<R: Real> {
    form: Form<R>,
    s: [R; 2],
}

/// A discrete filter section; `Biquad` is the `f64` one, `Biquad<f32>` the
/// firmware one.
pub type Biquad<R = f64> = BiquadOf<R>;

/// 2x2 state-space `(A, B, C, D)` of a section, in `f64`.
type StateSpace = ([[f64; 2]; 2], [f64; 2], [f64; 2], f64);

impl BiquadOf<f64> {
    /// The `f64` section of `f` for sampling period `period_s` (see
    /// [`BiquadOf::build`]; `Biquad::<f32>::build` for single precision).
    pub fn new(f: &Filter, period_s: f64) -> Self {
        Self::build(f, period_s)
    }
}

impl<R: Real> BiquadOf<R> {
    /// Discretise `f` for sampling period `period_s` (bilinear transform
    /// pre-warped at the filter's frequency). Coefficients are computed in
    /// `f64` and rounded to `R` once. Parameters are assumed validated
    /// ([`crate::validate`]); a frequency at or above Nyquist gives a
    /// non-finite design (not a panic).
    pub fn build(f: &Filter, period_s: f64) -> Self {
        let r = R::from_f64;
        let form = match *f {
            Filter::None => Form::Pass,
            Filter::Notch {
                freq_hz,
                damping,
                depth,
            } => {
                let (b1, a2, a3, k) = svf(freq_hz, damping, period_s);
                Form::Svf(Svf {
                    b1: r(b1),
                    a2: r(a2),
                    a3: r(a3),
                    m0: R::ONE,
                    m1: r(-(1.0 - depth) * k),
                    m2: R::ZERO,
                })
            }
            Filter::LowPass2 { freq_hz, damping } => {
                let (b1, a2, a3, _) = svf(freq_hz, damping, period_s);
                Form::Svf(Svf {
                    b1: r(b1),
                    a2: r(a2),
                    a3: r(a3),
                    m0: R::ZERO,
                    m1: R::ZERO,
                    m2: R::ONE,
                })
            }
            Filter::LeadLag { zero_hz, pole_hz } => {
                let (wz, wp) = (2.0 * PI * zero_hz, 2.0 * PI * pole_hz);
                let w0 = libm::sqrt(wz * wp);
                let g = wp * libm::tan(0.5 * w0 * period_s) / w0;
                let ratio = wp / wz;
                Form::OnePole {
                    c: r(g / (1.0 + g)),
                    m0: r(ratio),
                    m2: r(1.0 - ratio),
                }
            }
        };
        Self {
            form,
            s: [R::ZERO; 2],
        }
    }

    /// Start from steady state at input `x` (no transient on the first
    /// sample): every section has unit DC gain, its low-pass state is `x`.
    pub fn prime(&mut self, x: R) {
        self.s = match self.form {
            Form::Pass => [R::ZERO; 2],
            Form::Svf(_) => [R::ZERO, x],
            Form::OnePole { .. } => [x, R::ZERO],
        };
    }

    /// Clear the state.
    pub fn clear(&mut self) {
        self.s = [R::ZERO; 2];
    }

    /// One sample.
    #[inline]
    pub fn update(&mut self, x: R) -> R {
        match self.form {
            Form::Pass => x,
            Form::Svf(Svf {
                b1,
                a2,
                a3,
                m0,
                m1,
                m2,
            }) => {
                let [s1, s2] = self.s;
                let v3 = x - s2;
                let v1 = (s1 - b1 * s1) + a2 * v3;
                let v2 = s2 + a2 * s1 + a3 * v3;
                self.s = [v1 + v1 - s1, v2 + v2 - s2];
                m0 * x + m1 * v1 + m2 * v2
            }
            Form::OnePole { c, m0, m2 } => {
                let s = self.s[0];
                let v = c * (x - s);
                let lp = v + s;
                self.s[0] = lp + v;
                m0 * x + m2 * lp
            }
        }
    }

    /// Whether this is a pass-through slot.
    pub fn is_pass(&self) -> bool {
        self.form == Form::Pass
    }

    /// The section as state space `x' = A x + B u`, `y = C x + D u`, from the
    /// coefficients as stored in `R` (widened exactly to `f64`).
    fn state_space(&self) -> StateSpace {
        match self.form {
            Form::Pass => ([[0.0; 2]; 2], [0.0; 2], [0.0; 2], 1.0),
            Form::Svf(c) => {
                let [b1, a2, a3, m0, m1, m2] =
                    [c.b1, c.a2, c.a3, c.m0, c.m1, c.m2].map(|v| v.to_f64());
                let a1 = 1.0 - b1;
                (
                    [[1.0 - 2.0 * b1, -2.0 * a2], [2.0 * a2, 1.0 - 2.0 * a3]],
                    [2.0 * a2, 2.0 * a3],
                    [m1 * a1 + m2 * a2, m2 * (1.0 - a3) - m1 * a2],
                    m0 + m1 * a2 + m2 * a3,
                )
            }
            Form::OnePole { c, m0, m2 } => {
                let (c, m0, m2) = (c.to_f64(), m0.to_f64(), m2.to_f64());
                (
                    [[1.0 - 2.0 * c, 0.0], [0.0, 0.0]],
                    [2.0 * c, 0.0],
                    [m2 * (1.0 - c), 0.0],
                    m0 + m2 * c,
                )
            }
        }
    }

    /// Frequency response at `freq_hz` as (magnitude, phase in rad, in
    /// `-pi..=pi`), of the filter as realised in `R`.
    pub fn response(&self, freq_hz: f64, period_s: f64) -> (f64, f64) {
        let (a, b, c, d) = self.state_space();
        let th = 2.0 * PI * freq_hz * period_s;
        let z = (libm::cos(th), libm::sin(th));
        // H = D + C (z I - A)^-1 B, complex 2x2.
        let m = [
            [(z.0 - a[0][0], z.1), (-a[0][1], 0.0)],
            [(-a[1][0], 0.0), (z.0 - a[1][1], z.1)],
        ];
        let det = csub(cmul(m[0][0], m[1][1]), cmul(m[0][1], m[1][0]));
        // adj(M) B
        let x0 = csub(cscale(m[1][1], b[0]), cscale(m[0][1], b[1]));
        let x1 = csub(cscale(m[0][0], b[1]), cscale(m[1][0], b[0]));
        let num = cadd(cscale(x0, c[0]), cscale(x1, c[1]));
        let q = cdiv(num, det);
        let h = (q.0 + d, q.1);
        (libm::sqrt(h.0 * h.0 + h.1 * h.1), libm::atan2(h.1, h.0))
    }

    /// Largest pole radius of the section as realised in `R` (< 1:
    /// stable; 0 for a pass-through).
    pub fn poles_radius(&self) -> f64 {
        let (a, _, _, _) = self.state_space();
        // z^2 - tr z + det
        let tr = a[0][0] + a[1][1];
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let disc = tr * tr - 4.0 * det;
        if disc >= 0.0 {
            let r = libm::sqrt(disc);
            libm::fabs(0.5 * (tr + r)).max(libm::fabs(0.5 * (tr - r)))
        } else {
            libm::sqrt(det)
        }
    }
}

/// `(b1, a2, a3, k)` of the second-order state-variable form.
fn svf(freq_hz: f64, damping: f64, period_s: f64) -> (f64, f64, f64, f64) {
    let g = libm::tan(PI * freq_hz * period_s);
    let k = 2.0 * damping;
    let a1 = 1.0 / (1.0 + g * (g + k));
    let a2 = g * a1;
    (g * (g + k) * a1, a2, g * a2, k)
}

type C = (f64, f64);
fn cadd(a: C, b: C) -> C {
    (a.0 + b.0, a.1 + b.1)
}
fn csub(a: C, b: C) -> C {
    (a.0 - b.0, a.1 - b.1)
}
fn cmul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}
fn cscale(a: C, k: f64) -> C {
    (a.0 * k, a.1 * k)
}
fn cdiv(a: C, b: C) -> C {
    let n = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / n, (a.1 * b.0 - a.0 * b.1) / n)
}
