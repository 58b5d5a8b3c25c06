//! The FE plant's base-motion terms (D_bm, K_bm, Q_bm, gravity in B,
//! gyroscopic base coupling) against an independent model: a stiff rotor
//! on linear springs, simulated by the plant in the moving base frame B,
//! and as a 6-DOF rigid body in the inertial frame I (quaternion attitude,
//! Euler's equations, springs anchored on the moving base, RK4 at 5 us),
//! for each of the six base motions alone, all six combined, and tilting
//! motions with the rotor spinning (physics.md section 7).

use amb_motion::{BaseState, GRAVITY_I_M_S2};
use amb_plant::{seed_rig, FlexParams, FlexPlant, PlantModel, RigParams, SpinProfile};
use amb_signals::CurrentCommand;

type M3 = [[f64; 3]; 3];
type V3 = [f64; 3];

fn mm(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}
fn mt(a: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[j][i];
        }
    }
    c
}
fn madd(a: &M3, b: &M3) -> M3 {
    let mut c = *a;
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] += b[i][j];
        }
    }
    c
}
fn mv(a: &M3, v: &V3) -> V3 {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}
fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// Skew matrix to vector.
fn vee(s: &M3) -> V3 {
    [
        0.5 * (s[2][1] - s[1][2]),
        0.5 * (s[0][2] - s[2][0]),
        0.5 * (s[1][0] - s[0][1]),
    ]
}

/// Elementary rotation about axis `k` by `t` and its first two derivatives
/// with respect to `t`.
fn rot(k: usize, t: f64) -> [M3; 3] {
    let (s, c) = t.sin_cos();
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let mut r = [[0.0; 3]; 3];
    let mut d = [[0.0; 3]; 3];
    let mut dd = [[0.0; 3]; 3];
    r[k][k] = 1.0;
    r[i][i] = c;
    r[j][j] = c;
    r[i][j] = -s;
    r[j][i] = s;
    d[i][i] = -s;
    d[j][j] = -s;
    d[i][j] = -c;
    d[j][i] = c;
    dd[i][i] = -c;
    dd[j][j] = -c;
    dd[i][j] = s;
    dd[j][i] = -s;
    [r, d, dd]
}

/// A harmonic `a sin(w t + ph)` and its two derivatives.
fn harm(a: f64, f_hz: f64, ph: f64, t: f64) -> [f64; 3] {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let (s, c) = (w * t + ph).sin_cos();
    [a * s, a * w * c, -a * w * w * s]
}

/// The base pose and its derivatives.
struct Pose {
    r: M3,
    rd: M3,
    rdd: M3,
    p: V3,
    pd: V3,
    pdd: V3,
}

/// Case table: rotation angles about x, y, z (rad) and translations (m),
/// each a harmonic (amplitude, frequency Hz, phase rad).
const CASES: [[(f64, f64, f64); 6]; 8] = {
    const Z: (f64, f64, f64) = (0.0, 1.0, 0.0);
    const ROT: f64 = 0.17453292519943295; // 10 deg
    const TR: f64 = 0.005; // 5 mm
    [
        [Z, Z, Z, (TR, 5.0, 0.3), Z, Z],
        [Z, Z, Z, Z, (TR, 4.0, 0.2), Z],
        [Z, Z, Z, Z, Z, (TR, 6.0, 0.1)],
        [(ROT, 2.0, 0.4), Z, Z, Z, Z, Z],
        [Z, (ROT, 1.5, 0.5), Z, Z, Z, Z],
        [Z, Z, (ROT, 2.5, 0.6), Z, Z, Z],
        [
            (ROT, 2.0, 0.4),
            (ROT, 1.5, 0.5),
            (ROT, 2.5, 0.6),
            (TR, 5.0, 0.3),
            (TR, 4.0, 0.2),
            (TR, 6.0, 0.1),
        ],
        // Spinning: tilting and translating only (no rotation about the
        // rotor axis, so the free rigid body keeps its spin relative to B).
        [(ROT, 2.0, 0.4), (ROT, 1.5, 0.5), Z, (TR, 5.0, 0.3), Z, Z],
    ]
};

