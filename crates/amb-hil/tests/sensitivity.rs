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

/// Every axis of a rig within 1 dB of the model at every tone, 1 Hz .. 2 kHz,
/// and nothing clamped.
fn acceptance(rig: &str, ctrl: &str) {
    let (rig, cp) = load(rig, ctrl);
    let model = sens::model(&rig, &cp).unwrap();
    let cfg = MeasureConfig {
        points_per_decade: 6.0,
        ..Default::default()
    };
    for (axis, name) in AXIS_NAMES.iter().enumerate() {
        let m = sens::measure_axis(&rig, &cp, axis, &cfg).unwrap();
        assert!(
            (m.freq_hz[0] - 1.0).abs() < 1e-3 && (m.freq_hz.last().unwrap() - 2000.0).abs() < 1.0
        );
        let (worst, pm, pk) = compare(&model, &m);
        eprintln!(
            "{} {}: peak measured {pm:.2} dB, model {pk:.2} dB, max |diff| {worst:.3} dB, clamped {}, coil limit rows {}, slew rows {}, gap clamped {}, {:.1} s simulated in {:.2} s",
            rig.name, name, m.counts.injection_clamped, m.counts.coil_limit_rows, m.counts.slew_limited_rows, m.counts.gap_clamped, m.simulated_s, m.wall_s
        );
        assert!(worst < 1.0, "axis {}: {worst} dB", name);
        assert_eq!(m.counts.injection_clamped, 0);
        assert_eq!(m.counts.coil_limit_rows, 0);
        assert_eq!(m.counts.slew_limited_rows, 0);
        assert_eq!(m.counts.gap_clamped, 0);
        assert_eq!(m.counts.command_faults, 0);
    }
}

#[test]
fn measured_sensitivity_matches_the_model_on_the_rigid_rig() {
    acceptance("zhang2023-rigid", "zhang2023-rigid");
}

#[test]
fn measured_sensitivity_matches_the_model_on_the_fe_rig() {
    acceptance("zhang2023", "zhang2023");
}

/// Halving kd costs phase margin: the measured peak rises, by what the
/// model predicts (on the same tones).
#[test]
fn halving_kd_raises_the_measured_peak_as_the_model_predicts() {
    let (rig, cp) = load("zhang2023-rigid", "zhang2023-rigid");
    let mut soft = cp;
    for a in soft.axes.iter_mut().take(4) {
        a.kd_a_s_per_m *= 0.5;
    }
    let cfg = MeasureConfig {
        f_min_hz: 50.0,
        f_max_hz: 1000.0,
        points_per_decade: 20.0,
        ..Default::default()
    };
    let peak = |cp: &amb_control::ControllerParams| {
        let model = sens::model(&rig, cp).unwrap();
        let m = sens::measure_axis(&rig, cp, 0, &cfg).unwrap();
        assert_eq!(m.counts.injection_clamped + m.counts.coil_limit_rows, 0);
        let (_, pm, pk) = compare(&model, &m);
        (pm, pk)
    };
    let (m0, k0) = peak(&cp);
    let (m1, k1) = peak(&soft);
    eprintln!("kd halved: measured peak {m0:.2} -> {m1:.2} dB, model {k0:.2} -> {k1:.2} dB");
    assert!(
        m1 - m0 > 2.0,
        "the measured peak rose by {} dB only",
        m1 - m0
    );
    assert!(
        ((m1 - m0) - (k1 - k0)).abs() < 0.2,
        "measured rise {} dB, model rise {} dB",
        m1 - m0,
        k1 - k0
    );
}

/// A feature the model does not cover is refused, not modelled wrongly.
#[test]
fn an_off_centre_setpoint_is_refused() {
    let (rig, mut cp) = load("zhang2023-rigid", "zhang2023-rigid");
    cp.axes[1].setpoint_m = 5e-6;
    let e = sens::model(&rig, &cp).unwrap_err();
    assert!(e.contains("setpoint_m"), "{e}");
}
