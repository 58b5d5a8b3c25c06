//! Finite-element rotor (physics.md section 2): Timoshenko beam elements
//! with 4 DOF per node, rigid disks and shrink-fit sleeves, structural
//! damping, the gyroscopic matrix; free-free and supported modal analysis,
//! Campbell data, and the reduced single-plane modal model the real-time
//! plant integrates.
//!
//! # Coordinates
//! Base frame B (physics.md section 1): `z` along the undeformed axis. Per
//! node `i` at `z_i` the DOFs are `[x_i, y_i, a_i, b_i]` (global index
//! `4 i + k`), lateral displacements `x, y` (m) and small tilts `a` about x,
//! `b` about y (rad), with `b = dx/dz`, `a = -dy/dz`.
//!
//! The x-plane of a node is `(x_i, b_i)`, its y-plane `(y_i, s_i)` with
//! `s_i = dy/dz = -a_i`. For an axisymmetric rotor both planes have the same
//! matrices in these coordinates, so the reduced model is built once for the
//! x-plane ([`PlaneModel`]); a plane vector has length `2 N`, order
//! `[x_0, b_0, x_1, b_1, ...]` (or `[y_0, s_0, ...]`).
//!
//! # Sign convention of the gyroscopic matrix
//! The equation of motion is `M q'' + (C + W G) q' + K q = f` with spin `W`
//! (rad/s) relative to B, and `G` skew with `G[a, b] = +Ip`, `G[b, a] = -Ip`
//! for a disk (the angular momentum derivation gives
//! `Id a'' + Ip W b' = Mx`, `Id b'' - Ip W a' = My`). On a spinning rotor the
//! forward whirl frequency rises with speed (tested).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use nalgebra::{DMatrix, DVector};

mod assemble;
mod campbell;
mod element;
mod fixture;
mod modal;
mod number;

pub use assemble::MAX_TOTAL_ELEMENTS;
pub use fixture::{seed_like_rotor, steel};
pub use number::{format_number, format_number_in};

/// An isotropic linear-elastic material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name, for reports (e.g. "steel").
    pub name: String,
    /// Density, kg/m^3; 100..=30000.
    pub density_kg_m3: f64,
    /// Young's modulus, Pa; 1e8..=1e13.
    pub youngs_modulus_pa: f64,
    /// Poisson's ratio, dimensionless; 0..=0.5 (shear modulus
    /// `E / (2 (1 + nu))`).
    pub poisson_ratio: f64,
}

/// A cylindrical shaft section; sections follow each other from the rotor's
/// left end without gaps.
#[derive(Clone, Debug, PartialEq)]
pub struct ShaftSection {
    /// Length, m; 1e-4..=20.
    pub length_m: f64,
    /// Outer diameter, m; 1e-4..=5.
    pub outer_diameter_m: f64,
    /// Inner diameter (bore), m; 0 ..< outer diameter.
    pub inner_diameter_m: f64,
    /// Material.
    pub material: Material,
    /// Number of beam elements the section is split into at least (more
    /// nodes are inserted where stations, disks or sleeve ends fall inside
    /// it); 1..=1000.
    pub elements: u32,
}

/// A rigid disk (impeller, collar, motor rotor treated as rigid) lumped at
/// one node.
#[derive(Clone, Debug, PartialEq)]
pub struct Disk {
    /// Name, for reports.
    pub name: String,
    /// Axial position of its centre of mass, m (a node is placed there).
    pub z_m: f64,
    /// Mass, kg; 0..=1e5.
    pub mass_kg: f64,
    /// Diametral moment of inertia about its own centre, kg m^2; 0..=1e4.
    pub diametral_inertia_kg_m2: f64,
    /// Polar moment of inertia, kg m^2; 0..=1e4.
    pub polar_inertia_kg_m2: f64,
}

/// A shrink-fit sleeve (AMB lamination stack, motor rotor, sensor target):
/// a tube over the shaft from `z_start_m` to `z_end_m`. It adds its
/// distributed mass and rotary/polar inertia to the elements it covers; it
/// adds bending stiffness only when `stiffening` is true.
#[derive(Clone, Debug, PartialEq)]
pub struct Sleeve {
    /// Name, for reports.
    pub name: String,
    /// Start, m (a node is placed there).
    pub z_start_m: f64,
    /// End, m, > start (a node is placed there).
    pub z_end_m: f64,
    /// Outer diameter, m.
    pub outer_diameter_m: f64,
    /// Inner diameter, m (normally the shaft's outer diameter).
    pub inner_diameter_m: f64,
    /// Material (its density always counts; its modulus only if
    /// `stiffening`).
    pub material: Material,
    /// Whether the sleeve adds bending stiffness (its `E I` added to the
    /// shaft's over its length).
    pub stiffening: bool,
}

