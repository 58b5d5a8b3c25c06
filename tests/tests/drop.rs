//! `amb drop` (issue "drop tests"): a full-speed drop of the seed 000 rig
//! closes its energy balance, and the whirl the report gives is the one
//! numpy finds in the recorded orbit (read back from the MDF4 file with
//! asammdf), within one frequency bin.
use amb_integration_tests::{amb_json, checker_python, root, serial};

const CHECK: &str = r#"
import json, sys
import numpy as np
from asammdf import MDF
mdf_path, csv_path, report = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
m = MDF(mdf_path)
t = m.get("x_tdb1").timestamps
out = {"rows": len(t)}
if csv_path:
    csv = np.genfromtxt(csv_path, delimiter=",", names=True)
    out["csv_rows"] = len(csv)
    # The MDF channels are the CSV columns, value for value.
    out["mdf_equals_csv"] = bool(all(
        np.array_equal(m.get(n).samples, csv[n + ("_" + u if u else "")])
        for n, u in [("x_tdb1", "m"), ("y_tdb2", "m"), ("spin_speed", "rpm"), ("race_temperature_tdb1", "degC")]
    ))
dt = t[1] - t[0]
w0, w1 = report["whirl_window_s"]
sel = (t >= w0 - dt / 2) & (t < w1 - dt / 2)
res = []
for j, (xn, yn) in enumerate([("x_tdb1", "y_tdb1"), ("x_tdb2", "y_tdb2")]):
    z = m.get(xn).samples[sel] + 1j * m.get(yn).samples[sel]
    z = z - z.mean()
    n = len(z)
    spec = np.abs(np.fft.fftshift(np.fft.fft(z * np.hanning(n + 1)[:n])))
    f = np.fft.fftshift(np.fft.fftfreq(n, dt))
    e = spec ** 2
    fwd = e[f > 0].sum() / e[f != 0].sum()
    side = f > 0 if fwd >= 0.5 else f < 0
    k = np.argmax(np.where(side, spec, -1.0))
    res.append({"peak_hz": float(f[k]), "bin_hz": float(1 / (n * dt)), "forward_fraction": float(fwd), "n": n})
out["whirl"] = res
print(json.dumps(out))
"#;

