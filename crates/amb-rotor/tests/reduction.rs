//! Reduced (modal + static correction) model against the full model.

mod common;
use amb_rotor::{
    free_free_modes, full_plane_model, receptance, receptance_full, reduce, seed_like_rotor,
    Assembled, PlaneModel, Reduction,
};
use amb_testkit::{assert_static_correction_matters, worst_error};
use common::log_space;
use nalgebra::DMatrix;

struct Seed {
    a: Assembled,
    amb: Vec<usize>,
    outputs: Vec<usize>,
}

fn seed() -> Seed {
    let a = seed_like_rotor().assemble().unwrap();
    let n = |z: f64| a.node_at(z).unwrap();
    let amb = vec![n(0.0), n(0.52)];
    let outputs = vec![n(0.0), n(0.52), n(-0.04), n(0.56), n(-0.07), n(0.59)];
    Seed { a, amb, outputs }
}

/// `reduce` of `a` to the modes up to `max_freq_hz` with static corrections
/// at `input_nodes`.
fn reduce_to(
    a: &Assembled,
    max_freq_hz: f64,
    input_nodes: Vec<usize>,
) -> Result<PlaneModel, amb_rotor::RotorError> {
    reduce(
        a,
        &Reduction {
            max_freq_hz,
            input_nodes,
        },
    )
}

fn check_modal(p: &PlaneModel, a: &Assembled) {
    let m = &a.plane_mt + &a.plane_mr;
    let n = p.n();
    let mm = p.shapes.transpose() * &m * &p.shapes;
    let kk = p.shapes.transpose() * &a.plane_k * &p.shapes;
    let id = DMatrix::<f64>::identity(n, n);
    assert!((&mm - &id).amax() < 1e-8, "mass {}", (&mm - &id).amax());
    let w2 = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        n,
        p.omega_rad_s.iter().map(|w| w * w),
    ));
    let scale = w2.amax();
    assert!((&kk - &w2).amax() < 1e-9 * scale, "stiffness");
    assert!((&p.tm + &p.rm - &id).amax() < 1e-8);
    for w in p.omega_rad_s.windows(2) {
        assert!(w[1] >= w[0]);
    }
    assert_eq!(p.omega_rad_s[0], 0.0);
    assert_eq!(p.omega_rad_s[1], 0.0);
    assert_eq!(p.damping_per_s[0], 0.0);
}

#[test]
fn reduced_receptance_matches_full_and_beats_plain_truncation() {
    let s = seed();
    let f = log_space(1.0, 1000.0, 400);
    let full = receptance_full(&s.a, &s.amb, &s.outputs, &f);
    let red = reduce_to(&s.a, 2500.0, s.outputs.clone()).unwrap();
    check_modal(&red, &s.a);
    let trunc = reduce_to(&s.a, 2500.0, vec![]).unwrap();
    let modes = free_free_modes(&s.a);
    let kept = modes.freq_hz.iter().filter(|&&f| f <= 2500.0).count();
    assert_eq!(trunc.n(), kept);
    assert_eq!(red.n(), kept + 6);
    let (e_red, f_red) = worst_error(&receptance(&red, &s.amb, &s.outputs, &f), &full, &f);
    let (e_tr, f_tr) = worst_error(&receptance(&trunc, &s.amb, &s.outputs, &f), &full, &f);
    println!(
        "reduced: {} modes ({} kept up to 2.5 kHz + 6 residual), worst error {e_red:.3e} at {f_red:.1} Hz; \
         truncation only: worst {e_tr:.3e} at {f_tr:.1} Hz",
        red.n(),
        kept
    );
    assert_static_correction_matters(e_red, e_tr);

    // The every-mode plane model is the full model.
    let all = full_plane_model(&s.a);
    check_modal(&all, &s.a);
    let (e_all, _) = worst_error(&receptance(&all, &s.amb, &s.outputs, &f), &full, &f);
    println!("full plane model vs direct solve: {e_all:.3e}");
    assert!(e_all < 1e-6);
}

