//! Time-optimal jerk-limited trajectories, written by hand.
//!
//! # Problem
//! One axis: position `p`, velocity `v`, acceleration `a`, jerk `j`, with
//! `|v| <= v_max`, `|a| <= a_max`, `|j| <= j_max`; from a start state to a
//! target state. The target must be *admissible*: within the limits and
//! reachable from `a = 0` without leaving `[-v_max, v_max]` (`|v - a|a|/(2
//! j_max)| <= v_max`). The start may be anything finite: a start outside
//! the limits (beyond `v_max` or `a_max`, or one whose acceleration cannot
//! be braked to zero before crossing `v_max`) is first brought back inside
//! by a braking phase of at most two segments, with the conditions and
//! times Ruckig uses (Berscheid & Kroeger 2021, "Jerk-limited real-time
//! trajectory generation with arbitrary target states"); the limits hold
//! from the end of that phase on.
//!
//! Every problem is solved in units where `a_max` and `j_max` are near 1
//! (time and length units that are powers of two, so scaling is exact):
//! the tolerances are relative, and tiny or huge limits (a `v_max` of
//! 1e300) plan like ordinary ones.
//!
//! # Method (one axis, minimum time)
//! By Pontryagin's principle the optimal jerk is bang-bang (`+-j_max`)
//! except on constraint arcs (`|a| = a_max` plateaus, `|v| = v_max`
//! cruises). We enumerate every profile of the two families that contain
//! the optimum for admissible states and keep the fastest that satisfies
//! all limits:
//! - **bang-bang `s, -s, s`** with optional plateaus (`s = +-1`): the last
//!   switch happens at acceleration `a_q`; the part before it is the
//!   second-order bang-bang transfer (pattern `s, -s`, forced) from `(v0, a0)`
//!   to `(v_m, a_q)`, where `v_m` follows from the final ramp to `(v1, a1)`.
//!   The position then depends on one scalar (`a_q`, or the length of the
//!   plateau at `a_q = -s a_max`), whose roots are found by scanning and
//!   Illinois refinement;
//! - **cruise at `+-v_max`**: second-order transfers `(v0, a0) -> (+-v_max,
//!   0)` and `(+-v_max, 0) -> (v1, a1)` (both patterns each) joined by a
//!   cruise whose length follows in closed form.
//!
//! Rest-to-rest the result equals the closed-form double-S minimum time
//! (tested against an independent closed form); on random problems with
//! starts inside the limits it equals Ruckig's (tests/ruckig.rs). The root
//! scans are numerical: a root missed by the scan or refined only to about
//! 1e-9 is possible (see "Limits of this planner").
//!
//! # Synchronisation
//! The valid profiles of those families are the axis's *time-extremal*
//! profiles: their durations bound the intervals of durations the axis can
//! take. Between two neighbouring ones (and above the last), the time-fixed
//! problem is solved at the midpoint: where it has no solution, the
//! interval is *blocked* (e.g. with a non-zero target velocity: just slower
//! than the fastest pass, an axis would have to turn back and pass again).
//! The synchronised duration is the smallest of the axes' minimum times and
//! blocked-interval ends that is at least every minimum and in no blocked
//! interval (as Ruckig synchronises).
//!
//! The time-fixed problem (a given duration) is solved with, in order:
//! waiting at rest before or after the optimum (start or target at rest);
//! the four-switch profiles `s, -s, s, -s` (two durations fixed by the end
//! acceleration and the duration, the end velocity linear in a third, the
//! fourth a root of the end-position error); the cruise family
//! (second-order transfers to `(v_c, 0)` and from it, every pattern, a
//! cruise for the time left; `v_c` a root of the end-position error,
//! scanned from the largest useful cruise velocity down to 1e-16 of it, so
//! tiny moves beside long ones are found); and the coast family (a plateau
//! at a reduced acceleration `a_c` between a transfer and a single ramp, at
//! the tail or the head; `a_c` a root of the end-position error, the
//! plateau's length a root of the duration error).
//!
//! Root scans see sign changes between samples, domain edges, and humps
//! (two roots between samples where the function comes near zero without
//! crossing it: a golden-section search for its extremum).
//!
//! A start still beyond `v_max` after braking comes back during the first
//! ramp and plateau (Ruckig's rule), on its own side and never beyond the
//! braked velocity. An end is accepted within 1e-9 (relative to one unit
//! plus the value) plus the rounding floor of a plan that long
//! ([`rounding_floor`]).
//!
//! # Limits of this planner
//! The root scans are numerical, so a profile can in principle be missed.
//! Measured by `tests/ruckig.rs` against Ruckig on 6 seeds of 4,000 random
//! problems of 1-6 axes (19,337 that Ruckig solves): no failure, every
//! duration equal to Ruckig's within 1e-9 except 3 where Ruckig's is valid
//! but slower (a start that must pass the opposite velocity limit before it
//! can turn; ours cruises back at `v_max` where Ruckig coasts), no plan
//! outside its limits or off its target. Of the problems Ruckig refuses,
//! about 95 % (4,449 of 4,663) are planned.

/// Segments in one plan at most.
pub const MAX_SEGMENTS: usize = 12;

/// Per-axis limits (units of the axis: m or rad, per s, s^2, s^3). All > 0
/// and finite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Velocity limit, units/s.
    pub v_max: f64,
    /// Acceleration limit, units/s^2.
    pub a_max: f64,
    /// Jerk limit, units/s^3.
    pub j_max: f64,
}

/// Kinematic state of one axis.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct State {
    /// Position, units.
    pub p: f64,
    /// Velocity, units/s.
    pub v: f64,
    /// Acceleration, units/s^2.
    pub a: f64,
}

/// Constant-jerk segment.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Segment {
    /// Duration, s, >= 0.
    pub duration_s: f64,
    /// Jerk, units/s^3, `|jerk| <= j_max`.
    pub jerk: f64,
}

/// A one-axis plan: piecewise-constant jerk from `start`. Fixed size, no
/// allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan1 {
    /// State at t = 0.
    pub start: State,
    segs: [Segment; MAX_SEGMENTS],
    len: usize,
}

/// Why a plan could not be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct PlanError(pub String);

#[inline]
fn step(s: State, d: f64, j: f64) -> State {
    State {
        p: s.p + d * (s.v + d * (s.a * 0.5 + d * j / 6.0)),
        v: s.v + d * (s.a + d * j * 0.5),
        a: s.a + d * j,
    }
}

impl Plan1 {
    fn empty(start: State) -> Self {
        Self {
            start,
            segs: [Segment::default(); MAX_SEGMENTS],
            len: 0,
        }
    }
    fn push(&mut self, d: f64, j: f64) {
        if d > 0.0 {
            debug_assert!(self.len < MAX_SEGMENTS);
            self.segs[self.len] = Segment {
                duration_s: d,
                jerk: j,
            };
            self.len += 1;
        }
    }
    fn extend(&mut self, segs: &[Segment]) {
        for s in segs {
            self.push(s.duration_s, s.jerk);
        }
    }
    /// The segments, in order.
    pub fn segments(&self) -> &[Segment] {
        &self.segs[..self.len]
    }
    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.segments().iter().fold(0.0, |t, s| t + s.duration_s)
    }
    /// State at the end of the plan.
    pub fn end(&self) -> State {
        self.segments()
            .iter()
            .fold(self.start, |s, g| step(s, g.duration_s, g.jerk))
    }
    /// `[p, v, a, j]` at `t_s` (s). Before 0 the start state is held with
    /// zero jerk (extrapolated); after the end the final acceleration is
    /// held (jerk 0).
    pub fn at(&self, t_s: f64) -> [f64; 4] {
        let mut s = self.start;
        let mut t = t_s.max(0.0);
        for g in self.segments() {
            if t <= g.duration_s {
                let e = step(s, t, g.jerk);
                return [e.p, e.v, e.a, g.jerk];
            }
            s = step(s, g.duration_s, g.jerk);
            t -= g.duration_s;
        }
        let e = step(s, t, 0.0);
        [e.p, e.v, e.a, 0.0]
    }
}

/// Relative tolerance for limit checks of candidate profiles.
const REL_TOL: f64 = 1e-9;