/// Structural damping `C_R`.
#[derive(Clone, Debug, PartialEq)]
pub enum Damping {
    /// `C = alpha M + beta K`; alpha in 1/s (0..=1e3), beta in s (0..=1e-2).
    Rayleigh {
        /// Mass-proportional coefficient, 1/s.
        alpha_per_s: f64,
        /// Stiffness-proportional coefficient, s.
        beta_s: f64,
    },
    /// The same damping ratio for every flexible mode; 0..=1 (rigid-body
    /// modes undamped).
    Modal {
        /// Damping ratio, dimensionless.
        ratio: f64,
    },
}

/// A rotor as listed in a rig file.
#[derive(Clone, Debug, PartialEq)]
pub struct RotorModel {
    /// Axial position of the left end (frame B), m.
    pub left_end_z_m: f64,
    /// Shaft sections from the left end.
    pub sections: Vec<ShaftSection>,
    /// Rigid disks.
    pub disks: Vec<Disk>,
    /// Shrink-fit sleeves.
    pub sleeves: Vec<Sleeve>,
    /// Structural damping.
    pub damping: Damping,
    /// Axial positions where the model must have a node (AMB and sensor
    /// planes, TDBs, unbalance planes), m; each within the rotor.
    pub stations_z_m: Vec<f64>,
}

/// Why a rotor model could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("rotor {field}: {message}")]
pub struct RotorError {
    /// Field path, e.g. `sections[2].outer_diameter_m`.
    pub field: String,
    /// What is wrong and the allowed range.
    pub message: String,
}

/// The assembled full model: global matrices of size `4 N` in the DOF order
/// of the module docs, plus the single-plane matrices of size `2 N`.
#[derive(Clone, Debug)]
pub struct Assembled {
    /// Node positions, m, increasing.
    pub node_z_m: Vec<f64>,
    /// Global mass `Mt + Mr`, 4N x 4N, kg / kg m^2.
    pub m: DMatrix<f64>,
    /// Global stiffness, 4N x 4N.
    pub k: DMatrix<f64>,
    /// Global gyroscopic matrix (skew), 4N x 4N, per rad/s of spin.
    pub g: DMatrix<f64>,
    /// Global structural damping, 4N x 4N.
    pub c: DMatrix<f64>,
    /// x-plane translational mass (beam `Mt` parts and disk/sleeve masses), 2N x 2N.
    pub plane_mt: DMatrix<f64>,
    /// x-plane diametral rotary mass (beam `Mr`, disk `Id`, sleeves), 2N x 2N.
    pub plane_mr: DMatrix<f64>,
    /// x-plane polar "mass" `P` (beam `2 Mr` for a solid of revolution,
    /// disk `Ip`), 2N x 2N: the gyroscopic coupling is `W P` between planes.
    pub plane_p: DMatrix<f64>,
    /// x-plane stiffness, 2N x 2N.
    pub plane_k: DMatrix<f64>,
    /// x-plane structural damping `C_R`, 2N x 2N, N s/m (the global `c` is
    /// this matrix placed in both planes).
    pub plane_c: DMatrix<f64>,
    /// The damping law the model was built with (the reduced model's modal
    /// damping follows it).
    pub damping: Damping,
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Overall length, m.
    pub length_m: f64,
    /// Axial centre of mass, m.
    pub center_of_mass_z_m: f64,
    /// Diametral inertia about the centre of mass, kg m^2.
    pub diametral_inertia_kg_m2: f64,
    /// Polar inertia, kg m^2.
    pub polar_inertia_kg_m2: f64,
}

impl RotorModel {
    /// Validate, mesh and assemble.
    ///
    /// Nodes: every section end, station, disk and sleeve end (points within
    /// 1e-9 m are one node; distinct ones closer than 1e-6 m are an error),
    /// and between consecutive such points equal elements no longer than
    /// the section's `length_m / elements`, so each section has at least
    /// `elements` elements. Errors name the offending field and its range.
    pub fn assemble(&self) -> Result<Assembled, RotorError> {
        assemble::assemble(self)
    }

    /// Node positions the model would be meshed with, m, increasing
    /// (validates like [`RotorModel::assemble`]).
    pub fn mesh_z_m(&self) -> Result<Vec<f64>, RotorError> {
        assemble::mesh(self)
    }
}

