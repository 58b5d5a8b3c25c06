//! Validation, meshing and assembly of a [`RotorModel`].

use crate::element::{beam_g, beam_k, beam_mr, beam_mt, cowper_kappa, Mat8};
use crate::modal::{free_free_eig, rigid_fields};
use crate::{Assembled, Damping, Material, RotorError, RotorModel};
use nalgebra::DMatrix;

/// Points closer than this are the same node, m.
pub(crate) const MERGE_TOL_M: f64 = 1e-9;
/// Distinct nodes must be at least this far apart, m.
pub(crate) const MIN_ELEMENT_M: f64 = 1e-6;

fn err(field: impl Into<String>, message: impl Into<String>) -> RotorError {
    RotorError {
        field: field.into(),
        message: message.into(),
    }
}

/// A number for a message: plain for moderate magnitudes, else `1e8` style.
fn num(v: f64) -> String {
    crate::format_number_in(v, 1e-3..1e5)
}

/// `lo <= v <= hi`, finite.
fn check_range(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), RotorError> {
    if !v.is_finite() || v < lo || v > hi {
        let u = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        return Err(err(
            field,
            format!(
                "is {}{u}; allowed range {}..={}{u}",
                num(v),
                num(lo),
                num(hi)
            ),
        ));
    }
    Ok(())
}

/// Outer diameter in range and a bore smaller than it, for a shaft section
/// or a sleeve at field path `p`.
fn check_tube(p: &str, outer_m: f64, inner_m: f64) -> Result<(), RotorError> {
    check_range(&format!("{p}.outer_diameter_m"), outer_m, 1e-4, 5.0, "m")?;
    if !inner_m.is_finite() || inner_m < 0.0 || inner_m >= outer_m {
        return Err(err(
            format!("{p}.inner_diameter_m"),
            format!("is {inner_m} m; allowed range 0 ..< outer diameter {outer_m} m"),
        ));
    }
    Ok(())
}

fn check_material(prefix: &str, m: &Material) -> Result<(), RotorError> {
    check_range(
        &format!("{prefix}.density_kg_m3"),
        m.density_kg_m3,
        100.0,
        30000.0,
        "kg/m^3",
    )?;
    check_range(
        &format!("{prefix}.youngs_modulus_pa"),
        m.youngs_modulus_pa,
        1e8,
        1e13,
        "Pa",
    )?;
    check_range(
        &format!("{prefix}.poisson_ratio"),
        m.poisson_ratio,
        0.0,
        0.5,
        "",
    )?;
    Ok(())
}

fn check_within(field: &str, z: f64, left: f64, right: f64) -> Result<(), RotorError> {
    if !z.is_finite() || z < left - MERGE_TOL_M || z > right + MERGE_TOL_M {
        return Err(err(
            field,
            format!("is {z} m; must lie on the rotor, {left}..={right} m"),
        ));
    }
    Ok(())
}

/// Check every field against the ranges in the doc comments; returns the
/// right end, m.
/// The most shaft elements a rotor may have in all sections together.
pub const MAX_TOTAL_ELEMENTS: u32 = 500;