/// Is a state admissible for these limits (see the module doc)?
pub fn admissible(s: State, lim: &Limits, as_target: bool) -> Result<(), PlanError> {
    let tol = 1.0 + REL_TOL;
    if !(s.p.is_finite() && s.v.is_finite() && s.a.is_finite()) {
        return Err(PlanError("state is not finite".into()));
    }
    if s.v.abs() > lim.v_max * tol {
        return Err(PlanError(format!(
            "velocity {} exceeds v_max {}",
            s.v, lim.v_max
        )));
    }
    if s.a.abs() > lim.a_max * tol {
        return Err(PlanError(format!(
            "acceleration {} exceeds a_max {}",
            s.a, lim.a_max
        )));
    }
    let vb = if as_target {
        s.v - s.a * s.a.abs() / (2.0 * lim.j_max)
    } else {
        s.v + s.a * s.a.abs() / (2.0 * lim.j_max)
    };
    if vb.abs() > lim.v_max * tol {
        return Err(PlanError(format!(
            "velocity {} with acceleration {} {} |v| <= v_max {} at jerk limit {} (velocity {} where a = 0)",
            s.v,
            s.a,
            if as_target { "cannot be reached within" } else { "cannot be braked within" },
            lim.v_max,
            lim.j_max,
            vb
        )));
    }
    Ok(())
}

fn check_limits(l: &Limits) -> Result<(), String> {
    for (n, x) in [("vmax", l.v_max), ("amax", l.a_max), ("jmax", l.j_max)] {
        if !(x.is_finite() && x > 0.0) {
            return Err(format!("{n} = {x}: must be finite and > 0"));
        }
    }
    Ok(())
}

/// Second-order transfer `(v0, a0) -> (vt, at)` with jerk pattern `s, [0],
/// -s` (s = +-1): returns the three segments (ramp, plateau, ramp). The
/// velocity change fixes only the square of the turning acceleration `ap`:
/// `ap = s sqrt(q)` (`inner = false`) or, when `-s sqrt(q)` is still beyond
/// both end accelerations in the direction `s`, `ap = -s sqrt(q)` (`inner`:
/// same velocity change, shorter).
#[inline]
fn transfer2(
    v0: f64,
    a0: f64,
    vt: f64,
    at: f64,
    lim: &Limits,
    s: f64,
    inner: bool,
) -> Option<[Segment; 3]> {
    let j = lim.j_max;
    let am = lim.a_max;
    let dv = vt - v0;
    let q = (2.0 * s * j * dv + a0 * a0 + at * at) * 0.5;
    let scale = a0 * a0 + at * at + (j * dv).abs() + am * am * 1e-6;
    if q < -1e-12 * scale {
        return None;
    }
    let mut ap = if inner { -s } else { s } * q.max(0.0).sqrt();
    let atol = 1e-9 * am;
    if s * ap < s * a0 - atol || s * ap < s * at - atol {
        return None;
    }
    let sj = s * j;
    let mut t2 = 0.0;
    if ap.abs() > am {
        ap = s * am;
        let dvr = (2.0 * am * am - a0 * a0 - at * at) / (2.0 * sj);
        t2 = (dv - dvr) / ap;
        if t2 < 0.0 {
            t2 = 0.0;
        }
    }
    let t1 = ((ap - a0) / sj).max(0.0);
    let t3 = ((ap - at) / sj).max(0.0);
    Some([
        Segment {
            duration_s: t1,
            jerk: sj,
        },
        Segment {
            duration_s: t2,
            jerk: 0.0,
        },
        Segment {
            duration_s: t3,
            jerk: -sj,
        },
    ])
}

fn seg_time(s: &[Segment]) -> f64 {
    s.iter().map(|g| g.duration_s).sum()
}

/// Jerk direction and turning-acceleration choice of a second-order transfer.
const VARIANTS: [(f64, bool); 4] = [(1.0, false), (1.0, true), (-1.0, false), (-1.0, true)];

/// The fastest second-order transfer.
#[inline]
fn transfer2_best(v0: f64, a0: f64, vt: f64, at: f64, lim: &Limits) -> Option<[Segment; 3]> {
    let mut best: Option<[Segment; 3]> = None;
    for (s, inner) in VARIANTS {
        if let Some(x) = transfer2(v0, a0, vt, at, lim, s, inner) {
            if best.is_none_or(|b| seg_time(&x) < seg_time(&b)) {
                best = Some(x);
            }
        }
    }
    best
}

/// Check every limit along a plan (analytically: velocity extremes where
/// `a = 0` inside a segment). Returns the end state. In the first
/// `free_head` segments the velocity may still be beyond the limit, on the
/// start's side and never beyond the start's velocity, until it is back
/// within: a start whose velocity is still beyond the limit after braking
/// (the braking phase ends at `-+a_max`) comes back during them, as in
/// Ruckig (its `Profile::check` skips the velocity after the first ramp and
/// the first plateau). Once back, the velocity stays within; a segment
/// that dips within and leaves again is refused.
fn validate(plan: &Plan1, lim: &Limits, free_head: usize) -> Option<State> {
    let vt = lim.v_max * (1.0 + REL_TOL);
    let at = lim.a_max * (1.0 + REL_TOL);
    let v0 = plan.start.v;
    let head = (v0.min(-vt), v0.max(vt));
    let within = |v: f64| (-vt..=vt).contains(&v);
    let mut back = free_head == 0 || within(v0);
    let mut s = plan.start;
    for (i, g) in plan.segments().iter().enumerate() {
        if g.jerk.abs() > lim.j_max * (1.0 + REL_TOL) {
            return None;
        }
        let (lo, hi) = if !back && i < free_head {
            head
        } else {
            (-vt, vt)
        };
        let e = step(s, g.duration_s, g.jerk);
        if e.a.abs() > at || e.v < lo || e.v > hi {
            return None;
        }
        if g.jerk != 0.0 && s.a * e.a < 0.0 {
            let vx = s.v - s.a * s.a / (2.0 * g.jerk);
            if vx < lo || vx > hi || (!back && within(vx) && !within(e.v)) {
                return None;
            }
        }
        back = back || within(e.v);
        s = e;
    }
    Some(s)
}

/// The last two defined samples of a root scan, carried from one scanned
/// piece to the next so that a pair of roots close together (a hump of
/// `f` that does not cross zero at any sample) is found across pieces too.
#[derive(Clone, Copy, Debug, Default)]
struct Trail {
    prev: Option<(f64, f64)>,
    last: Option<(f64, f64)>,
}

impl Trail {
    /// Takes the sample `(x, f(x))` (`None`: undefined, which breaks the
    /// trail); calls `found` for both roots of a hump between the sample
    /// before last and this one.
    fn push<F: Fn(f64) -> Option<f64>>(
        &mut self,
        f: &F,
        x: f64,
        fx: Option<f64>,
        found: &mut impl FnMut(f64),
    ) {
        let Some(fx) = fx else {
            *self = Self::default();
            return;
        };
        if let Some((xl, _)) = self.last {
            if xl == x {
                return;
            }
        }
        if let (Some((x1, f1)), Some((x2, f2))) = (self.prev, self.last) {
            if (x2 - x1) * (x - x2) > 0.0
                && f1 * f2 > 0.0
                && f2 * fx > 0.0
                && f2.abs() < f1.abs()
                && f2.abs() < fx.abs()
            {
                hump(f, (x1, f1), (x2, f2), (x, fx), found);
            }
        }
        self.prev = self.last;
        self.last = Some((x, fx));
    }
}

/// The two roots of a hump: `f` has the same sign at three points and is
/// nearest zero at the middle one. A golden-section search for the extremum
/// of `f` towards zero; where it crosses zero, both roots are refined.
fn hump<F: Fn(f64) -> Option<f64>>(
    f: &F,
    (x1, f1): (f64, f64),
    (x2, f2): (f64, f64),
    (x3, f3): (f64, f64),
    found: &mut impl FnMut(f64),
) {
    const G: f64 = 0.381_966_011_250_105_1;
    let sg = f2.signum();
    let (mut a, mut b, mut c, mut fb) = (x1, x2, x3, f2);
    for _ in 0..80 {
        // Probe the larger of the two sub-intervals.
        let x = if (c - b).abs() > (b - a).abs() {
            b + G * (c - b)
        } else {
            b - G * (b - a)
        };
        if x == b || x == a || x == c {
            return;
        }
        let Some(fx) = f(x) else { return };
        if sg * fx <= 0.0 {
            if fx == 0.0 {
                found(x);
            } else {
                found(refine(f, x1, f1, x, fx));
                found(refine(f, x, fx, x3, f3));
            }
            return;
        }
        if sg * fx < sg * fb {
            // x is the new middle.
            if (x - b) * (c - b) > 0.0 {
                a = b;
            } else {
                c = b;
            }
            b = x;
            fb = fx;
        } else if (x - b) * (c - b) > 0.0 {
            c = x;
        } else {
            a = x;
        }
    }
}