impl Assembled {
    /// Index of the node at `z_m` (within 1e-9 m), if any.
    pub fn node_at(&self, z_m: f64) -> Option<usize> {
        self.node_z_m.iter().position(|z| (z - z_m).abs() <= 1e-9)
    }
}

/// Planar modes: natural frequencies (Hz, increasing) and mass-normalised
/// x-plane shapes (2N x n, one column per mode).
#[derive(Clone, Debug)]
pub struct Modes {
    /// Natural frequencies, Hz, increasing (rigid-body modes ~0).
    pub freq_hz: Vec<f64>,
    /// Shapes, columns mass-normalised (`phi^T M phi = 1`).
    pub shapes: DMatrix<f64>,
}

/// All planar modes of the free-free rotor (the two rigid-body modes first,
/// at ~0 Hz, then the bending modes).
///
/// The two rigid-body modes are the exact rigid fields (translation of the
/// centre of mass, rotation about it), mass-normalised, with frequency
/// exactly 0; the elastic modes come from the generalised symmetric
/// eigenproblem `plane_k phi = w^2 (plane_mt + plane_mr) phi` (Cholesky of
/// M, symmetric eigen-decomposition), each shape's largest entry positive.
pub fn free_free_modes(a: &Assembled) -> Modes {
    modal::free_free_modes(a)
}

/// A linear isotropic support: a spring (and dashpot) to ground at a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Support {
    /// Axial position (must be a node), m.
    pub z_m: f64,
    /// Stiffness, N/m (may be negative: an AMB's `-ks`).
    pub stiffness_n_per_m: f64,
    /// Damping, N s/m.
    pub damping_n_s_per_m: f64,
}

/// Planar modes with the supports' stiffness added (damping ignored).
///
/// Errors: a support not at a node (`supports[i].z_m`), or a supported
/// stiffness that is not positive definite (`supports`).
pub fn supported_modes(a: &Assembled, supports: &[Support]) -> Result<Modes, RotorError> {
    modal::supported_modes(a, supports)
}

/// One speed of a Campbell diagram: damped natural frequencies, Hz, of the
/// supported spinning rotor, each tagged forward (`true`) or backward whirl.
#[derive(Clone, Debug)]
pub struct CampbellPoint {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// `(frequency_hz, forward)` pairs, increasing frequency.
    pub whirl: Vec<(f64, bool)>,
}

/// Campbell data of the supported rotor (full model, with gyroscopics and
/// damping) at each speed, the lowest `modes` whirl frequencies.
///
/// Method: the two planes are combined into the complex whirl coordinate
/// `r = u + j v`, `M r'' + (C + C_s - j W P) r' + (K + K_s) r = 0`, whose
/// eigenvalues `mu` are those of the full real `4N` state-space model (with
/// their conjugates); `Im(mu) > 0` is a whirl from x towards y, which is
/// forward (turning with the spin) for `W >= 0` and backward for `W < 0`, and
/// the damped frequency is `|Im(mu)| / 2 pi` (eigenvalues with no
/// imaginary part, e.g. free rigid-body modes or overdamped ones, are not
/// whirls and are left out). To keep the complex Schur decomposition small
/// the equation is first projected on the undamped supported planar modes
/// up to 10 times the frequency of the `modes`-th one (at least `2 modes +
/// 2` of them); [`campbell_full`] keeps every mode. The supports may be
/// negative (the supported stiffness need not be positive definite).
///
/// Errors: `modes == 0`, a support not at a node, a non-finite speed, or a
/// non-converging eigenvalue iteration.
pub fn campbell(
    a: &Assembled,
    supports: &[Support],
    speeds_rad_s: &[f64],
    modes: usize,
) -> Result<Vec<CampbellPoint>, RotorError> {
    campbell::campbell_basis(a, supports, speeds_rad_s, modes, Some(10.0))
}

/// [`campbell`] without the modal projection: the complex whirl equation on
/// every planar mode (state size `4 N`, an exact change of coordinates of
/// the full model; slower).
pub fn campbell_full(
    a: &Assembled,
    supports: &[Support],
    speeds_rad_s: &[f64],
    modes: usize,
) -> Result<Vec<CampbellPoint>, RotorError> {
    campbell::campbell_basis(a, supports, speeds_rad_s, modes, None)
}

/// How to reduce.
#[derive(Clone, Debug, PartialEq)]
pub struct Reduction {
    /// Keep every free-free mode up to this frequency, Hz.
    pub max_freq_hz: f64,
    /// Nodes where forces enter (AMB planes, TDBs, unbalance planes): a
    /// static-correction vector per node (translation) is added so the
    /// reduced model's static flexibility at these inputs equals the full
    /// model's.
    pub input_nodes: Vec<usize>,
}