#[test]
fn a_full_speed_drop_of_the_seed_000_rig_closes_its_balance_and_reports_the_orbits_whirl() {
    let _serial = serial();
    let dir = std::env::temp_dir().join(format!("amb-drop-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, mdf) = (dir.join("drop.csv"), dir.join("drop.mf4"));
    let v = amb_json(&[
        "drop",
        "--rig",
        "configs/rigs/zhang2023.toml",
        "--ctrl",
        "configs/controllers/zhang2023.toml",
        "--speed",
        "9000",
        "--max-time",
        "2",
        "--out",
        csv.to_str().unwrap(),
        "--mdf",
        mdf.to_str().unwrap(),
        "--plot",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let e = &v["energy"];
    assert_eq!(e["closes"], true, "{v}");
    let rel = e["relative_residual"].as_f64().unwrap();
    assert!(
        rel < 1e-6,
        "balance residual {rel:e} of the throughput: {v}"
    );
    // It fell, touched both TDBs, slowed down and warmed their races.
    let w_end = v["final_speed_rpm"].as_f64().unwrap();
    assert!(w_end < 0.99 * 9000.0 && w_end > 0.0, "{v}");
    for b in v["bearings"].as_array().unwrap() {
        assert!(b["contacts"].as_u64().unwrap() > 0, "{b}");
        assert!(b["dissipated_j"].as_f64().unwrap() > 0.0, "{b}");
        assert!(b["peak_race_temperature_c"].as_f64().unwrap() > 20.0, "{b}");
    }
    // The spin's kinetic energy went into the bearings and their races
    // (`race_inertia_kg_m2 = 2e-6` in the rig file); the rest (the rotor's
    // lateral motion, the contact springs) is small.
    let lost =
        e["spin_kinetic_start_j"].as_f64().unwrap() - e["spin_kinetic_end_j"].as_f64().unwrap();
    let diss = e["dissipated_j"].as_f64().unwrap();
    let races: f64 = (0..2)
        .map(|j| {
            let w = v["bearings"][j]["final_race_speed_rpm"].as_f64().unwrap()
                * std::f64::consts::PI
                / 30.0;
            0.5 * 2e-6 * w * w
        })
        .sum();
    assert!(
        (lost - diss - races).abs() < 1e-2 * lost,
        "spin lost {lost} J, dissipated {diss} J, races hold {races} J"
    );
    for png in ["drop_orbit.png", "drop_speed.png", "drop_temperature.png"] {
        assert!(
            std::fs::metadata(dir.join(png)).unwrap().len() > 1000,
            "{png}"
        );
    }
    check_with_numpy(&v, &mdf, Some(&csv));
    std::fs::remove_dir_all(&dir).ok();
}

/// Reads the drop's MDF4 record with asammdf (and its CSV, when given,
/// against it) and finds each TDB's whirl with numpy's FFT over the
/// report's window: the report's frequency within one bin of numpy's peak,
/// the same bin width and forward fraction. Returns numpy's findings.
fn check_with_numpy(
    v: &serde_json::Value,
    mdf: &std::path::Path,
    csv: Option<&std::path::Path>,
) -> serde_json::Value {
    let out = std::process::Command::new(checker_python())
        .args([
            "-c",
            CHECK,
            mdf.to_str().unwrap(),
            csv.map_or("", |c| c.to_str().unwrap()),
            &v.to_string(),
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(c["rows"], v["steps"], "{c}");
    if csv.is_some() {
        assert_eq!(c["csv_rows"], v["steps"], "{c}");
        assert_eq!(c["mdf_equals_csv"], true, "{c}");
    }
    for j in 0..2 {
        let w = &v["bearings"][j]["whirl"];
        let n = &c["whirl"][j];
        let bin = n["bin_hz"].as_f64().unwrap();
        assert!(
            (w["bin_hz"].as_f64().unwrap() - bin).abs() < 1e-9,
            "{w} {n}"
        );
        let (f, g) = (
            w["frequency_hz"].as_f64().unwrap(),
            n["peak_hz"].as_f64().unwrap(),
        );
        assert!(
            (f - g).abs() <= bin,
            "TDB{}: report {f} Hz, numpy {g} Hz (bin {bin} Hz)",
            j + 1
        );
        let (a, b) = (
            w["forward_fraction"].as_f64().unwrap(),
            n["forward_fraction"].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() < 1e-6,
            "TDB{}: forward fraction {a} vs numpy {b}",
            j + 1
        );
    }
    c
}

/// The seed 001 rig with heavier touchdown races (5e-5 kg m^2: they take
/// long enough to spin up for the friction to act), dropped at 1600 r/min
/// by a sensor failure: at `mu` 0.01 the unbalance carries the rotor round
/// its races with the spin (forward, synchronous); at `mu` 0.21 the
/// friction drives it round against the spin (backward whirl). numpy finds
/// the same whirl in each record.
#[test]
fn low_friction_whirls_forward_and_high_friction_backward() {
    let _serial = serial();
    let dir = std::env::temp_dir().join(format!("amb-drop-whirl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (mu, want) in [("0.01", "forward"), ("0.21", "backward")] {
        let mdf = dir.join(format!("drop-{mu}.mf4"));
        let v = amb_json(&[
            "drop",
            "--rig",
            "configs/rigs/seed001.toml",
            "--ctrl",
            "configs/controllers/seed001.toml",
            "--speed",
            "1600",
            "--trip",
            "sensor",
            "--race-inertia",
            "5e-5",
            "--friction",
            mu,
            "--max-time",
            "0.5",
            "--mdf",
            mdf.to_str().unwrap(),
            "--json",
        ]);
        assert!(v["blow_up"].is_null(), "mu {mu}: {v}");
        assert_eq!(v["energy"]["closes"], true, "mu {mu}: {v}");
        for j in 0..2 {
            let w = &v["bearings"][j]["whirl"];
            assert_eq!(w["direction"], want, "mu {mu}, TDB{}: {w}", j + 1);
            let ratio = w["frequency_ratio"].as_f64().unwrap();
            match want {
                // Synchronous: the unbalance's whirl at the spin speed.
                "forward" => assert!((ratio - 1.0).abs() < 0.1, "mu {mu}: {w}"),
                _ => assert!(ratio < -0.5, "mu {mu}: {w}"),
            }
        }
        let c = check_with_numpy(&v, &mdf, None);
        for j in 0..2 {
            let f = c["whirl"][j]["forward_fraction"].as_f64().unwrap();
            match want {
                "forward" => assert!(f > 2.0 / 3.0, "numpy: {c}"),
                _ => assert!(f < 1.0 / 3.0, "numpy: {c}"),
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