/// Find the roots of `f` on `[lo, hi]` (f may be undefined: `None`) by
/// scanning `n` intervals and refining sign changes; calls `found(x)`.
fn roots<F: Fn(f64) -> Option<f64>>(
    f: &F,
    lo: f64,
    hi: f64,
    n: usize,
    trail: &mut Trail,
    found: &mut impl FnMut(f64),
) {
    if hi
        .partial_cmp(&lo)
        .is_none_or(|o| o == std::cmp::Ordering::Less)
    {
        return;
    }
    scan_points(
        f,
        n,
        &|i| {
            if i == n {
                hi
            } else {
                lo + (hi - lo) * (i as f64) / (n as f64)
            }
        },
        trail,
        found,
    );
}

/// Find the roots of `f` between the points `x(0), x(1), ..., x(n)`
/// (monotonic), refining sign changes, domain edges and humps (two roots
/// between samples where `f` comes near zero without crossing; see
/// [`Trail`]); calls `found(x)`.
fn scan_points<F: Fn(f64) -> Option<f64>>(
    f: &F,
    n: usize,
    x: &impl Fn(usize) -> f64,
    trail: &mut Trail,
    found: &mut impl FnMut(f64),
) {
    let mut xa = x(0);
    let mut fa = f(xa);
    if fa == Some(0.0) {
        found(xa);
    }
    trail.push(f, xa, fa, found);
    for i in 1..=n {
        let xb = x(i);
        let fb = f(xb);
        match (fa, fb) {
            (Some(a), Some(b)) => {
                if b == 0.0 {
                    found(xb);
                } else if a * b < 0.0 {
                    found(refine(f, xa, a, xb, b));
                }
            }
            (Some(a), None) => {
                let (xv, fv) = edge(f, xa, xb);
                if fv == 0.0 || a * fv < 0.0 {
                    found(if fv == 0.0 {
                        xv
                    } else {
                        refine(f, xa, a, xv, fv)
                    });
                }
            }
            (None, Some(b)) => {
                let (xv, fv) = edge(f, xb, xa);
                if b != 0.0 && (fv == 0.0 || b * fv < 0.0) {
                    found(if fv == 0.0 {
                        xv
                    } else {
                        refine(f, xv, fv, xb, b)
                    });
                }
            }
            (None, None) => {}
        }
        trail.push(f, xb, fb, found);
        xa = xb;
        fa = fb;
    }
}

/// Bisect the edge of the domain of `f` between a valid `xv` and an invalid
/// `xi`: returns the valid point nearest the edge and its value.
fn edge<F: Fn(f64) -> Option<f64>>(f: &F, mut xv: f64, mut xi: f64) -> (f64, f64) {
    let mut fv = f(xv).unwrap_or(f64::NAN);
    for _ in 0..48 {
        let xm = 0.5 * (xv + xi);
        if xm == xv || xm == xi {
            break;
        }
        match f(xm) {
            Some(v) => {
                xv = xm;
                fv = v;
            }
            None => xi = xm,
        }
    }
    (xv, fv)
}

/// Illinois refinement of a bracketed root (falls back to bisection when
/// the function is undefined inside).
fn refine<F: Fn(f64) -> Option<f64>>(
    f: &F,
    mut a: f64,
    mut fa: f64,
    mut b: f64,
    mut fb: f64,
) -> f64 {
    let mut side = 0i8;
    for _ in 0..100 {
        let mut x = (a * fb - b * fa) / (fb - fa);
        if !(x > a.min(b) && x < a.max(b)) {
            x = 0.5 * (a + b);
        }
        let fx = match f(x) {
            Some(v) => v,
            None => {
                x = 0.5 * (a + b);
                match f(x) {
                    Some(v) => v,
                    None => return if fa.abs() < fb.abs() { a } else { b },
                }
            }
        };
        if fx == 0.0 {
            return x;
        }
        if fx * fb < 0.0 {
            a = b;
            fa = fb;
            b = x;
            fb = fx;
            side = 0;
        } else {
            b = x;
            fb = fx;
            fa *= 0.5;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        }
        if (a - b).abs() <= 4.0 * f64::EPSILON * (a.abs().max(b.abs()) + f64::MIN_POSITIVE) {
            break;
        }
    }
    if fa.abs() < fb.abs() {
        a
    } else {
        b
    }
}

/// Number of scan intervals per piece for the one-scalar profile families.
const SCAN: usize = 4;

/// Roots of `f` on `[lo, hi]`, scanning separately between the sorted
/// breakpoints `br` (where the domain of `f` may change).
fn scan_pieces<F: Fn(f64) -> Option<f64>>(
    f: &F,
    br: &mut [f64],
    lo: f64,
    hi: f64,
    trail: &mut Trail,
    found: &mut impl FnMut(f64),
) {
    for x in br.iter_mut() {
        *x = x.clamp(lo, hi);
    }
    br.sort_unstable_by(f64::total_cmp);
    for w in br.windows(2) {
        if w[1] > w[0] {
            roots(f, w[0], w[1], SCAN, trail, found);
        }
    }
}

/// Powers of two that make a problem well scaled: time unit `a_max / j_max`
/// and length unit `a_max^3 / j_max^2` (both rounded to a power of two, so
/// scaling is exact), in which `a_max` and `j_max` are near 1. The search
/// below runs in these units: its tolerances are then relative, and no
/// limit is too small or too large for it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Scale {
    /// log2 of the time unit.
    et: i32,
    /// log2 of the length unit.
    el: i32,
}

/// `2^e` (0 or infinity outside the range of f64).
fn pow2(e: i32) -> f64 {
    if e > 1023 {
        f64::INFINITY
    } else if e < -1074 {
        0.0
    } else if e < -1022 {
        2f64.powi(e + 60) * 2f64.powi(-60)
    } else {
        2f64.powi(e)
    }
}

impl Scale {
    fn new(l: &Limits) -> Self {
        let t = (l.a_max.log2() - l.j_max.log2()).round();
        let el = (3.0 * l.a_max.log2() - 2.0 * l.j_max.log2()).round();
        Self {
            et: t as i32,
            el: el as i32,
        }
    }
    /// A factor `time^k / length` with `k` = 0 (position), 1 (velocity),
    /// 2 (acceleration), 3 (jerk): from physical to scaled units.
    fn f(&self, k: i32) -> f64 {
        pow2(k * self.et - self.el)
    }
    fn state(&self, s: State) -> State {
        State {
            p: s.p * self.f(0),
            v: s.v * self.f(1),
            a: s.a * self.f(2),
        }
    }
    fn limits(&self, l: &Limits) -> Limits {
        Limits {
            v_max: l.v_max * self.f(1),
            a_max: l.a_max * self.f(2),
            j_max: l.j_max * self.f(3),
        }
    }
    /// A scaled plan back in physical units, starting at `start`.
    fn unscale(&self, p: &Plan1, start: State) -> Plan1 {
        let (ft, fj) = (pow2(self.et), 1.0 / self.f(3));
        let mut out = Plan1::empty(start);
        for g in p.segments() {
            out.push(g.duration_s * ft, g.jerk * fj);
        }
        out
    }
    fn time(&self, t: f64) -> f64 {
        t * pow2(self.et)
    }
    fn scaled_time(&self, t: f64) -> f64 {
        t * pow2(-self.et)
    }
}

