//! The spin as a state of the finite-element plant (issue "drop tests"):
//! a rotor dropped on its touchdown bearings with the drive off coasts
//! down by the friction the contact law gives, hands its angular impulse
//! to the races, heats them, and the energy ledger closes.
use amb_plant::spin::{SpinDrive, SpinDynamics};
use amb_plant::{FlexPlant, PlantModel, RigParams, SpinProfile};
use amb_signals::CurrentCommand;
use std::f64::consts::PI;

mod common;

/// [`common::fe_rig`] spinning at `rpm` with the drive off.
fn fe_rig(rpm: f64) -> RigParams {
    let mut rig = common::fe_rig();
    rig.spin = SpinProfile {
        start_rpm: rpm,
        end_rpm: rpm,
        ramp_s: 0.0,
    };
    rig.spin_dynamics = SpinDynamics {
        drive: SpinDrive::Off,
        ..SpinDynamics::default()
    };
    rig
}

fn unpowered(p: &mut FlexPlant, ticks: usize) {
    for _ in 0..ticks {
        p.step(&CurrentCommand::default());
    }
}

fn ip_kg_m2() -> f64 {
    amb_rotor::seed_like_rotor()
        .assemble()
        .unwrap()
        .polar_inertia_kg_m2
}

/// The rotor falls from the centre onto both TDBs and slides on them with
/// the drive off. Once it has settled at the friction angle (`tan = mu`)
/// the normal forces hold to 2 % (the rotor rocks about that angle, a
/// pendulum the saturated friction does not damp: their mean over the
/// window is the `N` below) and the slip is far above the regularisation
/// speed, so Coulomb friction
/// decelerates the spin linearly, `Ip W' = -mu R_r (N1 + N2)`, spins each
/// race up as `J w' = mu N R_i - c_r w`, and heats it as `C T' = P - G (T -
/// T_h)` with `P = mu N v_s`: each checked against its closed form over
/// 0.2 s, with the normal forces and slip the plant reports.
#[test]
fn a_rotor_sliding_on_its_races_decelerates_linearly_and_spins_them_up() {
    let mut rig = fe_rig(3000.0);
    // A well-damped shaft (30 % on every bending mode) so the fall's
    // ringing dies within the settling time and the normal forces hold.
    rig.flexible.as_mut().unwrap().rotor.damping = amb_rotor::Damping::Modal { ratio: 0.3 };
    let c = &mut rig.touchdown.contact;
    c.restitution = 0.1;
    c.race_inertia_kg_m2 = 1e-2;
    c.race_drag_n_m_s = 1e-2;
    let mut p = FlexPlant::new(&rig).unwrap();
    // 0.3 s to fall, bounce and settle at the friction angle.
    unpowered(&mut p, 3000);
    let t0 = p.time_s();
    let (w0, races0, temp0) = (
        p.spin_speed_rad_s(),
        p.touchdown().race_speed_rad_s,
        p.race_temperature_c(),
    );
    let n0 = p.observe().tdb_normal_force_n;
    let (mut sum_n, mut steps) = ([0.0; 2], 0);
    for _ in 0..2000 {
        p.step(&CurrentCommand::default());
        let n = p.observe().tdb_normal_force_n;
        sum_n[0] += n[0];
        sum_n[1] += n[1];
        steps += 1;
    }
    let t = p.time_s() - t0;
    let n_mean = sum_n.map(|s| s / steps as f64);
    for j in 0..2 {
        assert!(
            (n_mean[j] - n0[j]).abs() < 2e-2 * n0[j],
            "TDB{} normal force not settled: {} N then {} N",
            j + 1,
            n0[j],
            n_mean[j]
        );
    }
    let cp = rig.touchdown.contact;
    let mu = cp.friction_coefficient;
    let r_r = cp.journal_radius_m;
    let r_i = r_r + rig.touchdown.radial_clearance_m;
    let ip = ip_kg_m2();
    // The spin: linear.
    let w_closed = w0 - mu * r_r * (n_mean[0] + n_mean[1]) * t / ip;
    let w = p.spin_speed_rad_s();
    eprintln!(
        "spin: {w} rad/s, closed form {w_closed}: {:.2e} of the decrease",
        (w - w_closed).abs() / (w0 - w_closed)
    );
    assert!(
        (w - w_closed).abs() < 1e-3 * (w0 - w_closed),
        "spin {w} rad/s, closed form {w_closed} (from {w0})"
    );
    // Each race: J w' = mu N R_i - c_r w.
    let (j_race, c_r) = (cp.race_inertia_kg_m2, cp.race_drag_n_m_s);
    for j in 0..2 {
        let w_inf = mu * n_mean[j] * r_i / c_r;
        let closed = w_inf + (races0[j] - w_inf) * (-c_r * t / j_race).exp();
        let got = p.touchdown().race_speed_rad_s[j];
        eprintln!(
            "race {}: {got} rad/s, closed form {closed}: {:.2e} of the rise",
            j + 1,
            (got - closed).abs() / (closed - races0[j]).abs()
        );
        assert!(
            (got - closed).abs() < 1e-3 * (closed - races0[j]).abs(),
            "race {}: {got} rad/s, closed form {closed}",
            j + 1
        );
    }
    // Heat: the friction power falls as the slip does; over 0.2 s the
    // temperature rise is the integral of P / C less the small loss to the
    // housing (G t / C = 0.002): checked to 1e-2 of the rise.
    let temp = p.race_temperature_c();
    for j in 0..2 {
        let slip0 = r_r * w0 - r_i * races0[j];
        let slip1 = r_r * w - r_i * p.touchdown().race_speed_rad_s[j];
        let heat_j = mu * n_mean[j] * 0.5 * (slip0 + slip1) * t;
        let rise = heat_j / cp.race_heat_capacity_j_per_k;
        let got = temp[j] - temp0[j];
        eprintln!(
            "race {} warmed by {got} K, closed form {rise} K: {:.2e}",
            j + 1,
            (got - rise).abs() / rise
        );
        assert!(
            (got - rise).abs() < 1e-2 * rise,
            "race {} warmed by {got} K, closed form {rise} K",
            j + 1
        );
    }
}

