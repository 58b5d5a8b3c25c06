//! 6-UPS platform: IK against a hand computation, IK -> FK round trip,
//! the seed robot's limits (20 deg per axis, period >= 1 s), and
//! `amb motion check` (`amb_config::platform::check_files`) on the seed's motion files.

use amb_config::platform::check_files;
use amb_motion::math::{mul_m, rot};
use amb_motion::platform::{check, Platform, PlatformPose};
use amb_motion::Motion;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}
fn plat() -> Platform {
    amb_config::load_platform(&root().join("configs/platform/zhang2023-6ups.toml")).unwrap()
}

#[test]
fn home_leg_lengths_match_a_hand_computation() {
    let p = plat();
    // base joint at 120k +- 10 deg on r = 0.45, platform joint at the
    // matching 120k -+ 50 deg... leg 1: base at -10 deg, platform at -50 deg
    let (b, q) = ((-10f64).to_radians(), (-50f64).to_radians());
    let dy = 0.30 * q.cos() - 0.45 * b.cos();
    let dz = 0.30 * q.sin() - 0.45 * b.sin();
    let want = (0.55f64 * 0.55 + dy * dy + dz * dz).sqrt();
    for l in p.leg_lengths(&p.home()) {
        assert!((l - want).abs() < 1e-12, "{l} vs {want}");
    }
}

#[test]
fn inverse_then_forward_kinematics_round_trip_within_1e_9_m() {
    let p = plat();
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for i in 0..2000 {
        let ax = [rnd(), rnd(), rnd()];
        let n = (ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
            .sqrt()
            .max(1e-9);
        let r1 = rot(
            [ax[0] / n, ax[1] / n, ax[2] / n],
            15f64.to_radians() * rnd(),
        );
        let r2 = rot([1.0, 0.0, 0.0], 10f64.to_radians() * rnd());
        let pose = PlatformPose {
            rotation: mul_m(&r1, &r2),
            centre_m: [0.55 + 0.04 * rnd(), 0.04 * rnd(), 0.04 * rnd()],
        };
        let legs = p.leg_lengths(&pose);
        let back = p
            .pose_from_legs(&legs, &p.home())
            .unwrap_or_else(|| panic!("case {i}: FK did not converge"));
        for k in 0..6 {
            let (a, b) = (p.upper_joint(&pose, k), p.upper_joint(&back, k));
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            assert!(d <= 1e-9, "case {i}: joint {k} differs by {d} m");
        }
        for k in 0..3 {
            assert!((pose.centre_m[k] - back.centre_m[k]).abs() <= 1e-9);
        }
    }
}

fn rotation(axis: &str, deg: f64, period_s: f64) -> Motion {
    amb_config::parse_motion(
        &format!("[[component]]\nkind = \"rotation\"\naxis = \"{axis}\"\nprofile = \"harmonic\"\namplitude_deg = {deg}\nperiod_s = {period_s}\n"),
        "test.toml",
    )
    .unwrap()
}

#[test]
fn seed_robot_does_20_deg_about_each_axis_with_the_centre_still_and_no_more() {
    let p = plat();
    for ax in ["x", "y", "z"] {
        assert!(
            check(&rotation(ax, 20.0, 1.0), &p, 1.0).is_ok(),
            "20 deg about {ax} at 1 s"
        );
        assert!(
            check(&rotation(ax, 21.0, 2.0), &p, 2.0).is_err(),
            "21 deg about {ax}"
        );
        let v = check(&rotation(ax, 5.0, 0.9), &p, 1.0).unwrap_err();
        assert_eq!(v.quantity, "rotation_period");
        assert!((v.value - 0.9).abs() < 1e-12 && v.limit == 1.0);
    }
}

#[test]
fn check_files_accepts_the_seed_experiments_and_refuses_the_45_deg_roll() {
    let pf = root().join("configs/platform/zhang2023-6ups.toml");
    for f in [
        "zhang2023-case1-5deg-3s",
        "zhang2023-case1-15deg-3s",
        "zhang2023-case1-5deg-2s",
        "zhang2023-case1-5deg-1s",
        "zhang2023-case2-5deg-5s",
        "zhang2023-case2-15deg-5s",
        "zhang2023-case2-5deg-3s",
        "zhang2023-case2-5deg-1s",
        "zhang2023-case3-10deg-5s-50mm-1hz",
        "zhang2023-case3-5deg-3s-30mm-1hz",
        "ship-yaw-4deg-20s",
    ] {
        let r = check_files(&root().join(format!("configs/motion/{f}.toml")), &pf).unwrap();
        assert!(r.feasible(), "{f}: {}", r.to_json());
    }
    for f in ["zhang2023-case2-45deg-5s", "ship-roll-45deg-5s"] {
        let r = check_files(&root().join(format!("configs/motion/{f}.toml")), &pf).unwrap();
        let j = r.to_json();
        assert!(!r.feasible(), "{f}: {j}");
        let v: serde_json::Value = serde_json::from_str(&j).unwrap();
        let viol = &v["violation"];
        assert_eq!(viol["quantity"], "leg_length_max", "{j}");
        assert!(
            viol["leg"].as_u64().unwrap() >= 1
                && viol["value"].as_f64().unwrap() > viol["limit"].as_f64().unwrap()
        );
        // the violation comes before the roll reaches 20 deg-ish
        let t = viol["t_s"].as_f64().unwrap();
        let roll = 45.0 * (2.0 * std::f64::consts::PI * t / 5.0).sin();
        assert!(roll > 19.0 && roll < 22.0, "first violation at {roll} deg");
    }
    assert!(check_files(&root().join("configs/motion/nope.toml"), &pf).is_err());
}
