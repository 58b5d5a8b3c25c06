//! Issue 19, item 7: `amb motion plan` exits with the bad-input code (2) for
//! malformed JSON, a bad `--sample` and a rejected problem, and with 0 for
//! what the planner solves now and refused before (a start that cannot be
//! braked within v_max, a tiny move beside a long one, a huge v_max).
use std::process::Command;

use amb_integration_tests::{bin_dir, run_with_stdin};

/// `amb motion plan ARGS` with `stdin`: exit code and stderr.
fn plan(args: &[&str], stdin: &str) -> (Option<i32>, String, String) {
    let out = run_with_stdin(
        Command::new(bin_dir().join("amb"))
            .args(["motion", "plan"])
            .args(args),
        stdin.as_bytes(),
    );
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const DOF: &str = r#""p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10"#;

fn dofs(extra: &str) -> String {
    format!(r#"{{"dofs":[{{{DOF}}}{extra}]}}"#)
}

#[test]
fn malformed_json_exits_2() {
    for input in ["", "{", "not json", "[1, 2"] {
        let (code, _, err) = plan(&[], input);
        assert_eq!(code, Some(2), "{input:?}: {err}");
        assert!(err.contains("not JSON"), "{input:?}: {err}");
    }
    let (code, _, err) = plan(&[], "\u{0}\u{ff}");
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn a_bad_sample_exits_2() {
    for s in ["0", "-1", "1e-300"] {
        let arg = format!("--sample={s}");
        let (code, _, err) = plan(&[&arg], &dofs(""));
        assert_eq!(code, Some(2), "--sample {s}: {err}");
        assert!(err.contains("--sample"), "--sample {s}: {err}");
    }
}

#[test]
fn a_rejected_problem_exits_2_naming_the_key() {
    let cases = [
        (r#"{"dofs":[]}"#.to_string(), "empty"),
        (r#"{"dof":[]}"#.to_string(), "unknown key"),
        (r#"{"dofs":[{"p0":0}]}"#.to_string(), "missing"),
        (
            dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":0,"amax":2,"jmax":10}"#),
            "vmax",
        ),
        (
            dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":1,"v1":3,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
            "target",
        ),
        (
            dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":5,"vmax":1,"amax":2,"jmax":10}"#),
            "target",
        ),
    ];
    for (input, words) in cases {
        let (code, _, err) = plan(&[], &input);
        assert_eq!(code, Some(2), "{input}: {err}");
        assert!(err.contains(words), "{input}: {err}");
    }
}

#[test]
fn problems_refused_before_now_plan_and_exit_0() {
    let cases = [
        // a start that cannot be braked within v_max, and one beyond it
        dofs(r#",{"p0":0,"v0":0.95,"a0":2,"p1":0,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
        dofs(r#",{"p0":0,"v0":3,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
        // a tiny move beside a long one (Ruckig: 1.7 s)
        dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":5e-6,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
        // a huge v_max
        dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1e60,"amax":2,"jmax":10}"#),
    ];
    for input in cases {
        let (code, out, err) = plan(&[], &input);
        assert_eq!(code, Some(0), "{input}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(v["duration_s"].as_f64().unwrap() > 0.0, "{out}");
    }
    let (_, out, _) = plan(
        &[],
        &dofs(r#",{"p0":0,"v0":0,"a0":0,"p1":5e-6,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        (v["duration_s"].as_f64().unwrap() - 1.7).abs() < 1e-12,
        "{out}"
    );
}
