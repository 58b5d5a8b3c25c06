//! Time-optimal jerk-limited trajectories, written by hand.
//!
//! # Problem
//! One axis: position `p`, velocity `v`, acceleration `a`, jerk `j`, with
//! `|v| <= v_max`, `|a| <= a_max`, `|j| <= j_max`; from a start state to a
//! target state, both *admissible*: within the limits and such that the
//! velocity limit is not inevitably crossed (`|v +- a|a|/(2 j_max)| <=
//! v_max`, i.e. the start can be braked to `a = 0`, and the target can be
//! reached from `a = 0`, without leaving `[-v_max, v_max]`).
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
//! (tested against an independent closed form).
//!
//! # Synchronisation
//! For a fixed duration `T` we use the profiles "second-order optimal
//! transfer to a cruise velocity `v_c`, cruise, second-order optimal transfer
//! to the target", `|v_c| <= v_max` (and `v_c = 0`, i.e. waiting, when the
//! transfers alone reach the target). Their durations `T(v_c)` are sampled
//! and refined into intervals; the complement, above the axis's own minimum
//! time, are its *blocked intervals* (durations it cannot take, e.g. with a
//! non-zero target velocity: just slower than the fastest pass, an axis
//! would have to turn back and pass again). The synchronised duration is
//! the earliest `T >= max_i T_min,i` outside every axis's blocked set.
//!
//! Where this is exact: rest-to-rest and any start/target with `a0 = a1 =
//! 0` (the optimum passes `a = 0` and every slower duration is a cruise
//! profile). With `a0 != 0` or `a1 != 0`, an axis whose minimum-time profile
//! never passes `a = 0` is used as is at its own `T_min`; durations strictly
//! between its `T_min` and the start of its cruise-profile intervals are
//! treated as blocked, which can make the synchronised time later than the
//! true earliest one (never infeasible).

/// Segments in one plan at most.
pub const MAX_SEGMENTS: usize = 8;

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
/// `a = 0` inside a segment). Returns the end state.
fn validate(plan: &Plan1, lim: &Limits) -> Option<State> {
    let vt = lim.v_max * (1.0 + REL_TOL) + 1e-12;
    let at = lim.a_max * (1.0 + REL_TOL) + 1e-12;
    let mut s = plan.start;
    for g in plan.segments() {
        if g.jerk.abs() > lim.j_max * (1.0 + REL_TOL) {
            return None;
        }
        let e = step(s, g.duration_s, g.jerk);
        if e.a.abs() > at || e.v.abs() > vt {
            return None;
        }
        if g.jerk != 0.0 && s.a * e.a < 0.0 {
            let vx = s.v - s.a * s.a / (2.0 * g.jerk);
            if vx.abs() > vt {
                return None;
            }
        }
        s = e;
    }
    Some(s)
}

/// Find the roots of `f` on `[lo, hi]` (f may be undefined: `None`) by
/// scanning `n` intervals and refining sign changes; calls `found(x)`.
fn roots<F: Fn(f64) -> Option<f64>>(
    f: &F,
    lo: f64,
    hi: f64,
    n: usize,
    found: &mut impl FnMut(f64),
) {
    if hi
        .partial_cmp(&lo)
        .is_none_or(|o| o == std::cmp::Ordering::Less)
    {
        return;
    }
    let mut xa = lo;
    let mut fa = f(lo);
    if fa == Some(0.0) {
        found(lo);
    }
    for i in 1..=n {
        let xb = if i == n {
            hi
        } else {
            lo + (hi - lo) * (i as f64) / (n as f64)
        };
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
    found: &mut impl FnMut(f64),
) {
    for x in br.iter_mut() {
        *x = x.clamp(lo, hi);
    }
    br.sort_unstable_by(f64::total_cmp);
    for w in br.windows(2) {
        if w[1] > w[0] {
            roots(f, w[0], w[1], SCAN, found);
        }
    }
}

/// Time-optimal plan for one axis from `s0` to `s1`. No allocation.
pub fn plan_axis(s0: State, s1: State, lim: &Limits) -> Result<Plan1, PlanError> {
    check_limits(lim).map_err(PlanError)?;
    admissible(s0, lim, false).map_err(|e| PlanError(format!("start: {e}")))?;
    admissible(s1, lim, true).map_err(|e| PlanError(format!("target: {e}")))?;
    let mut best: Option<(f64, Plan1)> = None;
    let ptol = 1e-10 * (1.0 + s1.p.abs().max(s0.p.abs()));
    let mut consider = |plan: Plan1| {
        if let Some(e) = validate(&plan, lim) {
            if (e.p - s1.p).abs() <= ptol && (e.v - s1.v).abs() <= 1e-9 * (1.0 + lim.v_max) {
                let t = plan.duration_s();
                if best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, plan));
                }
            }
        }
    };
    // Already there.
    if s0 == s1 && s0.v == 0.0 && s0.a == 0.0 {
        return Ok(Plan1::empty(s0));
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
        scan_pieces(&f1, &mut br[..nb], lo, hi, &mut |x| {
            if let Some(p) = build_n1(x) {
                consider(p)
            }
        });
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
        let mut br = [0.0, tmax, -q0 / (j * am), (mm * mm - q0) / (j * am)];
        scan_pieces(&f2, &mut br, 0.0, tmax, &mut |x| {
            if let Some(p) = build_n2(x) {
                consider(p)
            }
        });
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
    best.map(|(_, p)| p).ok_or_else(|| {
        PlanError(format!(
            "no profile found from {s0:?} to {s1:?} with {lim:?} (please report: this is a planner bug)"
        ))
    })
}

