//! The jerk-limited planner against independent truth: limits under dense
//! sampling, final states, closed-form rest-to-rest minimum times, the
//! Pontryagin structure of the optimum, and synchronisation (common end,
//! no earlier common time, checked with an independent brute force of the
//! blocked intervals).

use amb_motion::plan::{admissible, plan_axis, plan_sync, AxisTask, Limits, Plan1, State};

// Deterministic test randomness.
use amb_testkit::XorShift as Rng;

/// Random limits and admissible states.
trait Random {
    fn limits(&mut self) -> Limits;
    fn state(&mut self, l: &Limits, target: bool, zero_v: bool, zero_a: bool) -> State;
}

impl Random for Rng {
    fn limits(&mut self) -> Limits {
        Limits {
            v_max: 10f64.powf(self.range(-1.0, 1.0)),
            a_max: 10f64.powf(self.range(-1.0, 1.0)),
            j_max: 10f64.powf(self.range(-1.0, 1.5)),
        }
    }
    /// A random admissible state; `zero_a`: a = 0; `zero_v`: v = 0.
    fn state(&mut self, l: &Limits, target: bool, zero_v: bool, zero_a: bool) -> State {
        loop {
            let s = State {
                p: self.range(-3.0, 3.0),
                v: if zero_v {
                    0.0
                } else {
                    self.range(-l.v_max, l.v_max)
                },
                a: if zero_a {
                    0.0
                } else {
                    self.range(-l.a_max, l.a_max)
                },
            };
            if admissible(s, l, target).is_ok() {
                return s;
            }
        }
    }
}

/// `n` random cases from `seed`: limits, an admissible start and an
/// admissible target, `(v = 0, a = 0)` for case `i` as `zero(i)` says.
fn random_cases(
    seed: u64,
    n: usize,
    zero: impl Fn(usize) -> (bool, bool),
) -> impl Iterator<Item = (usize, Limits, State, State)> {
    let mut r = Rng(seed);
    (0..n).map(move |i| {
        let l = r.limits();
        let (zv, za) = zero(i);
        let s0 = r.state(&l, false, zv, za);
        let s1 = r.state(&l, true, zv, za);
        (i, l, s0, s1)
    })
}

/// Closed-form minimum time of a rest-to-rest double-S move (Biagiotti &
/// Melchiorri, Trajectory Planning for Automatic Machines, sec. 3.4),
/// written independently of the planner.
fn double_s_time(d: f64, l: &Limits) -> f64 {
    let d = d.abs();
    if d == 0.0 {
        return 0.0;
    }
    let (v, a, j) = (l.v_max, l.a_max, l.j_max);
    // time to reach v_max from rest (and acceleration-phase length)
    let ta_v = if v * j >= a * a {
        a / j + v / a
    } else {
        2.0 * (v / j).sqrt()
    };
    if d >= v * ta_v {
        return d / v + ta_v;
    }
    let tj = a / j;
    let ta = 0.5 * (tj + (tj * tj + 4.0 * d / a).sqrt());
    if ta >= 2.0 * tj {
        2.0 * ta
    } else {
        4.0 * (d / (2.0 * j)).cbrt()
    }
}

/// Dense check of the limits and the final state of a plan.
fn check_plan(p: &Plan1, s1: State, l: &Limits, what: &str) {
    let tol = 1.0 + 1e-9;
    let t_end = p.duration_s();
    let n = 4000;
    for k in 0..=n {
        let t = t_end * k as f64 / n as f64;
        let [_, v, a, j] = p.at(t);
        assert!(
            v.abs() <= l.v_max * tol + 1e-12,
            "{what}: v = {v} > {} at t = {t}",
            l.v_max
        );
        assert!(
            a.abs() <= l.a_max * tol + 1e-12,
            "{what}: a = {a} > {} at t = {t}",
            l.a_max
        );
        assert!(j.abs() <= l.j_max * tol, "{what}: j = {j} at t = {t}");
    }
    // and at every segment boundary
    let mut t = 0.0;
    for g in p.segments() {
        assert!(g.duration_s >= 0.0);
        t += g.duration_s;
        let [_, v, a, _] = p.at(t);
        assert!(
            v.abs() <= l.v_max * tol + 1e-12 && a.abs() <= l.a_max * tol + 1e-12,
            "{what}: at boundary {t}"
        );
    }
    let e = p.end();
    assert!(
        (e.p - s1.p).abs() <= 1e-9,
        "{what}: p end {} vs {}",
        e.p,
        s1.p
    );
    assert!(
        (e.v - s1.v).abs() <= 1e-9,
        "{what}: v end {} vs {}",
        e.v,
        s1.v
    );
    assert!(
        (e.a - s1.a).abs() <= 1e-9,
        "{what}: a end {} vs {}",
        e.a,
        s1.a
    );
}