pub(crate) fn validate(r: &RotorModel) -> Result<f64, RotorError> {
    if !r.left_end_z_m.is_finite() || r.left_end_z_m.abs() > 1e3 {
        return Err(err(
            "left_end_z_m",
            format!("is {} m; must be finite, within +-1000 m", r.left_end_z_m),
        ));
    }
    if r.sections.is_empty() {
        return Err(err(
            "sections",
            "is empty; a rotor needs at least one shaft section",
        ));
    }
    for (i, s) in r.sections.iter().enumerate() {
        let p = format!("sections[{i}]");
        check_range(&format!("{p}.length_m"), s.length_m, 1e-4, 20.0, "m")?;
        check_tube(&p, s.outer_diameter_m, s.inner_diameter_m)?;
        check_material(&format!("{p}.material"), &s.material)?;
        if s.elements < 1 || s.elements > 1000 {
            return Err(err(
                format!("{p}.elements"),
                format!("is {}; allowed range 1..=1000", s.elements),
            ));
        }
    }
    // Bounded in total, not only per section: the dense model has 4 DOFs
    // per node, and its matrices and eigen-solution grow with the square
    // and the cube of that (1,044 elements took 1.15 GB and 3 min 41 s in
    // `amb modal`; 10,000 sections of one element would need 12.9 GB).
    let total: u64 = r.sections.iter().map(|s| s.elements as u64).sum();
    if total > MAX_TOTAL_ELEMENTS as u64 {
        return Err(err(
            "sections",
            format!(
                "have {total} elements in all; allowed 1..={MAX_TOTAL_ELEMENTS} ({} DOFs, dense {}x{} matrices)",
                4 * (MAX_TOTAL_ELEMENTS + 1),
                4 * (MAX_TOTAL_ELEMENTS + 1),
                4 * (MAX_TOTAL_ELEMENTS + 1)
            ),
        ));
    }
    let left = r.left_end_z_m;
    let right = left + r.sections.iter().map(|s| s.length_m).sum::<f64>();
    for (i, d) in r.disks.iter().enumerate() {
        let p = format!("disks[{i}]");
        check_within(&format!("{p}.z_m"), d.z_m, left, right)?;
        check_range(&format!("{p}.mass_kg"), d.mass_kg, 0.0, 1e5, "kg")?;
        check_range(
            &format!("{p}.diametral_inertia_kg_m2"),
            d.diametral_inertia_kg_m2,
            0.0,
            1e4,
            "kg m^2",
        )?;
        check_range(
            &format!("{p}.polar_inertia_kg_m2"),
            d.polar_inertia_kg_m2,
            0.0,
            1e4,
            "kg m^2",
        )?;
    }
    for (i, s) in r.sleeves.iter().enumerate() {
        let p = format!("sleeves[{i}]");
        check_within(&format!("{p}.z_start_m"), s.z_start_m, left, right)?;
        check_within(&format!("{p}.z_end_m"), s.z_end_m, left, right)?;
        if s.z_end_m < s.z_start_m + MIN_ELEMENT_M {
            return Err(err(
                format!("{p}.z_end_m"),
                format!(
                    "is {} m; must exceed z_start_m = {} m by at least {MIN_ELEMENT_M} m",
                    s.z_end_m, s.z_start_m
                ),
            ));
        }
        check_tube(&p, s.outer_diameter_m, s.inner_diameter_m)?;
        check_material(&format!("{p}.material"), &s.material)?;
    }
    match r.damping {
        Damping::Rayleigh {
            alpha_per_s,
            beta_s,
        } => {
            check_range("damping.alpha_per_s", alpha_per_s, 0.0, 1e3, "1/s")?;
            check_range("damping.beta_s", beta_s, 0.0, 1e-2, "s")?;
        }
        Damping::Modal { ratio } => check_range("damping.ratio", ratio, 0.0, 1.0, "")?,
    }
    for (i, &z) in r.stations_z_m.iter().enumerate() {
        check_within(&format!("stations_z_m[{i}]"), z, left, right)?;
    }
    Ok(right)
}

/// Node positions: section ends, stations, disks and sleeve ends, and
/// between consecutive such points equal elements no longer than the
/// section's `length / elements`.
pub(crate) fn mesh(r: &RotorModel) -> Result<Vec<f64>, RotorError> {
    let right = validate(r)?;
    // (z, label) of every point that must be a node.
    let mut must: Vec<(f64, String)> = Vec::new();
    let mut z = r.left_end_z_m;
    must.push((z, "left_end_z_m".into()));
    // (start, end, max element length) per section.
    let mut spans = Vec::new();
    for (i, s) in r.sections.iter().enumerate() {
        let z1 = if i + 1 == r.sections.len() {
            right
        } else {
            z + s.length_m
        };
        spans.push((z, z1, s.length_m / f64::from(s.elements)));
        must.push((z1, format!("sections[{i}].length_m")));
        z = z1;
    }
    for (i, &z) in r.stations_z_m.iter().enumerate() {
        must.push((z, format!("stations_z_m[{i}]")));
    }
    for (i, d) in r.disks.iter().enumerate() {
        must.push((d.z_m, format!("disks[{i}].z_m")));
    }
    for (i, s) in r.sleeves.iter().enumerate() {
        must.push((s.z_start_m, format!("sleeves[{i}].z_start_m")));
        must.push((s.z_end_m, format!("sleeves[{i}].z_end_m")));
    }
    // Stable sort keeps section ends ahead of coincident user points, so a
    // merged node sits exactly on the section end.
    must.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut nodes: Vec<(f64, String)> = Vec::new();
    for (z, label) in must {
        let z = z.clamp(r.left_end_z_m, right);
        if let Some((zl, ll)) = nodes.last() {
            let gap = z - zl;
            if gap <= MERGE_TOL_M {
                continue;
            }
            if gap < MIN_ELEMENT_M {
                return Err(err(
                    label,
                    format!(
                        "is {z} m, {gap:e} m from the node required by {ll} at {zl} m; \
                         make them coincide (within {MERGE_TOL_M} m) or at least \
                         {MIN_ELEMENT_M} m apart"
                    ),
                ));
            }
        }
        nodes.push((z, label));
    }
    let mut out = vec![nodes[0].0];
    for w in nodes.windows(2) {
        let (z0, z1) = (w[0].0, w[1].0);
        let mid = 0.5 * (z0 + z1);
        let h = spans
            .iter()
            .find(|s| mid >= s.0 && mid <= s.1)
            .map_or(z1 - z0, |s| s.2);
        let n = (((z1 - z0) / h) - 1e-6).ceil().max(1.0) as usize;
        for k in 1..n {
            out.push(z0 + (z1 - z0) * k as f64 / n as f64);
        }
        out.push(z1);
    }
    Ok(out)
}