fn pose(case: usize, t: f64) -> Pose {
    let c = &CASES[case];
    let ang: Vec<[f64; 3]> = (0..3).map(|k| harm(c[k].0, c[k].1, c[k].2, t)).collect();
    let tr: Vec<[f64; 3]> = (3..6).map(|k| harm(c[k].0, c[k].1, c[k].2, t)).collect();
    // R = Rz(g) Ry(b) Rx(a), each factor a function of time.
    let f: Vec<[M3; 3]> = [2usize, 1, 0]
        .iter()
        .map(|&k| {
            let [r, d, dd] = rot(k, ang[k][0]);
            let (v, a) = (ang[k][1], ang[k][2]);
            let mut d1 = [[0.0; 3]; 3];
            let mut d2 = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    d1[i][j] = d[i][j] * v;
                    d2[i][j] = dd[i][j] * v * v + d[i][j] * a;
                }
            }
            [r, d1, d2]
        })
        .collect();
    let prod = |a: usize, b: usize, c: usize| mm(&mm(&f[0][a], &f[1][b]), &f[2][c]);
    let r = prod(0, 0, 0);
    let rd = madd(&madd(&prod(1, 0, 0), &prod(0, 1, 0)), &prod(0, 0, 1));
    let mut rdd = madd(&madd(&prod(2, 0, 0), &prod(0, 2, 0)), &prod(0, 0, 2));
    for (a, b, c) in [(1, 1, 0), (1, 0, 1), (0, 1, 1)] {
        let t2 = prod(a, b, c);
        rdd = madd(&rdd, &madd(&t2, &t2));
    }
    Pose {
        r,
        rd,
        rdd,
        p: [tr[0][0], tr[1][0], tr[2][0]],
        pd: [tr[0][1], tr[1][1], tr[2][1]],
        pdd: [tr[0][2], tr[1][2], tr[2][2]],
    }
}

fn base(case: usize, t: f64) -> BaseState {
    let p = pose(case, t);
    let rt = mt(&p.r);
    let w = vee(&mm(&rt, &p.rd));
    let wd = vee(&madd(&mm(&mt(&p.rd), &p.rd), &mm(&rt, &p.rdd)));
    BaseState {
        t_s: t,
        rotation_b_to_i: p.r,
        origin_i_m: p.p,
        omega_b_rad_s: w,
        omega_dot_b_rad_s2: wd,
        accel_b_m_s2: mv(&rt, &p.pdd),
        gravity_b_m_s2: mv(&rt, &GRAVITY_I_M_S2),
    }
}

/// `base(case, _)` for each case, as the plant's base function (a plain
/// `fn`: the plant takes no closure).
const CASE_FNS: [fn(f64) -> BaseState; 8] = [
    |t| base(0, t),
    |t| base(1, t),
    |t| base(2, t),
    |t| base(3, t),
    |t| base(4, t),
    |t| base(5, t),
    |t| base(6, t),
    |t| base(7, t),
];
const NAMES: [&str; 8] = [
    "translation x",
    "translation y",
    "translation z",
    "rotation x",
    "rotation y",
    "rotation z",
    "all six",
    "tilt + translation, spinning",
];

const K_R: f64 = 2.0e5;
const C_R: f64 = 150.0;
const K_Z: f64 = 2.0e5;
const C_Z: f64 = 150.0;

