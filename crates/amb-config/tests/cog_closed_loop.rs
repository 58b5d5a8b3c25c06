//! The shipped COG example on the rigid seed plant, closed loop, in f64 and
//! in f32: both levitate, drop, lift off again from the touchdown bearings
//! and run at 12,000 r/min through the gain schedule, and the f32 loop's
//! sensor readings stay within a count or two of the f64 loop's.
use amb_config::{load_controller, load_rig};
use amb_control::{Controller, ControllerOf, Real, SupervisorState};
use amb_plant::RigidPlant;
use amb_signals::{CurrentCommand, AXES};
use amb_testkit::OnePeriodDelay;
use std::path::Path;

fn configs() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// Sensor counts of every tick (drop at 0.3 s, lift-off at 0.6 s).
fn run<R: Real>(ctrl: &mut ControllerOf<R>, rig: &amb_plant::RigParams) -> Vec<[i16; AXES]> {
    let mut plant = RigidPlant::new(rig).unwrap();
    let mut lp = OnePeriodDelay::new(CurrentCommand {
        answers_tick: u32::MAX,
        ..Default::default()
    });
    let steps = (1.5 * rig.exchange_rate_hz) as u64;
    let mut out = Vec::with_capacity(steps as usize);
    for k in 0..steps {
        let t = k as f64 * rig.period_s();
        ctrl.set_speed_rpm(rig.spin.at(t).0 * 30.0 / std::f64::consts::PI);
        if k == 3000 {
            ctrl.disable(); // currents off: the rotor drops onto the TDBs
        }
        if k == 6000 {
            ctrl.levitate();
        }
        out.push(lp.step(&mut plant, ctrl).sample.adc_counts);
    }
    out
}

#[test]
fn cog_example_levitates_drops_and_lifts_off_in_f64_and_f32_alike() {
    let mut rig = load_rig(&configs().join("rigs/zhang2023-rigid.toml")).unwrap();
    // Spin up 0 -> 12000 r/min over the first second: the schedule moves.
    rig.spin = amb_plant::SpinProfile {
        start_rpm: 0.0,
        end_rpm: 12_000.0,
        ramp_s: 1.0,
    };
    let p = load_controller(
        &configs().join("controllers/zhang2023-rigid-cog.toml"),
        &rig,
    )
    .unwrap();
    let mut c64 = Controller::new(&p).unwrap();
    let mut c32 = Controller::<f32>::build(&p).unwrap();
    let a = run(&mut c64, &rig);
    let b = run(&mut c32, &rig);
    assert_eq!(c64.state(), SupervisorState::Run);
    assert_eq!(c32.state(), SupervisorState::Run);
    let um = |c: i16| c as f64 * rig.scaling.sensor_m_per_count * 1e6;
    let band = 0.5 * rig.touchdown.radial_clearance_m * 1e6;
    // Levitated before the drop (after 0.1 s) and after the lift-off
    // (ramp ~0.13 s, from 0.75 s on): within half the TDB clearance.
    let mut worst = 0.0_f64;
    let mut max_diff = 0;
    let mut dropped = 0.0_f64;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        for i in 0..AXES {
            max_diff = max_diff.max((x[i] as i32 - y[i] as i32).abs());
            if (1000..3000).contains(&k) || k >= 7500 {
                worst = worst.max(um(x[i]).abs()).max(um(y[i]).abs());
            }
            if (4000..6000).contains(&k) && i == 0 {
                dropped = dropped.min(um(x[i]));
            }
        }
    }
    eprintln!(
        "COG example closed loop: |x| <= {worst:.2} um while levitated (band {band} um), \
         dropped to {dropped:.1} um, f32 vs f64 sensor readings differ by <= {max_diff} counts"
    );
    assert!(worst < band, "{worst} um");
    assert!(dropped < -100.0, "did not drop: {dropped}");
    assert!(max_diff <= 3, "{max_diff} counts");
}
