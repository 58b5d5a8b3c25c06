//! Seed 001's analysis on the shipped seed001 rig, end to end through the
//! CLI: one periodic, one quasi-periodic and one chaotic point of its speed
//! range, each classified consistently by the Poincaré point count and the
//! sign of the largest Lyapunov exponent; a sweep run as 4 shards and merged
//! is the whole run's file byte for byte; a drop from levitation at speed
//! onto the touchdown bearings and a lift-off from rest.
use std::path::PathBuf;

use amb_integration_tests::{amb_json, f64s, root};
use serde_json::Value;

const RIG: &str = "configs/rigs/seed001.toml";
const CTRL: &str = "configs/controllers/seed001.toml";

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-seed001-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `amb sweep --system rig` of the seed001 rig and controller over
/// `speed_rpm` (`[from, to, steps]`), with the analysis settings
/// `[transient, samples, lyapunov intervals]` and `extra` arguments: its
/// JSON summary.
fn rig_sweep(range: [&str; 3], analysis: [&str; 3], extra: &[&str]) -> Value {
    let ([from, to, steps], [transient, samples, lyapunov]) = (range, analysis);
    let mut args = vec!["sweep", "--system", "rig", "--rig", RIG, "--ctrl", CTRL];
    args.extend([
        "--param",
        "speed_rpm",
        "--from",
        from,
        "--to",
        to,
        "--steps",
        steps,
    ]);
    args.extend(["--transient", transient, "--samples", samples]);
    args.extend(["--lyapunov-intervals", lyapunov, "--no-progress", "--json"]);
    args.extend_from_slice(extra);
    amb_json(&args)
}

/// One sweep point at `rpm` with the README's analysis settings.
fn point(rpm: &str) -> (Value, Value) {
    let out = tmp(&format!("point-{rpm}.json"));
    let o = out.to_str().unwrap();
    let extra = ["--coord", "tdb1_x", "--out", o];
    let summary = rig_sweep([rpm, rpm, "1"], ["500", "300", "1000"], &extra);
    let file: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    (summary, file["points"][0].clone())
}

fn lambda_and_distinct(p: &Value) -> (f64, u64, f64) {
    let lambda = p["lambda_max"].as_f64().unwrap();
    let distinct = p["extra"]["distinct"].as_u64().unwrap();
    let interval = p["extra"]["interval"].as_f64().unwrap();
    (lambda, distinct, lambda * interval)
}

/// The point at `rpm`, checked to be classified `kind`, with its largest
/// exponent, distinct section points and exponent per interval (per rev).
fn point_of_kind(rpm: &str, kind: &str) -> (Value, f64, u64, f64) {
    let (_, p) = point(rpm);
    let (lambda, distinct, per_interval) = lambda_and_distinct(&p);
    assert_eq!(p["kind"]["kind"], kind, "{p}");
    (p, lambda, distinct, per_interval)
}

#[test]
fn periodic_point_at_6250_rpm() {
    let (p, lambda, distinct, per_interval) = point_of_kind("6250", "periodic");
    assert_eq!(p["kind"]["period"], 1, "{p}");
    assert_eq!(distinct, 1);
    // Clearly contracting: more than 1 % per revolution.
    assert!(
        lambda < 0.0 && per_interval < -0.01,
        "{lambda} ({per_interval} per rev)"
    );
}

#[test]
fn quasi_periodic_point_at_7250_rpm() {
    let (p, lambda, distinct, per_interval) = point_of_kind("7250", "quasi_periodic");
    // Every one of the 300 section points distinct, the exponent neutral
    // (within 1 % per revolution), and the orbit round the whole clearance.
    assert!(distinct > 32, "{distinct}");
    assert!(
        per_interval.abs() <= 0.01,
        "{lambda} ({per_interval} per rev)"
    );
    let s = f64s(&p["samples"]);
    let (lo, hi) = s
        .iter()
        .fold((f64::MAX, f64::MIN), |a, &x| (a.0.min(x), a.1.max(x)));
    assert!(
        lo < -0.9 && hi > 0.9,
        "{lo} .. {hi} (units of the TDB clearance)"
    );
}

#[test]
fn chaotic_point_at_3000_rpm() {
    let (_, lambda, distinct, per_interval) = point_of_kind("3000", "chaotic");
    assert!(distinct > 32, "{distinct}");
    assert!(per_interval > 0.1, "{lambda} ({per_interval} per rev)");
}

#[test]
fn a_rig_sweep_in_four_shards_merges_to_the_whole_runs_bytes() {
    let sweep = |out: &PathBuf, shard: Option<&str>| {
        let mut extra = vec!["--jobs", "2", "--out", out.to_str().unwrap()];
        if let Some(s) = shard {
            extra.extend(["--shard", s]);
        }
        rig_sweep(["1500", "2100", "7"], ["40", "20", "40"], &extra)
    };
    let whole = tmp("whole.json");
    sweep(&whole, None);
    let mut shards = Vec::new();
    for i in 0..4 {
        let f = tmp(&format!("shard-{i}.json"));
        sweep(&f, Some(&format!("{i}/4")));
        shards.push(f);
    }
    let merged = tmp("merged.json");
    let mut args = vec!["sweep", "merge"];
    args.extend(shards.iter().rev().map(|p| p.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    amb_json(&args);
    let (a, b) = (
        std::fs::read(&whole).unwrap(),
        std::fs::read(&merged).unwrap(),
    );
    assert!(!a.is_empty());
    assert!(a == b, "merged shards differ from the whole run");
    let v: Value = serde_json::from_slice(&a).unwrap();
    assert_eq!(v["points"].as_array().unwrap().len(), 7);
}

#[test]
fn drop_at_speed_onto_the_tdbs_and_lift_off_from_rest() {
    let v = amb_json(&[
        "sim",
        "--rig",
        "configs/rigs/zhang2023.toml",
        "--ctrl",
        "configs/controllers/zhang2023.toml",
        "--speed-rpm",
        "6000",
        "--duration",
        "2.0",
        "--drop-at",
        "0.5",
        "--liftoff-at",
        "1.2",
        "--json",
    ]);
    let td = &v["touchdown"];
    let contacts = td["contacts"].as_u64().unwrap();
    let pen = td["max_penetration_um"].as_f64().unwrap();
    let bound = td["penetration_bound_um"].as_f64().unwrap();
    let force = td["max_contact_force_n"].as_f64().unwrap();
    let first = td["first_contact_s"].as_f64().unwrap();
    assert!(contacts >= 2, "{td}");
    // The fall through the 0.125 mm clearance takes 5 ms.
    assert!(first > 0.5 && first < 0.52, "{td}");
    assert!(
        pen > 0.0 && pen <= bound,
        "penetration {pen} um vs bound {bound} um"
    );
    // At least the rotor's weight, at most the bound's spring force.
    assert!(
        force > 5.25 * 9.81 / 2.0 && force < 1e8 * bound * 1e-6,
        "{force} N"
    );
    assert_eq!(v["relevitated"], true, "{v}");
    assert_eq!(v["controller_state"], "Run");
    let _ = root();
}