#[test]
fn rest_to_rest_durations_equal_the_closed_form() {
    let mut r = Rng(0x1234_5678_9abc_def1);
    for i in 0..5000 {
        let l = r.limits();
        let s0 = State {
            p: r.range(-3.0, 3.0),
            v: 0.0,
            a: 0.0,
        };
        // distances across all regimes (tiny to long)
        let d = 10f64.powf(r.range(-4.0, 1.5)) * if r.next_f64() < 0.5 { -1.0 } else { 1.0 };
        let s1 = State {
            p: s0.p + d,
            v: 0.0,
            a: 0.0,
        };
        let p = plan_axis(s0, s1, &l).unwrap();
        let want = double_s_time(d, &l);
        assert!(
            (p.duration_s() - want).abs() <= 1e-9 * (1.0 + want),
            "case {i}: {} vs closed form {want} (d = {d}, {l:?})",
            p.duration_s()
        );
        check_plan(&p, s1, &l, &format!("rest case {i}"));
    }
}

#[test]
fn arbitrary_states_stay_within_limits_and_end_on_target() {
    let zero = |i| (i % 4 == 1, i % 4 == 2);
    for (i, l, s0, s1) in random_cases(0xdead_beef_cafe_f00d, 20000, zero) {
        let p = plan_axis(s0, s1, &l).unwrap_or_else(|e| panic!("case {i}: {e}"));
        check_plan(&p, s1, &l, &format!("case {i} {s0:?} -> {s1:?} {l:?}"));
    }
}

/// Pontryagin's necessary conditions, checked on the result independently
/// of how it was found: every segment is bang (|j| = j_max) or a constraint
/// arc (|a| = a_max, or a = 0 at |v| = v_max); at most 7 segments.
#[test]
fn optimal_profiles_have_the_bang_bang_structure() {
    for (i, l, s0, s1) in random_cases(42, 10000, |_| (false, false)) {
        let p = plan_axis(s0, s1, &l).unwrap();
        assert!(
            p.segments().len() <= 7,
            "case {i}: {} segments",
            p.segments().len()
        );
        let mut t = 0.0;
        for g in p.segments() {
            let [_, v, a, _] = p.at(t + 0.5 * g.duration_s);
            if g.jerk == 0.0 {
                let on_a = (a.abs() - l.a_max).abs() <= 1e-7 * l.a_max;
                let on_v = a.abs() <= 1e-7 * l.a_max && (v.abs() - l.v_max).abs() <= 1e-7 * l.v_max;
                assert!(
                    on_a || on_v || g.duration_s < 1e-9,
                    "case {i}: coasting segment off the constraints: a = {a}, v = {v}"
                );
            } else {
                assert!((g.jerk.abs() - l.j_max).abs() <= 1e-12 * l.j_max);
            }
            t += g.duration_s;
        }
    }
}

