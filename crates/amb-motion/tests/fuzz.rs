//! Fuzz tests of the motion decoders, mutation-based from the shipped
//! files: motion files (`amb_config::parse_motion`, `configs/motion/*.toml`), the
//! replay CSV a motion file names (`configs/motion/replay-example.csv`),
//! platform files (`amb_config::parse_platform`, `configs/platform/*.toml`) and the
//! JSON problem of `amb motion plan` (`plan_command`).
//!
//! Inputs per target: `AMB_FUZZ_CASES` (see
//! `crates/amb-signals/tests/fuzzkit/mod.rs`; `hil/fuzz` runs a million).
//! Properties: no input panics; every error names the file it is about
//! and says something; a motion that parses can be evaluated (outcome
//! `ok_nonfinite_state` counts motions accepted whose state is not finite
//! somewhere in their span).
#[path = "../../amb-signals/tests/fuzzkit/mod.rs"]
mod fuzzkit;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use amb_config::ConfigError;
use amb_motion::{BaseState, Motion};
use fuzzkit::{fuzz_text, names_origin, seeds_in, Dialect, Seed, Verdict};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn finite(s: &BaseState) -> bool {
    let mut v = vec![s.t_s];
    v.extend(s.rotation_b_to_i.iter().flatten());
    for a in [
        s.origin_i_m,
        s.omega_b_rad_s,
        s.omega_dot_b_rad_s2,
        s.accel_b_m_s2,
        s.gravity_b_m_s2,
    ] {
        v.extend(a);
    }
    v.iter().all(|x| x.is_finite())
}

/// A parsed motion, evaluated over its span.
fn judge_motion(m: &Motion) -> Verdict {
    let h = m.duration_hint_s;
    let ok = [0.0, 0.37 * h, h, 2.0 * h + 1.0]
        .iter()
        .all(|&t| finite(&m.state(t)) && m.velocity_i_m_s(t).iter().all(|x| x.is_finite()));
    Ok(if ok { "ok" } else { "ok_nonfinite_state" })
}

/// The keys of errors in a replay's CSV (`header`, `rows`, `line N`,
/// `line N.column`).
fn csv_key(k: &str) -> bool {
    k == "header" || k == "rows" || k.starts_with("line ")
}

/// An error must name the motion file or (for an error in a replay's CSV)
/// the CSV it read, and say something.
fn judge_motion_error(e: &ConfigError, origin: &str) -> Verdict {
    let about_csv = csv_key(&e.key) && !e.file.is_empty();
    if e.file != origin && !about_csv {
        return Err(format!(
            "error names file {:?}, not {origin:?}: {e}",
            e.file
        ));
    }
    if e.message.trim().is_empty() {
        return Err(format!("empty error message (key {:?})", e.key));
    }
    names_origin(&e.to_string(), &e.file)?;
    Ok(if e.file == origin {
        "err"
    } else {
        "err_in_csv"
    })
}

#[test]
fn motion_files() {
    // Absolute origins: a replay's CSV is found next to its motion file.
    let dir = configs().join("motion");
    let prefix = format!("{}/", dir.display());
    let seeds = seeds_in(&dir, ".toml", &prefix);
    fuzz_text(
        "motion_files",
        &seeds,
        Dialect::Toml,
        &|b, origin| match amb_config::parse_motion(&String::from_utf8_lossy(b), origin) {
            Ok(m) => judge_motion(&m),
            Err(e) => judge_motion_error(&e, origin),
        },
    );
}

