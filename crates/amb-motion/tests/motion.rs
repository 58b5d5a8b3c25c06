//! Motion descriptions: the seed's relations (eqs. 7-11) exactly, analytic
//! derivatives against finite differences of the pose for every motion
//! kind, gravity, and config errors.

use amb_motion::{BaseState, Motion, GRAVITY_I_M_S2};
use std::f64::consts::PI;
use std::path::PathBuf;

fn cfg(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/motion")
        .join(name)
}

fn load(name: &str) -> Motion {
    amb_config::load_motion(&cfg(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn times(n: usize, t_end: f64) -> impl Iterator<Item = f64> {
    // deterministic, irregular sample times in [0, t_end]
    (0..n).map(move |k| t_end * ((k as f64 * 0.618_033_988_749_895) % 1.0))
}

/// For each (amplitude in degrees, period in s) of `runs`, the motion file
/// `zhang2023-case{case}-{amplitude}deg-{period}s.toml`: `check` of the
/// file's name, a sample time t over four periods (2000 of them), the
/// amplitude in rad, the angular frequency and the state at t.
fn each_sinusoid_state(
    case: u32,
    runs: &[(f64, f64)],
    mut check: impl FnMut(&str, f64, f64, f64, BaseState),
) {
    for &(amp_deg, period) in runs {
        let f = format!("zhang2023-case{case}-{amp_deg}deg-{period}s.toml");
        let m = load(&f);
        let (amp, w) = (amp_deg.to_radians(), 2.0 * PI / period);
        for t in times(2000, 4.0 * period) {
            check(&f, t, amp, w, m.state(t));
        }
    }
}

#[test]
fn case1_files_satisfy_eqs_7_8_exactly() {
    let l0b = 0.26;
    each_sinusoid_state(
        1,
        &[(5.0, 3.0), (15.0, 3.0), (5.0, 2.0), (5.0, 1.0)],
        |f, t, ab, w, s| {
            let alpha = ab * (w * t).sin();
            // the pose is a rotation about x by alpha
            assert_eq!(s.rotation_b_to_i[2][1], alpha.sin(), "{f} t={t}");
            assert_eq!(s.rotation_b_to_i[1][1], alpha.cos(), "{f} t={t}");
            // eq. 7
            assert_eq!(
                s.omega_b_rad_s,
                [w * ab * (w * t).cos(), 0.0, 0.0],
                "{f} t={t}"
            );
            // eq. 8
            assert_eq!(s.origin_i_m[1], l0b * alpha.sin(), "{f} t={t}");
            // w' = alpha''
            let wd = -(w * w * ab * (w * t).sin());
            assert!((s.omega_dot_b_rad_s2[0] - wd).abs() <= 1e-15 * (1.0 + wd.abs()));
        },
    );
}

#[test]
fn case2_files_satisfy_eqs_9_11_exactly() {
    let h0b = 0.25;
    each_sinusoid_state(
        2,
        &[(5.0, 5.0), (15.0, 5.0), (5.0, 3.0), (5.0, 1.0), (45.0, 5.0)],
        |f, t, gb, w, s| {
            let gamma = gb * (w * t).sin();
            assert_eq!(
                s.omega_b_rad_s,
                [0.0, 0.0, w * gb * (w * t).cos()],
                "{f} eq. 9 t={t}"
            );
            assert_eq!(s.origin_i_m[0], h0b * gamma.cos(), "{f} eq. 10 t={t}");
            assert_eq!(s.origin_i_m[1], h0b * gamma.sin(), "{f} eq. 11 t={t}");
            assert_eq!(s.origin_i_m[2], 0.0);
            // gravity turns with gamma (physics.md: g_by = 9.81 sin(gamma))
            let g = s.gravity_b_m_s2;
            assert!(
                (g[0] + 9.81 * gamma.cos()).abs() < 1e-14
                    && (g[1] - 9.81 * gamma.sin()).abs() < 1e-14
            );
            assert_eq!(g[2], 0.0);
        },
    );
}

#[test]
fn case3_files_are_case2_plus_vertical_translation() {
    for (f, amp_deg, period, a_m) in [
        ("zhang2023-case3-10deg-5s-50mm-1hz.toml", 10.0f64, 5.0, 0.05),
        ("zhang2023-case3-5deg-3s-30mm-1hz.toml", 5.0, 3.0, 0.03),
    ] {
        let m = load(f);
        let (gb, w, h0b) = (amp_deg.to_radians(), 2.0 * PI / period, 0.25);
        for t in times(1000, 2.0 * period) {
            let s = m.state(t);
            let gamma = gb * (w * t).sin();
            let d = a_m * (2.0 * PI * t).sin();
            assert_eq!(s.omega_b_rad_s, [0.0, 0.0, w * gb * (w * t).cos()], "{f}");
            assert!(
                (s.origin_i_m[0] - (d + h0b * gamma.cos())).abs() < 1e-16,
                "{f}"
            );
            assert_eq!(s.origin_i_m[1], h0b * gamma.sin(), "{f}");
        }
    }
}

/// `vee(R^T dR)` from central differences of R.
fn omega_fd(m: &Motion, t: f64, h: f64) -> [f64; 3] {
    let (a, b, r) = (
        m.state(t + h).rotation_b_to_i,
        m.state(t - h).rotation_b_to_i,
        m.state(t).rotation_b_to_i,
    );
    let mut d = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            d[i][j] = (a[i][j] - b[i][j]) / (2.0 * h);
        }
    }
    // W = R^T dR (skew)
    let mut w = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            w[i][j] = (0..3).map(|k| r[k][i] * d[k][j]).sum();
        }
    }
    [
        0.5 * (w[2][1] - w[1][2]),
        0.5 * (w[0][2] - w[2][0]),
        0.5 * (w[1][0] - w[0][1]),
    ]
}