/// The braking phase of a start outside the limits, as Ruckig makes it
/// (Berscheid & Kroeger 2021, sec. "Braking"; the same conditions and
/// times): at most two segments (jerk `-+j_max`, then a constant
/// acceleration at `-+a_max`) after which the state is inside the limits
/// (`|a| <= a_max`, and `|v| <= v_max` once the acceleration is braked to
/// zero). `eps` pads the times as Ruckig does (2.2e-14 s, in the units of
/// `lim`). Empty when the start is inside.
fn brake(v0: f64, a0: f64, lim: &Limits, eps: f64) -> [Segment; 2] {
    let (vm, am, jm) = (lim.v_max, lim.a_max, lim.j_max);
    let up = BrakeLimits {
        v_max: vm,
        v_min: -vm,
        a_max: am,
        a_min: -am,
        j_max: jm,
    };
    let down = up.mirrored();
    let v_at_a_zero = |j: f64| v0 + a0 * a0 / (2.0 * j);
    if a0 > am {
        acceleration_brake(v0, a0, &up, eps)
    } else if a0 < -am {
        acceleration_brake(v0, a0, &down, eps)
    } else if (v0 > vm && v_at_a_zero(-jm) > -vm) || (a0 > 0.0 && v_at_a_zero(jm) > vm) {
        velocity_brake(v0, a0, &up, eps)
    } else if (v0 < -vm && v_at_a_zero(jm) < vm) || (a0 < 0.0 && v_at_a_zero(-jm) < -vm) {
        velocity_brake(v0, a0, &down, eps)
    } else {
        [Segment::default(); 2]
    }
}

/// The limits as a brake in one direction sees them: braking a state above
/// the limits (`v_max > 0`, `j_max > 0`), or, [`BrakeLimits::mirrored`],
/// below them (every sign flipped). Units of the axis' [`Limits`].
#[derive(Clone, Copy, Debug)]
struct BrakeLimits {
    v_max: f64,
    v_min: f64,
    a_max: f64,
    a_min: f64,
    j_max: f64,
}

impl BrakeLimits {
    fn mirrored(&self) -> Self {
        Self {
            v_max: -self.v_max,
            v_min: -self.v_min,
            a_max: -self.a_max,
            a_min: -self.a_min,
            j_max: -self.j_max,
        }
    }
}

/// `a < b ? b : a` and `b < a ? b : a`, NaN-propagating like C++'s
/// `std::max` and `std::min` (the braking times follow Ruckig's).
fn cmax(a: f64, b: f64) -> f64 {
    if a < b {
        b
    } else {
        a
    }
}
fn cmin(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

fn v_at_t(v0: f64, a0: f64, j: f64, t: f64) -> f64 {
    v0 + t * (a0 + j * t / 2.0)
}

/// Braking from `a0` beyond `a_max` (signs as given: `j_max < 0` mirrors).
fn acceleration_brake(v0: f64, a0: f64, lim: &BrakeLimits, eps: f64) -> [Segment; 2] {
    let (v_max, v_min, a_max, j_max) = (lim.v_max, lim.v_min, lim.a_max, lim.j_max);
    let t_to_a_max = (a0 - a_max) / j_max;
    let t_to_a_zero = a0 / j_max;
    let v_at_a_max = v_at_t(v0, a0, -j_max, t_to_a_max);
    let v_at_a_zero = v_at_t(v0, a0, -j_max, t_to_a_zero);
    let seg = |t0: f64, t1: f64| brake_segments(t0, t1, j_max);
    if (v_at_a_zero > v_max && j_max > 0.0) || (v_at_a_zero < v_max && j_max < 0.0) {
        velocity_brake(v0, a0, lim, eps)
    } else if (v_at_a_max < v_min && j_max > 0.0) || (v_at_a_max > v_min && j_max < 0.0) {
        let t_to_v_min = -(v_at_a_max - v_min) / a_max;
        let t_to_v_max = -a_max / (2.0 * j_max) - (v_at_a_max - v_max) / a_max;
        seg(
            t_to_a_max + eps,
            cmax(cmin(t_to_v_min, t_to_v_max - eps), 0.0),
        )
    } else {
        seg(t_to_a_max + eps, 0.0)
    }
}

/// Braking a velocity that is (or will be) beyond `v_max`.
fn velocity_brake(v0: f64, a0: f64, lim: &BrakeLimits, eps: f64) -> [Segment; 2] {
    let (v_max, v_min, a_min, j_max) = (lim.v_max, lim.v_min, lim.a_min, lim.j_max);
    let t_to_a_min = (a0 - a_min) / j_max;
    let t_to_v_max = a0 / j_max + (a0 * a0 + 2.0 * j_max * (v0 - v_max)).sqrt() / j_max.abs();
    let t_to_v_min = a0 / j_max + (a0 * a0 / 2.0 + j_max * (v0 - v_min)).sqrt() / j_max.abs();
    let t_min_to_v_max = cmin(t_to_v_max, t_to_v_min);
    let (t0, t1) = if t_to_a_min < t_min_to_v_max {
        let v_at_a_min = v_at_t(v0, a0, -j_max, t_to_a_min);
        let with_constant_max = -(v_at_a_min - v_max) / a_min;
        let with_constant_min = a_min / (2.0 * j_max) - (v_at_a_min - v_min) / a_min;
        (
            cmax(t_to_a_min - eps, 0.0),
            cmax(cmin(with_constant_max, with_constant_min), 0.0),
        )
    } else {
        (cmax(t_min_to_v_max - eps, 0.0), 0.0)
    };
    brake_segments(t0, t1, j_max)
}

/// A braking phase: `t0` s at jerk `-j_max`, then `t1` s at constant
/// acceleration.
fn brake_segments(t0: f64, t1: f64, j_max: f64) -> [Segment; 2] {
    [
        Segment {
            duration_s: t0,
            jerk: -j_max,
        },
        Segment {
            duration_s: t1,
            jerk: 0.0,
        },
    ]
}

/// Ruckig's padding of braking times, s.
const BRAKE_EPS_S: f64 = 2.2e-14;

/// One axis made ready for planning: limits checked, the target checked,
/// everything scaled (see [`Scale`]) and the start braked into the limits.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Prepared {
    scale: Scale,
    /// The physical start.
    start: State,
    /// The braking phase (scaled; empty if the start is inside).
    brake: Plan1,
    /// The scaled state after braking.
    s0: State,
    /// The scaled target.
    s1: State,
    /// The scaled limits.
    lim: Limits,
}

impl Prepared {
    fn new(s0: State, s1: State, lim: &Limits) -> Result<Self, PlanError> {
        check_limits(lim).map_err(PlanError)?;
        if !(s0.p.is_finite() && s0.v.is_finite() && s0.a.is_finite()) {
            return Err(PlanError("start: state is not finite".into()));
        }
        admissible(s1, lim, true).map_err(|e| PlanError(format!("target: {e}")))?;
        let scale = Scale::new(lim);
        let sl = scale.limits(lim);
        let (a, b) = (scale.state(s0), scale.state(s1));
        let finite = |s: State| s.p.is_finite() && s.v.is_finite() && s.a.is_finite();
        if !(finite(a)
            && finite(b)
            && sl.v_max.is_finite()
            && sl.v_max > 0.0
            && pow2(scale.et).is_finite()
            && pow2(scale.et) > 0.0)
        {
            return Err(PlanError(format!(
                "the limits {lim:?} with these states give times or lengths beyond the range of f64"
            )));
        }
        let segs = brake(a.v, a.a, &sl, scale.scaled_time(BRAKE_EPS_S));
        let mut brake_plan = Plan1::empty(a);
        brake_plan.extend(&segs);
        let sb = brake_plan.end();
        if !finite(sb) {
            return Err(PlanError(format!(
                "start {s0:?}: its braking phase leaves the range of f64"
            )));
        }
        Ok(Self {
            scale,
            start: s0,
            brake: brake_plan,
            s0: sb,
            s1: b,
            lim: sl,
        })
    }
    /// Segments at the head of a plan from the braked state whose velocity
    /// may still be beyond the limit: 2 (a ramp and a plateau) when the
    /// braked state is outside the velocity limit or cannot bring its
    /// acceleration to zero within it, else 0.
    fn free_head(&self) -> usize {
        let (s, l) = (self.s0, &self.lim);
        let vt = l.v_max * (1.0 + REL_TOL);
        let v_braked = s.v + s.a * s.a.abs() / (2.0 * l.j_max);
        if s.v.abs() > vt || v_braked.abs() > vt {
            2
        } else {
            0
        }
    }
    /// Duration of the braking phase, scaled.
    fn brake_time(&self) -> f64 {
        self.brake.duration_s()
    }
    /// A scaled plan from the braked state, in physical units with the
    /// braking phase first.
    fn finish(&self, p: &Plan1) -> Plan1 {
        let mut all = self.brake;
        all.extend(p.segments());
        self.scale.unscale(&all, self.start)
    }
    /// Is a scaled plan from the braked state valid and `t` long (to
    /// rounding)?
    fn fits(&self, plan: &Plan1, t: f64) -> bool {
        self.accepts(plan) && (plan.duration_s() - t).abs() <= 1e-12 * (1.0 + t)
    }
    /// Is a scaled plan from the braked state valid: within the limits and
    /// ending on the target?
    fn accepts(&self, plan: &Plan1) -> bool {
        // Relative to one physical unit plus the values (as if unscaled).
        // Plus the rounding floor of a plan of duration T: an acceleration
        // that should be 0 is left with one ulp, which moves the end by
        // ulp(a) T^2 / 2 (1e-10 after a cruise of 2,000 scaled units).
        let sc = &self.scale;
        let (floor_p, floor_v) = rounding_floor(&self.lim, plan.duration_s());
        let ptol = 1e-9 * (sc.f(0) + self.s1.p.abs().max(self.s0.p.abs())) + floor_p;
        let vtol =
            1e-9 * (sc.f(1) + self.lim.v_max.min(1e10 * (sc.f(1) + self.s1.v.abs()))) + floor_v;
        let atol = 1e-9 * (sc.f(2) + self.lim.a_max);
        validate(plan, &self.lim, self.free_head()).is_some_and(|e| {
            (e.p - self.s1.p).abs() <= ptol
                && (e.v - self.s1.v).abs() <= vtol
                && (e.a - self.s1.a).abs() <= atol
        })
    }
}