/// The seed-like rotor made 40 times stiffer (first bending ~950 Hz, 20 times the spring modes) (a rigid body for these
/// frequencies) on the seed rig.
fn stiff_rig(spin_rpm: f64) -> RigParams {
    let mut rotor = amb_rotor::seed_like_rotor();
    for s in &mut rotor.sections {
        s.material.youngs_modulus_pa *= 40.0;
    }
    for s in &mut rotor.sleeves {
        s.material.youngs_modulus_pa *= 40.0;
    }
    let mut rig = seed_rig();
    rig.flexible = Some(FlexParams {
        rotor,
        reduction_max_freq_hz: 3000.0,
        unbalance: vec![],
    });
    rig.substeps = 10;
    // The reference has no touchdown bearings: open the clearances (the
    // springs sag 0.13 mm under gravity and the base motions add up to
    // 0.1 mm, more than the seed's 0.125 mm TDB clearance); the magnets'
    // gaps, unused by the springs, are widened to allow it.
    for a in &mut rig.radial_amb {
        a.air_gap_m = 1.0e-3;
    }
    rig.axial_amb.air_gap_m = 1.0e-3;
    rig.touchdown.radial_clearance_m = 0.9e-3;
    rig.touchdown.axial_clearance_m = 0.9e-3;
    rig.spin = SpinProfile {
        start_rpm: spin_rpm,
        end_rpm: spin_rpm,
        ramp_s: 0.0,
    };
    rig
}

/// The rigid-body reference in I.
struct Rigid {
    m: f64,
    zc: f64,
    j: V3,
    z_amb: [f64; 2],
    case: usize,
}

/// State: c (3), v (3), q (4, body to I), w_body (3).
type S = [f64; 13];

fn quat_to_m(q: &[f64]) -> M3 {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn m_to_quat(r: &M3) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let w = 0.5 * (1.0 + tr).sqrt();
    [
        w,
        (r[2][1] - r[1][2]) / (4.0 * w),
        (r[0][2] - r[2][0]) / (4.0 * w),
        (r[1][0] - r[0][1]) / (4.0 * w),
    ]
}

impl Rigid {
    /// Displacement (in B) and its rate relative to B of the rotor axis
    /// point at `z` (B coordinate), from the body state.
    fn rel(&self, s: &S, t: f64, z: f64) -> (V3, V3) {
        let p = pose(self.case, t);
        let rt = mt(&p.r);
        let w_b = vee(&mm(&rt, &p.rd));
        let q = quat_to_m(&s[6..10]);
        let c: V3 = [s[0], s[1], s[2]];
        let v: V3 = [s[3], s[4], s[5]];
        let wb: V3 = [s[10], s[11], s[12]];
        let arm = [0.0, 0.0, z - self.zc];
        let r_pt = add(&c, &mv(&q, &arm));
        let r_v = add(&v, &mv(&q, &cross(&wb, &arm)));
        let anchor = add(&p.p, &mv(&p.r, &[0.0, 0.0, z]));
        let anchor_v = add(&p.pd, &mv(&p.rd, &[0.0, 0.0, z]));
        let d = mv(&rt, &sub(&r_pt, &anchor));
        let dv = sub(&mv(&rt, &sub(&r_v, &anchor_v)), &cross(&w_b, &d));
        (d, dv)
    }

    fn deriv(&self, s: &S, t: f64) -> S {
        let p = pose(self.case, t);
        let q = quat_to_m(&s[6..10]);
        let c: V3 = [s[0], s[1], s[2]];
        let wb: V3 = [s[10], s[11], s[12]];
        let mut f_i = scale(&GRAVITY_I_M_S2, self.m);
        let mut tau_i = [0.0; 3];
        for &z in &self.z_amb {
            let (d, dv) = self.rel(s, t, z);
            let f_b = [-K_R * d[0] - C_R * dv[0], -K_R * d[1] - C_R * dv[1], 0.0];
            let f = mv(&p.r, &f_b);
            f_i = add(&f_i, &f);
            let arm_i = mv(&q, &[0.0, 0.0, z - self.zc]);
            tau_i = add(&tau_i, &cross(&arm_i, &f));
        }
        let (dc, dcv) = self.rel(s, t, self.zc);
        f_i = add(&f_i, &mv(&p.r, &[0.0, 0.0, -K_Z * dc[2] - C_Z * dcv[2]]));
        let tau_b = mv(&mt(&q), &tau_i);
        let jw = [self.j[0] * wb[0], self.j[1] * wb[1], self.j[2] * wb[2]];
        let gyro = cross(&wb, &jw);
        let wd = [
            (tau_b[0] - gyro[0]) / self.j[0],
            (tau_b[1] - gyro[1]) / self.j[1],
            (tau_b[2] - gyro[2]) / self.j[2],
        ];
        let qv = &s[6..10];
        // q' = 1/2 q (x) (0, w_body)
        let qd = [
            -0.5 * (qv[1] * wb[0] + qv[2] * wb[1] + qv[3] * wb[2]),
            0.5 * (qv[0] * wb[0] + qv[2] * wb[2] - qv[3] * wb[1]),
            0.5 * (qv[0] * wb[1] + qv[3] * wb[0] - qv[1] * wb[2]),
            0.5 * (qv[0] * wb[2] + qv[1] * wb[1] - qv[2] * wb[0]),
        ];
        let _ = c;
        let mut out = [0.0; 13];
        out[0..3].copy_from_slice(&s[3..6]);
        out[3..6].copy_from_slice(&scale(&f_i, 1.0 / self.m));
        out[6..10].copy_from_slice(&qd);
        out[10..13].copy_from_slice(&wd);
        out
    }

