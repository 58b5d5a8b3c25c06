//! Plant + controller in one thread with the one-period command delay: at
//! tick k read the sensors -> sample k; apply the command answering k-1;
//! step. The first period applies a command with ENABLE and the bias
//! currents (what the controller would answer to a centred rotor).
#![allow(clippy::needless_range_loop)]
use amb_control::{seed_controller, Controller, SupervisorState};
use amb_plant::{seed_rig, PlantModel, RigParams, RigidPlant, RigidState};
use amb_signals::{command_flags, CurrentCommand, AXES};
use amb_testkit::{bias_command, OnePeriodDelay};

/// Run `periods` exchange periods; `each(k, plant, applied command)` after
/// every step.
fn run(
    plant: &mut RigidPlant,
    ctrl: &mut Controller,
    periods: u32,
    mut each: impl FnMut(u32, &RigidPlant, &CurrentCommand),
) {
    let mut lp = OnePeriodDelay::new(bias_command(ctrl.params()));
    lp.run(plant, ctrl, periods, |p, _, t| {
        assert_eq!(t.answer.answers_tick, t.sample.tick);
        each(t.sample.tick, p, &t.applied);
    });
}

fn seed_pair(rig: &RigParams) -> (RigidPlant, Controller) {
    let plant = RigidPlant::new(rig).unwrap();
    let ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    (plant, ctrl)
}

#[test]
fn seed_rig_levitates_and_balances_gravity() {
    let rig = seed_rig();
    let (mut plant, mut ctrl) = seed_pair(&rig);
    let mut peak_sag_tdb: f64 = 0.0;
    let mut max_after = [0.0f64; AXES];
    let mut max_counts_after = [0i16; AXES];
    let mut settled_at = 0.0;
    let mut fsum = 0.0;
    let mut fn_ = 0;
    run(&mut plant, &mut ctrl, 20_000, |_, p, _| {
        let t = p.time_s();
        let o = p.observe();
        if t <= 0.2 {
            for d in p.tdb_displacement_m() {
                peak_sag_tdb = peak_sag_tdb.max(d.abs());
            }
        } else {
            let c = p.read_sensors();
            for a in 0..AXES {
                max_after[a] = max_after[a].max(o.sensor_displacement_m[a].abs());
                max_counts_after[a] = max_counts_after[a].max(c[a].abs());
            }
        }
        if o.sensor_displacement_m.iter().any(|x| x.abs() > 2e-6) {
            settled_at = t;
        }
        if t > 1.5 {
            fsum += o.amb_force_n[0] + o.amb_force_n[2];
            fn_ += 1;
        }
    });
    // Levitation: every sensor axis within 10 % of the 0.3 mm gap after
    // 0.2 s (in fact at the ADC's quantisation level) ...
    for a in 0..AXES {
        assert!(
            max_after[a] < 30e-6,
            "axis {a}: {:.3} um after 0.2 s",
            max_after[a] * 1e6
        );
        assert!(
            max_after[a] < 0.5e-6,
            "axis {a}: {:.3} um after 0.2 s",
            max_after[a] * 1e6
        );
        assert!(
            max_counts_after[a] <= 5,
            "axis {a}: {} counts",
            max_counts_after[a]
        );
    }
    // ... never near the 0.125 mm touchdown clearance while the integrator
    // takes over ...
    assert!(
        peak_sag_tdb < 0.125e-3 * 0.5,
        "peak sag {:.1} um",
        peak_sag_tdb * 1e6
    );
    assert!(
        peak_sag_tdb > 20e-6,
        "the test must see the gravity sag ({:.1} um)",
        peak_sag_tdb * 1e6
    );
    assert!(settled_at < 0.1, "settled within 2 um at {settled_at} s");
    // ... and the steady magnet forces carry the weight.
    let mg = rig.rotor.mass_kg * 9.81;
    let mean = fsum / fn_ as f64;
    assert!(
        (mean - mg).abs() < 0.01 * mg,
        "mean x force {mean} N vs m g {mg} N"
    );
    let o = plant.observe();
    assert!((o.amb_force_n[0] + o.amb_force_n[2] - mg).abs() < 0.01 * mg);
    // Symmetric rotor: each AMB carries half, with i+ > i- in x.
    assert!((o.amb_force_n[0] - mg / 2.0).abs() < 0.02 * mg);
    assert!(o.coil_current_a[0] > o.coil_current_a[1]);
    // Lateral y and axial z see no load.
    for a in [1, 3, 4] {
        assert!(o.amb_force_n[a].abs() < 0.01 * mg);
    }
    assert_eq!(o.gap_clamped, 0);
    assert_eq!(ctrl.state(), SupervisorState::Run);
}