/// Cruise-family profile for a cruise velocity `vc` (see the module doc):
/// `(duration, plan)` if it exists.
fn cruise_profile(s0: State, s1: State, lim: &Limits, vc: f64) -> Option<(f64, Plan1)> {
    let pa = transfer2_best(s0.v, s0.a, vc, 0.0, lim)?;
    let pb = transfer2_best(vc, 0.0, s1.v, s1.a, lim)?;
    let mut p = Plan1::empty(s0);
    p.extend(&pa);
    p.extend(&pb);
    let gap = s1.p - p.end().p;
    let tc = if vc == 0.0 {
        if gap.abs() <= 1e-12 * (1.0 + s1.p.abs()) {
            0.0
        } else {
            return None;
        }
    } else {
        gap / vc
    };
    if tc < 0.0 {
        return None;
    }
    let mut q = Plan1::empty(s0);
    q.extend(&pa);
    q.push(tc, 0.0);
    q.extend(&pb);
    validate(&q, lim)?;
    Some((q.duration_s(), q))
}

/// One interval of durations an axis can take with cruise-family profiles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DurationInterval {
    /// Shortest duration, s.
    pub from_s: f64,
    /// Longest duration, s (`f64::INFINITY` if unbounded).
    pub to_s: f64,
    vc_from: f64,
    vc_to: f64,
}

/// Durations one axis can take, beyond its minimum time.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisDurations {
    /// The time-optimal plan.
    pub optimal: Plan1,
    /// Its duration, s.
    pub t_min_s: f64,
    /// Intervals of achievable durations (cruise family), sorted by start.
    pub intervals: Vec<DurationInterval>,
    s0: State,
    s1: State,
    lim: Limits,
}

/// Grid points per sign of the cruise velocity.
const GRID: usize = 48;

impl AxisDurations {
    /// Analyse one axis.
    pub fn new(s0: State, s1: State, lim: &Limits) -> Result<Self, PlanError> {
        let optimal = plan_axis(s0, s1, lim)?;
        let t_min_s = optimal.duration_s();
        let mut intervals = Vec::new();
        let tf = |vc: f64| cruise_profile(s0, s1, lim, vc).map(|x| x.0);
        if let Some((t0, _)) = cruise_profile(s0, s1, lim, 0.0) {
            intervals.push(DurationInterval {
                from_s: t0,
                to_s: f64::INFINITY,
                vc_from: 0.0,
                vc_to: 0.0,
            });
        }
        for sg in [1.0f64, -1.0] {
            let xs: Vec<f64> = (1..=GRID)
                .map(|k| sg * lim.v_max * ((k as f64) / (GRID as f64)).powi(2))
                .collect();
            let ts: Vec<Option<f64>> = xs.iter().map(|&x| tf(x)).collect();
            let mut k = 0;
            while k < GRID {
                if ts[k].is_none() {
                    k += 1;
                    continue;
                }
                let k0 = k;
                while k < GRID && ts[k].is_some() {
                    k += 1;
                }
                let k1 = k - 1;
                // Points of the piece, with refined edges.
                let mut pts: Vec<(f64, f64)> = (k0..=k1).map(|i| (xs[i], ts[i].unwrap())).collect();
                let inner_edge = if k0 > 0 {
                    Some(edge(&tf, xs[k0], xs[k0 - 1]))
                } else {
                    // towards vc = 0
                    let tiny = sg * lim.v_max * 1e-12;
                    match tf(tiny) {
                        Some(t) => Some((tiny, t)),
                        None => Some(edge(&tf, xs[0], tiny)),
                    }
                };
                if let Some(e) = inner_edge {
                    pts.insert(0, e);
                }
                if k1 + 1 < GRID {
                    pts.push(edge(&tf, xs[k1], xs[k1 + 1]));
                }
                let unbounded = k0 == 0 && tf(sg * lim.v_max * 1e-12).is_some();
                let (mut imin, mut imax) = (0, 0);
                for (i, p) in pts.iter().enumerate() {
                    if p.1 < pts[imin].1 {
                        imin = i;
                    }
                    if p.1 > pts[imax].1 {
                        imax = i;
                    }
                }
                let (vmin, tmin) = golden(&tf, &pts, imin, true);
                let (vmax, tmax) = if unbounded {
                    (pts[0].0, f64::INFINITY)
                } else {
                    golden(&tf, &pts, imax, false)
                };
                intervals.push(DurationInterval {
                    from_s: tmin,
                    to_s: tmax,
                    vc_from: vmin,
                    vc_to: vmax,
                });
            }
        }
        intervals.sort_by(|a, b| a.from_s.total_cmp(&b.from_s));
        Ok(Self {
            optimal,
            t_min_s,
            intervals,
            s0,
            s1,
            lim: *lim,
        })
    }

