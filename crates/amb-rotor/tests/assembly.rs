//! Assembled matrices: mass properties against hand sums, symmetry, plane
//! and global consistency, meshing and validation.

mod common;
use amb_rotor::{
    seed_like_rotor, steel, Assembled, Damping, Disk, RotorModel, ShaftSection, Sleeve,
};
use common::material;
use nalgebra::{Cholesky, DMatrix, DVector};
use std::f64::consts::PI;

/// A stepped shaft: solid, hollow and solid sections of two materials, two
/// disks, a non-stiffening and a stiffening sleeve.
fn stepped() -> RotorModel {
    let alu = material(2700.0, 7.0e10, 0.33);
    RotorModel {
        left_end_z_m: -0.1,
        sections: vec![
            ShaftSection {
                length_m: 0.12,
                outer_diameter_m: 0.03,
                inner_diameter_m: 0.0,
                material: steel(),
                elements: 5,
            },
            ShaftSection {
                length_m: 0.3,
                outer_diameter_m: 0.05,
                inner_diameter_m: 0.02,
                material: steel(),
                elements: 9,
            },
            ShaftSection {
                length_m: 0.08,
                outer_diameter_m: 0.025,
                inner_diameter_m: 0.0,
                material: alu.clone(),
                elements: 3,
            },
        ],
        disks: vec![
            Disk {
                name: "impeller".into(),
                z_m: 0.37,
                mass_kg: 1.7,
                diametral_inertia_kg_m2: 0.004,
                polar_inertia_kg_m2: 0.007,
            },
            Disk {
                name: "collar".into(),
                z_m: -0.043,
                mass_kg: 0.3,
                diametral_inertia_kg_m2: 1e-4,
                polar_inertia_kg_m2: 1.8e-4,
            },
        ],
        sleeves: vec![
            Sleeve {
                name: "laminations".into(),
                z_start_m: 0.05,
                z_end_m: 0.137,
                outer_diameter_m: 0.08,
                inner_diameter_m: 0.05,
                material: material(7600.0, 2e11, 0.3),
                stiffening: false,
            },
            Sleeve {
                name: "target".into(),
                z_start_m: 0.33,
                z_end_m: 0.36,
                outer_diameter_m: 0.04,
                inner_diameter_m: 0.025,
                material: alu,
                stiffening: true,
            },
        ],
        damping: Damping::Rayleigh {
            alpha_per_s: 1.0,
            beta_s: 1e-5,
        },
        stations_z_m: vec![0.0, 0.2, 0.2 + 5e-10],
    }
}

/// Hand sums: (mass, first moment, second moment about z = 0 incl. own
/// diametral inertia, polar).
fn tube(rho: f64, od: f64, id: f64, z0: f64, z1: f64) -> [f64; 4] {
    let l = z1 - z0;
    let m = rho * PI * (od * od - id * id) / 4.0 * l;
    let zc = 0.5 * (z0 + z1);
    let jd = m * ((od * od + id * id) / 16.0 + l * l / 12.0);
    [m, m * zc, jd + m * zc * zc, m * (od * od + id * id) / 8.0]
}

#[test]
fn mass_properties_equal_hand_sums() {
    let r = stepped();
    let a = r.assemble().unwrap();
    let parts = [
        tube(7850.0, 0.03, 0.0, -0.1, 0.02),
        tube(7850.0, 0.05, 0.02, 0.02, 0.32),
        tube(2700.0, 0.025, 0.0, 0.32, 0.40),
        tube(7600.0, 0.08, 0.05, 0.05, 0.137),
        tube(2700.0, 0.04, 0.025, 0.33, 0.36),
        [1.7, 1.7 * 0.37, 0.004 + 1.7 * 0.37 * 0.37, 0.007],
        [0.3, -0.3 * 0.043, 1e-4 + 0.3 * 0.043 * 0.043, 1.8e-4],
    ];
    let sum = |k: usize| parts.iter().map(|p| p[k]).sum::<f64>();
    let mass = sum(0);
    let zc = sum(1) / mass;
    let jd = sum(2) - mass * zc * zc;
    let ip = sum(3);
    println!(
        "mass {} vs {mass}, zc {} vs {zc}, Jd {} vs {jd}, Ip {} vs {ip}",
        a.mass_kg, a.center_of_mass_z_m, a.diametral_inertia_kg_m2, a.polar_inertia_kg_m2
    );
    let rel = |x: f64, y: f64| ((x - y) / y).abs();
    assert!(rel(a.mass_kg, mass) < 1e-9);
    assert!(rel(a.center_of_mass_z_m, zc) < 1e-9);
    assert!(rel(a.diametral_inertia_kg_m2, jd) < 1e-9);
    assert!(rel(a.polar_inertia_kg_m2, ip) < 1e-9);
    assert!((a.length_m - 0.5).abs() < 1e-12);
    // The y-plane carries the same mass (global matrix, y-translation field).
    let n = a.node_z_m.len();
    let ey = DVector::from_fn(4 * n, |i, _| if i % 4 == 1 { 1.0 } else { 0.0 });
    assert!(rel((ey.transpose() * &a.m * &ey)[(0, 0)], mass) < 1e-9);
}