    fn initial(&self, spin_rad_s: f64) -> S {
        let p = pose(self.case, 0.0);
        let w_b = vee(&mm(&mt(&p.r), &p.rd));
        let c = add(&p.p, &mv(&p.r, &[0.0, 0.0, self.zc]));
        let v = add(&p.pd, &mv(&p.rd, &[0.0, 0.0, self.zc]));
        let q = m_to_quat(&p.r);
        let mut s = [0.0; 13];
        s[0..3].copy_from_slice(&c);
        s[3..6].copy_from_slice(&v);
        s[6..10].copy_from_slice(&q);
        s[10..13].copy_from_slice(&[w_b[0], w_b[1], w_b[2] + spin_rad_s]);
        s
    }
}

fn rk4(r: &Rigid, s: &mut S, t: f64, h: f64) {
    let k1 = r.deriv(s, t);
    let mut x = *s;
    for i in 0..13 {
        x[i] = s[i] + 0.5 * h * k1[i];
    }
    let k2 = r.deriv(&x, t + 0.5 * h);
    for i in 0..13 {
        x[i] = s[i] + 0.5 * h * k2[i];
    }
    let k3 = r.deriv(&x, t + 0.5 * h);
    for i in 0..13 {
        x[i] = s[i] + h * k3[i];
    }
    let k4 = r.deriv(&x, t + h);
    for i in 0..13 {
        s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    let n = (s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]).sqrt();
    for v in &mut s[6..10] {
        *v /= n;
    }
}