    /// Can the axis take exactly `t_s`? (cruise family or its optimum)
    pub fn can_take(&self, t_s: f64) -> bool {
        self.is_optimal_time(t_s)
            || self
                .intervals
                .iter()
                .any(|i| t_s >= i.from_s && t_s <= i.to_s)
    }

    fn is_optimal_time(&self, t_s: f64) -> bool {
        (t_s - self.t_min_s).abs() <= 1e-12 * (1.0 + self.t_min_s)
    }

    /// Earliest achievable duration `>= t_s`.
    pub fn next_from(&self, t_s: f64) -> Option<f64> {
        if self.can_take(t_s) {
            return Some(t_s);
        }
        let mut best = if self.t_min_s > t_s {
            Some(self.t_min_s)
        } else {
            None
        };
        for i in &self.intervals {
            if i.from_s > t_s && best.is_none_or(|b| i.from_s < b) {
                best = Some(i.from_s);
            }
        }
        best
    }

    /// Blocked intervals above the minimum time, s: durations in `(from,
    /// to)` the axis cannot take.
    pub fn blocked(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut reach = self.t_min_s;
        for i in &self.intervals {
            if i.to_s <= reach {
                continue;
            }
            if i.from_s > reach * (1.0 + 1e-12) + 1e-15 {
                out.push((reach, i.from_s));
            }
            reach = reach.max(i.to_s);
        }
        if reach.is_finite() {
            out.push((reach, f64::INFINITY));
        }
        out
    }

    /// A plan of exactly `t_s` (within 1e-9 s), if the axis can take it.
    pub fn plan_for(&self, t_s: f64) -> Option<Plan1> {
        if self.is_optimal_time(t_s) {
            return Some(self.optimal);
        }
        let tf = |vc: f64| cruise_profile(self.s0, self.s1, &self.lim, vc).map(|x| x.0 - t_s);
        for i in &self.intervals {
            if !(t_s >= i.from_s && t_s <= i.to_s) {
                continue;
            }
            if i.vc_from == 0.0 && i.vc_to == 0.0 {
                // wait at vc = 0: put the extra time into the cruise
                let (t0, p) = cruise_profile(self.s0, self.s1, &self.lim, 0.0)?;
                return Some(stretch_zero_cruise(p, t_s - t0));
            }
            let fa = tf(i.vc_from)?;
            if fa.abs() <= 1e-12 * (1.0 + t_s) {
                return cruise_profile(self.s0, self.s1, &self.lim, i.vc_from).map(|x| x.1);
            }
            let (xb, fb) = if i.to_s.is_infinite() {
                // walk towards vc = 0 until the duration exceeds t_s
                let mut x = i.vc_from;
                let mut fx = fa;
                for _ in 0..200 {
                    if fx > 0.0 {
                        break;
                    }
                    x *= 0.5;
                    fx = tf(x)?;
                }
                (x, fx)
            } else {
                (i.vc_to, tf(i.vc_to)?)
            };
            if fb.abs() <= 1e-12 * (1.0 + t_s) {
                return cruise_profile(self.s0, self.s1, &self.lim, xb).map(|x| x.1);
            }
            if fa * fb > 0.0 {
                continue;
            }
            let x = refine(&tf, i.vc_from, fa, xb, fb);
            if let Some((t, p)) = cruise_profile(self.s0, self.s1, &self.lim, x) {
                if (t - t_s).abs() <= 1e-9 {
                    return Some(p);
                }
            }
        }
        None
    }
}