/// The reduced single-plane model: `n` mass-normalised Ritz modes with
/// diagonal stiffness and damping. The same model describes the y-plane in
/// `(y, s)` coordinates (module docs).
#[derive(Clone, Debug)]
pub struct PlaneModel {
    /// Modal circular frequencies, rad/s (rigid-body modes 0).
    pub omega_rad_s: Vec<f64>,
    /// Modal damping coefficients `c_i` (the modal equation is
    /// `eta'' + c_i eta' + omega_i^2 eta = f_i`), 1/s.
    pub damping_per_s: Vec<f64>,
    /// Basis, 2N x n: plane displacement = `shapes * eta`.
    pub shapes: DMatrix<f64>,
    /// `shapes^T Mt shapes`, n x n.
    pub tm: DMatrix<f64>,
    /// `shapes^T Mr shapes`, n x n.
    pub rm: DMatrix<f64>,
    /// `shapes^T P shapes`, n x n.
    pub pm: DMatrix<f64>,
    /// `shapes^T M e_t` where `e_t` is the unit rigid translation field
    /// (`x_i = 1`, `b_i = 0`), n.
    pub load_translation: DVector<f64>,
    /// `shapes^T M e_r` where `e_r` is the unit rigid rotation field about
    /// the origin of B (`x_i = z_i`, `b_i = 1`), n.
    pub load_rotation: DVector<f64>,
    /// `shapes^T P e_r`, n.
    pub load_polar: DVector<f64>,
}

impl PlaneModel {
    /// Number of modal coordinates.
    pub fn n(&self) -> usize {
        self.omega_rad_s.len()
    }

    /// Row of the basis giving the translation at node `node`, length n.
    pub fn translation_row(&self, node: usize) -> Vec<f64> {
        self.shapes.row(2 * node).iter().copied().collect()
    }
}

/// Reduce the full model (modal truncation plus static correction at the
/// input nodes, re-orthogonalised so the result is again modal).
///
/// Keeps both rigid-body modes and every free-free elastic mode up to
/// `max_freq_hz`; for each input node adds the residual flexibility vector
/// `sum over discarded elastic modes phi phi^T e / w^2` (inertia-relieved
/// static correction, `e` a unit force on the node's translation),
/// dropping numerically dependent ones (singular value below 1e-10 of the
/// largest), then diagonalises `M`, `K` on the residual vectors (Ritz). The
/// columns are sorted by frequency. Modal damping: Rayleigh gives
/// `alpha + beta w^2`, a modal ratio `2 zeta w` (rigid modes 0).
///
/// Errors: `max_freq_hz` not > 0 (`reduction.max_freq_hz`), an input node
/// out of range (`reduction.input_nodes[i]`).
pub fn reduce(a: &Assembled, r: &Reduction) -> Result<PlaneModel, RotorError> {
    modal::reduce(a, r)
}

/// The full model as a [`PlaneModel`] (every mode kept, no truncation): the
/// offline reference the reduced model is checked against.
pub fn full_plane_model(a: &Assembled) -> PlaneModel {
    modal::full_plane_model(a)
}

/// Receptance of a plane model, `H(jw) = shapes_out (diag(omega^2 - w^2 +
/// j w c))^-1 shapes_in^T`, from unit forces at `inputs` (node translations)
/// to translations at `outputs`, at `freq_hz`; result `[freq][out][in]` as
/// `(re, im)` in m/N.
pub fn receptance(
    p: &PlaneModel,
    inputs: &[usize],
    outputs: &[usize],
    freq_hz: &[f64],
) -> Vec<Vec<Vec<(f64, f64)>>> {
    modal::receptance(p, inputs, outputs, freq_hz)
}

/// Receptance of the full assembled model, independent of any eigen-
/// decomposition: `H(jw) = (plane_k - w^2 (plane_mt + plane_mr) + j w
/// plane_c)^-1` solved by complex LU, from unit forces at `inputs` (node
/// translations) to translations at `outputs`, at `freq_hz`; result
/// `[freq][out][in]` as `(re, im)` in m/N (NaN if the matrix is singular,
/// e.g. a free rotor at 0 Hz).
pub fn receptance_full(
    a: &Assembled,
    inputs: &[usize],
    outputs: &[usize],
    freq_hz: &[f64],
) -> Vec<Vec<Vec<(f64, f64)>>> {
    modal::receptance_full(a, inputs, outputs, freq_hz)
}