/// The rounding floor of a plan of duration `t` within `lim` (any
/// consistent units): the end-position and end-velocity errors that f64
/// arithmetic alone leaves, `4 eps (a_max t^2 + v_max t)` and `4 eps a_max
/// t`. The planner accepts a plan ending this far (plus 1e-9 relative)
/// from its target.
pub fn rounding_floor(lim: &Limits, t: f64) -> (f64, f64) {
    let e = 4.0 * f64::EPSILON;
    (e * (lim.a_max * t * t + lim.v_max * t), e * lim.a_max * t)
}

/// Time-optimal plan for one axis from `s0` to `s1`. A start outside the
/// limits (beyond `v_max` or `a_max`, or unable to brake its acceleration
/// before crossing `v_max`) is first brought back inside them by a braking
/// phase, as Ruckig does; the target must be admissible (see
/// [`admissible`]). No allocation.
pub fn plan_axis(s0: State, s1: State, lim: &Limits) -> Result<Plan1, PlanError> {
    let pr = Prepared::new(s0, s1, lim)?;
    let mut best: Option<(f64, Plan1)> = None;
    extremals(&pr, &mut |plan| {
        let t = plan.duration_s();
        if best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, plan));
        }
    });
    best.map(|(_, p)| pr.finish(&p)).ok_or_else(|| {
        PlanError(format!(
            "no profile found from {s0:?} to {s1:?} with {lim:?} (please report: this is a planner bug)"
        ))
    })
}