/// Cross-section properties of one element (shaft plus covering sleeves).
struct ElementProps {
    rho_a: f64,
    rho_i: f64,
    ei: f64,
    kappa_ga: f64,
}

fn tube(od: f64, id: f64) -> (f64, f64) {
    let a = std::f64::consts::PI * (od * od - id * id) / 4.0;
    let i = std::f64::consts::PI * (od.powi(4) - id.powi(4)) / 64.0;
    (a, i)
}

fn add(global: &mut DMatrix<f64>, e: &Mat8, first: usize) {
    for i in 0..8 {
        for j in 0..8 {
            global[(first + i, first + j)] += e[i][j];
        }
    }
}

/// Global index of plane DOF `p` in the x-plane: `x_i -> 4i`, `b_i -> 4i+3`.
pub(crate) fn x_index(p: usize) -> usize {
    4 * (p / 2) + if p.is_multiple_of(2) { 0 } else { 3 }
}

/// Global index of plane DOF `p` in the y-plane and its sign:
/// `y_i -> (4i+1, +1)`, `s_i = -a_i -> (4i+2, -1)`.
pub(crate) fn y_index(p: usize) -> (usize, f64) {
    if p.is_multiple_of(2) {
        (4 * (p / 2) + 1, 1.0)
    } else {
        (4 * (p / 2) + 2, -1.0)
    }
}

/// Place a plane matrix into both planes of a global one.
pub(crate) fn place_both_planes(plane: &DMatrix<f64>, global: &mut DMatrix<f64>) {
    let n = plane.nrows();
    for p in 0..n {
        let (yp, sp) = y_index(p);
        for q in 0..n {
            let (yq, sq) = y_index(q);
            global[(x_index(p), x_index(q))] += plane[(p, q)];
            global[(yp, yq)] += sp * sq * plane[(p, q)];
        }
    }
}

fn x_plane(global: &DMatrix<f64>) -> DMatrix<f64> {
    let n = global.nrows() / 2;
    DMatrix::from_fn(n, n, |p, q| global[(x_index(p), x_index(q))])
}