#[test]
fn recovers_from_initial_offsets_in_every_coordinate() {
    let rig = seed_rig();
    let (mut plant, mut ctrl) = seed_pair(&rig);
    plant.set_rotor_state(&RigidState {
        x_m: 20e-6,
        y_m: -25e-6,
        a_rad: 6e-5,
        b_rad: -5e-5,
        z_m: 40e-6,
        vy_m_s: 5e-3,
        ..Default::default()
    });
    let mut max_after = [0.0f64; AXES];
    run(&mut plant, &mut ctrl, 5_000, |_, p, _| {
        if p.time_s() > 0.2 {
            let o = p.observe();
            for a in 0..AXES {
                max_after[a] = max_after[a].max(o.sensor_displacement_m[a].abs());
            }
        }
    });
    for a in 0..AXES {
        assert!(
            max_after[a] < 1e-6,
            "axis {a}: {:.3} um",
            max_after[a] * 1e6
        );
    }
    assert_eq!(ctrl.state(), SupervisorState::Run);
}

#[test]
fn rotated_actuator_and_sensor_axes_share_the_weight() {
    // V/W axes at 45 deg: each magnet sees the projection of the motion,
    // its force is projected back; gravity loads both axes of each AMB.
    let mut rig = seed_rig();
    rig.radial_amb[0].axis_angle_deg = 45.0;
    rig.radial_amb[1].axis_angle_deg = 45.0;
    rig.sensors.axis_angle_deg = 45.0;
    let (mut plant, mut ctrl) = seed_pair(&rig);
    run(&mut plant, &mut ctrl, 10_000, |_, _, _| {});
    let o = plant.observe();
    let mg = rig.rotor.mass_kg * 9.81;
    let c = std::f64::consts::FRAC_1_SQRT_2;
    // Axis "x" at +45 deg (cos, sin) = (c, c); axis "y" at 135 deg (-c, c).
    let fx = c * (o.amb_force_n[0] + o.amb_force_n[2]) - c * (o.amb_force_n[1] + o.amb_force_n[3]);
    let fy = c * (o.amb_force_n[0] + o.amb_force_n[2]) + c * (o.amb_force_n[1] + o.amb_force_n[3]);
    assert!((fx - mg).abs() < 0.01 * mg, "fx {fx}");
    assert!(fy.abs() < 0.01 * mg, "fy {fy}");
    let s = plant.state();
    assert!(s.x_m.abs() < 1e-6 && s.y_m.abs() < 1e-6);
}

#[test]
fn a_trip_zeroes_the_currents_and_the_rotor_drops() {
    let rig = seed_rig();
    let (mut plant, mut ctrl) = seed_pair(&rig);
    run(&mut plant, &mut ctrl, 2_000, |_, _, _| {});
    assert_eq!(ctrl.state(), SupervisorState::Run);
    // Kick the rotor past the trip limit.
    let mut s = plant.state();
    s.x_m = -0.22e-3;
    plant.set_rotor_state(&s);
    let mut flags = Vec::new();
    run(&mut plant, &mut ctrl, 200, |_, _, cmd| {
        flags.push(cmd.flags)
    });
    assert!(matches!(ctrl.state(), SupervisorState::Fault(_)));
    assert!(flags.contains(&command_flags::FAULT));
    assert!(plant.observe().coil_current_a.iter().all(|i| *i < 1e-3));
}

#[test]
fn two_runs_give_the_same_bits() {
    fn trace() -> (u64, u64) {
        let rig = seed_rig();
        let (mut plant, mut ctrl) = seed_pair(&rig);
        plant.set_rotor_state(&RigidState {
            y_m: 10e-6,
            z_m: -5e-6,
            ..Default::default()
        });
        // FNV-1a over every observed f64 and every applied command.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut mix = |v: u64| {
            h ^= v;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        };
        run(&mut plant, &mut ctrl, 3_000, |_, p, cmd| {
            let o = p.observe();
            o.sensor_displacement_m
                .iter()
                .chain(&o.coil_current_a)
                .chain(&o.amb_force_n)
                .for_each(|x| mix(x.to_bits()));
            cmd.coil_counts.iter().for_each(|c| mix(*c as u64));
            p.read_sensors().iter().for_each(|c| mix(*c as u16 as u64));
        });
        let s = plant.state();
        (
            h,
            s.x_m.to_bits() ^ s.y_m.to_bits().rotate_left(7) ^ s.z_m.to_bits().rotate_left(13),
        )
    }
    let a = trace();
    let b = trace();
    assert_eq!(a, b);
}

#[test]
fn seed_gains_tolerate_slower_amplifiers_and_sensors() {
    // Linear analysis gives ~40 deg phase margin with a 1 kHz amplifier and
    // a 2 kHz sensor (45 deg nominal): the loop must still levitate cleanly.
    let mut rig = seed_rig();
    rig.amplifier.cutoff_hz = 1000.0;
    rig.sensors.cutoff_hz = 2000.0;
    let (mut plant, mut ctrl) = seed_pair(&rig);
    let mut peak: f64 = 0.0;
    let mut max_after: f64 = 0.0;
    run(&mut plant, &mut ctrl, 5_000, |_, p, _| {
        let o = p.observe();
        let m = o
            .sensor_displacement_m
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        peak = peak.max(m);
        if p.time_s() > 0.2 {
            max_after = max_after.max(m);
        }
    });
    assert!(peak < 60e-6, "peak {:.1} um", peak * 1e6);
    assert!(max_after < 0.5e-6, "after 0.2 s {:.2} um", max_after * 1e6);
}