/// Independent brute force of the cruise-profile durations of one axis
/// (second-order transfers in closed form, written again here), on a fine
/// grid of cruise velocities: the sorted list of achievable durations.
fn brute_durations(s0: State, s1: State, l: &Limits) -> Vec<f64> {
    fn transfer(v0: f64, a0: f64, vt: f64, at: f64, l: &Limits) -> Option<(f64, f64)> {
        // returns (time, distance) of the fastest transfer, with v0 at p = 0
        let mut best: Option<(f64, f64)> = None;
        for s in [1.0f64, -1.0] {
            let q = (2.0 * s * l.j_max * (vt - v0) + a0 * a0 + at * at) / 2.0;
            if q < -1e-12 {
                continue;
            }
            let mut ap = s * q.max(0.0).sqrt();
            if s * ap < s * a0 - 1e-9 || s * ap < s * at - 1e-9 {
                continue;
            }
            let mut tp = 0.0;
            if ap.abs() > l.a_max {
                ap = s * l.a_max;
                tp = ((vt - v0)
                    - (2.0 * l.a_max * l.a_max - a0 * a0 - at * at) / (2.0 * s * l.j_max))
                    / ap;
            }
            let t1 = ((ap - a0) / (s * l.j_max)).max(0.0);
            let t3 = ((ap - at) / (s * l.j_max)).max(0.0);
            // integrate
            let (mut p, mut v, mut a) = (0.0, v0, a0);
            for (d, j) in [(t1, s * l.j_max), (tp.max(0.0), 0.0), (t3, -s * l.j_max)] {
                p += v * d + a * d * d / 2.0 + j * d * d * d / 6.0;
                v += a * d + j * d * d / 2.0;
                a += j * d;
            }
            let t = t1 + tp.max(0.0) + t3;
            if best.is_none_or(|b| t < b.0) {
                best = Some((t, p));
            }
        }
        best
    }
    let mut out = Vec::new();
    let n = 200_000;
    for k in 0..=n {
        // cubic grid: fine near vc = 0, where the duration ~ gap / vc
        let u = 2.0 * k as f64 / n as f64 - 1.0;
        let vc = l.v_max * u * u * u;
        let (Some((ta, da)), Some((tb, db))) = (
            transfer(s0.v, s0.a, vc, 0.0, l),
            transfer(vc, 0.0, s1.v, s1.a, l),
        ) else {
            continue;
        };
        let gap = s1.p - s0.p - da - db;
        if vc == 0.0 {
            continue;
        }
        let tc = gap / vc;
        if tc >= 0.0 {
            out.push(ta + tb + tc);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

#[test]
fn synchronised_axes_end_together_at_the_earliest_common_time() {
    let mut r = Rng(7);
    let mut blocked_seen = 0;
    let mut later_than_max = 0;
    for case in 0..150 {
        let n = 2 + case % 5;
        let tasks: Vec<AxisTask> = (0..n)
            .map(|i| {
                let l = r.limits();
                // mix rest-to-rest and moving targets (a = 0)
                let moving = (case + i) % 2 == 0;
                AxisTask {
                    start: r.state(&l, false, !moving, true),
                    target: r.state(&l, true, !moving, true),
                    limits: l,
                }
            })
            .collect();
        let sp = plan_sync(&tasks).unwrap();
        let t_max = sp.axis_min_s.iter().cloned().fold(0.0, f64::max);
        assert!(sp.duration_s >= t_max * (1.0 - 1e-12));
        for (i, (p, t)) in sp.plans.iter().zip(&tasks).enumerate() {
            assert!(
                (p.duration_s() - sp.duration_s).abs() <= 1e-9,
                "case {case} axis {i}: {} vs {}",
                p.duration_s(),
                sp.duration_s
            );
            check_plan(
                p,
                t.target,
                &t.limits,
                &format!("sync case {case} axis {i}"),
            );
            // each axis alone: its own minimum time
            let alone = plan_axis(t.start, t.target, &t.limits).unwrap();
            assert!((alone.duration_s() - sp.axis_min_s[i]).abs() <= 1e-12);
        }
        if !sp
            .blocked_s
            .iter()
            .all(|b| b.iter().all(|x| x.1.is_infinite()))
        {
            blocked_seen += 1;
        }
        if sp.duration_s > t_max * (1.0 + 1e-9) {
            later_than_max += 1;
            // It is later than the slowest axis: some axis must be unable to
            // take any duration in [t_max, T): check with the brute force on
            // a grid of durations just below T and between.
            let brute: Vec<Vec<f64>> = tasks
                .iter()
                .map(|t| brute_durations(t.start, t.target, &t.limits))
                .collect();
            let near = |b: &Vec<f64>, x: f64, eps: f64| {
                let i = b.partition_point(|&y| y < x - eps);
                i < b.len() && b[i] <= x + eps
            };
            let t_sync = sp.duration_s;
            for k in 0..50 {
                let x = t_max + (t_sync - t_max) * (k as f64 + 0.5) / 50.0;
                let eps = 1e-4 * (t_sync - t_max);
                if x > t_sync - 3.0 * eps {
                    continue;
                }
                let all_can = tasks
                    .iter()
                    .enumerate()
                    .all(|(i, _)| near(&brute[i], x, eps) || (x - sp.axis_min_s[i]).abs() <= eps);
                assert!(
                    !all_can,
                    "case {case}: every axis could take {x} s < synchronised {t_sync} s"
                );
            }
            // (that every axis can take T itself is proved by its plan,
            // checked above)
        }
    }
    assert!(
        blocked_seen > 0 && later_than_max > 0,
        "the random cases did not exercise blocked intervals ({blocked_seen}, {later_than_max})"
    );
}

/// The classic blocked interval: an axis passing through at full speed
/// (v0 = v1 = v_max) can be a little slower by dipping, or much slower by
/// turning back, but nothing in between. Stretching it to the slower axis's
/// time would be infeasible; the synchronised time is the end of the block.
#[test]
fn blocked_interval_defers_synchronisation_past_the_slowest_axis() {
    let l = Limits {
        v_max: 1.0,
        a_max: 2.0,
        j_max: 10.0,
    };
    let fast = AxisTask {
        start: State {
            p: 0.0,
            v: 1.0,
            a: 0.0,
        },
        target: State {
            p: 0.1,
            v: 1.0,
            a: 0.0,
        },
        limits: l,
    };
    let slow = AxisTask {
        start: State::default(),
        target: State {
            p: 0.08,
            v: 0.0,
            a: 0.0,
        },
        limits: l,
    };
    let sp = plan_sync(&[fast, slow]).unwrap();
    let t_slow = sp.axis_min_s[1];
    assert!((sp.axis_min_s[0] - 0.1).abs() < 1e-12);
    let b = &sp.blocked_s[0];
    assert!(
        b.iter().any(|&(lo, hi)| lo < t_slow && t_slow < hi),
        "slow time {t_slow} should be blocked for the fast axis: {b:?}"
    );
    assert!(sp.duration_s > t_slow * 1.5);
    // independent: brute force says the fast axis cannot take t_slow
    let brute = brute_durations(fast.start, fast.target, &l);
    assert!(
        !brute.iter().any(|&x| (x - t_slow).abs() < 1e-3),
        "brute force finds {t_slow}"
    );
    assert!(brute.iter().any(|&x| (x - sp.duration_s).abs() < 1e-3));
    for (p, t) in sp.plans.iter().zip([fast, slow]) {
        check_plan(p, t.target, &l, "blocked case");
    }
}

/// Issue 19: a start that cannot be braked within v_max (or beyond v_max
/// or a_max) is braked first, as Ruckig does, then planned; a target
/// outside the limits is still refused, with a reason.
#[test]
fn a_start_outside_the_limits_is_braked_first_and_a_bad_target_refused() {
    let l = Limits {
        v_max: 1.0,
        a_max: 2.0,
        j_max: 10.0,
    };
    for s0 in [
        State {
            p: 0.0,
            v: 0.95,
            a: 2.0,
        },
        State {
            p: 0.0,
            v: 3.0,
            a: 0.0,
        },
        State {
            p: 0.0,
            v: -0.5,
            a: -5.0,
        },
    ] {
        let p = plan_axis(s0, State::default(), &l).unwrap_or_else(|e| panic!("{s0:?}: {e}"));
        let e = p.end();
        assert!(
            e.p.abs() < 1e-9 && e.v.abs() < 1e-9 && e.a.abs() < 1e-9,
            "{s0:?}: {e:?}"
        );
        // jerk always within its limit
        assert!(p
            .segments()
            .iter()
            .all(|g| g.jerk.abs() <= l.j_max * (1.0 + 1e-12)));
    }
    let e = plan_axis(
        State::default(),
        State {
            p: 0.0,
            v: 1.5,
            a: 0.0,
        },
        &l,
    )
    .unwrap_err();
    assert!(e.0.contains("exceeds v_max"), "{e}");
}

/// Issue 19: a tiny rest-to-rest move beside a long one synchronises at
/// the long one's time (Ruckig: 1.7 s; the grid of cruise velocities
/// found no duration for it).
#[test]
fn a_tiny_move_beside_a_long_one_synchronises_at_the_long_ones_time() {
    let out = amb_motion::plan_command(
        r#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10},
                    {"p0":0,"v0":0,"a0":0,"p1":5e-6,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}]}"#,
        None,
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        (v["duration_s"].as_f64().unwrap() - 1.7).abs() < 1e-12,
        "{out}"
    );
}

/// Issue 19: a huge v_max (above about 6.6e55 it gave "no profile found")
/// and tiny limits plan like ordinary ones.
#[test]
fn huge_and_tiny_limits_still_plan() {
    let rest = State::default();
    let target = State {
        p: 1.0,
        v: 0.0,
        a: 0.0,
    };
    let base = Limits {
        v_max: 1e3,
        a_max: 2.0,
        j_max: 10.0,
    };
    let t_base = plan_axis(rest, target, &base).unwrap().duration_s();
    for v_max in [1e56, 1e100, 1e300] {
        let l = Limits { v_max, ..base };
        let t = plan_axis(rest, target, &l)
            .unwrap_or_else(|e| panic!("v_max {v_max}: {e}"))
            .duration_s();
        assert!(
            (t - t_base).abs() <= 1e-12 * t_base,
            "v_max {v_max}: {t} vs {t_base}"
        );
    }
    // everything 1e-150 of a normal problem: a time of 1 s stays 1 s when
    // lengths shrink by the same factor
    let k = 1e-150;
    let l = Limits {
        v_max: base.v_max * k,
        a_max: base.a_max * k,
        j_max: base.j_max * k,
    };
    let tiny = State { p: k, ..rest };
    let t = plan_axis(rest, tiny, &l).unwrap().duration_s();
    assert!((t - t_base).abs() <= 1e-12 * t_base, "{t} vs {t_base}");
}

#[test]
fn plan_command_reads_and_writes_the_documented_json() {
    let out = amb_motion::plan_command(
        r#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10},
                    {"p0":0,"v0":0,"a0":0,"p1":0.2,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}]}"#,
        None,
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["duration_s"].as_f64().unwrap() - 1.7).abs() < 1e-12);
    assert!((v["dofs"][0]["duration_s"].as_f64().unwrap() - 1.7).abs() < 1e-12);
    let d1 = v["dofs"][1]["duration_s"].as_f64().unwrap();
    let l = Limits {
        v_max: 1.0,
        a_max: 2.0,
        j_max: 10.0,
    };
    assert!((d1 - double_s_time(0.2, &l)).abs() < 1e-12);
    assert!(v.get("t_s").is_none());

    let out = amb_motion::plan_command(
        r#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}]}"#,
        Some(0.1),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let ts = v["t_s"].as_array().unwrap();
    assert_eq!(ts.len(), 18); // 0, 0.1, ..., 1.7
    let p = v["dofs"][0]["p"].as_array().unwrap();
    assert!((p.last().unwrap().as_f64().unwrap() - 1.0).abs() < 1e-9);

    for (bad, needle) in [
        ("{}", "dofs"),
        (r#"{"dofs":[{"p0":0}]}"#, "dofs[0].v0: missing"),
        (
            r#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10,"x":1}]}"#,
            "dofs[0].x: unknown",
        ),
        (
            r#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":-1,"amax":2,"jmax":10}]}"#,
            "vmax",
        ),
        ("not json", "JSON"),
    ] {
        let e = amb_motion::plan_command(bad, None).unwrap_err();
        assert!(e.to_string().contains(needle), "{bad}: {e}");
    }
}

/// The minimum time is a property of the problem, not of the search: the
/// time-reversed problem (target -> start with velocities negated) and the
/// mirrored problem (all signs flipped) must give the same minimum time,
/// though the planner reaches them through different profile families.
#[test]
fn minimum_time_is_invariant_under_time_reversal_and_mirroring() {
    for (i, l, s0, s1) in random_cases(99, 10000, |_| (false, false)) {
        let t = plan_axis(s0, s1, &l).unwrap().duration_s();
        let rev = |s: State| State {
            p: s.p,
            v: -s.v,
            a: s.a,
        };
        let mir = |s: State| State {
            p: -s.p,
            v: -s.v,
            a: -s.a,
        };
        let tr = plan_axis(rev(s1), rev(s0), &l).unwrap().duration_s();
        let tm = plan_axis(mir(s0), mir(s1), &l).unwrap().duration_s();
        assert!(
            (t - tr).abs() <= 1e-8 * (1.0 + t),
            "case {i}: {t} vs reversed {tr} ({s0:?} -> {s1:?}, {l:?})"
        );
        assert!(
            (t - tm).abs() <= 1e-8 * (1.0 + t),
            "case {i}: {t} vs mirrored {tm}"
        );
    }
}