#[test]
fn duplicate_inputs_are_dropped_not_fatal() {
    let s = seed();
    let once = reduce_to(&s.a, 2000.0, s.amb.clone()).unwrap();
    let twice = reduce_to(&s.a, 2000.0, vec![s.amb[0], s.amb[1], s.amb[0], s.amb[1]]).unwrap();
    assert_eq!(once.n(), twice.n());
    for (a, b) in once.omega_rad_s.iter().zip(&twice.omega_rad_s) {
        assert!((a - b).abs() <= 1e-9 * b.max(1.0));
    }
    let e = reduce_to(&s.a, 2000.0, vec![1000]).unwrap_err();
    assert_eq!(e.field, "reduction.input_nodes[0]");
}

/// Loads and inertia projections against the rigid-body mechanics they
/// stand for: a rigid translation `e_t` carries the mass, the rotation
/// `e_r` about z = 0 the moment of inertia about the origin.
#[test]
fn reduced_loads_reproduce_rigid_body_inertia() {
    let s = seed();
    let p = reduce_to(&s.a, 2500.0, s.amb.clone()).unwrap();
    // The rigid modes are in the basis, so sum over modes of (Phi^T M e)^2 =
    // e^T M e exactly.
    let mt: f64 = p.load_translation.iter().map(|x| x * x).sum();
    assert!((mt - s.a.mass_kg).abs() < 1e-9 * s.a.mass_kg);
    let zc = s.a.center_of_mass_z_m;
    let j0 = s.a.diametral_inertia_kg_m2 + s.a.mass_kg * zc * zc;
    let jr: f64 = p.load_rotation.iter().map(|x| x * x).sum();
    assert!((jr - j0).abs() < 1e-9 * j0, "{jr} vs {j0}");
    let cross: f64 = p
        .load_translation
        .iter()
        .zip(p.load_rotation.iter())
        .map(|(a, b)| a * b)
        .sum();
    assert!((cross - s.a.mass_kg * zc).abs() < 1e-9 * s.a.mass_kg);
    // load_polar . (coefficients of e_r) = e_r^T P e_r = polar inertia.
    let m = &s.a.plane_mt + &s.a.plane_mr;
    let n = s.a.node_z_m.len();
    let er = nalgebra::DVector::from_fn(2 * n, |q, _| {
        if q.is_multiple_of(2) {
            s.a.node_z_m[q / 2]
        } else {
            1.0
        }
    });
    let coeff = p.shapes.transpose() * &m * &er;
    let ip = p.load_polar.dot(&coeff);
    assert!((ip - s.a.polar_inertia_kg_m2).abs() < 1e-9 * s.a.polar_inertia_kg_m2);
    assert_eq!(p.translation_row(s.amb[1]).len(), p.n());
}

#[test]
fn contact_at_the_tdbs_needs_their_static_correction() {
    // Contact forces enter at the TDB planes (70 mm outboard of the AMBs):
    // without a static correction there the TDB-to-TDB receptance is off by
    // about 14 % at 1 kHz (the contact frequency); with it, by 3e-4.
    let s = seed();
    let n = |z: f64| s.a.node_at(z).unwrap();
    let tdb = vec![n(-0.07), n(0.59)];
    let f = log_space(1.0, 1000.0, 300);
    let full = receptance_full(&s.a, &tdb, &tdb, &f);
    let err = |inputs: Vec<usize>| {
        let red = reduce_to(&s.a, 2000.0, inputs).unwrap();
        worst_error(&receptance(&red, &tdb, &tdb, &f), &full, &f).0
    };
    let amb_only = err(s.amb.clone());
    let with_tdb = err(vec![s.amb[0], s.amb[1], tdb[0], tdb[1]]);
    println!("TDB receptance: AMB corrections only {amb_only:.3e}, with the TDBs' {with_tdb:.3e}");
    assert!(with_tdb < 1e-3, "{with_tdb}");
    assert!(amb_only > 0.05, "{amb_only}");
}