#[test]
fn mesh_has_required_nodes_and_no_short_elements() {
    let r = stepped();
    let z = r.mesh_z_m().unwrap();
    let a = r.assemble().unwrap();
    assert_eq!(z, a.node_z_m);
    for p in [
        -0.1, 0.02, 0.32, 0.40, 0.37, -0.043, 0.05, 0.137, 0.33, 0.36, 0.0, 0.2,
    ] {
        assert!(a.node_at(p).is_some(), "no node at {p}");
    }
    // 0.2 and 0.2 + 5e-10 are one node.
    assert_eq!(z.iter().filter(|&&x| (x - 0.2).abs() < 1e-6).count(), 1);
    let sections = [(-0.1, 0.02, 5), (0.02, 0.32, 9), (0.32, 0.40, 3)];
    for (z0, z1, n) in sections {
        let h = (z1 - z0) / n as f64;
        let inside: Vec<f64> = z
            .windows(2)
            .filter(|w| w[0] >= z0 - 1e-12 && w[1] <= z1 + 1e-12)
            .map(|w| w[1] - w[0])
            .collect();
        assert!(inside.len() >= n, "section {z0}..{z1}");
        assert!(inside.iter().all(|&l| l <= h + 1e-12 && l >= 1e-6));
        assert!((inside.iter().sum::<f64>() - (z1 - z0)).abs() < 1e-12);
    }
}

fn y_index(p: usize) -> (usize, f64) {
    if p.is_multiple_of(2) {
        (4 * (p / 2) + 1, 1.0)
    } else {
        (4 * (p / 2) + 2, -1.0)
    }
}
fn x_index(p: usize) -> usize {
    4 * (p / 2) + if p.is_multiple_of(2) { 0 } else { 3 }
}

fn check_structure(a: &Assembled) {
    let nd = a.m.nrows();
    let np = nd / 2;
    let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).amax() / y.amax().max(1e-300);
    assert!(rel(&a.m.transpose(), &a.m) < 1e-14);
    assert!(rel(&a.k.transpose(), &a.k) < 1e-14);
    assert!(rel(&a.c.transpose(), &a.c) < 1e-12);
    assert!((&a.g + a.g.transpose()).amax() <= 1e-14 * a.g.amax());
    assert!(
        Cholesky::new(a.m.clone()).is_some(),
        "M not positive definite"
    );
    let pm = &a.plane_mt + &a.plane_mr;
    for (name, glob, plane, tol) in [
        ("M", &a.m, &pm, 1e-14),
        ("K", &a.k, &a.plane_k, 1e-14),
        ("C", &a.c, &a.plane_c, 1e-12),
    ] {
        let s = plane.amax();
        for p in 0..np {
            let (yp, sp) = y_index(p);
            for q in 0..np {
                let (yq, sq) = y_index(q);
                // x-plane block is the plane matrix, y-plane block with the
                // a rows/cols negated too, no x-y coupling.
                assert!(
                    (glob[(x_index(p), x_index(q))] - plane[(p, q)]).abs() <= tol * s,
                    "{name} x"
                );
                assert!(
                    (glob[(yp, yq)] * sp * sq - plane[(p, q)]).abs() <= tol * s,
                    "{name} y"
                );
                assert!(glob[(x_index(p), yq)].abs() <= tol * s, "{name} xy");
            }
        }
    }
    // Gyroscopic coupling in plane coordinates: with q built from u (x-plane)
    // and v (y-plane), (G q)_x = P v and D (G q)_y = -P u.
    let mut rng = 12345u64;
    let mut rnd = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let u = DVector::from_fn(np, |_, _| rnd());
    let v = DVector::from_fn(np, |_, _| rnd());
    let mut q = DVector::zeros(nd);
    for p in 0..np {
        q[x_index(p)] = u[p];
        let (yp, sp) = y_index(p);
        q[yp] = sp * v[p];
    }
    let gq = &a.g * &q;
    let pv = &a.plane_p * &v;
    let pu = &a.plane_p * &u;
    let s = pv.amax().max(pu.amax());
    for p in 0..np {
        let (yp, sp) = y_index(p);
        assert!((gq[x_index(p)] - pv[p]).abs() <= 1e-13 * s);
        assert!((sp * gq[yp] + pu[p]).abs() <= 1e-13 * s);
    }
    assert!(rel(&a.plane_p.transpose(), &a.plane_p) < 1e-14);
}

