//! The seed rig as a finite-element rotor, from its shipped files: mass and
//! first bending frequency against the paper, the plant's reduced model
//! against the full FE model, the integrator's sub-step convergence, and
//! determinism of the closed loop under base motion.
use std::path::PathBuf;

use amb_control::Controller;
use amb_motion::Motion;
use amb_plant::{FlexPlant, PlantModel, RigParams};
use amb_signals::{CurrentCommand, AXES};
use amb_testkit::{assert_static_correction_matters, worst_error, OnePeriodDelay};

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn rig() -> RigParams {
    amb_config::load_rig(&configs().join("rigs/zhang2023.toml")).unwrap()
}

/// The FE model with the planes the plant puts nodes at.
fn assembled(rig: &RigParams) -> amb_rotor::Assembled {
    let mut m = rig.flexible.as_ref().unwrap().rotor.clone();
    m.stations_z_m.extend(rig.planes_z_m());
    m.assemble().unwrap()
}

#[test]
fn seed_rig_weighs_5_25_kg_and_bends_first_at_150_hz() {
    let r = rig();
    let a = assembled(&r);
    let ff = amb_rotor::free_free_modes(&a);
    eprintln!(
        "mass {:.4} kg, length {:.3} m, first free-free bending {:.2} Hz",
        a.mass_kg, a.length_m, ff.freq_hz[2]
    );
    assert!((a.mass_kg - 5.25).abs() <= 0.05, "{}", a.mass_kg);
    assert!((a.length_m - 0.84).abs() < 1e-9);
    assert!(ff.freq_hz[1] < 1e-3, "two rigid-body modes first");
    assert!(
        (ff.freq_hz[2] / 150.0 - 1.0).abs() <= 0.05,
        "{}",
        ff.freq_hz[2]
    );
    // The rigid-body properties the rig exposes come from the FE model.
    assert!((r.rotor.mass_kg / a.mass_kg - 1.0).abs() < 1e-12);
}

#[test]
fn plants_reduced_model_matches_the_full_model_within_1_percent_below_1_khz() {
    let r = rig();
    let p = FlexPlant::new(&r).unwrap();
    let red = p.reduced();
    let a = assembled(&r);
    let inputs = red.amb_nodes.to_vec();
    let outputs = [
        red.amb_nodes[0],
        red.amb_nodes[1],
        red.sensor_nodes[0],
        red.sensor_nodes[1],
    ];
    let f: Vec<f64> = (0..300)
        .map(|k| 10f64.powf(3.0 * k as f64 / 299.0))
        .collect();
    let full = amb_rotor::receptance_full(&a, &inputs, &outputs, &f);
    let (e_red, _) = worst_error(
        &amb_rotor::receptance(&red.model, &inputs, &outputs, &f),
        &full,
        &f,
    );
    // The same truncation without the static correction.
    let fx = r.flexible.as_ref().unwrap();
    let plain = amb_rotor::reduce(
        &a,
        &amb_rotor::Reduction {
            max_freq_hz: fx.reduction_max_freq_hz,
            input_nodes: vec![],
        },
    )
    .unwrap();
    let (e_plain, _) = worst_error(
        &amb_rotor::receptance(&plain, &inputs, &outputs, &f),
        &full,
        &f,
    );
    eprintln!(
        "{} modes/plane: worst error 1 Hz..1 kHz {:.2e} (plain truncation, {} modes: {:.2e})",
        red.model.n(),
        e_red,
        plain.n(),
        e_plain
    );
    assert_static_correction_matters(e_red, e_plain);
}

fn closed_loop(rig: &RigParams, motion: &Motion, secs: f64) -> Vec<[f64; AXES]> {
    let cp =
        amb_config::load_controller(&configs().join("controllers/zhang2023.toml"), rig).unwrap();
    let mut ctrl = Controller::new(&cp).unwrap();
    let mut plant = FlexPlant::new(rig).unwrap();
    plant.set_motion(Some(motion.clone()));
    let mut out = Vec::new();
    let ticks = (secs * rig.exchange_rate_hz) as u32;
    OnePeriodDelay::new(CurrentCommand::default()).run(&mut plant, &mut ctrl, ticks, |p, _, _| {
        out.push(p.observe().sensor_displacement_m)
    });
    out
}

fn p2p(v: &[[f64; AXES]], k: usize, from: usize) -> f64 {
    let (lo, hi) = v[from..]
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(x[k]), h.max(x[k])));
    hi - lo
}

#[test]
fn two_sub_steps_agree_with_twenty_in_the_seed_case_2_closed_loop() {
    let m =
        amb_config::load_motion(&configs().join("motion/zhang2023-case2-15deg-5s.toml")).unwrap();
    let coarse = rig();
    assert_eq!(
        coarse.substeps, 2,
        "the shipped rig's setting is what is checked"
    );
    let mut fine = coarse.clone();
    fine.substeps = 20;
    let a = closed_loop(&coarse, &m, 7.0);
    let b = closed_loop(&fine, &m, 7.0);
    let from = 20_000;
    for k in 0..4 {
        let (pa, pb) = (p2p(&a, k, from), p2p(&b, k, from));
        let diff = a[from..]
            .iter()
            .zip(&b[from..])
            .map(|(x, y)| (x[k] - y[k]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "axis {k}: p-p {:.4} vs {:.4} um, max diff {:.4} um",
            pa * 1e6,
            pb * 1e6,
            diff * 1e6
        );
        // Within 0.5 % plus half a sensor count (0.05 um): the loop closes
        // through 0.1 um counts, and a count flipping at another tick moves
        // a 2.4 um peak-to-peak by a few hundredths of a micrometre (2, 3
        // and 4 sub-steps all read 2.43-2.44 um against 20 sub-steps'
        // 2.47 um on x2, while y2 agrees within 0.06 %).
        assert!(
            (pa - pb).abs() < 0.005 * pb + 0.05e-6,
            "axis {k}: {pa} vs {pb}"
        );
        // Quantisation (0.1 um counts) makes the two loops' commands differ
        // by a count now and then: the traces agree to two counts.
        assert!(diff < 0.2e-6 + 0.01 * pb, "axis {k}: {diff}");
    }
    // The lift-off transient too (the first 0.2 s: the sag and its recovery).
    let sag = |v: &[[f64; AXES]]| v[..2000].iter().map(|x| x[0]).fold(0.0, f64::min);
    assert!(
        (sag(&a) / sag(&b) - 1.0).abs() < 0.005,
        "{} vs {}",
        sag(&a),
        sag(&b)
    );
}

#[test]
fn closed_loop_under_base_motion_is_bit_for_bit_repeatable() {
    let r = rig();
    let m =
        amb_config::load_motion(&configs().join("motion/zhang2023-case3-10deg-5s-50mm-1hz.toml"))
            .unwrap();
    let a = closed_loop(&r, &m, 1.0);
    let b = closed_loop(&r, &m, 1.0);
    assert!(a
        .iter()
        .zip(&b)
        .all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())));
    assert!(a.iter().any(|x| x[1] != 0.0), "the motion moves the rotor");
}
