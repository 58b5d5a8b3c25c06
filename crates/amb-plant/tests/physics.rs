//! Plant physics against independent closed forms.
#![allow(clippy::needless_range_loop)]
use amb_plant::force::MagnetAxis;
use amb_plant::{seed_rig, PlantModel, RigParams, RigidPlant, RigidState, MU0_H_PER_M};
use amb_signals::{command_flags, CurrentCommand, AXES, COILS};
use std::f64::consts::PI;

fn enabled(coils_a: [f64; COILS], rig: &RigParams) -> CurrentCommand {
    let mut c = CurrentCommand {
        answers_tick: 0,
        flags: command_flags::ENABLE,
        coil_counts: [0; COILS],
    };
    for k in 0..COILS {
        c.coil_counts[k] = rig.scaling.current_to_counts(coils_a[k]);
    }
    c
}

fn disabled() -> CurrentCommand {
    CurrentCommand::default()
}

/// The RK4 growth factor of y' = -w y over one step h: the Taylor
/// polynomial of exp(-w h) to 4th order. A first-order lag integrated with n
/// RK4 steps decays as R^n exactly.
fn rk4_factor(w: f64, h: f64) -> f64 {
    let z = -w * h;
    1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

// ------------------------------------------------------------ force law

#[test]
fn ki_and_ks_from_finite_differences_match_closed_forms() {
    let (c0, area, n, a0) = (0.3e-3, 200e-6, 120.0, 22.5f64.to_radians());
    let i0 = 1.3;
    // Closed forms written out independently of the crate (physics.md 4).
    let ki = MU0_H_PER_M * area * n * n * i0 * a0.cos() / (c0 * c0);
    let ks = MU0_H_PER_M * area * n * n * i0 * i0 * a0.cos().powi(2) / (c0 * c0 * c0);
    assert!(rel(ki, 48.3) < 1e-3, "ki {ki}");
    assert!(rel(ks, 1.93e5) < 2e-3, "ks {ks}");

    let m = MagnetAxis::new(c0, area, 120, 22.5);
    let f = |s: f64, ic: f64| m.force_n(s, i0 + ic, i0 - ic).0;
    let (di, ds) = (1e-4, 1e-8);
    let ki_fd = (f(0.0, di) - f(0.0, -di)) / (2.0 * di);
    let ks_fd = (f(ds, 0.0) - f(-ds, 0.0)) / (2.0 * ds);
    assert!(rel(ki_fd, ki) < 1e-6, "ki fd {ki_fd} vs {ki}");
    assert!(rel(ks_fd, ks) < 1e-6, "ks fd {ks_fd} vs {ks}");
    // The crate's own closed forms agree.
    assert!(rel(m.ki_n_per_a(i0), ki) < 1e-12);
    assert!(rel(m.ks_n_per_m(i0), ks) < 1e-12);

    // Axial magnet (alpha0 = 0) of the seed rig: ki = 47.1 N/A, ks = 1.77e5 N/m at 1.5 A.
    let ax = seed_rig().axial_amb;
    let mz = MagnetAxis::new(ax.air_gap_m, ax.pole_area_m2, ax.turns_per_coil, 0.0);
    let fz = |s: f64, ic: f64| mz.force_n(s, 1.5 + ic, 1.5 - ic).0;
    let kiz = (fz(0.0, di) - fz(0.0, -di)) / (2.0 * di);
    let ksz = (fz(ds, 0.0) - fz(-ds, 0.0)) / (2.0 * ds);
    assert!(rel(kiz, 47.12) < 1e-3, "kiz {kiz}");
    assert!(rel(ksz, 1.767e5) < 1e-3, "ksz {ksz}");
}

#[test]
fn magnet_is_destabilising_and_plus_coil_pulls_plus() {
    let m = MagnetAxis::new(0.3e-3, 200e-6, 120, 22.5);
    // At ic = 0 the force pushes away from the centre.
    assert!(m.force_n(10e-6, 1.3, 1.3).0 > 0.0);
    assert!(m.force_n(-10e-6, 1.3, 1.3).0 < 0.0);
    assert_eq!(m.force_n(0.0, 1.3, 1.3).0, 0.0);
    // The + coil pulls towards +s, the - coil towards -s.
    assert!(m.force_n(0.0, 1.0, 0.0).0 > 0.0);
    assert!(m.force_n(0.0, 0.0, 1.0).0 < 0.0);
    // Closed form at the centre with one coil: k (i / C0)^2.
    let k = 0.25 * MU0_H_PER_M * 200e-6 * 14400.0 * 22.5f64.to_radians().cos();
    assert!(rel(m.force_n(0.0, 2.6, 0.0).0, k * (2.6 / 0.3e-3f64).powi(2)) < 1e-12);
}

#[test]
fn gap_is_clamped_and_counted_never_nan() {
    let m = MagnetAxis::new(0.3e-3, 200e-6, 120, 22.5);
    let (f, n) = m.force_n(1.0, 2.0, 2.0);
    assert!(f.is_finite() && f > 0.0);
    assert_eq!(n, 1);
    let (f, n) = m.force_n(f64::NAN, 1.0, 1.0);
    assert!(f.is_finite());
    assert_eq!(n, 2);

    // Through the plant: rotor beyond the pole face of AMB1's x axis.
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    p.set_gravity_b_m_s2([0.0; 3]);
    p.set_rotor_state(&RigidState {
        x_m: 0.4e-3,
        ..Default::default()
    });
    assert_eq!(p.observe().gap_clamped, 0);
    p.step(&enabled([1.3; COILS], &rig));
    let o = p.observe();
    assert!(o.gap_clamped > 0);
    assert!(o.amb_force_n.iter().all(|f| f.is_finite()));
    assert!(o.amb_force_n[0] > 0.0 && o.amb_force_n[2] > 0.0);
}

// ------------------------------------------------------------ rotor

#[test]
fn free_fall_with_amplifiers_disabled_follows_g_t2_over_2() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    let t = p.period_s();
    // Until the rotor reaches the touchdown bearings (tests/touchdown.rs
    // takes over from there).
    let g1 = rig.touchdown.radial_clearance_m;
    let ticks = ((2.0 * g1 / 9.81).sqrt() / t).floor() as u64;
    assert!(ticks >= 50);
    for k in 1..=ticks {
        p.step(&disabled());
        let tk = k as f64 * t;
        assert_eq!(p.time_s(), tk);
        let expect = -0.5 * 9.81 * tk * tk;
        let o = p.observe();
        for a in [0, 2] {
            // RK4 is exact for a quadratic: only rounding remains.
            assert!(
                (o.sensor_displacement_m[a] - expect).abs() <= 1e-12 * expect.abs() + 1e-18,
                "k {k} axis {a}"
            );
        }
        for a in [1, 3, 4] {
            assert_eq!(o.sensor_displacement_m[a], 0.0);
        }
        assert_eq!(o.coil_current_a, [0.0; COILS]);
        assert_eq!(o.amb_force_n, [0.0; AXES]);
    }
    let s = p.state();
    assert!(rel(s.vx_m_s, -9.81 * ticks as f64 * t) < 1e-12);
    assert_eq!(p.touchdown().total_contacts(), 0);
    // Then the touchdown bearings catch it: it never reaches the magnets.
    for _ in 0..5000 {
        p.step(&disabled());
    }
    assert!(p.touchdown().total_contacts() > 0);
    assert_eq!(p.observe().gap_clamped, 0);
}