pub(crate) fn assemble(r: &RotorModel) -> Result<Assembled, RotorError> {
    let z = mesh(r)?;
    let nn = z.len();
    let nd = 4 * nn;
    let mut mt = DMatrix::zeros(nd, nd);
    let mut mr = DMatrix::zeros(nd, nd);
    let mut k = DMatrix::zeros(nd, nd);
    let mut g = DMatrix::zeros(nd, nd);
    let mut zs = r.left_end_z_m;
    let ends: Vec<(f64, f64)> = r
        .sections
        .iter()
        .map(|s| {
            let z0 = zs;
            zs += s.length_m;
            (z0, zs)
        })
        .collect();
    for e in 0..nn - 1 {
        let l = z[e + 1] - z[e];
        let mid = 0.5 * (z[e] + z[e + 1]);
        let si = ends
            .iter()
            .position(|&(a, b)| mid >= a && mid <= b)
            .unwrap_or(r.sections.len() - 1);
        let s = &r.sections[si];
        let (a_s, i_s) = tube(s.outer_diameter_m, s.inner_diameter_m);
        let mat = &s.material;
        let shear = mat.youngs_modulus_pa / (2.0 * (1.0 + mat.poisson_ratio));
        let mut pr = ElementProps {
            rho_a: mat.density_kg_m3 * a_s,
            rho_i: mat.density_kg_m3 * i_s,
            ei: mat.youngs_modulus_pa * i_s,
            kappa_ga: cowper_kappa(mat.poisson_ratio, s.inner_diameter_m / s.outer_diameter_m)
                * shear
                * a_s,
        };
        for sl in &r.sleeves {
            if mid > sl.z_start_m && mid < sl.z_end_m {
                let (a, i) = tube(sl.outer_diameter_m, sl.inner_diameter_m);
                let m = &sl.material;
                pr.rho_a += m.density_kg_m3 * a;
                pr.rho_i += m.density_kg_m3 * i;
                if sl.stiffening {
                    let gs = m.youngs_modulus_pa / (2.0 * (1.0 + m.poisson_ratio));
                    pr.ei += m.youngs_modulus_pa * i;
                    pr.kappa_ga +=
                        cowper_kappa(m.poisson_ratio, sl.inner_diameter_m / sl.outer_diameter_m)
                            * gs
                            * a;
                }
            }
        }
        let p = 12.0 * pr.ei / (pr.kappa_ga * l * l);
        let emr = beam_mr(pr.rho_i, l, p);
        add(&mut mt, &beam_mt(pr.rho_a, l, p), 4 * e);
        add(&mut mr, &emr, 4 * e);
        add(&mut k, &beam_k(pr.ei, l, p), 4 * e);
        add(&mut g, &beam_g(&emr), 4 * e);
    }
    for d in &r.disks {
        let j = z
            .iter()
            .position(|zz| (zz - d.z_m).abs() <= MERGE_TOL_M)
            .expect("mesh has a node at every disk");
        mt[(4 * j, 4 * j)] += d.mass_kg;
        mt[(4 * j + 1, 4 * j + 1)] += d.mass_kg;
        mr[(4 * j + 2, 4 * j + 2)] += d.diametral_inertia_kg_m2;
        mr[(4 * j + 3, 4 * j + 3)] += d.diametral_inertia_kg_m2;
        g[(4 * j + 2, 4 * j + 3)] += d.polar_inertia_kg_m2;
        g[(4 * j + 3, 4 * j + 2)] -= d.polar_inertia_kg_m2;
    }
    let m = &mt + &mr;
    let plane_mt = x_plane(&mt);
    let plane_mr = x_plane(&mr);
    let plane_k = x_plane(&k);
    let plane_m = &plane_mt + &plane_mr;
    let np = 2 * nn;
    // G[x rows, y cols] = P D with D = diag(+1 for y, -1 for a).
    let plane_p = DMatrix::from_fn(np, np, |p, q| {
        let (yq, sq) = y_index(q);
        g[(x_index(p), yq)] * sq
    });
    let (plane_c, c) = match r.damping {
        Damping::Rayleigh {
            alpha_per_s,
            beta_s,
        } => (
            &plane_m * alpha_per_s + &plane_k * beta_s,
            &m * alpha_per_s + &k * beta_s,
        ),
        Damping::Modal { ratio } => {
            let eig = free_free_eig(&plane_k, &plane_m, &z)
                .ok_or_else(|| err("sections", "the mass matrix is not positive definite"))?;
            let mut d = DMatrix::zeros(np, np);
            for i in 2..np {
                d[(i, i)] = 2.0 * ratio * eig.lambda[i].max(0.0).sqrt();
            }
            let mphi = &plane_m * &eig.phi;
            let pc = &mphi * d * mphi.transpose();
            let pc = (&pc + pc.transpose()) * 0.5;
            let mut c = DMatrix::zeros(nd, nd);
            place_both_planes(&pc, &mut c);
            (pc, c)
        }
    };
    let (et, er) = rigid_fields(&z);
    let mass = (et.transpose() * &plane_m * &et)[(0, 0)];
    let first = (et.transpose() * &plane_m * &er)[(0, 0)];
    let second = (er.transpose() * &plane_m * &er)[(0, 0)];
    let polar = (er.transpose() * &plane_p * &er)[(0, 0)];
    let zc = first / mass;
    Ok(Assembled {
        length_m: right_end(r) - r.left_end_z_m,
        node_z_m: z,
        m,
        k,
        g,
        c,
        plane_mt,
        plane_mr,
        plane_p,
        plane_k,
        plane_c,
        damping: r.damping.clone(),
        mass_kg: mass,
        center_of_mass_z_m: zc,
        diametral_inertia_kg_m2: second - mass * zc * zc,
        polar_inertia_kg_m2: polar,
    })
}

fn right_end(r: &RotorModel) -> f64 {
    r.left_end_z_m + r.sections.iter().map(|s| s.length_m).sum::<f64>()
}
