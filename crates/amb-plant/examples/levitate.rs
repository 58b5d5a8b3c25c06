//! Closed loop of the seed rig with the seed controller, one thread, one
//! period of command delay; prints the figures of merit.
//!
//! `cargo run --release -p amb-plant --example levitate [-- kp ki kd fd]`
//! (optional overrides of the radial gains, A/m, A/(m s), A s/m, Hz).
use amb_control::{seed_controller, Controller};
use amb_plant::{seed_rig, PlantModel, RigidPlant};
use amb_signals::{AXES, AXIS_NAMES};
use amb_testkit::{bias_command, OnePeriodDelay};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("number"))
        .collect();
    let rig = seed_rig();
    let mut cp = seed_controller(rig.period_s(), rig.scaling);
    for a in cp.axes.iter_mut().take(4) {
        if let Some(v) = args.first() {
            a.kp_a_per_m = *v;
        }
        if let Some(v) = args.get(1) {
            a.ki_a_per_m_s = *v;
        }
        if let Some(v) = args.get(2) {
            a.kd_a_s_per_m = *v;
        }
        if let Some(v) = args.get(3) {
            a.d_filter_hz = *v;
        }
    }
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = Controller::new(&cp).unwrap();
    let mut lp = OnePeriodDelay::new(bias_command(&cp));
    let n = (2.0 * rig.exchange_rate_hz) as u32;
    let mut max_after = [0.0f64; AXES];
    let mut peak = [0.0f64; AXES];
    let mut peak_tdb = 0.0f64;
    let mut peak_t = 0.0;
    let mut max_ic = 0.0f64;
    let mut last_out = 0.0;
    let mut fsum = 0.0;
    let mut fcount = 0;
    for _ in 0..n {
        lp.step(&mut plant, &mut ctrl);
        let o = plant.observe();
        let t = plant.time_s();
        for a in 0..AXES {
            let x = o.sensor_displacement_m[a];
            if x.abs() > peak[a] {
                peak[a] = x.abs();
                if a == 0 {
                    peak_t = t;
                }
            }
            if t > 0.2 {
                max_after[a] = max_after[a].max(x.abs());
            }
            if x.abs() > 2e-6 {
                last_out = t;
            }
        }
        for d in plant.tdb_displacement_m() {
            peak_tdb = peak_tdb.max(d.abs());
        }
        for ic in ctrl.control_current_a() {
            max_ic = max_ic.max(ic.abs());
        }
        if t > 1.5 {
            fsum += o.amb_force_n[0] + o.amb_force_n[2];
            fcount += 1;
        }
    }
    let mg = rig.rotor.mass_kg * 9.81;
    println!(
        "gains kp {} ki {} kd {} fd {}",
        cp.axes[0].kp_a_per_m,
        cp.axes[0].ki_a_per_m_s,
        cp.axes[0].kd_a_s_per_m,
        cp.axes[0].d_filter_hz
    );
    for a in 0..AXES {
        println!(
            "{:>3}: peak {:8.3} um, max after 0.2 s {:8.3} um",
            AXIS_NAMES[a],
            peak[a] * 1e6,
            max_after[a] * 1e6
        );
    }
    println!("peak sag at x1 at t = {:.4} s; peak at TDB planes {:.3} um; settled within 2 um after {:.4} s", peak_t, peak_tdb * 1e6, last_out);
    println!("largest control current {:.3} A", max_ic);
    println!(
        "mean radial x force (1.5..2 s) {:.4} N vs m g {:.4} N ({:+.3} %)",
        fsum / fcount as f64,
        mg,
        (fsum / fcount as f64 / mg - 1.0) * 100.0
    );
    println!("gap clamps {}", plant.observe().gap_clamped);
}