/// Energy of the test configuration: kinetic + springs - gravity work.
fn energy(p: &RigidPlant, k_r: f64, k_z: f64) -> f64 {
    let r = p.rig();
    let s = p.state();
    let m = r.rotor.mass_kg;
    let id = r.rotor.transverse_inertia_kg_m2;
    let g = p.gravity_b_m_s2();
    let mut e = 0.5 * m * (s.vx_m_s.powi(2) + s.vy_m_s.powi(2) + s.vz_m_s.powi(2))
        + 0.5 * id * (s.va_rad_s.powi(2) + s.vb_rad_s.powi(2));
    for amb in &r.radial_amb {
        let l = amb.z_m - r.rotor.center_of_mass_z_m;
        let x = s.x_m + s.b_rad * l;
        let y = s.y_m - s.a_rad * l;
        e += 0.5 * k_r * (x * x + y * y);
    }
    e += 0.5 * k_z * s.z_m * s.z_m;
    e - m * (g[0] * s.x_m + g[1] * s.y_m + g[2] * s.z_m)
}

#[test]
fn undamped_rigid_body_on_linear_springs_conserves_energy() {
    let rig = seed_rig();
    let (k_r, k_z) = (2.0e6, 1.0e6);
    let mut p = RigidPlant::new_with_linear_springs(&rig, k_r, k_z).unwrap();
    p.set_gravity_b_m_s2([-9.81, 2.0, 1.0]);
    p.set_rotor_state(&RigidState {
        x_m: 20e-6,
        y_m: -10e-6,
        a_rad: 3e-5,
        b_rad: -5e-5,
        z_m: 15e-6,
        vx_m_s: 1e-3,
        vy_m_s: 0.0,
        va_rad_s: -0.01,
        vb_rad_s: 0.02,
        vz_m_s: -2e-3,
    });
    let e0 = energy(&p, k_r, k_z);
    let mut max_dev: f64 = 0.0;
    // 2 s = 20000 periods: about 300 periods of the fastest mode.
    let periods = 20_000;
    for _ in 0..periods {
        p.step(&disabled());
        max_dev = max_dev.max((energy(&p, k_r, k_z) - e0).abs());
    }
    // RK4 is not symplectic: on an oscillator of frequency w it loses the
    // fraction (w h)^6 / 72 of the energy per step. Bound the drift by that
    // for the fastest mode (conical, w^2 = 2 k l^2 / Id), with margin 2.
    let r = p.rig();
    let l = r.radial_amb[0].z_m - r.rotor.center_of_mass_z_m;
    let w_max = (2.0 * k_r * l * l / r.rotor.transverse_inertia_kg_m2)
        .sqrt()
        .max((2.0 * k_r / r.rotor.mass_kg).sqrt());
    let h = p.period_s() / r.substeps as f64;
    let bound = 2.0 * (periods * r.substeps) as f64 * (w_max * h).powi(6) / 72.0;
    assert!(
        max_dev <= bound * e0.abs(),
        "energy drift {:e} of {e0:e} (bound {bound:e} relative)",
        max_dev
    );
    assert!(max_dev <= 1e-8 * e0.abs());
}

