//! The planner against an independent planner: Ruckig (the `ruckig` Python
//! package, installed into `hil/.cache/py` by `hil/install-deps`; the
//! script `ruckig_durations.py` beside this file asks it).
//!
//! Seeded random problems of 1-6 axes with arbitrary states (starts beyond
//! `v_max` and `a_max`, tiny moves of 1e-9..1e-5, limits over several
//! decades): no failure where Ruckig succeeds, the synchronised duration
//! equal to Ruckig's within 1e-9 (relative to max(1, T)), and every plan,
//! sampled densely, within its limits (a start outside them only until the
//! state is back inside) and ending on its target.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use amb_motion::plan::{admissible, plan_sync, rounding_floor, AxisTask, Limits, Plan1, State};
use amb_testkit::XorShift as Rng;

/// Problems per seed (the issue asks for at least 3,000).
const PROBLEMS: usize = 4000;

/// The seeds: the test runs the first; `AMB_RUCKIG_SEEDS=N` runs the first
/// N (the figures in `crates/amb-motion/README.md` are from all six).
const SEEDS: [u64; 6] = [
    0x5eed_0019_ca1c_0001,
    0x0bad_cafe_0000_0042,
    0x7777_1111_2222_3333,
    0x0000_0000_dead_beef,
    0x1357_9bdf_2468_ace0,
    0x2468_1357_0000_1111,
];

fn python() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cache = std::env::var_os("AMB_GUEST_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("hil/.cache"));
    let py = cache.join("py/bin/python");
    let ok = Command::new(&py)
        .args(["-c", "import ruckig"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{} with the `ruckig` package is missing: run hil/install-deps \
         (it makes the venv and installs ruckig==0.19.4)",
        py.display()
    );
    py
}

/// Ruckig's duration per problem (`Err`: Ruckig refused or failed), and
/// with `check` the worst excess of Ruckig's own trajectory over its limits
/// (relative; by the rule of [`limit_excess`]).
fn ruckig_durations(problems: &[Vec<AxisTask>], check: bool) -> Vec<Result<(f64, f64), String>> {
    let json: Vec<serde_json::Value> = problems
        .iter()
        .map(|p| serde_json::Value::Array(p.iter().map(dof_json).collect()))
        .collect();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ruckig_durations.py");
    let mut child = Command::new(python())
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start python");
    let input = serde_json::to_vec(&serde_json::json!({"problems": json, "check": check})).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().expect("python ran");
    writer.join().unwrap().expect("write to python");
    assert!(out.status.success(), "{} failed", script.display());
    let v: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).expect("python's JSON");
    assert_eq!(v.len(), problems.len());
    v.iter()
        .map(|r| match r["duration_s"].as_f64() {
            Some(t) => Ok((t, r["limit_excess"].as_f64().unwrap_or(0.0))),
            None => Err(r["error"].to_string()),
        })
        .collect()
}

/// A problem as `amb motion plan` reads it (to reproduce a failure).
fn dofs_json(p: &[AxisTask]) -> String {
    serde_json::json!({ "dofs": p.iter().map(dof_json).collect::<Vec<_>>() }).to_string()
}

fn dof_json(t: &AxisTask) -> serde_json::Value {
    serde_json::json!({
        "p0": t.start.p, "v0": t.start.v, "a0": t.start.a,
        "p1": t.target.p, "v1": t.target.v, "a1": t.target.a,
        "vmax": t.limits.v_max, "amax": t.limits.a_max, "jmax": t.limits.j_max,
    })
}

fn log_uniform(r: &mut Rng, lo: f64, hi: f64) -> f64 {
    10f64.powf(r.range(lo, hi))
}

fn sign(r: &mut Rng) -> f64 {
    if r.next_f64() < 0.5 {
        -1.0
    } else {
        1.0
    }
}

