//! `amb sensitivity` as an operator runs it: the JSON per axis (measured
//! through the real loop and from the model, peaks, zones, clamp counts)
//! and the refusals of bad options (exit code 2, one line naming the
//! option, the value and the allowed range).
use std::process::Command;

use amb_integration_tests::{amb_json, bin_dir, root};

#[test]
fn sensitivity_json_reports_peaks_zones_and_agrees_with_the_model() {
    let v = amb_json(&[
        "sensitivity",
        "--rig",
        "configs/rigs/zhang2023-rigid.toml",
        "--ctrl",
        "configs/controllers/zhang2023-rigid.toml",
        "--axes",
        "x1,z",
        "--points-per-decade",
        "3",
        "--json",
    ]);
    let axes = v["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 2);
    assert_eq!(axes[0]["axis"], "x1");
    assert_eq!(axes[1]["axis"], "z");
    for a in axes {
        let n = a["freq_hz"].as_array().unwrap().len();
        assert!(n >= 10, "{a}");
        for k in [
            "measured_db",
            "model_db",
            "measured_phase_deg",
            "model_phase_deg",
        ] {
            assert_eq!(a[k].as_array().unwrap().len(), n, "{k}");
        }
        assert!(a["max_abs_diff_db"].as_f64().unwrap() < 1.0, "{a}");
        let (pm, pk) = (
            a["peak_db_measured"].as_f64().unwrap(),
            a["peak_db_model"].as_f64().unwrap(),
        );
        assert!((pm - pk).abs() < 1.0 && pm > 0.0 && pm < 9.5, "{a}");
        // At 3 tones per decade the grid straddles the peak; the extra tone
        // at the model's fine-grid peak measures the peak itself.
        let (fine, fine_hz, pm_hz) = (
            a["peak_db_model_fine"].as_f64().unwrap(),
            a["peak_hz_model_fine"].as_f64().unwrap(),
            a["peak_hz_measured"].as_f64().unwrap(),
        );
        assert!((pm - fine).abs() < 0.3, "{a}");
        assert!((pm_hz / fine_hz - 1.0).abs() < 0.01, "{a}");
        assert_eq!(a["zone"], "A");
        assert_eq!(a["zone_model"], "A");
        assert_eq!(a["injection_clamped"], 0);
        assert_eq!(a["coil_limit_rows"], 0);
    }
}

#[test]
fn bad_sensitivity_options_exit_2_naming_option_value_and_range() {
    let cases: &[(&[&str], &str)] = &[
        (&["--axes", "x1,w"], "--axes x1,w: unknown axis \"w\""),
        (&["--axes", "x1,x1"], "--axes x1,x1: x1 is listed twice"),
        (
            &["--f-max-hz", "6000"],
            "--f-max-hz 6000 is out of range (allowed > 0 ..= 4500 Hz",
        ),
        (
            &["--f-min-hz", "3000"],
            "--f-min-hz 3000 is out of range (allowed 0.1 ..< --f-max-hz 2000 Hz)",
        ),
        (
            &["--points-per-decade", "0"],
            "--points-per-decade 0 is out of range (allowed 1 ..= 100)",
        ),
        (
            &["--amplitude-a", "2"],
            "--amplitude-a 2 is out of range (allowed 0.001 ..= 0.433 A, a third",
        ),
        (
            &["--settle-s", "0"],
            "--settle-s 0 is out of range (allowed 0.01 ..= 10 s)",
        ),
    ];
    for (args, want) in cases {
        let out = Command::new(bin_dir().join("amb"))
            .arg("sensitivity")
            .args(*args)
            .current_dir(root())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
    }
}

/// At a board profile's loop rate and scaling (`--board`): the 1 kHz
/// classic board's controller (a lead-lag, tuned on the model) is zone B on
/// the radial axes and the measurement agrees with the model there too; a
/// range past the board's Nyquist limit is refused.
#[test]
fn sensitivity_at_a_board_profiles_rate_agrees_with_the_model() {
    let v = amb_json(&[
        "sensitivity",
        "--board",
        "amb-ref-classic",
        "--ctrl",
        "configs/boards/controllers/zhang2023-rigid-1khz.toml",
        "--axes",
        "x1,y1,z",
        "--f-max-hz",
        "450",
        "--points-per-decade",
        "5",
        "--json",
    ]);
    for a in v["axes"].as_array().unwrap() {
        assert!(a["max_abs_diff_db"].as_f64().unwrap() < 1.0, "{a}");
        let pk = a["peak_db_measured"].as_f64().unwrap();
        let fine = a["peak_db_model_fine"].as_f64().unwrap();
        assert!((pk - fine).abs() < 1.0, "{a}");
        if a["axis"] == "z" {
            assert_eq!(a["zone"], "A", "{a}");
        } else {
            assert_eq!(a["zone"], "B", "{a}");
        }
    }
    let out = Command::new(bin_dir().join("amb"))
        .current_dir(root())
        .args([
            "sensitivity",
            "--board",
            "amb-ref-classic",
            "--ctrl",
            "configs/boards/controllers/zhang2023-rigid-1khz.toml",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--f-max-hz 2000 is out of range (allowed > 0 ..= 450 Hz"),
        "{err}"
    );
}
