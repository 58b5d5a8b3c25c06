//! Jerk-limited rest-to-rest move (double-S, 7 segments), closed form.
//!
//! A [`Ramp`] moves a distance `h >= 0` (metres) from rest to rest under a
//! velocity limit `v_max`, an acceleration limit `a_max` and a jerk limit
//! `j_max`, in the shortest time those limits allow (Biagiotti and
//! Melchiorri, *Trajectory Planning for Automatic Machines and Robots*,
//! 2008, sec. 3.4, with `v0 = v1 = 0`). [`Ramp::at`] gives position (m,
//! `0..=h`), velocity (m/s) and acceleration (m/s^2) at a time;
//! [`Ramp::fraction`] the position normalised to `0..=1`, which is what the
//! supervisor scales each axis' move with.
//!
//! The profile is symmetric: an acceleration phase of length `Ta` (jerk
//! `+j` for `Tj`, constant acceleration `a_lim = j Tj` for `Ta - 2 Tj`, jerk
//! `-j` for `Tj`), a cruise at `v_lim = a_lim (Ta - Tj)` for `Tv`, and the
//! mirrored deceleration phase; `T = 2 Ta + Tv`. Three regimes, with
//! `Tj* = a_max / j_max`:
//!
//! ```text
//! v_max reached:  Tj = Tj*, Ta = Tj + v_max/a_max   if v_max j_max >= a_max^2
//!                 Tj = sqrt(v_max/j_max), Ta = 2 Tj  otherwise
//!                 and h >= v_max Ta:        Tv = h/v_max - Ta,   T = h/v_max + Ta
//! only a_max:     h < v_max Ta, h >= 2 a_max^3/j_max^2:
//!                 Tj = Tj*, Ta = (Tj + sqrt(Tj^2 + 4 h/a_max)) / 2,  Tv = 0, T = 2 Ta
//! neither:        Tj = cbrt(h / (2 j_max)), Ta = 2 Tj,  Tv = 0, T = 4 Tj
//! ```
//!
//! Pure and allocation-free; no input makes it panic. A zero distance gives
//! a zero duration. A distance that is not `> 0`, or a limit that is not
//! finite and `> 0`, gives a zero-duration ramp too (a step: the controller's
//! [`validate`](crate::validate) rejects such limits before any ramp is
//! built).

/// A jerk-limited rest-to-rest move of `distance_m`, see the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    h: f64,
    j: f64,
    tj: f64,
    ta: f64,
    tv: f64,
    t: f64,
    a_lim: f64,
    v_lim: f64,
}

impl Ramp {
    /// The zero ramp: no distance, zero duration.
    pub const ZERO: Self = Self {
        h: 0.0,
        j: 0.0,
        tj: 0.0,
        ta: 0.0,
        tv: 0.0,
        t: 0.0,
        a_lim: 0.0,
        v_lim: 0.0,
    };

    /// The time-optimal profile for `distance_m` (m, `>= 0`) under the
    /// limits `v_max_m_s` (m/s), `a_max_m_s2` (m/s^2) and `j_max_m_s3`
    /// (m/s^3), all `> 0`. See the module docs for invalid inputs.
    pub fn new(distance_m: f64, v_max_m_s: f64, a_max_m_s2: f64, j_max_m_s3: f64) -> Self {
        let (h, v, a, j) = (distance_m, v_max_m_s, a_max_m_s2, j_max_m_s3);
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(h > 0.0 && ok(v) && ok(a) && ok(j)) {
            return Self::still(if h > 0.0 { h } else { 0.0 });
        }
        // Acceleration phase that just reaches v_max.
        let (mut tj, mut ta) = if v * j >= a * a {
            (a / j, a / j + v / a)
        } else {
            let tj = libm::sqrt(v / j);
            (tj, 2.0 * tj)
        };
        let mut tv = h / v - ta;
        if tv <= 0.0 {
            tv = 0.0;
            tj = a / j;
            if h >= 2.0 * a * tj * tj {
                ta = 0.5 * (tj + libm::sqrt(tj * tj + 4.0 * h / a));
            } else {
                tj = libm::cbrt(h / (2.0 * j));
                ta = 2.0 * tj;
            }
        }
        let a_lim = j * tj;
        let r = Self {
            h,
            j,
            tj,
            ta,
            tv,
            t: 2.0 * ta + tv,
            a_lim,
            v_lim: a_lim * (ta - tj),
        };
        if r.t.is_finite() {
            r
        } else {
            // Limits so small against the distance that the move would
            // never end (finite inputs overflowing): do not move at all.
            Self::still(0.0)
        }
    }