fn check_fd(name: &str, m: &Motion, t_end: f64, h: f64, rel_tol: f64) {
    let samples: Vec<(f64, BaseState)> = times(600, t_end)
        .map(|t| (t + 2.0 * h, m.state(t + 2.0 * h)))
        .collect();
    let peak = |f: &dyn Fn(&BaseState) -> [f64; 3]| {
        samples
            .iter()
            .map(|(_, s)| f(s).iter().map(|x| x.abs()).fold(0.0, f64::max))
            .fold(1e-12, f64::max)
    };
    let (pw, pwd, pa) = (
        peak(&|s| s.omega_b_rad_s),
        peak(&|s| s.omega_dot_b_rad_s2),
        peak(&|s| s.accel_b_m_s2),
    );
    // round-off floor of a second difference: the positions (and the
    // centre offsets cancelled inside them) are O(1 m)
    let floor = 1e-15 / (h * h);
    for (t, s) in &samples {
        let t = *t;
        let w = omega_fd(m, t, h);
        let w1 = omega_fd(m, t + h, h);
        let w0 = omega_fd(m, t - h, h);
        let wd: Vec<f64> = (0..3).map(|i| (w1[i] - w0[i]) / (2.0 * h)).collect();
        let (p1, p0, p) = (
            m.state(t + h).origin_i_m,
            m.state(t - h).origin_i_m,
            s.origin_i_m,
        );
        let acc_i: Vec<f64> = (0..3)
            .map(|i| (p1[i] - 2.0 * p[i] + p0[i]) / (h * h))
            .collect();
        let r = s.rotation_b_to_i;
        let acc_b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| r[k][i] * acc_i[k]).sum())
            .collect();
        let g_b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| r[k][i] * GRAVITY_I_M_S2[k]).sum())
            .collect();
        for i in 0..3 {
            assert!(
                (w[i] - s.omega_b_rad_s[i]).abs() <= rel_tol * pw,
                "{name} t={t} w[{i}]: fd {} analytic {}",
                w[i],
                s.omega_b_rad_s[i]
            );
            assert!(
                (wd[i] - s.omega_dot_b_rad_s2[i]).abs() <= rel_tol * pwd.max(pw) + floor,
                "{name} t={t} w'[{i}]: fd {} analytic {}",
                wd[i],
                s.omega_dot_b_rad_s2[i]
            );
            assert!(
                (acc_b[i] - s.accel_b_m_s2[i]).abs() <= rel_tol * pa + floor,
                "{name} t={t} a_b[{i}]: fd {} analytic {}",
                acc_b[i],
                s.accel_b_m_s2[i]
            );
            assert!((g_b[i] - s.gravity_b_m_s2[i]).abs() <= 1e-13, "{name} g_b");
        }
        // R stays a rotation
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
    }
}

#[test]
fn analytic_derivatives_match_finite_differences_for_every_file() {
    let dir = cfg("");
    let mut n = 0;
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    for p in names {
        if p.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let m = amb_config::load_motion(&p).unwrap_or_else(|e| panic!("{e}"));
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let smooth = m.components.iter().all(|c| {
            matches!(
                c,
                amb_motion::Component::Rotation {
                    angle: amb_motion::Profile::Harmonic { .. },
                    ..
                } | amb_motion::Component::Translation {
                    displacement: amb_motion::Profile::Harmonic { .. },
                    ..
                }
            )
        });
        // Smooth motions: tight; piecewise ones (jerk jumps at breakpoints
        // make the second difference err by ~h * jump / 6): looser, small h.
        let (h, tol) = if smooth { (1e-4, 1e-6) } else { (2e-6, 2e-3) };
        check_fd(&name, &m, m.duration_hint_s.max(1.0) * 1.2, h, tol);
        n += 1;
    }
    assert!(n >= 20, "only {n} motion files checked");
}

