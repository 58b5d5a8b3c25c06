//! The FE rig's and the motion crate's commands, end to end: `amb modal`,
//! `amb motion plan`, `amb motion check`.
use std::process::Command;

use amb_integration_tests::{amb_json, bin_dir, f64s, root, run_with_stdin};

#[test]
fn amb_modal_reports_the_seed_rigs_mass_length_and_bending_frequencies() {
    let v = amb_json(&[
        "modal",
        "--rig",
        "configs/rigs/zhang2023.toml",
        "--ctrl",
        "configs/controllers/zhang2023.toml",
        "--json",
    ]);
    let mass = v["mass_kg"].as_f64().unwrap();
    let len = v["length_m"].as_f64().unwrap();
    let ff = f64s(&v["free_free_hz"]);
    assert!((mass - 5.25).abs() <= 0.05, "{v}");
    assert!((len - 0.84).abs() < 1e-9, "{v}");
    assert!((ff[0] / 150.0 - 1.0).abs() <= 0.05, "{v}");
    assert!(ff.windows(2).all(|w| w[0] < w[1]), "lowest first: {ff:?}");
    // Supported on the AMBs' proportional stiffness: two rigid-body modes
    // below the first bending mode, which the support stiffens.
    let sup = f64s(&v["supported_hz"]);
    assert!(sup[1] < ff[0] && sup[2] > ff[0], "{sup:?} vs {ff:?}");
    // 7 free-free modes up to 2 kHz, a static correction at each AMB and
    // each TDB plane.
    assert_eq!(v["reduced"]["modes_per_plane"], 11);
}

#[test]
fn amb_modal_refuses_a_rigid_rig() {
    let out = Command::new(bin_dir().join("amb"))
        .args(["modal", "--rig", "configs/rigs/zhang2023-rigid.toml"])
        .current_dir(root())
        .output()
        .unwrap();
    // A rig the command cannot use is a usage error: exit code 2.
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("zhang2023-rigid.toml") && err.contains("[shaft]"),
        "{err}"
    );
}

#[test]
fn amb_motion_plan_prints_the_synchronised_and_per_axis_durations() {
    let out = run_with_stdin(
        Command::new(bin_dir().join("amb")).args(["motion", "plan"]),
        br#"{"dofs":[{"p0":0,"v0":0,"a0":0,"p1":1,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10},
                     {"p0":0,"v0":0,"a0":0,"p1":0.5,"v1":0,"a1":0,"vmax":1,"amax":2,"jmax":10}]}"#,
    );
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Rest to rest, 1 m with vmax 1, amax 2, jmax 10: the double-S reaches
    // vmax (v after the acceleration phase a^2/j + ... = 1), so the time is
    // p/vmax + vmax/amax + amax/jmax = 1 + 0.5 + 0.2 = 1.7 s.
    let d = v["duration_s"].as_f64().unwrap();
    assert!((d - 1.7).abs() < 1e-9, "{v}");
    assert!((v["dofs"][0]["duration_s"].as_f64().unwrap() - 1.7).abs() < 1e-9);
    assert!(v["dofs"][1]["duration_s"].as_f64().unwrap() < 1.7);
}

#[test]
fn amb_motion_check_refuses_a_45_degree_roll_on_the_seed_robot() {
    let run = |motion: &str| {
        Command::new(bin_dir().join("amb"))
            .args([
                "motion",
                "check",
                motion,
                "--platform",
                "configs/platform/zhang2023-6ups.toml",
            ])
            .current_dir(root())
            .output()
            .unwrap()
    };
    let bad = run("configs/motion/zhang2023-case2-45deg-5s.toml");
    assert_eq!(bad.status.code(), Some(4), "infeasible is exit code 4");
    let v: serde_json::Value = serde_json::from_slice(&bad.stdout).unwrap();
    assert_eq!(v["feasible"], false);
    assert!(
        v["violation"]["t_s"].as_f64().is_some() && v["violation"]["leg"].is_number(),
        "{v}"
    );
    let ok = run("configs/motion/zhang2023-case2-15deg-5s.toml");
    assert_eq!(ok.status.code(), Some(0));
}