/// Every valid profile of the families that hold the time-extremal
/// profiles (see the module doc), from the braked state of `pr` (scaled
/// units): the fastest of them is the optimum, and their durations bound
/// the intervals of durations the axis can take.
fn extremals(pr: &Prepared, out: &mut impl FnMut(Plan1)) {
    let (s0, s1, lim) = (pr.s0, pr.s1, &pr.lim);
    let mut consider = |plan: Plan1| {
        if pr.accepts(&plan) {
            out(plan)
        }
    };
    // Already there.
    if s0 == s1 && s0.v == 0.0 && s0.a == 0.0 {
        consider(Plan1::empty(s0));
        return;
    }
    let (j, am, vm) = (lim.j_max, lim.a_max, lim.v_max);
    for (sg, inner) in VARIANTS {
        // Family N1: s, -s, s without a plateau at the valley a_q.
        let build_n1 = |aq: f64| -> Option<Plan1> {
            let t3 = (s1.a - aq) / (sg * j);
            if t3 < 0.0 {
                return None;
            }
            let vmid = s1.v - (aq * t3 + 0.5 * sg * j * t3 * t3);
            let part = transfer2(s0.v, s0.a, vmid, aq, lim, sg, inner)?;
            let mut p = Plan1::empty(s0);
            p.extend(&part);
            p.push(t3, sg * j);
            Some(p)
        };
        let f1 = |aq: f64| build_n1(aq).map(|p| p.end().p - s1.p);
        // The junction velocity v_m = v1 - sg (a1^2 - a_q^2) / (2 j) must be
        // within the velocity limit: this bounds |a_q| (and keeps the scan
        // where the roots are when a_max is large).
        let u = s1.a * s1.a + 2.0 * j * (vm - sg * s1.v);
        let aq_abs = if u > 0.0 {
            u.sqrt() * (1.0 + 1e-9)
        } else {
            s1.a.abs()
        };
        let (lo, hi) = if sg > 0.0 {
            ((-am).max(-aq_abs), s1.a)
        } else {
            (s1.a, am.min(aq_abs))
        };
        // Validity of the forced transfer changes only where q = C + a_q^2
        // crosses 0 or a0^2, or a_q crosses 0: scan each piece apart.
        let c = sg * j * (s1.v - s0.v) + 0.5 * (s0.a * s0.a - s1.a * s1.a);
        let mut br = [lo, hi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut nb = 3;
        for r2 in [-c, s0.a * s0.a - c] {
            if r2 > 0.0 {
                br[nb] = r2.sqrt();
                br[nb + 1] = -r2.sqrt();
                nb += 2;
            }
        }
        scan_pieces(
            &f1,
            &mut br[..nb],
            lo,
            hi,
            &mut Trail::default(),
            &mut |x| {
                if let Some(p) = build_n1(x) {
                    consider(p)
                }
            },
        );
        // Family N2: s, -s, s with a plateau at a_q = -s a_max.
        let build_n2 = |tp: f64| -> Option<Plan1> {
            let aq = -sg * am;
            let t3 = ((s1.a - aq) / (sg * j)).max(0.0);
            let vmid = s1.v - (aq * t3 + 0.5 * sg * j * t3 * t3) - aq * tp;
            let part = transfer2(s0.v, s0.a, vmid, aq, lim, sg, inner)?;
            let mut p = Plan1::empty(s0);
            p.extend(&part);
            p.push(tp, 0.0);
            p.push(t3, sg * j);
            Some(p)
        };
        let f2 = |tp: f64| build_n2(tp).map(|p| p.end().p - s1.p);
        // q(tp) = q0 + j a_max tp: validity changes where q = 0 or q = M^2.
        let tmax = 2.0 * vm / am;
        let q0 = {
            let aq = -sg * am;
            let t3 = ((s1.a - aq) / (sg * j)).max(0.0);
            let vb = s1.v - (aq * t3 + 0.5 * sg * j * t3 * t3);
            sg * j * (vb - s0.v) + 0.5 * (s0.a * s0.a + am * am)
        };
        let mm = (sg * s0.a).max(-am);
        // In scaled units (a_max, j_max near 1) plateaus beyond a few
        // units are long; a huge v_max allows plateaus up to 2 v_max /
        // a_max: scan [0, 4], [4, 16], ... so the scan stays fine where the
        // roots of ordinary moves are.
        let mut lo = 0.0;
        let mut trail = Trail::default();
        while lo < tmax {
            let hi = if lo == 0.0 { 4.0 } else { 4.0 * lo }.min(tmax);
            let mut br = [lo, hi, -q0 / (j * am), (mm * mm - q0) / (j * am)];
            scan_pieces(&f2, &mut br, lo, hi, &mut trail, &mut |x| {
                if let Some(p) = build_n2(x) {
                    consider(p)
                }
            });
            lo = hi;
        }
        // Family C: cruise at +-v_max (once per direction).
        if inner {
            continue;
        }
        let vc = sg * vm;
        for (s_a, i_a) in VARIANTS {
            let Some(pa) = transfer2(s0.v, s0.a, vc, 0.0, lim, s_a, i_a) else {
                continue;
            };
            for (s_b, i_b) in VARIANTS {
                let Some(pb) = transfer2(vc, 0.0, s1.v, s1.a, lim, s_b, i_b) else {
                    continue;
                };
                let mut p = Plan1::empty(s0);
                p.extend(&pa);
                p.extend(&pb);
                let tc = (s1.p - p.end().p) / vc;
                if tc >= 0.0 {
                    let mut q = Plan1::empty(s0);
                    q.extend(&pa);
                    q.push(tc, 0.0);
                    q.extend(&pb);
                    consider(q);
                }
            }
        }
    }
}

/// The cruise-family profile of duration `t` (scaled, from the braked
/// state): the fastest second-order transfer to `(vc, 0)`, a cruise at `vc`
/// for whatever time is left, the fastest transfer to the target. Returns
/// the end-position error and the plan, if the transfers fit into `t`.
fn cruise_for(pr: &Prepared, vc: f64, t: f64, variants: (usize, usize)) -> Option<(f64, Plan1)> {
    let (s0, s1, lim) = (pr.s0, pr.s1, &pr.lim);
    let pick = |k: usize, v0: f64, a0: f64, v1: f64, a1: f64| {
        if k == VARIANTS.len() {
            transfer2_best(v0, a0, v1, a1, lim)
        } else {
            transfer2(v0, a0, v1, a1, lim, VARIANTS[k].0, VARIANTS[k].1)
        }
    };
    let pa = pick(variants.0, s0.v, s0.a, vc, 0.0)?;
    let pb = pick(variants.1, vc, 0.0, s1.v, s1.a)?;
    let tc = t - seg_time(&pa) - seg_time(&pb);
    if tc < 0.0 {
        return None;
    }
    let mut q = Plan1::empty(s0);
    q.extend(&pa);
    q.push(tc, 0.0);
    q.extend(&pb);
    Some((q.end().p - s1.p, q))
}

/// Cruise velocities tried per sign and decade between the largest useful
/// one and 1e-16 of it (a bracketing scan; each sign change is refined).
const CRUISE_PER_DECADE: usize = 6;
/// Decades of cruise velocity below the largest useful one.
const CRUISE_DECADES: usize = 16;
/// Linear points per sign (the upper decade is scanned finer).
const CRUISE_LINEAR: usize = 24;

/// A profile of exactly `t` (scaled, from the braked state, braking not
/// included), or `None`. The time-fixed problem: waiting at rest before or
/// after the optimum when the start or the target is at rest; otherwise a
/// cruise-family profile whose cruise velocity is a root of its end-position
/// error, found over the whole range of useful cruise velocities (down to
/// 1e-16 of the largest, so tiny moves beside long ones are found). No
/// allocation.
fn time_fixed(pr: &Prepared, optimal: &Plan1, t: f64) -> Option<Plan1> {
    let t_opt = optimal.duration_s();
    if t < t_opt {
        return None;
    }
    let rest = |s: State| s.v == 0.0 && s.a == 0.0;
    if rest(pr.s1) {
        let mut p = *optimal;
        p.push(t - t_opt, 0.0);
        if pr.accepts(&p) {
            return Some(p);
        }
    }
    if rest(pr.s0) {
        let mut p = Plan1::empty(pr.s0);
        p.push(t - t_opt, 0.0);
        p.extend(optimal.segments());
        if pr.accepts(&p) {
            return Some(p);
        }
    }
    let ok = |p: &Plan1| pr.fits(p, t);
    const BEST: usize = VARIANTS.len();
    if let Some((_, p)) = cruise_for(pr, 0.0, t, (BEST, BEST)) {
        if ok(&p) {
            return Some(p);
        }
    }
    if let Some(p) = four_switch(pr, t) {
        return Some(p);
    }
    // No velocity beyond |v0| + a_max t is reachable in t.
    let vtop = pr.lim.v_max.min(pr.s0.v.abs() + pr.lim.a_max * t);
    if vtop.is_nan() || vtop <= 0.0 {
        return None;
    }

    let n_geo = CRUISE_DECADES * CRUISE_PER_DECADE;
    let x_at = |i: usize| -> f64 {
        // 0, then geometric up to 10^-(1/6) of vtop... then linear to vtop
        if i == 0 {
            0.0
        } else if i <= n_geo {
            vtop * 10f64.powf(-((n_geo - i + CRUISE_PER_DECADE) as f64) / CRUISE_PER_DECADE as f64)
        } else {
            let k = i - n_geo;
            let lo = vtop * 0.1;
            lo + (vtop - lo) * k as f64 / CRUISE_LINEAR as f64
        }
    };
    let n = n_geo + CRUISE_LINEAR;
    // The fastest transfers first, then every pattern of each transfer
    // (a slower one is what stretches a profile whose acceleration passes
    // zero between two jerk switches).
    let mut combos = [(BEST, BEST); 1 + BEST * BEST];
    for a in 0..BEST {
        for b in 0..BEST {
            combos[1 + a * BEST + b] = (a, b);
        }
    }
    for variants in combos {
        let g = |vc: f64| cruise_for(pr, vc, t, variants).map(|x| x.0);
        for sg in [1.0, -1.0] {
            let mut found: Option<Plan1> = None;
            scan_points(&g, n, &|i| sg * x_at(i), &mut Trail::default(), &mut |vc| {
                if found.is_none() {
                    if let Some((_, p)) = cruise_for(pr, vc, t, variants) {
                        if ok(&p) {
                            found = Some(p);
                        }
                    }
                }
            });
            if found.is_some() {
                return found;
            }
        }
    }
    coast(pr, t)
}

/// Keeps in `found` the first plan (`plan()`, built only while none is
/// kept) that fits `t` ([`Prepared::fits`]).
fn keep_first_fit(
    pr: &Prepared,
    t: f64,
    found: &mut Option<Plan1>,
    plan: impl FnOnce() -> Option<Plan1>,
) {
    if found.is_none() {
        *found = plan().filter(|p| pr.fits(p, t));
    }
}

/// Scan points per piece of the coast family's acceleration, and of the
/// coast's length for each acceleration.
const COAST_SCAN: usize = 6;

/// The coast family of `t` (scaled, from the braked state): a constant
/// acceleration `a_c` strictly inside the limits, held for `t_c`, between
/// a second-order transfer and a single ramp. At the tail (`tail`): the
/// transfer `(v0, a0) -> (v_m, a_c)`, the coast, one ramp to `(v1, a1)`;
/// at the head: one ramp from `(v0, a0)` to `a_c`, the coast, the transfer
/// to `(v1, a1)`. Ruckig's time-fixed profiles with a plateau at a reduced
/// acceleration (segment 5 or 1 of its seven). For each `a_c` the length
/// `t_c` is a root of the duration error (both the first and the last
/// root are followed); `a_c` is a root of the end-position error. No
/// allocation.
fn coast(pr: &Prepared, t: f64) -> Option<Plan1> {
    let (s0, s1, lim) = (pr.s0, pr.s1, &pr.lim);
    let (j, am) = (lim.j_max, lim.a_max);
    let ramp = |from: f64, to: f64| ((to - from).abs() / j, (to - from).signum() * j);
    for tail in [true, false] {
        for (sg, inner) in VARIANTS {
            // The plan for (a_c, t_c), if the transfer exists.
            let build = |ac: f64, tc: f64| -> Option<Plan1> {
                let mut p = Plan1::empty(s0);
                if tail {
                    let (t3, j3) = ramp(ac, s1.a);
                    let vb = s1.v - (ac * t3 + 0.5 * j3 * t3 * t3);
                    let tr = transfer2(s0.v, s0.a, vb - ac * tc, ac, lim, sg, inner)?;
                    p.extend(&tr);
                    p.push(tc, 0.0);
                    p.push(t3, j3);
                } else {
                    let (t1, j1) = ramp(s0.a, ac);
                    let va = s0.v + s0.a * t1 + 0.5 * j1 * t1 * t1 + ac * tc;
                    let tr = transfer2(va, ac, s1.v, s1.a, lim, sg, inner)?;
                    p.push(t1, j1);
                    p.push(tc, 0.0);
                    p.extend(&tr);
                }
                Some(p)
            };
            // The coast length for a_c: the first or the last root of the
            // duration error on [0, t].
            let coast_len = |ac: f64, last: bool| -> Option<f64> {
                let d = |tc: f64| build(ac, tc).map(|p| p.duration_s() - t);
                let mut pick: Option<f64> = None;
                roots(&d, 0.0, t, COAST_SCAN, &mut Trail::default(), &mut |tc| {
                    if last || pick.is_none() {
                        pick = Some(tc);
                    }
                });
                pick
            };
            for last in [false, true] {
                let plan = |ac: f64| coast_len(ac, last).and_then(|tc| build(ac, tc));
                let e = |ac: f64| plan(ac).map(|p| p.end().p - s1.p);
                let mut br = [-am, am, 0.0, s0.a, s1.a];
                let mut found: Option<Plan1> = None;
                let mut trail = Trail::default();
                scan_pieces(&e, &mut br, -am, am, &mut trail, &mut |ac| {
                    keep_first_fit(pr, t, &mut found, || plan(ac))
                });
                if found.is_some() {
                    return found;
                }
            }
        }
    }
    None
}

/// Scan points of the four-switch family.
const FOUR_SWITCH_SCAN: usize = 64;

/// The time-fixed profiles with jerk `s, -s, s, -s` (`s = +-1`, full jerk,
/// no plateau; segments may be empty) and durations `(x, y, P - x, Q -
/// y)`: the end acceleration and the duration fix `P` and `Q`, the end
/// velocity is linear in `y` (so `y` follows from `x`), and `x` is a root
/// of the end-position error. These stretch an optimum whose acceleration
/// does not pass zero where a cruise could be put. No allocation.
fn four_switch(pr: &Prepared, t: f64) -> Option<Plan1> {
    let (s0, s1, lim) = (pr.s0, pr.s1, &pr.lim);
    for sg in [1.0, -1.0] {
        let jj = sg * lim.j_max;
        let a_d = (s1.a - s0.a) / jj;
        let (pp, qq) = (0.5 * (t + a_d), 0.5 * (t - a_d));
        if pp < 0.0 || qq < 0.0 {
            continue;
        }
        let build = |x: f64, y: f64| {
            let mut p = Plan1::empty(s0);
            p.push(x, jj);
            p.push(y, -jj);
            p.push((pp - x).max(0.0), jj);
            p.push((qq - y).max(0.0), -jj);
            p
        };
        let solve_y = |x: f64| -> Option<Plan1> {
            let v_at = |y: f64| build(x, y).end().v;
            let (c0, c1) = (v_at(0.0), v_at(qq) - v_at(0.0));
            if c1 == 0.0 {
                return None;
            }
            let y = (s1.v - c0) / c1 * qq;
            if !(y >= 0.0 && y <= qq) {
                return None;
            }
            Some(build(x, y))
        };
        let f = |x: f64| solve_y(x).map(|p| p.end().p - s1.p);
        let mut found: Option<Plan1> = None;
        roots(
            &f,
            0.0,
            pp,
            FOUR_SWITCH_SCAN,
            &mut Trail::default(),
            &mut |x| keep_first_fit(pr, t, &mut found, || solve_y(x)),
        );
        if found.is_some() {
            return found;
        }
    }
    None
}

/// The durations one axis can take: its minimum time, and the blocked
/// intervals above it (Berscheid & Kroeger 2021: durations between two
/// time-extremal profiles that no profile takes, e.g. with a non-zero
/// target velocity an axis just slower than its fastest pass would have to
/// turn back and pass again).
///
/// The time-extremal profiles (the valid profiles of the families of
/// [`plan_axis`]) bound the intervals of reachable durations; between two
/// neighbouring ones, reachability is the same everywhere and is decided
/// by solving the time-fixed problem at the midpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisDurations {
    /// The time-optimal plan.
    pub optimal: Plan1,
    /// Its duration, s.
    pub t_min_s: f64,
    /// Open intervals of durations above `t_min_s` the axis cannot take, s
    /// (`to` may be infinite).
    pub blocked_s: Vec<(f64, f64)>,
    pr: Prepared,
    /// Time-extremal profiles: total scaled duration (braking included)
    /// and the scaled plan from the braked state, by duration.
    extremal: Vec<(f64, Plan1)>,
}