    /// A ramp of zero duration (already at its end).
    fn still(h: f64) -> Self {
        Self {
            h: if h.is_finite() { h } else { 0.0 },
            ..Self::ZERO
        }
    }

    /// Distance, m.
    pub fn distance_m(&self) -> f64 {
        self.h
    }

    /// Total duration `T = 2 Ta + Tv`, s (0 for a zero distance).
    pub fn duration_s(&self) -> f64 {
        self.t
    }

    /// Length of each jerk segment `Tj`, s.
    pub fn jerk_time_s(&self) -> f64 {
        self.tj
    }

    /// Length of the acceleration phase `Ta` (and of the deceleration
    /// phase), s.
    pub fn accel_time_s(&self) -> f64 {
        self.ta
    }

    /// Length of the constant-velocity phase `Tv`, s (0 when `v_max` is
    /// not reached).
    pub fn cruise_time_s(&self) -> f64 {
        self.tv
    }

    /// Peak velocity `v_lim <= v_max`, m/s.
    pub fn peak_velocity_m_s(&self) -> f64 {
        self.v_lim
    }

    /// Peak acceleration `a_lim <= a_max`, m/s^2.
    pub fn peak_accel_m_s2(&self) -> f64 {
        self.a_lim
    }

    /// The acceleration phase (from rest) at `0 <= t <= Ta`: (s, v, a).
    fn accel_phase(&self, t: f64) -> (f64, f64, f64) {
        let (j, tj, ta, al, vl) = (self.j, self.tj, self.ta, self.a_lim, self.v_lim);
        if t < tj {
            (j * t * t * t / 6.0, 0.5 * j * t * t, j * t)
        } else if t < ta - tj {
            (
                al / 6.0 * (3.0 * t * t - 3.0 * tj * t + tj * tj),
                al * (t - 0.5 * tj),
                al,
            )
        } else {
            let u = ta - t;
            (
                0.5 * vl * ta - vl * u + j * u * u * u / 6.0,
                vl - 0.5 * j * u * u,
                j * u,
            )
        }
    }