/// Insert `extra` seconds of zero-velocity waiting into a `vc = 0` profile.
fn stretch_zero_cruise(p: Plan1, extra: f64) -> Plan1 {
    // The cruise-family profile is [pa (3), cruise, pb (3)] with empty
    // segments dropped; the wait goes where the velocity and acceleration
    // are both zero: after the first part.
    let mut out = Plan1::empty(p.start);
    let mut s = p.start;
    let mut done = false;
    for g in p.segments() {
        if !done && s.v.abs() <= 1e-12 && s.a.abs() <= 1e-12 && g.jerk != 0.0 && out.len > 0 {
            out.push(extra, 0.0);
            done = true;
        }
        out.push(g.duration_s, g.jerk);
        s = step(s, g.duration_s, g.jerk);
    }
    if !done {
        if p.start.v == 0.0 && p.start.a == 0.0 {
            let mut o2 = Plan1::empty(p.start);
            o2.push(extra, 0.0);
            o2.extend(p.segments());
            return o2;
        }
        out.push(extra, 0.0);
    }
    out
}

/// Golden-section refinement of a sampled extreme at `pts[i]`.
fn golden<F: Fn(f64) -> Option<f64>>(f: &F, pts: &[(f64, f64)], i: usize, min: bool) -> (f64, f64) {
    let sgn = if min { 1.0 } else { -1.0 };
    let (mut a, mut b) = (
        pts[i.saturating_sub(1)].0,
        pts[(i + 1).min(pts.len() - 1)].0,
    );
    let mut best = pts[i];
    let g = 0.618_033_988_749_894_9;
    for _ in 0..60 {
        let x1 = b - g * (b - a);
        let x2 = a + g * (b - a);
        let (f1, f2) = (f(x1), f(x2));
        for (x, fx) in [(x1, f1), (x2, f2)] {
            if let Some(v) = fx {
                if sgn * v < sgn * best.1 {
                    best = (x, v);
                }
            }
        }
        match (f1, f2) {
            (Some(u), Some(w)) if sgn * u < sgn * w => b = x2,
            (Some(_), Some(_)) => a = x1,
            (Some(_), None) => b = x2,
            (None, Some(_)) => a = x1,
            (None, None) => break,
        }
        if (b - a).abs() <= 1e-15 * (a.abs() + b.abs()) {
            break;
        }
    }
    best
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
    /// Per-axis blocked duration intervals above its minimum, s.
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

/// Plan several axes to arrive together at the earliest common duration.
pub fn plan_sync(tasks: &[AxisTask]) -> Result<SyncPlan, PlanError> {
    let mut axes = Vec::with_capacity(tasks.len());
    for (i, t) in tasks.iter().enumerate() {
        axes.push(
            AxisDurations::new(t.start, t.target, &t.limits)
                .map_err(|e| PlanError(format!("dof {i}: {e}")))?,
        );
    }
    let mut t = axes.iter().map(|a| a.t_min_s).fold(0.0, f64::max);
    'outer: for _ in 0..1000 {
        for (i, a) in axes.iter().enumerate() {
            match a.next_from(t) {
                Some(n) if n == t => {}
                Some(n) => {
                    t = n;
                    continue 'outer;
                }
                None => {
                    return Err(PlanError(format!(
                        "dof {i}: no duration >= {t} s is reachable"
                    )))
                }
            }
        }
        // every axis can take t
        let mut plans = Vec::with_capacity(axes.len());
        for a in axes.iter() {
            match a.plan_for(t) {
                Some(p) => plans.push(p),
                None => {
                    t = t * (1.0 + 1e-12) + 1e-12;
                    continue 'outer;
                }
            }
        }
        return Ok(SyncPlan {
            duration_s: t,
            axis_min_s: axes.iter().map(|a| a.t_min_s).collect(),
            plans,
            blocked_s: axes.iter().map(|a| a.blocked()).collect(),
        });
    }
    Err(PlanError(
        "synchronisation did not converge (please report)".into(),
    ))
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
    /// value not a finite number).
    BadProblem,
    /// A well-formed problem the planner cannot solve (limits not
    /// positive, a target it cannot reach).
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