#[test]
fn replay_csv() {
    // Each mutated CSV is written to a fresh file in a scratch directory
    // (rewriting one file costs a disk flush per input on ext4), named by a
    // motion file there, which is then parsed.
    let dir = std::env::temp_dir().join(format!("amb-fuzz-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let motion_origin = dir.join("replay.toml").display().to_string();
    let shipped = std::fs::read(configs().join("motion/replay-example.csv")).unwrap();
    let small = b"# a short record\nt_s,x_m,y_m,z_m,rx_deg,ry_deg,rz_deg\n0,0,0,0,0,0,0\n0.5,0.001,0,0,1.5,0,0\n1.0,0,0,0,0,0,0\n";
    let seeds = [
        Seed {
            origin: "replay-example.csv".into(),
            text: shipped,
        },
        Seed {
            origin: "short.csv".into(),
            text: small.to_vec(),
        },
    ];
    let next = AtomicU64::new(0);
    fuzz_text("replay_csv", &seeds, Dialect::Csv, &|b, _| {
        let name = format!("r{}.csv", next.fetch_add(1, Ordering::Relaxed));
        let csv = dir.join(&name).display().to_string();
        std::fs::write(&csv, b).unwrap();
        let motion = format!("[replay]\ncsv = \"{name}\"\ncentre_i_m = [-0.25, 0.0, 0.0]\n");
        let r = amb_config::parse_motion(&motion, &motion_origin);
        let _ = std::fs::remove_file(&csv);
        match r {
            Ok(m) => judge_motion(&m),
            // About the CSV: names it as the file, or in the message (the
            // motion file's `csv` key when it cannot be read).
            Err(e) if e.file == csv || e.message.contains(&csv) => {
                judge_motion_error(&e, &motion_origin)
            }
            Err(e) => Err(format!("a CSV error does not name the CSV: {e}")),
        }
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn platform_files() {
    let seeds = seeds_in(&configs().join("platform"), ".toml", "configs/platform/");
    fuzz_text(
        "platform_files",
        &seeds,
        Dialect::Toml,
        &|b, origin| match amb_config::parse_platform(&String::from_utf8_lossy(b), origin) {
            Ok(p) => {
                let legs = p.leg_lengths(&p.home());
                if legs.iter().all(|l| l.is_finite()) {
                    Ok("ok")
                } else {
                    Err(format!("accepted a platform with home legs {legs:?}"))
                }
            }
            Err(e) => {
                let e = e.to_string();
                if !e.starts_with(origin) {
                    return Err(format!("error does not start with the file: {e:?}"));
                }
                names_origin(&e, origin).map(|_| "err")
            }
        },
    );
}

#[test]
fn plan_json() {
    let problem = |dofs: &str| Seed {
        origin: "stdin".into(),
        text: format!("{{\"dofs\":[{dofs}]}}").into_bytes(),
    };
    let seeds = [
        problem(r#"{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#),
        problem(
            r#"{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10},
{"p0":0,"v0":0,"a0":0,"p1":0.2,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}"#,
        ),
        problem(
            r#"{"p0":-0.5,"v0":0.3,"a0":-1,"p1":0.25,"v1":-0.1,"a1":0.5,"vmax":2,"amax":4,"jmax":40},
{"p0":0.1,"v0":0,"a0":0,"p1":0.1,"v1":0,"a1":0,"vmax":0.5,"amax":1,"jmax":5},
{"p0":3,"v0":0,"a0":0,"p1":-2,"v1":0,"a1":0,"vmax":100,"amax":1000,"jmax":1e5}"#,
        ),
    ];
    fuzz_text("plan_json", &seeds, Dialect::Json, &|b, _| {
        match amb_motion::plan_command(&String::from_utf8_lossy(b), None) {
            Ok(out) => {
                let v: serde_json::Value = serde_json::from_str(&out)
                    .map_err(|e| format!("the answer is not JSON ({e}): {out}"))?;
                // Counted, not failed: finite inputs whose plan overflows
                // (see the report of this test's first runs).
                match v["duration_s"].as_f64() {
                    Some(d) if d.is_finite() && d >= 0.0 => Ok("ok"),
                    _ => Ok("ok_nonfinite_duration"),
                }
            }
            Err(e) if e.to_string().trim().is_empty() => Err("empty error message".into()),
            Err(_) => Ok("err"),
        }
    });
}

/// Found by `platform_files`: the toml crate gives an empty message for a
/// control character in a comment, and the platform error was only the
/// file name ("p.toml: "); motion files said "not valid TOML: ". Both now
/// give the position.
#[test]
fn toml_error_without_a_message_still_says_where() {
    let e = amb_config::parse_platform("#\u{11}", "p.toml")
        .unwrap_err()
        .to_string();
    names_origin(&e, "p.toml").unwrap();
    assert!(e.contains("line 1, column 2"), "{e}");
    let e = amb_config::parse_motion("name = \"x\"\n#\u{7f}", "m.toml").unwrap_err();
    names_origin(&e.to_string(), "m.toml").unwrap();
    assert!(e.message.contains("line 2, column 2"), "{e}");
}