/// With no drag anywhere, the friction at each TDB takes `Ft R_r` of
/// torque from the rotor and gives `Ft R_i` to its race: `Ip dW / R_r =
/// -J sum dw / R_i` to the integrator's accuracy. And the energy balance
/// closes over the drop: fall, impacts, whirl, sliding.
#[test]
fn a_drop_hands_the_races_its_angular_impulse_and_the_energy_balance_closes() {
    let mut rig = fe_rig(6000.0);
    rig.touchdown.contact.race_drag_n_m_s = 0.0;
    let mut p = FlexPlant::new(&rig).unwrap();
    let w0 = p.spin_speed_rad_s();
    assert!((w0 - 6000.0 * PI / 30.0).abs() < 1e-12);
    let mut worst = 0.0f64;
    for _ in 0..20 {
        unpowered(&mut p, 500);
        let b = p.energy_balance().expect("a free spin keeps the ledger");
        worst = worst.max(b.relative_residual());
    }
    let b = p.energy_balance().unwrap();
    let cp = rig.touchdown.contact;
    let r_i = cp.journal_radius_m + rig.touchdown.radial_clearance_m;
    let races = p.touchdown().race_speed_rad_s;
    let rotor = ip_kg_m2() * (p.spin_speed_rad_s() - w0) / cp.journal_radius_m;
    let given = -cp.race_inertia_kg_m2 * (races[0] + races[1]) / r_i;
    assert!(races[0] > 0.0 && races[1] > 0.0, "{races:?}");
    eprintln!(
        "angular impulse: rotor {rotor}, races {given} N s ({:.2e}); balance {worst:.2e}",
        (rotor - given).abs() / rotor.abs()
    );
    assert!(
        (rotor - given).abs() < 1e-6 * rotor.abs(),
        "rotor {rotor}, races {given} (N s)"
    );
    assert!(b.ledger.friction_j[0] > 0.0 && b.ledger.friction_j[1] > 0.0);
    assert!(
        worst < 1e-4,
        "energy balance residual {worst:e} of the throughput ({b:?})"
    );
}

/// The prescribed spin keeps no ledger and reports the profile.
#[test]
fn a_prescribed_spin_keeps_its_profile() {
    let mut rig = fe_rig(3000.0);
    rig.spin_dynamics = SpinDynamics::default();
    let mut p = FlexPlant::new(&rig).unwrap();
    unpowered(&mut p, 1000);
    assert_eq!(p.spin_speed_rad_s(), 3000.0 * PI / 30.0);
    assert!(p.energy_balance().is_none());
}