/// One random axis: `kind` picks the flavour (see the match).
fn random_axis(r: &mut Rng) -> AxisTask {
    let l = Limits {
        v_max: log_uniform(r, -2.0, 2.0),
        a_max: log_uniform(r, -2.0, 2.0),
        j_max: log_uniform(r, -2.0, 3.0),
    };
    let within = |r: &mut Rng, target: bool| loop {
        let s = State {
            p: 0.0,
            v: r.range(-l.v_max, l.v_max),
            a: r.range(-l.a_max, l.a_max),
        };
        let vb = if target {
            s.v - s.a * s.a.abs() / (2.0 * l.j_max)
        } else {
            s.v + s.a * s.a.abs() / (2.0 * l.j_max)
        };
        if vb.abs() <= l.v_max {
            return s;
        }
    };
    let rest = State::default();
    let p0 = r.range(-2.0, 2.0);
    let (mut s0, mut s1) = match (r.next_f64() * 10.0) as u32 {
        // rest to rest
        0 => (rest, rest),
        // a tiny move, from rest or from a slow state
        1 => {
            let d = log_uniform(r, -9.0, -5.0) * sign(r);
            let s1 = State { p: d, ..rest };
            if r.next_f64() < 0.5 {
                (rest, s1)
            } else {
                (
                    State {
                        v: r.range(-1e-4, 1e-4) * l.v_max,
                        ..rest
                    },
                    s1,
                )
            }
        }
        // a start beyond v_max (and perhaps a_max)
        2 | 3 => (
            State {
                p: 0.0,
                v: sign(r) * l.v_max * r.range(1.0, 3.0),
                a: r.range(-2.0, 2.0) * l.a_max,
            },
            within(r, true),
        ),
        // a start beyond a_max
        4 => (
            State {
                p: 0.0,
                v: r.range(-1.0, 1.0) * l.v_max,
                a: sign(r) * l.a_max * r.range(1.0, 2.0),
            },
            within(r, true),
        ),
        // a start that cannot be braked within v_max
        5 => {
            let a = sign(r) * l.a_max * r.range(0.2, 1.0);
            let v = a.signum() * (l.v_max - 0.5 * a * a / l.j_max * r.range(0.0, 1.0));
            (State { p: 0.0, v, a }, within(r, true))
        }
        // arbitrary admissible states
        _ => (within(r, false), within(r, true)),
    };
    s0.p = p0;
    let d = match (r.next_f64() * 3.0) as u32 {
        0 => 0.0,
        1 => log_uniform(r, -3.0, 0.0) * sign(r) * l.v_max * l.v_max / l.a_max,
        _ => r.range(-3.0, 3.0),
    };
    s1.p += p0 + if s1.p != 0.0 { 0.0 } else { d };
    AxisTask {
        start: s0,
        target: s1,
        limits: l,
    }
}

fn random_problems(seed: u64, n: usize) -> Vec<Vec<AxisTask>> {
    let mut r = Rng(seed);
    (0..n)
        .map(|_| {
            let axes = 1 + (r.next_f64() * 6.0) as usize;
            (0..axes).map(|_| random_axis(&mut r)).collect()
        })
        .collect()
}

/// Worst limit excess of a plan, relative to the limit: the jerk always;
/// the velocity and acceleration once the state is back inside the limits
/// (a start outside them brakes first; a start whose acceleration cannot
/// be brought to zero before its velocity passes the other limit, as
/// `v0 = -5.8 v_max, a0 = 0.4 a_max` with a small `j_max`, passes it
/// whatever the plan). Samples 2,000 points plus every
/// segment boundary.
fn limit_excess(p: &Plan1, t: &AxisTask) -> f64 {
    let l = &t.limits;
    let tol = 1e-9;
    // Inside: within the limits, and the acceleration can be braked to
    // zero without crossing v_max.
    let inside = |v: f64, a: f64| {
        let vb = v + a * a.abs() / (2.0 * l.j_max);
        let vt = l.v_max * (1.0 + tol) + 1e-12;
        v.abs() <= vt && vb.abs() <= vt && a.abs() <= l.a_max * (1.0 + tol) + 1e-12
    };
    let end = p.duration_s();
    let mut times: Vec<f64> = (0..=2000).map(|k| end * k as f64 / 2000.0).collect();
    let mut acc = 0.0;
    for g in p.segments() {
        acc += g.duration_s;
        times.push(acc);
    }
    times.sort_by(f64::total_cmp);
    let mut back_inside = false;
    let mut worst: f64 = 0.0;
    for &tt in &times {
        let [_, v, a, j] = p.at(tt);
        worst = worst.max(j.abs() / l.j_max - 1.0);
        if !back_inside {
            back_inside = inside(v, a);
        }
        if back_inside {
            worst = worst
                .max(v.abs() / l.v_max - 1.0)
                .max(a.abs() / l.a_max - 1.0);
        }
    }
    worst
}