#[test]
fn forward_whirl_rises_with_speed_as_the_closed_form_says() {
    // A disk-like rotor (large Ip) spinning on isotropic springs: the
    // conical whirl frequencies solve Id w^2 -+ Ip W w - k_t = 0.
    let mut rig = seed_rig();
    rig.rotor.polar_inertia_kg_m2 = 0.2;
    let k = 1.0e6;
    let zc = rig.rotor.center_of_mass_z_m;
    let k_t: f64 = rig
        .radial_amb
        .iter()
        .map(|a| k * (a.z_m - zc).powi(2))
        .sum();
    let (id, ip, w_spin): (f64, f64, f64) = (rig.rotor.transverse_inertia_kg_m2, 0.2, 600.0);
    let disc = ((ip * w_spin).powi(2) + 4.0 * id * k_t).sqrt();
    let w_f = (ip * w_spin + disc) / (2.0 * id);
    let w_b = (-ip * w_spin + disc) / (2.0 * id);
    let w_0 = (k_t / id).sqrt();
    assert!(w_f > w_0 && w_b < w_0);
    for (w, dir) in [(w_f, 1.0), (w_b, -1.0)] {
        let mut p = RigidPlant::new_with_linear_springs(&rig, k, k).unwrap();
        p.set_gravity_b_m_s2([0.0; 3]);
        p.set_spin_speed_rad_s(w_spin);
        // Axis direction (b, -a) = th (cos wt, dir * sin wt): forward whirl
        // (dir = +1) turns from x to y like the spin.
        let th = 1e-4;
        p.set_rotor_state(&RigidState {
            b_rad: th,
            va_rad_s: -dir * th * w,
            ..Default::default()
        });
        for n in 1..=2000 {
            p.step(&disabled());
            let t = n as f64 * p.period_s();
            let s = p.state();
            let err = ((s.b_rad - th * (w * t).cos()).powi(2)
                + (-s.a_rad - dir * th * (w * t).sin()).powi(2))
            .sqrt();
            assert!(err < 1e-7 * th, "dir {dir} n {n}: err {err:e}");
        }
    }
}