#[test]
fn general_rotation_about_a_tilted_axis_and_composition() {
    // Two rotations about oblique axes through different centres plus a
    // translation: every term of the composition formulas is exercised.
    let text = r#"
        rest_origin_i_m = [0.1, -0.2, 0.3]
        [[component]]
        kind = "translation"
        axis = [1, 2, 2]
        profile = "harmonic"
        amplitude_m = 0.05
        frequency_hz = 0.7
        phase_deg = 30
        [[component]]
        kind = "rotation"
        axis = [1, 1, 0]
        centre_i_m = [0.5, 0.0, -0.2]
        profile = "harmonic"
        amplitude_deg = 20
        period_s = 2.5
        offset_deg = 5
        [[component]]
        kind = "rotation"
        axis = [0, -1, 3]
        centre_i_m = [-0.3, 0.4, 0.1]
        profile = "harmonic"
        amplitude_deg = 12
        period_s = 1.3
        phase_deg = -45
    "#;
    let m = amb_config::parse_motion(text, "composed.toml").unwrap();
    check_fd("composed", &m, 5.0, 1e-4, 1e-6);
}

#[test]
fn stationary_is_at_rest() {
    let m = Motion::stationary();
    for t in [0.0, 1.0, 1e3] {
        let s = m.state(t);
        let mut r = BaseState::at_rest(t);
        r.t_s = t;
        assert_eq!(s, r);
    }
}