    /// Position (m, `0..=distance`), velocity (m/s) and acceleration
    /// (m/s^2) at `t_s` seconds after the start. Before the start (or for a
    /// NaN time) the start state `(0, 0, 0)`; from `duration_s()` on exactly
    /// the end state `(distance, 0, 0)`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        let t = t_s;
        if t >= self.t {
            return (self.h, 0.0, 0.0);
        }
        if t.is_nan() || t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (s, v, a) = if t < self.ta {
            self.accel_phase(t)
        } else if t < self.ta + self.tv {
            (
                0.5 * self.v_lim * self.ta + self.v_lim * (t - self.ta),
                self.v_lim,
                0.0,
            )
        } else {
            let (s, v, a) = self.accel_phase(self.t - t);
            (self.h - s, v, -a)
        };
        (s.max(0.0).min(self.h), v, a)
    }

    /// Position normalised to the distance, `0..=1`, at `t_s`: exactly 0
    /// at and before the start and exactly 1 from `duration_s()` on (also
    /// for a zero distance).
    pub fn fraction(&self, t_s: f64) -> f64 {
        if t_s >= self.t {
            return 1.0;
        }
        if self.h <= 0.0 {
            return 0.0;
        }
        (self.at(t_s).0 / self.h).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        libm::fabs(a - b) <= tol
    }

    /// Segment boundaries of a ramp.
    fn boundaries(r: &Ramp) -> [f64; 7] {
        let (tj, ta, tv, t) = (r.tj, r.ta, r.tv, r.t);
        [tj, ta - tj, ta, ta + tv, ta + tv + tj, t - tj, t]
    }

    #[test]
    fn duration_closed_forms_of_the_three_regimes() {
        // v_max and a_max reached: Tj = a/j = 0.2, Ta = Tj + v/a = 0.7,
        // T = h/v + Ta = 1.7.
        let r = Ramp::new(1.0, 1.0, 2.0, 10.0);
        assert!(close(r.jerk_time_s(), 0.2, 1e-15));
        assert!(close(r.accel_time_s(), 0.7, 1e-15));
        assert!(close(r.cruise_time_s(), 0.3, 1e-14));
        assert!(close(r.duration_s(), 1.7, 1e-14));
        assert!(close(r.peak_velocity_m_s(), 1.0, 1e-15));
        assert!(close(r.peak_accel_m_s2(), 2.0, 1e-15));
        // v_max reached, a_max not (v j < a^2): Tj = sqrt(v/j) = 0.1,
        // Ta = 0.2, T = h/v + Ta = 10.2, peak acceleration sqrt(v j) = 1.
        let r = Ramp::new(1.0, 0.1, 2.0, 10.0);
        assert!(close(r.jerk_time_s(), 0.1, 1e-15));
        assert!(close(r.duration_s(), 10.2, 1e-13));
        assert!(close(r.peak_accel_m_s2(), 1.0, 1e-15));
        assert!(close(r.peak_velocity_m_s(), 0.1, 1e-15));
        // a_max reached, v_max not: h = 0.5 < v Ta = 0.7 and
        // h >= 2 a^3 / j^2 = 0.16: Ta = (Tj + sqrt(Tj^2 + 4 h / a)) / 2.
        let r = Ramp::new(0.5, 1.0, 2.0, 10.0);
        let ta = 0.5 * (0.2 + libm::sqrt(0.04 + 1.0));
        assert_eq!(r.cruise_time_s(), 0.0);
        assert!(close(r.duration_s(), 2.0 * ta, 1e-15));
        assert!(close(r.peak_accel_m_s2(), 2.0, 1e-15));
        // h = v_lim Ta (rest to rest, symmetric).
        assert!(close(r.peak_velocity_m_s() * ta, 0.5, 1e-15));
        // Neither: h = 0.1 < 0.16: Tj = cbrt(h / (2 j)), T = 4 Tj.
        let r = Ramp::new(0.1, 1.0, 2.0, 10.0);
        let tj = libm::cbrt(0.1 / 20.0);
        assert!(close(r.duration_s(), 4.0 * tj, 1e-15));
        assert!(close(r.peak_accel_m_s2(), 10.0 * tj, 1e-14));
        assert!(r.peak_accel_m_s2() < 2.0 && r.peak_velocity_m_s() < 1.0);
        // The regime borders are continuous in the duration.
        let e = 1e-9;
        let d = |h: f64| Ramp::new(h, 1.0, 2.0, 10.0).duration_s();
        assert!(close(d(0.16 - e), d(0.16 + e), 1e-7));
        assert!(close(d(0.7 - e), d(0.7 + e), 1e-7));
        // The controller's default limits on the seed rig's 0.125 mm lift:
        // a_max reached, v_max not, about 0.13 s.
        let r = Ramp::new(0.125e-3, 2e-3, 0.05, 2.0);
        let ta = 0.5 * (0.025 + libm::sqrt(0.025 * 0.025 + 4.0 * 0.125e-3 / 0.05));
        assert!(close(r.duration_s(), 2.0 * ta, 1e-15));
        assert!(close(r.duration_s(), 0.128, 1e-3), "{}", r.duration_s());
    }

    /// A deterministic spread of distances and limits over the regimes.
    fn cases() -> impl Iterator<Item = Ramp> {
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut u = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..300).map(move |_| {
            let h = libm::pow(10.0, -6.0 + 6.0 * u());
            let v = libm::pow(10.0, -4.0 + 4.0 * u());
            let a = libm::pow(10.0, -3.0 + 5.0 * u());
            let j = libm::pow(10.0, -1.0 + 6.0 * u());
            Ramp::new(h, v, a, j)
        })
    }

    #[test]
    fn limits_are_never_exceeded_and_the_move_is_monotone() {
        let mut regimes = [0; 3];
        for r in cases() {
            let (h, t) = (r.h, r.t);
            let (v_max, a_max) = (r.v_lim, r.a_lim);
            regimes[if r.tv > 0.0 {
                0
            } else if r.ta > 2.0 * r.tj * (1.0 + 1e-12) {
                1
            } else {
                2
            }] += 1;
            let n = 4000;
            let mut prev = r.at(0.0);
            for i in 1..=n {
                let ti = t * i as f64 / n as f64;
                let (s, v, a) = r.at(ti);
                assert!(s >= prev.0 && s <= h, "{r:?} t {ti}: s {s}");
                assert!(
                    v >= 0.0 && v <= v_max * (1.0 + 1e-12),
                    "{r:?} t {ti}: v {v}"
                );
                assert!(
                    libm::fabs(a) <= a_max * (1.0 + 1e-12),
                    "{r:?} t {ti}: a {a}"
                );
                let jerk = (a - prev.2) / (t / n as f64);
                assert!(
                    libm::fabs(jerk) <= r.j * (1.0 + 1e-6),
                    "{r:?} t {ti}: j {jerk}"
                );
                prev = (s, v, a);
            }
        }
        // The peak values are themselves within the requested limits.
        for (r, (v, a, j)) in [
            (Ramp::new(1.0, 1.0, 2.0, 10.0), (1.0, 2.0, 10.0)),
            (Ramp::new(1.0, 0.1, 2.0, 10.0), (0.1, 2.0, 10.0)),
            (Ramp::new(0.5, 1.0, 2.0, 10.0), (1.0, 2.0, 10.0)),
            (Ramp::new(0.1, 1.0, 2.0, 10.0), (1.0, 2.0, 10.0)),
        ] {
            assert!(r.v_lim <= v * (1.0 + 1e-15) && r.a_lim <= a * (1.0 + 1e-15));
            assert_eq!(r.j, j);
        }
        assert!(regimes.iter().all(|&c| c > 10), "{regimes:?}");
    }

    #[test]
    fn position_velocity_and_acceleration_are_continuous_at_segment_boundaries() {
        for r in cases() {
            let eps = 1e-9 * r.t;
            for b in boundaries(&r) {
                let (s0, v0, a0) = r.at(b - eps);
                let (s1, v1, a1) = r.at(b + eps);
                // Changes over 2 eps bounded by the limits (1 % for the
                // rounding of t near the boundary), plus rounding.
                let ds = 2.02 * eps * r.v_lim + 1e-12 * r.h;
                let dv = 2.02 * eps * r.a_lim + 1e-12 * r.v_lim;
                let da = 2.02 * eps * r.j + 1e-9 * r.a_lim;
                assert!(libm::fabs(s1 - s0) <= ds, "{r:?} at {b}: s {s0} {s1}");
                assert!(libm::fabs(v1 - v0) <= dv, "{r:?} at {b}: v {v0} {v1}");
                assert!(libm::fabs(a1 - a0) <= da, "{r:?} at {b}: a {a0} {a1}");
            }
        }
    }

    #[test]
    fn velocity_and_acceleration_integrate_to_position_and_velocity() {
        // Independent of the closed forms' algebra: trapezoidal integration.
        let r = Ramp::new(1.0, 1.0, 2.0, 10.0);
        let n = 200_000;
        let dt = r.t / n as f64;
        let (mut s, mut v) = (0.0, 0.0);
        let mut prev = r.at(0.0);
        for i in 1..=n {
            let cur = r.at(i as f64 * dt);
            s += 0.5 * (prev.1 + cur.1) * dt;
            v += 0.5 * (prev.2 + cur.2) * dt;
            assert!(close(v, cur.1, 1e-6), "v at {}", i as f64 * dt);
            assert!(close(s, cur.0, 1e-6), "s at {}", i as f64 * dt);
            prev = cur;
        }
        assert!(close(s, 1.0, 1e-8) && close(v, 0.0, 1e-8));
    }

    #[test]
    fn end_state_is_exactly_the_target_and_the_profile_symmetric() {
        for r in cases() {
            assert_eq!(r.at(r.t), (r.h, 0.0, 0.0));
            assert_eq!(r.at(r.t + 1.0), (r.h, 0.0, 0.0));
            assert_eq!(r.at(0.0), (0.0, 0.0, 0.0));
            assert_eq!(r.at(-1.0), (0.0, 0.0, 0.0));
            assert_eq!(r.fraction(r.t), 1.0);
            assert_eq!(r.fraction(0.0), 0.0);
            for i in 1..10 {
                let t = r.t * i as f64 / 10.0;
                let (s0, v0, a0) = r.at(t);
                let (s1, v1, a1) = r.at(r.t - t);
                assert!(close(s0 + s1, r.h, 1e-12 * r.h), "{r:?}");
                assert!(close(v0, v1, 1e-9 * r.v_lim) && close(a0, -a1, 1e-9 * r.a_lim));
            }
        }
    }

    #[test]
    fn zero_distance_and_invalid_inputs_give_a_zero_ramp_without_panic() {
        let r = Ramp::new(0.0, 1.0, 1.0, 1.0);
        assert_eq!(r.duration_s(), 0.0);
        assert_eq!(r.at(0.0), (0.0, 0.0, 0.0));
        assert_eq!(r.fraction(0.0), 1.0);
        let odd = [
            0.0,
            -1.0,
            1e-300,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
        ];
        for h in odd {
            for v in odd {
                for a in odd {
                    for j in odd {
                        let r = Ramp::new(h, v, a, j);
                        let d = r.duration_s();
                        assert!(d.is_finite() && d >= 0.0, "{h} {v} {a} {j}: {d}");
                        for t in [-1.0, 0.0, 0.3 * d, 0.5 * d, 0.9 * d, d, 1e300] {
                            let (s, _, _) = r.at(t);
                            let f = r.fraction(t);
                            assert!(!s.is_nan() && (0.0..=1.0).contains(&f), "{r:?} {t}");
                        }
                        assert!(!r.at(f64::NAN).0.is_nan());
                    }
                }
            }
        }
    }
}