// ------------------------------------------------------------ amplifiers

#[test]
fn amplifier_step_follows_first_order_closed_form() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    p.set_gravity_b_m_s2([0.0; 3]);
    let w = 2.0 * PI * rig.amplifier.cutoff_hz;
    let mut refs = [0.0; COILS];
    // Small enough to stay off the slew limit: w r = 4.7e3 A/s < (48 V - R r)/L = 7.9e3 A/s.
    refs[0] = 0.5;
    refs[9] = 0.25;
    let cmd = enabled(refs, &rig);
    let h = p.period_s() / rig.substeps as f64;
    let rk = rk4_factor(w, h);
    for n in 1..=50 {
        p.step(&cmd);
        let t = n as f64 * p.period_s();
        let i = p.observe().coil_current_a;
        for (k, r) in [(0, 0.5), (9, 0.25)] {
            // The integrator's exact discrete solution, to rounding ...
            let discrete = r * (1.0 - rk.powi((n * rig.substeps) as i32));
            assert!(
                (i[k] - discrete).abs() < 1e-13,
                "n {n} coil {k}: {} vs {discrete}",
                i[k]
            );
            // ... and the continuous closed form within the RK4 error (~1e-7).
            assert!(
                (i[k] - r * (1.0 - (-w * t).exp())).abs() < 1e-6 * r,
                "n {n} coil {k}: {}",
                i[k]
            );
        }
        assert_eq!(i[1], 0.0);
    }
}

#[test]
fn amplifier_slew_is_voltage_limited() {
    let mut rig = seed_rig();
    rig.amplifier.supply_voltage_v = 10.0;
    let mut p = RigidPlant::new(&rig).unwrap();
    p.set_gravity_b_m_s2([0.0; 3]);
    let (v, r, l) = (10.0, 1.0, 6.0e-3);
    let w = 2.0 * PI * rig.amplifier.cutoff_hz;
    let i_ref = 2.5;
    // Phase 1: L di/dt = V - R i, until the first-order law asks for less:
    // w (i_ref - i) = (V - R i) / L.
    let i_s = (w * l * i_ref - v) / (w * l - r);
    let t_s = -(l / r) * (1.0 - i_s * r / v).ln();
    let closed = |t: f64| {
        if t <= t_s {
            v / r * (1.0 - (-r * t / l).exp())
        } else {
            i_ref + (i_s - i_ref) * (-w * (t - t_s)).exp()
        }
    };
    let mut refs = [0.0; COILS];
    refs[2] = i_ref;
    let cmd = enabled(refs, &rig);
    let mut prev = 0.0;
    for n in 1..=100 {
        p.step(&cmd);
        let t = n as f64 * p.period_s();
        let i = p.observe().coil_current_a[2];
        // Slope never above V / L.
        assert!((i - prev) / p.period_s() <= v / l * (1.0 + 1e-9), "n {n}");
        prev = i;
        assert!(
            (i - closed(t)).abs() < 2e-5,
            "n {n} t {t}: {i} vs {}",
            closed(t)
        );
    }
    assert!(
        t_s > 5e-4,
        "the test must exercise the slew limit (t_s {t_s})"
    );
    // Disable: the current decays, limited by -(V + R i)/L, never below 0.
    let mut prev = p.observe().coil_current_a[2];
    for _ in 0..100 {
        p.step(&disabled());
        let i = p.observe().coil_current_a[2];
        assert!(i >= 0.0 && i <= prev);
        assert!((prev - i) / p.period_s() <= (v + r * prev) / l * (1.0 + 1e-9));
        prev = i;
    }
    assert!(prev < 1e-3);
}

