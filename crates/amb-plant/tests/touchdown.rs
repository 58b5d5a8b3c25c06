//! Touchdown-bearing contact against statics, an independent impact model
//! and the contact law's closed form.
use amb_plant::force::MagnetAxis;
use amb_plant::tdb::{damping_ratio_from_restitution, Contact};
use amb_plant::{seed_rig, FlexPlant, PlantModel, RigidPlant, RigidState};
use amb_signals::CurrentCommand;

fn off() -> CurrentCommand {
    CurrentCommand::default()
}

/// `ticks` steps of `p` with the amplifiers off.
fn unpowered(p: &mut impl PlantModel, ticks: usize) {
    for _ in 0..ticks {
        p.step(&off());
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

mod common;
use common::fe_rig;

#[test]
fn contact_law_matches_its_closed_form() {
    let rig = seed_rig();
    let c = Contact::new(&rig);
    let p = c.p;
    // Rotor 3 um into the race at 30 deg, moving outwards at 0.01 m/s and
    // whirling; spinning at 300 rad/s; race at 10 rad/s.
    let g1 = rig.touchdown.radial_clearance_m;
    let th = 30f64.to_radians();
    let e = g1 + 3e-6;
    let (n, t) = ([th.cos(), th.sin()], [-th.sin(), th.cos()]);
    let pos = [e * n[0], e * n[1]];
    let (vr, vt) = (0.01, 0.02);
    let vel = [vr * n[0] + vt * t[0], vr * n[1] + vt * t[1]];
    let r = c.radial(0, pos, vel, 300.0, 10.0);
    let normal = p.stiffness_n_per_m * 3e-6 + c.damping_n_s_per_m[0] * vr;
    assert!(rel(r.normal_n, normal) < 1e-9, "{} vs {normal}", r.normal_n);
    let slip = p.journal_radius_m * 300.0 + vt - (p.journal_radius_m + g1) * 10.0;
    let ft = p.friction_coefficient * normal * (slip / p.slip_regularisation_m_s).tanh();
    for k in 0..2 {
        let want = -normal * n[k] - ft * t[k];
        assert!((r.force_n[k] - want).abs() < 1e-9 * normal, "{k}");
    }
    let race = ft * (p.journal_radius_m + g1) / p.race_inertia_kg_m2
        - p.race_drag_n_m_s * 10.0 / p.race_inertia_kg_m2;
    assert!(rel(r.race_accel_rad_s2, race) < 1e-9);
    // Clear of the race: nothing but the race's drag.
    let clear = c.radial(0, [0.5 * g1, 0.0], [1.0, 0.0], 300.0, 10.0);
    assert_eq!((clear.normal_n, clear.force_n), (0.0, [0.0, 0.0]));
    // Leaving fast: the dashpot never pulls.
    let leaving = c.radial(0, pos, [-10.0 * n[0], -10.0 * n[1]], 300.0, 10.0);
    assert_eq!(leaving.normal_n, 0.0);
    // Restitution 1 is undamped; 0.6 gives the closed-form ratio.
    assert_eq!(damping_ratio_from_restitution(1.0), 0.0);
    let z = damping_ratio_from_restitution(0.6);
    assert!(((-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp() - 0.6).abs() < 1e-12);
}

#[test]
fn geometric_coupling_reduces_to_the_axis_law_on_the_axis() {
    let m = MagnetAxis::new(0.3e-3, 200e-6, 120, 22.5);
    for s in [-0.2e-3, -0.05e-3, 0.0, 0.1e-3, 0.25e-3] {
        let (a, _) = m.force_n(s, 2.0, 0.7);
        let (b, cross, _) = m.force_per_pole_n(s, 0.0, 2.0, 0.7);
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{s}: {a} vs {b}");
        assert!(cross.abs() < 1e-9, "{s}: cross {cross}");
    }
    // Off the axis: the cross force is destabilising with the stiffness
    // ks tan^2(a0) at the centre (finite difference).
    let i0 = 1.3;
    let d = 1e-9;
    let (_, fp, _) = m.force_per_pole_n(0.0, d, i0, i0);
    let (_, fm, _) = m.force_per_pole_n(0.0, -d, i0, i0);
    let k_cross = (fp - fm) / (2.0 * d);
    let want = m.ks_n_per_m(i0) * 22.5f64.to_radians().tan().powi(2);
    assert!(rel(k_cross, want) < 1e-5, "{k_cross} vs {want}");
}

#[test]
fn resting_rigid_rotor_sinks_by_its_weight_over_the_contact_stiffness() {
    let rig = seed_rig();
    let mut p = RigidPlant::new(&rig).unwrap();
    unpowered(&mut p, 10_000);
    let ro = &rig.rotor;
    let (z1, z2) = (rig.touchdown.z_m[0], rig.touchdown.z_m[1]);
    let w = ro.mass_kg * 9.81;
    // Statics of a beam on two supports.
    let f1 = w * (z2 - ro.center_of_mass_z_m) / (z2 - z1);
    let f2 = w - f1;
    let k = rig.touchdown.contact.stiffness_n_per_m;
    let obs = p.observe();
    assert!(
        rel(obs.tdb_normal_force_n[0], f1) < 1e-6,
        "{:?}",
        obs.tdb_normal_force_n
    );
    assert!(rel(obs.tdb_normal_force_n[1], f2) < 1e-6);
    let d = p.tdb_displacement_m();
    let g1 = rig.touchdown.radial_clearance_m;
    assert!(
        rel(-d[0] - g1, f1 / k) < 1e-5,
        "{} vs {}",
        -d[0] - g1,
        f1 / k
    );
    assert!(rel(-d[2] - g1, f2 / k) < 1e-5);
    assert!(d[1].abs() < 1e-15 && d[3].abs() < 1e-15);
    let td = p.touchdown();
    assert!(td.in_contact[0] && td.in_contact[1] && !td.in_contact[2]);
}

#[test]
fn resting_flexible_rotor_carries_its_weight_on_the_tdbs() {
    let rig = fe_rig();
    let mut p = FlexPlant::new(&rig).unwrap();
    // 6 s: the shaft's first bending mode on the TDBs (about 140 Hz) rings
    // with a damping ratio of about 0.2 % after the fall from the centre.
    unpowered(&mut p, 60_000);
    let f = p.observe().tdb_normal_force_n;
    let mass = amb_rotor::seed_like_rotor().assemble().unwrap().mass_kg;
    let w = mass * 9.81;
    assert!(rel(f[0] + f[1], w) < 2e-4, "{f:?} vs {w}");
    // A symmetric shaft: equal shares.
    assert!(rel(f[0], f[1]) < 1e-3, "{f:?}");
    let td = p.touchdown();
    assert!(td.in_contact[0] && td.in_contact[1]);
    assert!(p.contact_substeps() > 1, "the contact step must be finer");
}

/// Independent reference: a point mass `m` on `springs` identical
/// spring-dashpots `max(0, k d + c d')`, RK4 at a tiny step; returns the
/// rebound speed for an impact at `v0`.
fn one_dof_rebound(m: f64, k: f64, c: f64, springs: f64, v0: f64) -> f64 {
    let f = |d: f64, v: f64| -> f64 {
        if d > 0.0 {
            -springs * (k * d + c * v).max(0.0) / m
        } else {
            0.0
        }
    };
    let (mut d, mut v) = (0.0, v0);
    let h = 1e-8;
    loop {
        let (k1d, k1v) = (v, f(d, v));
        let (k2d, k2v) = (v + 0.5 * h * k1v, f(d + 0.5 * h * k1d, v + 0.5 * h * k1v));
        let (k3d, k3v) = (v + 0.5 * h * k2v, f(d + 0.5 * h * k2d, v + 0.5 * h * k2v));
        let (k4d, k4v) = (v + h * k3v, f(d + h * k3d, v + h * k3v));
        d += h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if d < 0.0 && v < 0.0 {
            return -v;
        }
    }
}

#[test]
fn impact_rebound_matches_an_independent_point_mass_model() {
    for (restitution, stiffness) in [(0.6, 1e8), (0.3, 1e9), (1.0, 1e10)] {
        let mut rig = seed_rig();
        rig.gravity_b_m_s2 = [0.0; 3];
        rig.touchdown.contact.stiffness_n_per_m = stiffness;
        rig.touchdown.contact.restitution = restitution;
        rig.touchdown.contact.friction_coefficient = 0.0;
        let c = Contact::new(&rig);
        let mut p = RigidPlant::new(&rig).unwrap();
        // The TDBs sit symmetrically about the centre of mass: a vertical
        // drop is a pure translation onto both at once.
        let v0 = 0.05;
        p.set_rotor_state(&RigidState {
            x_m: -0.12e-3,
            vx_m_s: -v0,
            ..Default::default()
        });
        let mut min_x = 0.0f64;
        // Until the first impact is over (the rotor then crosses the
        // clearance in a few ms and would hit the top of the race).
        for _ in 0..200 {
            p.step(&off());
            min_x = min_x.min(p.state().x_m);
            let td = p.touchdown();
            if td.contacts[0] > 0 && !td.in_contact[0] {
                break;
            }
        }
        let s = p.state();
        assert!(s.vx_m_s > 0.0, "no rebound");
        let m = rig.rotor.mass_kg;
        let want = one_dof_rebound(m, stiffness, c.damping_n_s_per_m[0], 2.0, v0);
        eprintln!(
            "restitution {restitution} k {stiffness:e}: rebound {:.6} m/s, reference {want:.6} ({:+.2e})",
            s.vx_m_s,
            s.vx_m_s / want - 1.0
        );
        assert!(
            // The dashpot's force jumps to c v0 at first touch, inside an
            // integration step: an O(h) error, largest for heavy damping
            // (measured: -2.7e-3, -9.6e-3, -4.0e-4).
            rel(s.vx_m_s, want) < 1.5e-2,
            "e {restitution} k {stiffness}: rebound {} vs reference {want}",
            s.vx_m_s
        );
        // Penetration (at the ticks, and at every integration step in the
        // statistics) within the undamped energy bound v0 sqrt(m / 2k).
        let bound = v0 * (m / (2.0 * stiffness)).sqrt() * 1.001;
        let pen = -min_x - rig.touchdown.radial_clearance_m;
        let td = p.touchdown();
        assert_eq!(td.contacts[..2], [1, 1]);
        assert!(pen > 0.0 && pen <= td.max_penetration_m[0], "{pen} {td:?}");
        assert!(td.max_penetration_m[0] <= bound, "{td:?} vs {bound}");
    }
}

#[test]
fn spinning_rotor_on_the_race_spins_it_up_and_climbs_against_the_spin() {
    for mut rig in [seed_rig(), fe_rig()] {
        rig.spin = amb_plant::SpinProfile {
            start_rpm: 3000.0,
            end_rpm: 3000.0,
            ramp_s: 0.0,
        };
        let mut p = amb_plant::Plant::new(&rig).unwrap();
        if let amb_plant::Plant::Rigid(r) = &mut p {
            r.set_spin_speed_rad_s(3000.0 * std::f64::consts::PI / 30.0);
        }
        unpowered(&mut p, 2000);
        let td = p.touchdown();
        // Positive spin (about +z, x up): the contact point at the bottom
        // moves towards -y, friction pushes the rotor to +y and drives the
        // race the same way as the shaft.
        assert!(
            td.race_speed_rad_s[0] > 0.0 && td.race_speed_rad_s[1] > 0.0,
            "{td:?}"
        );
        let d = p.tdb_displacement_m();
        assert!(d[1] > 1e-6 && d[3] > 1e-6, "{d:?}");
        // Never through the race by more than the undamped drop bound.
        let g1 = rig.touchdown.radial_clearance_m;
        for j in 0..2 {
            let e = (d[2 * j].powi(2) + d[2 * j + 1].powi(2)).sqrt();
            assert!(e.is_finite() && e < g1 + 20e-6, "{e}");
        }
    }
}

/// A board's watchdog opens the bridges: every coil current decays on its
/// own `L/R` from where it was, `i(t) = i0 exp(-R t / L)`, whatever the
/// command says; closed again, the currents follow the command.
#[test]
fn amplifiers_off_the_coil_currents_decay_at_the_coil_time_constant() {
    let rig = seed_rig();
    let mut cmd = CurrentCommand {
        flags: amb_signals::command_flags::ENABLE,
        ..Default::default()
    };
    cmd.coil_counts = [1300; amb_signals::COILS];
    let tau = |k: usize| {
        let (r, l) = if k < 8 {
            let a = &rig.radial_amb[k / 4];
            (a.coil_resistance_ohm, a.coil_inductance_h)
        } else {
            (
                rig.axial_amb.coil_resistance_ohm,
                rig.axial_amb.coil_inductance_h,
            )
        };
        l / r
    };
    let plants: [Box<dyn PlantModel>; 2] = [
        Box::new(RigidPlant::new(&rig).unwrap()),
        Box::new(FlexPlant::new(&fe_rig()).unwrap()),
    ];
    for mut p in plants {
        // Hold the rotor at the centre is not needed: the currents do not
        // depend on it. Let them settle at the reference first.
        for _ in 0..200 {
            p.step(&cmd);
        }
        let i0 = p.observe().coil_current_a;
        p.set_amplifiers_off(true);
        let n = 100;
        for _ in 0..n {
            p.step(&cmd);
        }
        let t = n as f64 * p.period_s();
        let i = p.observe().coil_current_a;
        for k in 0..amb_signals::COILS {
            let want = i0[k] * (-t / tau(k)).exp();
            assert!(rel(i[k], want) < 1e-6, "coil {k}: {} vs {want}", i[k]);
        }
        p.set_amplifiers_off(false);
        for _ in 0..200 {
            p.step(&cmd);
        }
        let back = p.observe().coil_current_a;
        assert!(back.iter().all(|&x| (x - 1.3).abs() < 1e-3), "{back:?}");
    }
}

/// The spin as a state (rigid plant, no drive, no drag): the rotor dropped
/// at 3000 r/min onto its TDBs slows down, and the friction's angular
/// impulse is conserved between the rotor and the races. With no race drag
/// `Ip (W - W0) = -(R_r / R_i) J (w_1 + w_2)`: a linear invariant of the
/// equations, which RK4 keeps to round-off.
#[test]
fn a_free_spin_slows_down_on_the_races_and_hands_them_its_angular_impulse() {
    use amb_plant::spin::{SpinDrive, SpinDynamics};
    let mut rig = seed_rig();
    rig.spin = amb_plant::SpinProfile {
        start_rpm: 3000.0,
        end_rpm: 3000.0,
        ramp_s: 0.0,
    };
    rig.spin_dynamics = SpinDynamics {
        drive: SpinDrive::Off,
        ..SpinDynamics::default()
    };
    rig.touchdown.contact.race_drag_n_m_s = 0.0;
    let w0 = 3000.0 * std::f64::consts::PI / 30.0;
    let mut p = amb_plant::Plant::new(&rig).unwrap();
    unpowered(&mut p, 2000);
    let amb_plant::Plant::Rigid(r) = &p else {
        panic!("the seed rig is rigid");
    };
    let w = r.spin_speed_rad_s();
    let td = p.touchdown();
    let c = amb_plant::tdb::Contact::new(&rig);
    let j = rig.touchdown.contact.race_inertia_kg_m2;
    let ip = rig.rotor.polar_inertia_kg_m2;
    let races = td.race_speed_rad_s[0] + td.race_speed_rad_s[1];
    assert!(w < 0.999 * w0 && w > 0.0, "{w} from {w0}");
    assert!(races > 0.0, "{td:?}");
    let rotor = ip * (w - w0);
    let given = -(rig.touchdown.contact.journal_radius_m / c.race_radius_m) * j * races;
    assert!(
        (rotor - given).abs() <= 1e-9 * rotor.abs(),
        "rotor {rotor} N m s, races {given} N m s"
    );
    assert!(r.spin_angle_rad() > 0.0);
    // The rigid plant's energy ledger closes over the drop.
    let b = r.energy_balance().expect("a free spin keeps the ledger");
    assert!(b.ledger.friction_j[0] > 0.0, "{b:?}");
    assert!(b.relative_residual() < 1e-6, "{b:?}");
}