/// Worst relative difference over the AMB-plane x, y and the axial
/// displacement: max |plant - reference| / max |reference| per channel.
fn compare(case: usize, spin_rpm: f64) -> [f64; 5] {
    let rig = stiff_rig(spin_rpm);
    let mut plant = FlexPlant::new_with_linear_springs(&rig, K_R, C_R, K_Z, C_Z).unwrap();
    plant.set_base_fn(Some(CASE_FNS[case]));
    let mut model = rig.flexible.as_ref().unwrap().rotor.clone();
    model.stations_z_m.extend([0.0, 0.52]);
    let asm = model.assemble().unwrap();
    let r = Rigid {
        m: asm.mass_kg,
        zc: asm.center_of_mass_z_m,
        j: [
            asm.diametral_inertia_kg_m2,
            asm.diametral_inertia_kg_m2,
            asm.polar_inertia_kg_m2,
        ],
        z_amb: [rig.radial_amb[0].z_m, rig.radial_amb[1].z_m],
        case,
    };
    let spin = spin_rpm * std::f64::consts::PI / 30.0;
    let mut s = r.initial(spin);
    let period = plant.period_s();
    let sub = 20;
    let h = period / sub as f64;
    let steps = (1.0 / period) as usize;
    let mut err = [0.0f64; 5];
    let mut peak = [0.0f64; 5];
    let cmd = CurrentCommand::default();
    for k in 0..steps {
        let t = k as f64 * period;
        let d = plant.amb_displacement_m();
        let (d1, _) = r.rel(&s, t, r.z_amb[0]);
        let (d2, _) = r.rel(&s, t, r.z_amb[1]);
        let (dc, _) = r.rel(&s, t, r.zc);
        let refv = [d1[0], d1[1], d2[0], d2[1], dc[2]];
        for i in 0..5 {
            err[i] = err[i].max((d[i] - refv[i]).abs());
            peak[i] = peak[i].max(refv[i].abs());
        }
        plant.step(&cmd);
        for j in 0..sub {
            rk4(&r, &mut s, t + j as f64 * h, h);
        }
    }
    let td = plant.touchdown();
    assert_eq!(
        td.total_contacts(),
        0,
        "{}: the rotor touched a TDB (penetration {:?} m): the reference has none",
        NAMES[case],
        td.max_penetration_m
    );
    let mut rel = [0.0; 5];
    for i in 0..5 {
        rel[i] = if peak[i] > 1e-9 {
            err[i] / peak[i]
        } else {
            err[i] / 1e-9
        };
    }
    eprintln!(
        "{:32} rel. error x1 {:.2e} y1 {:.2e} x2 {:.2e} y2 {:.2e} z {:.2e}; peaks um {:.1} {:.1} {:.1} {:.1} {:.1}",
        NAMES[case],
        rel[0],
        rel[1],
        rel[2],
        rel[3],
        rel[4],
        peak[0] * 1e6,
        peak[1] * 1e6,
        peak[2] * 1e6,
        peak[3] * 1e6,
        peak[4] * 1e6
    );
    rel
}

#[test]
fn each_base_motion_alone_and_combined_matches_the_inertial_rigid_body() {
    let mut worst = 0.0f64;
    for (case, name) in NAMES.iter().enumerate().take(7) {
        let rel = compare(case, 0.0);
        for (i, e) in rel.iter().enumerate() {
            assert!(
                *e < 0.01,
                "{name}: channel {i} differs by {:.3} %",
                e * 100.0
            );
            worst = worst.max(*e);
        }
    }
    eprintln!("worst relative difference {:.3} %", worst * 100.0);
}

#[test]
fn tilting_base_under_a_spinning_rotor_matches_the_inertial_rigid_body() {
    // 12000 r/min: Ip W / Id ~ 0.1 of the tilt mode's frequency, so the
    // gyroscopic base-motion moments (Ip W wx, Ip W wy) are far from
    // negligible.
    let rel = compare(7, 12_000.0);
    for (i, e) in rel.iter().enumerate() {
        assert!(*e < 0.01, "channel {i} differs by {:.3} %", e * 100.0);
    }
}

#[test]
fn a_wrong_base_term_is_caught() {
    // The comparison must be able to fail: drop the Coriolis/centripetal
    // coupling by pretending the base only translates (gravity and
    // acceleration kept): the rotating cases then disagree.
    fn no_rotation(t: f64) -> BaseState {
        let mut b = base(6, t);
        b.omega_b_rad_s = [0.0; 3];
        b.omega_dot_b_rad_s2 = [0.0; 3];
        b
    }
    let rig = stiff_rig(0.0);
    let mut a = FlexPlant::new_with_linear_springs(&rig, K_R, C_R, K_Z, C_Z).unwrap();
    let mut b = a.clone();
    a.set_base_fn(Some(CASE_FNS[6]));
    b.set_base_fn(Some(no_rotation));
    let cmd = CurrentCommand::default();
    let mut diff = 0.0f64;
    let mut peak = 0.0f64;
    for _ in 0..10_000 {
        a.step(&cmd);
        b.step(&cmd);
        let (da, db) = (a.amb_displacement_m(), b.amb_displacement_m());
        for i in 0..4 {
            diff = diff.max((da[i] - db[i]).abs());
            peak = peak.max(da[i].abs());
        }
    }
    assert!(
        diff / peak > 0.05,
        "rotation terms change the response by only {:.3}",
        diff / peak
    );
}