#[test]
fn coil_current_is_clamped_to_the_amplifier_limit() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    let mut cmd = enabled([0.0; COILS], &rig);
    cmd.coil_counts[4] = 5000; // 5 A requested, amplifier limit 3 A
    for _ in 0..200 {
        p.step(&cmd);
        assert!(p.observe().coil_current_a[4] <= rig.amplifier.max_current_a);
    }
    assert!(rel(p.observe().coil_current_a[4], rig.amplifier.max_current_a) < 1e-6);
}

// ------------------------------------------------------------ sensors

#[test]
fn sensor_filter_follows_first_order_closed_form_then_quantises() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    p.set_gravity_b_m_s2([0.0; 3]);
    // A fixed rotor pose (no current, no gravity: nothing moves it).
    p.set_rotor_state(&RigidState {
        x_m: 20e-6,
        y_m: -7e-6,
        a_rad: 1e-5,
        b_rad: -2e-5,
        z_m: 3e-6,
        ..Default::default()
    });
    let zc = rig.rotor.center_of_mass_z_m;
    let ls = [rig.sensors.plane_z_m[0] - zc, rig.sensors.plane_z_m[1] - zc];
    let truth = [
        20e-6 - 2e-5 * ls[0],
        -7e-6 - 1e-5 * ls[0],
        20e-6 - 2e-5 * ls[1],
        -7e-6 - 1e-5 * ls[1],
        3e-6,
    ];
    assert_eq!(p.observe().sensor_displacement_m, truth);
    assert_eq!(p.read_sensors(), [0; AXES]);
    let w = 2.0 * PI * rig.sensors.cutoff_hz;
    let rk = rk4_factor(w, p.period_s() / rig.substeps as f64);
    for n in 1..=20 {
        p.step(&disabled());
        let t = n as f64 * p.period_s();
        let y = p.sensor_filtered_m();
        let c = p.read_sensors();
        for a in 0..AXES {
            let discrete = truth[a] * (1.0 - rk.powi((n * rig.substeps) as i32));
            assert!(
                (y[a] - discrete).abs() < 1e-12 * truth[a].abs(),
                "n {n} axis {a}: {} vs {discrete}",
                y[a]
            );
            // RK4 at w h = 0.31 is within ~2e-5 of the continuous lag.
            let expect = truth[a] * (1.0 - (-w * t).exp());
            assert!(
                (y[a] - expect).abs() < 3e-5 * truth[a].abs(),
                "n {n} axis {a}: {} vs {expect}",
                y[a]
            );
            assert_eq!(c[a], rig.scaling.displacement_to_counts(y[a]));
            assert!((c[a] as f64 * 1e-7 - y[a]).abs() <= 0.5e-7);
        }
    }
    // Settled (w t = 63): the counts are the quantised true displacement.
    assert_eq!(
        p.read_sensors(),
        truth.map(|t| rig.scaling.displacement_to_counts(t))
    );
}

// ------------------------------------------------------------ misc

#[test]
fn time_and_sensors_are_pure_reads() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    assert_eq!(p.time_s(), 0.0);
    assert_eq!(p.period_s(), 1e-4);
    p.step(&enabled([1.3; COILS], &rig));
    let (a, b) = (p.observe(), p.observe());
    assert_eq!(a, b);
    assert_eq!(p.read_sensors(), p.read_sensors());
    assert_eq!(p.tick(), 1);
}

#[test]
fn invalid_rigs_are_rejected_with_the_field() {
    let mut rig = seed_rig();
    rig.radial_amb[1].air_gap_m = -1.0;
    let e = RigidPlant::new(&rig).unwrap_err();
    assert_eq!(
        e.to_string(),
        "rig parameter radial_amb[1].air_gap_m = -1e0 is out of range (allowed 1e-5 ..= 1e-2)"
    );
    let mut rig = seed_rig();
    rig.substeps = 2;
    assert!(RigidPlant::new(&rig)
        .unwrap_err()
        .to_string()
        .starts_with("rig parameter substeps = 2 must be at least 4: "));
    let mut rig = seed_rig();
    rig.rotor.mass_kg = f64::NAN;
    assert!(RigidPlant::new(&rig).is_err());
}