impl AxisDurations {
    /// Analyse one axis.
    pub fn new(s0: State, s1: State, lim: &Limits) -> Result<Self, PlanError> {
        let pr = Prepared::new(s0, s1, lim)?;
        let tb = pr.brake_time();
        let mut extremal = Vec::new();
        extremals(&pr, &mut |p| extremal.push((tb + p.duration_s(), p)));
        extremal.sort_by(|a, b| a.0.total_cmp(&b.0));
        extremal.dedup_by(|b, a| b.0 - a.0 <= 1e-10 * (1.0 + a.0));
        let Some(&(t0, opt)) = extremal.first() else {
            return Err(PlanError(format!(
                "no profile found from {s0:?} to {s1:?} with {lim:?} (please report: this is a planner bug)"
            )));
        };
        let mut blocked = Vec::new();
        for k in 0..extremal.len() {
            let lo = extremal[k].0;
            let (hi, probe) = match extremal.get(k + 1) {
                Some(e) => (e.0, 0.5 * (lo + e.0)),
                None => (f64::INFINITY, 2.0 * lo + 1.0),
            };
            if time_fixed(&pr, &opt, probe - tb).is_none() {
                blocked.push((pr.scale.time(lo), pr.scale.time(hi)));
            }
        }
        Ok(Self {
            optimal: pr.finish(&opt),
            t_min_s: pr.scale.time(t0),
            blocked_s: blocked,
            pr,
            extremal,
        })
    }

    /// Is `t_s` below the minimum or inside a blocked interval?
    pub fn is_blocked(&self, t_s: f64) -> bool {
        t_s < self.t_min_s || self.blocked_s.iter().any(|&(a, b)| a < t_s && t_s < b)
    }

    /// Durations worth trying for synchronisation: the minimum and the
    /// upper ends of the blocked intervals, s.
    fn candidates(&self) -> impl Iterator<Item = f64> + '_ {
        std::iter::once(self.t_min_s)
            .chain(self.blocked_s.iter().map(|b| b.1).filter(|t| t.is_finite()))
    }

    /// A plan of exactly `t_s` (to rounding), if the axis can take it.
    pub fn plan_for(&self, t_s: f64) -> Option<Plan1> {
        let ts = self.pr.scale.scaled_time(t_s);
        for (d, p) in &self.extremal {
            if (ts - d).abs() <= 1e-12 * (1.0 + d) {
                return Some(self.pr.finish(p));
            }
        }
        let opt = self.extremal[0].1;
        time_fixed(&self.pr, &opt, ts - self.pr.brake_time()).map(|p| self.pr.finish(&p))
    }
}

/// A synchronised multi-axis plan.
#[derive(Clone, Debug, PartialEq)]
pub struct SyncPlan {
    /// Common duration, s.
    pub duration_s: f64,
    /// Each axis alone: its minimum time, s.
    pub axis_min_s: Vec<f64>,
    /// Per-axis plans, each lasting `duration_s`.
    pub plans: Vec<Plan1>,
    /// Per-axis blocked duration intervals above its minimum, s (open
    /// intervals; the upper end may be infinite).
    pub blocked_s: Vec<Vec<(f64, f64)>>,
}

/// One axis's planning problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisTask {
    /// Start state.
    pub start: State,
    /// Target state.
    pub target: State,
    /// Limits.
    pub limits: Limits,
}