#[test]
fn matrices_symmetric_skew_definite_and_planes_consistent() {
    let a = stepped().assemble().unwrap();
    check_structure(&a);
    // Disk G entries as documented: G[a, b] = +Ip at the impeller node
    // (beam parts subtracted via a copy without disks).
    let mut r = stepped();
    let i = a.node_at(0.37).unwrap();
    r.stations_z_m.extend(r.disks.iter().map(|d| d.z_m));
    r.disks.clear();
    let b = r.assemble().unwrap();
    let dg = &a.g - &b.g;
    assert!((dg[(4 * i + 2, 4 * i + 3)] - 0.007).abs() < 1e-15);
    assert!((dg[(4 * i + 3, 4 * i + 2)] + 0.007).abs() < 1e-15);
    // Without disks, P is twice the rotary mass (solid of revolution), and
    // the beam's G(a0, b0) is positive.
    assert!((&b.plane_p - &b.plane_mr * 2.0).amax() < 1e-14 * b.plane_p.amax());
    assert!(b.g[(2, 3)] > 0.0);
    // Modal damping variant is placed in both planes as well.
    let mut r = seed_like_rotor();
    r.disks.push(Disk {
        name: "d".into(),
        z_m: 0.26,
        mass_kg: 1.0,
        diametral_inertia_kg_m2: 1e-3,
        polar_inertia_kg_m2: 2e-3,
    });
    assert!(matches!(r.damping, Damping::Modal { .. }));
    check_structure(&r.assemble().unwrap());
}

#[test]
fn modal_damping_matrix_gives_the_ratio() {
    let a = seed_like_rotor().assemble().unwrap();
    let modes = amb_rotor::free_free_modes(&a);
    let c = modes.shapes.transpose() * &a.plane_c * &modes.shapes;
    for i in 0..c.nrows() {
        let w = 2.0 * PI * modes.freq_hz[i];
        assert!(
            (c[(i, i)] - 2.0 * 0.005 * w).abs() < 1e-6 * w.max(1.0),
            "mode {i}"
        );
    }
    assert!(c[(0, 0)].abs() < 1e-9 && c[(1, 1)].abs() < 1e-9);
}

#[test]
fn validation_errors_name_the_field() {
    type Edit = Box<dyn Fn(&mut RotorModel)>;
    // `set!(path = value)`: the edit that sets the field at `path`, and
    // `path` as the field the error must name.
    macro_rules! set {
        ($head:ident $([$i:literal])? $(. $rest:ident)* = $v:expr) => {
            (
                Box::new(|r: &mut RotorModel| r.$head $([$i])? $(.$rest)* = $v) as Edit,
                concat!(stringify!($head) $(, "[", stringify!($i), "]")? $(, ".", stringify!($rest))*),
            )
        };
    }
    let cases: Vec<(Edit, &str)> = vec![
        set!(sections[2].inner_diameter_m = 0.03),
        set!(sections[1].outer_diameter_m = 6.0),
        set!(sections[0].length_m = 0.0),
        set!(sections[0].elements = 0),
        set!(sections[1].material.poisson_ratio = 0.6),
        set!(sections[1].material.density_kg_m3 = f64::NAN),
        set!(sections[2].material.youngs_modulus_pa = 1.0),
        (Box::new(|r| r.sections.clear()), "sections"),
        set!(disks[1].z_m = 0.5),
        set!(disks[0].mass_kg = -1.0),
        set!(disks[0].polar_inertia_kg_m2 = 2e4),
        set!(sleeves[0].z_end_m = 0.01),
        set!(sleeves[1].inner_diameter_m = 0.05),
        set!(sleeves[1].material.poisson_ratio = -0.1),
        (
            Box::new(|r| r.damping = Damping::Modal { ratio: 1.5 }),
            "damping.ratio",
        ),
        (
            Box::new(|r| {
                r.damping = Damping::Rayleigh {
                    alpha_per_s: 0.0,
                    beta_s: 1.0,
                }
            }),
            "damping.beta_s",
        ),
        set!(stations_z_m[1] = -0.2),
        (
            Box::new(|r| r.stations_z_m.push(0.1 + 5e-7)),
            "stations_z_m[4]",
        ),
        set!(left_end_z_m = f64::INFINITY),
    ];
    for (edit, field) in cases {
        let mut r = stepped();
        r.stations_z_m.push(0.1);
        edit(&mut r);
        let e = r.assemble().unwrap_err();
        println!("{e}");
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().contains(field));
    }
    // The message carries the value and the range.
    let mut r = stepped();
    r.sections[2].inner_diameter_m = 0.03;
    let e = r.assemble().unwrap_err();
    assert!(
        e.message.contains("0.03") && e.message.contains("0.025"),
        "{}",
        e.message
    );
    let mut r = stepped();
    r.damping = Damping::Modal { ratio: 1.5 };
    let e = r.assemble().unwrap_err();
    assert!(
        e.message.contains("1.5") && e.message.contains("0..=1"),
        "{}",
        e.message
    );
}