#[test]
fn the_planner_equals_ruckig_on_random_problems() {
    let seeds = std::env::var("AMB_RUCKIG_SEEDS")
        .ok()
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or(1)
        .clamp(1, SEEDS.len());
    let problems: Vec<_> = SEEDS[..seeds]
        .iter()
        .flat_map(|&seed| random_problems(seed, PROBLEMS))
        .collect();
    let reference = ruckig_durations(&problems, false);
    let mut failures = Vec::new();
    let mut worse = Vec::new();
    let mut violations = Vec::new();
    let (mut compared, mut refused_by_ruckig, mut max_diff) = (0, 0, 0.0f64);
    let mut compared_outside = 0;
    // Problems Ruckig refuses, and how many of them we plan (each plan is
    // checked like the others).
    let mut planned_where_ruckig_refused = 0;
    for (i, (prob, rt)) in problems.iter().zip(&reference).enumerate() {
        let ours = plan_sync(prob);
        let sp = match (rt, ours) {
            (Err(e), ours) => {
                if refused_by_ruckig < 3 {
                    eprintln!("Ruckig refused problem {i}: {e}");
                }
                refused_by_ruckig += 1;
                match ours {
                    Ok(sp) => {
                        planned_where_ruckig_refused += 1;
                        sp
                    }
                    Err(_) => continue,
                }
            }
            (Ok((tr, _)), ours) => {
                compared += 1;
                if prob
                    .iter()
                    .any(|t| admissible(t.start, &t.limits, false).is_err())
                {
                    compared_outside += 1;
                }
                let Ok(sp) = ours.map_err(|e| {
                    failures.push(format!(
                        "problem {i}: {e}; Ruckig: {tr} s; {}",
                        dofs_json(prob)
                    ))
                }) else {
                    continue;
                };
                let diff = (sp.duration_s - tr).abs() / tr.max(1.0);
                max_diff = max_diff.max(diff);
                if diff > 1e-9 {
                    worse.push((i, sp.duration_s, *tr));
                }
                sp
            }
        };
        for (k, (p, t)) in sp.plans.iter().zip(prob).enumerate() {
            let ex = limit_excess(p, t);
            let e = p.end();
            // Relative to 1 + the value, beyond the rounding floor of a
            // plan this long (`rounding_floor`: an acceleration left one ulp
            // from 0 moves the end of a long cruise).
            let (floor_p, floor_v) = rounding_floor(&t.limits, p.duration_s());
            let scale = 1.0 + t.target.p.abs();
            let end_err = (((e.p - t.target.p).abs() - floor_p).max(0.0) / scale)
                .max(((e.v - t.target.v).abs() - floor_v).max(0.0) / (1.0 + t.limits.v_max))
                .max((e.a - t.target.a).abs() / (1.0 + t.limits.a_max));
            let dur_err = (p.duration_s() - sp.duration_s).abs() / sp.duration_s.max(1.0);
            if ex > 1e-9 || end_err > 2e-9 || dur_err > 1e-9 {
                violations.push(format!(
                    "problem {i} dof {k}: limit excess {ex:e}, end error {end_err:e}, \
                     duration error {dur_err:e}; {t:?}"
                ));
            }
        }
    }
    // Where the durations differ, ours must be the shorter (and within its
    // limits, checked above); Ruckig's own trajectory is checked by the same
    // rule, to say whether it is valid but slower.
    let differing: Vec<Vec<AxisTask>> = worse.iter().map(|w| problems[w.0].clone()).collect();
    let checked = ruckig_durations(&differing, true);
    let mut ruckig_slower = Vec::new();
    let mut wrong = Vec::new();
    for (&(i, ours, tr), c) in worse.iter().zip(&checked) {
        let excess = c.as_ref().map_or(f64::NAN, |r| r.1);
        if ours < tr {
            ruckig_slower.push(format!(
                "problem {i}: {ours} s, Ruckig {tr} s (its limit excess {excess:e})"
            ));
        } else {
            wrong.push(format!(
                "problem {i}: {ours} s, Ruckig {tr} s; {}",
                dofs_json(&problems[i])
            ));
        }
    }
    eprintln!(
        "{} problems, {compared} compared ({refused_by_ruckig} refused by Ruckig, \
         {planned_where_ruckig_refused} of them planned by ours; {compared_outside} \
         with a start outside the limits): {} failures where Ruckig \
         succeeds, {} durations off by > 1e-9 (max relative difference {max_diff:e}; \
         {} where Ruckig's is slower than ours: {:?}), {} plans outside their limits \
         or off their targets",
        problems.len(),
        failures.len(),
        wrong.len(),
        ruckig_slower.len(),
        ruckig_slower,
        violations.len(),
    );
    let show = |v: &[String]| v.iter().take(5).cloned().collect::<Vec<_>>().join("\n");
    assert!(
        failures.is_empty() && wrong.is_empty() && violations.is_empty(),
        "failures:\n{}\ndurations:\n{}\nlimits:\n{}",
        show(&failures),
        show(&wrong),
        show(&violations)
    );
    // Ruckig slower than the optimum is rare (problem 284 of the first seed: a
    // start at 17.6 v_max that must pass -11 v_max before it can turn; after
    // that Ruckig coasts back at a reduced acceleration where the optimum
    // cruises at v_max, 3,909 s against 3,055 s); more would make this
    // comparison weak.
    assert!(ruckig_slower.len() * 1000 <= compared, "{ruckig_slower:?}");
    assert!(
        compared >= 3000 * seeds,
        "only {compared} problems compared"
    );
}