/// Plan several axes to arrive together at the earliest common duration:
/// the smallest of the axes' minimum times and blocked-interval ends that
/// is at least every axis's minimum and inside no axis's blocked interval
/// (as Ruckig synchronises).
pub fn plan_sync(tasks: &[AxisTask]) -> Result<SyncPlan, PlanError> {
    let mut axes = Vec::with_capacity(tasks.len());
    for (i, t) in tasks.iter().enumerate() {
        axes.push(
            AxisDurations::new(t.start, t.target, &t.limits)
                .map_err(|e| PlanError(format!("dof {i}: {e}")))?,
        );
    }
    let t_max = axes.iter().map(|a| a.t_min_s).fold(0.0, f64::max);
    let mut cands: Vec<f64> = axes
        .iter()
        .flat_map(|a| a.candidates())
        .filter(|&t| t >= t_max)
        .collect();
    cands.sort_by(f64::total_cmp);
    'next: for &t in &cands {
        if axes.iter().any(|a| a.is_blocked(t)) {
            continue;
        }
        let mut plans = Vec::with_capacity(axes.len());
        for a in &axes {
            match a.plan_for(t) {
                Some(p) => plans.push(p),
                None => continue 'next,
            }
        }
        return Ok(SyncPlan {
            duration_s: t,
            axis_min_s: axes.iter().map(|a| a.t_min_s).collect(),
            plans,
            blocked_s: axes.iter().map(|a| a.blocked_s.clone()).collect(),
        });
    }
    Err(PlanError(format!(
        "no common duration >= {t_max} s found for the {} dofs (please report: this is a planner bug)",
        axes.len()
    )))
}
/// A piecewise-constant-jerk trajectory of any length (concatenated plans),
/// starting at its own t = 0: used by motion files (moves, trapezoidal
/// pulses).
#[derive(Clone, Debug, PartialEq)]
pub struct AxisTrajectory {
    /// Segment start times, s (increasing, first 0).
    t: Vec<f64>,
    /// State at each segment start.
    s: Vec<State>,
    /// Jerk in each segment, units/s^3.
    j: Vec<f64>,
}

impl AxisTrajectory {
    /// Build from a start state and segments.
    pub fn new(start: State, segments: &[Segment]) -> Self {
        let mut t = vec![0.0];
        let mut s = vec![start];
        let mut j = Vec::new();
        for g in segments {
            let last = *s.last().unwrap();
            j.push(g.jerk);
            s.push(step(last, g.duration_s, g.jerk));
            t.push(t.last().unwrap() + g.duration_s);
        }
        j.push(0.0);
        Self { t, s, j }
    }
    /// Total duration of the segments, s.
    pub fn duration_s(&self) -> f64 {
        *self.t.last().unwrap()
    }
    /// `[p, v, a, j]` at `t_s` (s): the start state held before 0 (jerk 0,
    /// constant acceleration), the final acceleration held after the end.
    /// No allocation.
    pub fn at(&self, t_s: f64) -> [f64; 4] {
        let i = match self.t.binary_search_by(|x| x.total_cmp(&t_s)) {
            Ok(i) => i,
            Err(0) => 0,
            Err(i) => i - 1,
        };
        let (d, j) = if t_s < 0.0 {
            (t_s, 0.0)
        } else {
            (t_s - self.t[i], self.j[i])
        };
        let e = step(self.s[i], d, j);
        [e.p, e.v, e.a, j]
    }
}

/// `amb motion plan`: read the JSON problem, return the JSON answer (see
/// the crate README). `sample_dt_s` (s, > 0) adds the sampled trajectory:
/// `"t_s": [...]` and per dof `"p"`, `"v"`, `"a"`, `"j"` arrays.
pub fn plan_command(
    stdin_json: &str,
    sample_dt_s: Option<f64>,
) -> Result<String, PlanCommandError> {
    use serde_json::{json, Value};
    use PlanCommandErrorKind::{BadProblem, BadSample, NoPlan, NotJson};
    let bad = |m: &str| PlanCommandError::new(BadProblem, m);
    let v: Value = serde_json::from_str(stdin_json)
        .map_err(|e| PlanCommandError::new(NotJson, format!("input is not JSON: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| bad("input must be an object {\"dofs\": [...]}"))?;
    for k in obj.keys() {
        if k != "dofs" {
            return Err(bad(&format!("unknown key `{k}` (expected only `dofs`)")));
        }
    }
    let dofs = obj
        .get("dofs")
        .and_then(|d| d.as_array())
        .ok_or_else(|| bad("`dofs` must be an array of objects"))?;
    if dofs.is_empty() {
        return Err(bad("`dofs` is empty"));
    }
    const KEYS: [&str; 9] = ["p0", "v0", "a0", "p1", "v1", "a1", "vmax", "amax", "jmax"];
    let mut tasks = Vec::new();
    for (i, d) in dofs.iter().enumerate() {
        let o = d
            .as_object()
            .ok_or_else(|| bad(&format!("dofs[{i}] must be an object")))?;
        for k in o.keys() {
            if !KEYS.contains(&k.as_str()) {
                return Err(bad(&format!(
                    "dofs[{i}].{k}: unknown key (allowed: {})",
                    KEYS.join(", ")
                )));
            }
        }
        let mut x = [0.0; 9];
        for (n, k) in KEYS.iter().enumerate() {
            x[n] = o
                .get(*k)
                .ok_or_else(|| bad(&format!("dofs[{i}].{k}: missing")))?
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(&format!("dofs[{i}].{k}: must be a finite number")))?;
        }
        tasks.push(AxisTask {
            start: State {
                p: x[0],
                v: x[1],
                a: x[2],
            },
            target: State {
                p: x[3],
                v: x[4],
                a: x[5],
            },
            limits: Limits {
                v_max: x[6],
                a_max: x[7],
                j_max: x[8],
            },
        });
    }
    // What the input can be refused for (bad limits, a target outside
    // them) is told apart from what the planner cannot solve.
    for (i, t) in tasks.iter().enumerate() {
        check_limits(&t.limits).map_err(|e| bad(&format!("dofs[{i}]: {e}")))?;
        admissible(t.target, &t.limits, true)
            .map_err(|e| bad(&format!("dofs[{i}]: target: {e}")))?;
    }
    let sp = plan_sync(&tasks).map_err(|e| PlanCommandError::new(NoPlan, e.0))?;
    let mut out_dofs: Vec<Value> = sp
        .axis_min_s
        .iter()
        .map(|d| json!({ "duration_s": d }))
        .collect();
    let mut out = json!({ "duration_s": sp.duration_s });
    if let Some(dt) = sample_dt_s {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlanCommandError::new(
                BadSample,
                format!("--sample {dt}: must be > 0 s"),
            ));
        }
        let n = (sp.duration_s / dt).floor() as usize;
        if n > 10_000_000 {
            return Err(PlanCommandError::new(
                BadSample,
                format!("--sample {dt}: {n} samples is too many"),
            ));
        }
        let mut ts: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        if ts.last().is_none_or(|&l| l < sp.duration_s) {
            ts.push(sp.duration_s);
        }
        for (d, p) in out_dofs.iter_mut().zip(&sp.plans) {
            let s: Vec<[f64; 4]> = ts.iter().map(|&t| p.at(t)).collect();
            d["p"] = json!(s.iter().map(|x| x[0]).collect::<Vec<_>>());
            d["v"] = json!(s.iter().map(|x| x[1]).collect::<Vec<_>>());
            d["a"] = json!(s.iter().map(|x| x[2]).collect::<Vec<_>>());
            d["j"] = json!(s.iter().map(|x| x[3]).collect::<Vec<_>>());
        }
        out["t_s"] = json!(ts);
    }
    out["dofs"] = Value::Array(out_dofs);
    Ok(out.to_string())
}

/// What kind of refusal a [`PlanCommandError`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum PlanCommandErrorKind {
    /// The input is not JSON.
    NotJson,
    /// JSON, but not the documented problem (a key missing or unknown, a
    /// value not a finite number, a limit not positive, a target outside
    /// the limits).
    BadProblem,
    /// A valid problem the planner found no plan for (times or lengths
    /// beyond the range of f64, or a gap of the planner: see the module
    /// doc's "Limits of this planner").
    NoPlan,
    /// The `--sample` step is not positive or gives too many samples.
    BadSample,
}

/// Why [`plan_command`] gave no answer; the message names the input key.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct PlanCommandError {
    kind: PlanCommandErrorKind,
    message: String,
}

impl PlanCommandError {
    fn new(kind: PlanCommandErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            message: message.into(),
        }
    }

    /// What kind of refusal this is.
    pub fn kind(&self) -> PlanCommandErrorKind {
        self.kind
    }
}