#[test]
fn state_is_deterministic_bits() {
    let m = load("zhang2023-case3-10deg-5s-50mm-1hz.toml");
    let m2 = m.clone();
    for t in times(100, 10.0) {
        let (a, b) = (m.state(t), m2.state(t));
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
}

fn parse_err(text: &str) -> amb_config::ConfigError {
    amb_config::parse_motion(text, "configs/motion/bad.toml").expect_err("should fail")
}

#[test]
fn config_errors_name_file_key_value_and_range() {
    let e = parse_err("[zhang2023]\ncase = 2\ngamma_b_deg = 120.0\nperiod_s = 5\nh0b_m = 0.25\n");
    assert_eq!(e.file, "configs/motion/bad.toml");
    assert_eq!(e.key, "zhang2023.gamma_b_deg");
    assert!(
        e.message.contains("120") && e.message.contains("[0, 90]"),
        "{e}"
    );

    let e =
        parse_err("[zhang2023]\ncase = 1\nalpha_b_deg = 5\nperiod_s = 3\nl0b_m = 0.26\nl0b = 1\n");
    assert_eq!(e.key, "zhang2023.l0b");
    assert!(e.message.contains("unknown key"), "{e}");

    let e = parse_err("[[component]]\nkind = \"rotation\"\naxis = \"x\"\nprofile = \"harmonic\"\namplitude_deg = 5\nperiod_s = -1\n");
    assert_eq!(e.key, "component[0].period_s");
    assert!(
        e.message.contains("-1") && e.message.contains("(0, "),
        "{e}"
    );

    let e = parse_err("[[component]]\nkind = \"translation\"\naxis = \"q\"\nprofile = \"harmonic\"\namplitude_m = 1\nperiod_s = 1\n");
    assert_eq!(e.key, "component[0].axis");
    assert!(e.message.contains("\"q\""), "{e}");

    let e = parse_err("[[component]]\nkind = \"translation\"\naxis = \"x\"\nprofile = \"harmonic\"\namplitude_deg = 1\nperiod_s = 1\n");
    assert_eq!(e.key, "component[0].amplitude_deg");

    let e = parse_err("[[component]]\nkind = \"rotation\"\naxis = \"x\"\nprofile = \"harmonic\"\namplitude_deg = 5\nperiod_s = 1\nwobble = 3\n");
    assert_eq!(e.key, "component[0].wobble");

    let e = parse_err(
        "nmae = \"x\"\n[zhang2023]\ncase = 1\nalpha_b_deg = 5\nperiod_s = 3\nl0b_m = 0.26\n",
    );
    assert_eq!(e.key, "nmae");

    let e = parse_err("[zhang2023]\ncase = 4\n");
    assert_eq!(e.key, "zhang2023.case");
    assert!(e.message.contains('4'));

    let e = parse_err("name = \"nothing\"\n");
    assert!(e.message.contains("exactly one of"), "{e}");

    let e = parse_err("[move]\nv_max_m_s = 1\na_max_m_s2 = 1\nj_max_m_s3 = 1\nv_max_deg_s = 1\na_max_deg_s2 = 1\nj_max_deg_s3 = 0\n");
    assert_eq!(e.key, "move.j_max_deg_s3");
    assert!(e.message.contains("(0, "), "{e}");

    let e = amb_config::load_motion(std::path::Path::new("/nonexistent/m.toml")).unwrap_err();
    assert_eq!(e.file, "/nonexistent/m.toml");
    assert!(format!("{e}").contains("cannot read"));
}

#[test]
fn shocks_have_the_standard_pulse_shapes() {
    let m = load("shock-half-sine-15g-11ms.toml");
    for k in 0..=110 {
        let t = 0.5 + k as f64 * 1e-4;
        let a = m.state(t).accel_b_m_s2[0];
        let want = 147.1 * (PI * (t - 0.5) / 0.011).sin();
        assert!((a - want).abs() < 1e-9, "t={t}: {a} vs {want}");
    }
    assert_eq!(m.state(0.49).accel_b_m_s2, [0.0; 3]);
    assert!(m.state(0.52).accel_b_m_s2[0].abs() < 1e-12);
    // velocity change 2 A tau / pi
    let dv = m.velocity_i_m_s(0.8)[0];
    assert!((dv - 2.0 * 147.1 * 0.011 / PI).abs() < 1e-12);

    let m = load("shock-trapezoid-10g-20ms.toml");
    for (t, want) in [
        (0.499, 0.0),
        (0.501, 49.05),
        (0.502, 98.1),
        (0.51, 98.1),
        (0.518, 98.1),
        (0.519, 49.05),
        (0.5201, 0.0),
    ] {
        let a = m.state(t).accel_b_m_s2[1];
        assert!((a - want).abs() < 1e-9, "t={t}: {a} vs {want}");
    }
}

#[test]
fn replay_passes_through_the_samples() {
    let m = load("replay-example.toml");
    let csv = std::fs::read_to_string(cfg("replay-example.csv")).unwrap();
    for l in csv.lines().skip(1) {
        let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        let s = m.state(f[0]);
        // rz only (rx = ry = 0): R = Rz(rz); the origin = Tx + Rz (centre offset)
        let rz = f[6].to_radians();
        assert!(
            (s.rotation_b_to_i[1][0] - rz.sin()).abs() < 1e-12,
            "t={}",
            f[0]
        );
        let c = [-0.25, 0.0];
        let want_x = f[1] + c[0] - (rz.cos() * c[0]);
        assert!((s.origin_i_m[0] - want_x).abs() < 1e-12, "t={}", f[0]);
    }
}

#[test]
fn move_reaches_its_poses_and_returns_to_rest() {
    let m = load("move-tilt-and-back.toml");
    let end = m.state(m.duration_hint_s + 0.5);
    let rest = Motion::stationary().state(0.0);
    for i in 0..3 {
        assert!((end.origin_i_m[i] - rest.origin_i_m[i]).abs() < 1e-12);
        for j in 0..3 {
            assert!((end.rotation_b_to_i[i][j] - rest.rotation_b_to_i[i][j]).abs() < 1e-12);
        }
    }
    assert!(end.omega_b_rad_s.iter().all(|w| w.abs() < 1e-15));
    // the roll (about z) peaks at exactly the 10 deg of the second pose,
    // held during the dwell
    let mut peak = 0.0f64;
    for k in 0..20000 {
        let s = m.state(k as f64 * m.duration_hint_s / 20000.0);
        peak = peak.max(s.rotation_b_to_i[1][0].asin().to_degrees());
    }
    assert!((peak - 10.0).abs() < 1e-6, "peak roll {peak}");
}

/// A replayed rotation of 1e30 degrees was accepted: angles beyond +-360
/// deg and positions beyond +-1 km are refused, naming the CSV line and
/// column.
#[test]
fn a_replay_with_an_absurd_rotation_is_refused() {
    let dir = std::env::temp_dir().join(format!("amb-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("m.toml"),
        "name = \"m\"\n[replay]\ncsv = \"m.csv\"\ncentre_i_m = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("m.csv"),
        "t_s,x_m,y_m,z_m,rx_deg,ry_deg,rz_deg\n0,0,0,0,0,0,0\n1,0,0,0,1e30,0,0\n",
    )
    .unwrap();
    let e = amb_config::load_motion(&dir.join("m.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 3.rx_deg") && e.contains("allowed -360 ..= 360 deg"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
