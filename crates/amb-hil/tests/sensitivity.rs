//! The sensitivity function measured through the real loop (plant loop and
//! controller loop over the in-process link, lockstep) against the
//! linearised closed-loop model (crates/amb-hil/src/sens.rs): the acceptance
//! of `amb sensitivity`.
use std::path::Path;

use amb_hil::sens::{self, MeasureConfig};
use amb_signals::AXIS_NAMES;

fn load(rig: &str, ctrl: &str) -> (amb_plant::RigParams, amb_control::ControllerParams) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let rig = amb_config::load_rig(&root.join(format!("configs/rigs/{rig}.toml"))).unwrap();
    let cp =
        amb_config::load_controller(&root.join(format!("configs/controllers/{ctrl}.toml")), &rig)
            .unwrap();
    (rig, cp)
}

/// Largest |measured - model| in dB over the tones, and both peaks (dB).
fn compare(model: &sens::LoopModel, m: &sens::AxisMeasurement) -> (f64, f64, f64) {
    let mut worst: f64 = 0.0;
    let (mut pm, mut pk) = (f64::MIN, f64::MIN);
    for (f, s) in m.freq_hz.iter().zip(&m.s) {
        let sm = model.s_kk(m.axis, *f);
        let d = sens::db(*s) - sens::db(sm);
        eprintln!(
            "{:>3} {f:9.2} Hz  meas {:7.2} dB {:7.1} deg  model {:7.2} dB {:7.1} deg  diff {d:+.3} dB",
            AXIS_NAMES[m.axis],
            sens::db(*s),
            s.arg().to_degrees(),
            sens::db(sm),
            sm.arg().to_degrees()
        );
        worst = worst.max(d.abs());
        pm = pm.max(sens::db(*s));
        pk = pk.max(sens::db(sm));
    }
    (worst, pm, pk)
}

#[test]
fn measured_sensitivity_matches_the_model_on_the_rigid_rig() {
    let (rig, cp) = load("zhang2023-rigid", "zhang2023-rigid");
    let model = sens::model(&rig, &cp).unwrap();
    let cfg = MeasureConfig {
        points_per_decade: 4.0,
        ..Default::default()
    };
    for axis in 0..5 {
        let m = sens::measure_axis(&rig, &cp, axis, &cfg).unwrap();
        let (worst, pm, pk) = compare(&model, &m);
        eprintln!(
            "{}: peak measured {pm:.2} dB, model {pk:.2} dB, max |diff| {worst:.3} dB, clamped {}, coil limit rows {}, slew rows {}, gap clamped {}, {:.1} s simulated in {:.2} s",
            AXIS_NAMES[axis], m.injection_clamped, m.coil_limit_rows, m.slew_limited_rows, m.gap_clamped, m.simulated_s, m.wall_s
        );
        assert!(worst < 1.0, "axis {}: {worst} dB", AXIS_NAMES[axis]);
        assert_eq!(m.injection_clamped, 0);
        assert_eq!(m.coil_limit_rows, 0);
    }
}
