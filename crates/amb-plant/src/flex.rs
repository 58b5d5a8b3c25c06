//! Flexible (finite-element) rotor on two radial AMBs and an axial AMB pair,
//! on a moving base: the seed 000 model (physics.md sections 1-4).
//!
//! # Model
//!
//! The rotor is the reduced single-plane modal model of `amb_rotor`
//! (free-free modes up to `reduction_max_freq_hz` plus static correction at
//! the force inputs): `n` mass-normalised modal coordinates per plane,
//! `eta_x` for the x-plane (`x_i, b_i`) and `eta_y` for the y-plane
//! (`y_i, s_i = -a_i`), with the same basis. Modal equations, everything
//! not diagonal moved to the right-hand side:
//!
//! ```text
//! eta_x'' + c eta_x' + w^2 eta_x = Phi_a^T Fx_amb + Phi_u^T Fx_unb + Qx_bm - Dxy eta_y' - Kxx eta_x - Kxy eta_y
//! eta_y'' + c eta_y' + w^2 eta_y = Phi_a^T Fy_amb + Phi_u^T Fy_unb + Qy_bm + Dxy eta_x' - Kyy eta_y - Kyx eta_x
//! ```
//!
//! with the base angular velocity `w = (wx, wy, wz)`, its rate `w'`, spin
//! `W` relative to the base and its rate `W'`, and the modal matrices
//! `Tm` (translational mass), `Rm` (diametral rotary mass), `Pm` (polar)
//! of [`amb_rotor::PlaneModel`] (`Tm + Rm = I`):
//!
//! ```text
//! Dxy = -2 wz I + (W + wz) Pm                                  (Coriolis, gyroscopic)
//! Kxx = -wy^2 Tm + wx^2 Rm - wz^2 I - (wx^2 - wz^2) Pm + W wz Pm
//!     = -(wy^2 + wz^2) I + (wx^2 + wy^2) Rm - (wx^2 - wz^2) Pm + W wz Pm
//! Kyy = -wx^2 Tm + wy^2 Rm - wz^2 I - (wy^2 - wz^2) Pm + W wz Pm
//! Kxy =  wx wy (I - Pm) - wz' I + (wz' + W') Pm
//! Kyx =  wx wy (I - Pm) + wz' I - (wz' + W') Pm
//! Qx_bm = -(A0 l_t + A1 l_r) + (wx wz + W wx) l_p,  A0 = a_bx - g_bx, A1 = wy' + wx wz
//! Qy_bm = -(B0 l_t + B1 l_r) + (wy wz + W wy) l_p,  B0 = a_by - g_by, B1 = wy wz - wx'
//! ```
//!
//! These are physics.md section 3's lumped-mass and disk equations written
//! for the consistent matrices, in plane coordinates (`l_t, l_r, l_p` are the
//! modal loads of the rigid translation and rotation fields). The disk tilt
//! equations carry the spin-acceleration term `Ip (W' + wz')` in both
//! planes (from `d/dt` of the spin angular momentum along the tilted axis),
//! where physics.md keeps it in one. The axial direction is one rigid
//! coordinate `u_z`: `m u_z'' = Fz + m (g_bz - a_bz) + m (wx^2 + wy^2) (z_c + u_z)
//! - [wx' Sy - wy' Sx + wz (wx Sx + wy Sy) + 2 (wx Py - wy Px)]`, with the
//! mass-weighted lateral displacements `S = l_t . eta` and momenta
//! `P = l_t . eta'`; in the lateral equations the axial displacement
//! lengthens the levers (`A0 -> A0 + A1 u_z + 2 wy u_z'`,
//! `B0 -> B0 + B1 u_z - 2 wx u_z'`).
//! Unbalance `m_u e` at spin angle `phi + phase` with absolute speed
//! `Ws = W + wz`: `F = m_u e [Ws^2 cos + Ws' sin, Ws^2 sin - Ws' cos]`.
//!
//! AMB forces use the nonlinear law of [`crate::force`] at the actuator
//! planes (geometric coupling of rotated axes as in [`crate::RigidPlant`]);
//! sensors read the node translations at the sensor planes.
//!
//! # Integrator
//!
//! Per sub-step `h`, everything linear and diagonal is integrated exactly
//! and only the coupling is approximated:
//! - each modal oscillator is advanced by its exact propagator for a force
//!   that varies linearly over the sub-step (first-order hold), from the
//!   matrix exponential computed once in [`FlexPlant::new`]: no stability
//!   limit from the modes, however stiff (the static-correction modes are);
//! - the modal force (AMB, unbalance, base-motion loads) is
//!   predicted-evaluated-corrected: force at the start, ZOH prediction of
//!   the end state, force there, FOH correction (Heun's scheme with exact
//!   propagators: second order), the velocity- and displacement-dependent
//!   coupling (`Dxy`, `K..`: Coriolis, centripetal, gyroscopic) with it, at
//!   both ends of every sub-step. (Holding the coupling over a period, as an
//!   earlier version did, is explicit Euler in the gyroscopic term: it adds
//!   energy at `(W Pm T)^2 / 2` per period, harmless for the seed 000 rotor
//!   (`W Pm` ~0.3 rad/s per 1000 rad/s of spin) but unstable within a few
//!   thousand r/min for a disk rotor like seed 001's, `Ip / Id` ~2. Heun's
//!   growth on a skew term is `(g h)^4 / 8` per step: the gyroscopic rate
//!   `g = W Pm` times the sub-step must stay well below 1, which a rig sets
//!   with `substeps`. The inertial-frame comparison in `tests/base_motion.rs`
//!   bounds the error, spinning included);
//! - coil currents: the amplifier's first-order lag toward the held
//!   reference, exact (`i1 = r + (i0 - r) e^{-wa h}`), then the voltage
//!   slew limit `|di| <= (V -+ R i0) h / L` and `0 <= i <= i_max`;
//! - sensor filters: exact first-order response to the FOH true
//!   displacement.
//!
//! The base state comes from `amb_motion::Motion::state` once per exchange
//! period (at its end; the start is the previous end) and is interpolated
//! linearly to the sub-step boundaries: base motion is below a few tens of
//! Hz, so over 100 us the interpolation error is ~(w T)^2/8 ~ 1e-8 relative.
//! A prescribed spin's `W`, `W'`, `phi` are analytic at every sub-step
//! boundary; a free spin ([`crate::spin`]) is a state of the scheme like
//! the races' speeds (predicted, evaluated, corrected), with `W'` from the
//! torques at each evaluation, and so are the energy ledger's integrals and
//! the races' temperatures.
//!
//! `step` allocates nothing and uses a fixed operation order: the same rig,
//! motion and commands give the same bits.

use crate::energy::{acc, EnergyBalance, EnergyLedger, StoredEnergy};
use crate::force::Electrics;
use crate::spin::SpinDynamics;
use crate::tdb::{Contact, TouchdownStats};
use crate::{Observation, PlantError, PlantModel, RigParams};
use amb_motion::{BaseState, Motion};
use amb_rotor::{PlaneModel, Reduction};
use amb_signals::{CurrentCommand, Scaling, AXES, COILS};
use nalgebra::{Matrix3, Matrix4};
use std::f64::consts::PI;

/// Levels of contact sub-steps (1, 2, 4, ... times the contact period's
/// need).
const FINE_LEVELS: usize = 7;

/// Exact FOH propagator of one modal oscillator over a sub-step:
/// `[eta, v]' = A [eta, v] + [0, f]`, `f` linear from `f0` to `f1`.
#[derive(Clone, Copy, Debug, Default)]
struct Propagator {
    a: [[f64; 2]; 2],
    b0: [f64; 2],
    b1: [f64; 2],
}

impl Propagator {
    fn new(omega: f64, c: f64, h: f64) -> Self {
        // Augmented [eta, v, u, du] with u' = du / h, du' = 0.
        let m = Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0,
            -omega * omega,
            -c,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0 / h,
            0.0,
            0.0,
            0.0,
            0.0,
        ) * h;
        let e = m.exp();
        let q1 = [e[(0, 2)], e[(1, 2)]];
        let q2 = [e[(0, 3)], e[(1, 3)]];
        Self {
            a: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]],
            b0: [q1[0] - q2[0], q1[1] - q2[1]],
            b1: q2,
        }
    }

    #[inline]
    fn apply(&self, eta: f64, v: f64, f0: f64, f1: f64) -> (f64, f64) {
        (
            self.a[0][0] * eta + self.a[0][1] * v + self.b0[0] * f0 + self.b1[0] * f1,
            self.a[1][0] * eta + self.a[1][1] * v + self.b0[1] * f0 + self.b1[1] * f1,
        )
    }
}

/// Exact FOH response of `y' = w (x - y)`: `y1 = a y0 + b0 x0 + b1 x1`.
fn first_order_foh(w: f64, h: f64) -> (f64, f64, f64) {
    let m = Matrix3::new(-w, w, 0.0, 0.0, 0.0, 1.0 / h, 0.0, 0.0, 0.0) * h;
    let e = m.exp();
    (e[(0, 0)], e[(0, 1)] - e[(0, 2)], e[(0, 2)])
}

/// Base and spin quantities at one instant, as the force evaluation uses
/// them.
#[derive(Clone, Copy, Debug, Default)]
struct Kin {
    w: [f64; 3],
    wd: [f64; 3],
    a_b: [f64; 3],
    g_b: [f64; 3],
    spin: f64,
    spin_rate: f64,
    phi: f64,
}

impl Kin {
    fn lerp(a: &Kin, b: &Kin, s: f64) -> [[f64; 3]; 4] {
        let l = |x: &[f64; 3], y: &[f64; 3]| {
            [
                x[0] + s * (y[0] - x[0]),
                x[1] + s * (y[1] - x[1]),
                x[2] + s * (y[2] - x[2]),
            ]
        };
        [
            l(&a.w, &b.w),
            l(&a.wd, &b.wd),
            l(&a.a_b, &b.a_b),
            l(&a.g_b, &b.g_b),
        ]
    }
}

/// The constants of one integration step length `h`.
#[derive(Clone, Debug)]
struct StepConsts {
    h_s: f64,
    prop: Vec<Propagator>,
    amp_decay: f64,
    /// Amplifiers off: each coil's free decay `exp(-R h / L)` over the step.
    off_decay: [f64; COILS],
    sens_foh: (f64, f64, f64),
}

impl StepConsts {
    fn new(red: &PlaneModel, wa: f64, ws: f64, e: &Electrics, h: f64) -> Self {
        Self {
            h_s: h,
            prop: (0..red.n())
                .map(|i| Propagator::new(red.omega_rad_s[i], red.damping_per_s[i], h))
                .collect(),
            amp_decay: (-wa * h).exp(),
            off_decay: core::array::from_fn(|k| {
                (-e.coil_r_ohm[k] * e.coil_inv_l_per_h[k] * h).exp()
            }),
            sens_foh: first_order_foh(ws, h),
        }
    }
}

/// Contact quantities of one force evaluation.
#[derive(Clone, Copy, Debug, Default)]
struct ContactOut {
    /// Normal force at TDB1, TDB2, axial stop, N.
    normal_n: [f64; 3],
    /// Penetration past the clearance, m (<= 0 clear).
    penetration_m: [f64; 3],
    /// Inner race accelerations, rad/s^2.
    race_accel: [f64; 2],
    /// Friction torques on the spin, TDB1, TDB2, N m.
    spin_torque: [f64; 2],
    /// Friction power, TDB1, TDB2, W.
    friction_power: [f64; 2],
    /// Dashpot power, TDB1, TDB2, W.
    damping_power: [f64; 2],
    /// Race drag power, TDB1, TDB2, W.
    race_drag_power: [f64; 2],
}

/// The rates a force evaluation gives beside the modal forces: the free
/// spin's, and the powers of the energy ledger.
#[derive(Clone, Copy, Debug, Default)]
struct Rates {
    /// Rate of the speed drive's integral, rad/s.
    integral: f64,
    /// Powers in the layout of [`acc`], W.
    power: [f64; acc::N],
    /// Race temperature rates, TDB1, TDB2, K/s.
    temperature: [f64; 2],
}

/// Constants of the reduced model and the rig (everything `step` reads but
/// never writes).
#[derive(Clone, Debug)]
struct Model {
    n: usize,
    /// Constants of the regular sub-step `h = T / substeps`.
    coarse: StepConsts,
    /// Constants of the contact sub-steps `h / fine_parts[k]`.
    fine: Vec<StepConsts>,
    /// Contact sub-steps per regular sub-step of each level: the contact
    /// period's need `fine_substeps` times 1, 2, 4, ... (the finer levels
    /// resolve the regularised friction under a large normal force).
    fine_parts: Vec<u32>,
    /// Contact sub-steps per regular sub-step the contact period needs
    /// (1: the regular one resolves it).
    fine_substeps: u32,
    /// The smaller TDB node's effective mass in the reduced basis, kg.
    tdb_mass_kg: f64,
    /// Touchdown contact law.
    contact: Contact,
    /// Geometric coupling per radial AMB.
    geometric: [bool; 2],
    /// Row-major n x n (`Tm = I - Rm` is not needed: see the coupling).
    rm: Vec<f64>,
    pm: Vec<f64>,
    load_t: Vec<f64>,
    load_r: Vec<f64>,
    load_p: Vec<f64>,
    amb_rows: [Vec<f64>; 2],
    sensor_rows: [Vec<f64>; 2],
    tdb_rows: [Vec<f64>; 2],
    /// (row, m_u e in kg m, phase in rad).
    unbalance: Vec<(Vec<f64>, f64, f64)>,
    /// Magnets, actuator and sensor axes, coils, amplifier supply and limit.
    el: Electrics,
    mass_kg: f64,
    com_z_m: f64,
    /// Test configuration: `[k_r, c_r, k_z, c_z]` springs instead of magnets.
    springs: Option<[f64; 4]>,
    /// The rotor's polar inertia, kg m^2.
    ip_kg_m2: f64,
    /// The spin's dynamics when the spin is a state (`None`: prescribed).
    free_spin: Option<SpinDynamics>,
    /// Modal `w_i^2`, 1/s^2, and damping `c_i`, 1/s (the energy ledger).
    omega2: Vec<f64>,
    damping: Vec<f64>,
}

/// Mechanical and electrical state.
#[derive(Clone, Debug)]
struct St {
    ex: Vec<f64>,
    ey: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    z: f64,
    vz: f64,
    cur: [f64; COILS],
    sens: [f64; AXES],
    /// Inner race speeds of TDB1, TDB2, rad/s.
    race: [f64; 2],
    /// Free spin: speed relative to the base `W`, rad/s, angle `phi`, rad,
    /// and the speed drive's integral, rad (unused while prescribed).
    spin: f64,
    phi: f64,
    drive_integral: f64,
    /// Race temperatures, TDB1, TDB2, deg C (free spin).
    temperature_c: [f64; 2],
    /// The energy ledger's integrals, J (free spin; layout of [`acc`]).
    acc: [f64; acc::N],
}

impl St {
    fn zeros(n: usize) -> Self {
        Self {
            ex: vec![0.0; n],
            ey: vec![0.0; n],
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            z: 0.0,
            vz: 0.0,
            cur: [0.0; COILS],
            sens: [0.0; AXES],
            race: [0.0; 2],
            spin: 0.0,
            phi: 0.0,
            drive_integral: 0.0,
            temperature_c: [0.0; 2],
            acc: [0.0; acc::N],
        }
    }
}

/// Preallocated work vectors for the coupling products.
#[derive(Clone, Debug)]
struct Scratch {
    v: [Vec<f64>; 8],
    /// The coupling forces of the last evaluation (x, y planes).
    cx: Vec<f64>,
    cy: Vec<f64>,
}

/// What a force evaluation does with the coupling terms (base-motion
/// `D_bm`, `K_bm` and gyroscopics).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Coupling {
    /// Base still and rotor not spinning: none.
    Off,
    /// Evaluate them at this state.
    Compute,
}

/// `a . b`, summed in index order from 0 (the order every product of the
/// plant keeps: the same order gives the same bits).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(&b[..a.len()]) {
        s += x * y;
    }
    s
}

/// `[row . x[0], row . x[1], ...]`: the `K` sums side by side, each in the
/// order of [`dot`] (the same bits as `K` calls, `K` independent chains).
#[inline]
fn dots<const K: usize>(row: &[f64], x: [&[f64]; K]) -> [f64; K] {
    let n = row.len();
    let x = x.map(|v| &v[..n]);
    let mut s = [0.0; K];
    for j in 0..n {
        let a = row[j];
        for k in 0..K {
            s[k] += a * x[k][j];
        }
    }
    s
}

/// `out[k] = m x[k]` for `K` vectors and the row-major `n x n` matrix `m`:
/// each row is read once and its `K` sums run side by side, each in the
/// order of [`dot`], so the results have the bits of `K` separate products.
#[inline]
fn matvec_many<const K: usize>(n: usize, m: &[f64], x: [&[f64]; K], out: [&mut [f64]; K]) {
    let x = x.map(|v| &v[..n]);
    let out = out.map(|o| &mut o[..n]);
    for i in 0..n {
        let row = &m[i * n..i * n + n];
        let mut s = [0.0; K];
        for j in 0..n {
            let a = row[j];
            for k in 0..K {
                s[k] += a * x[k][j];
            }
        }
        for k in 0..K {
            out[k][i] = s[k];
        }
    }
}

impl Model {
    /// Forces along the actuator axes (x1 y1 x2 y2 z), across them (the
    /// geometric coupling; x1 y1 x2 y2) and clamped gaps.
    #[inline]
    fn actuator_forces(&self, st: &St, cur: &[f64]) -> ([f64; AXES], [f64; 4], u32) {
        let mut f = [0.0; AXES];
        let mut fc = [0.0; 4];
        let mut clamped = 0;
        if let Some([kr, cr, kz, cz]) = self.springs {
            for j in 0..2 {
                let [xa, ya, vxa, vya] = dots(&self.amb_rows[j], [&st.ex, &st.ey, &st.vx, &st.vy]);
                for k in 0..2 {
                    let m = 2 * j + k;
                    f[m] = -kr * self.el.along(m, xa, ya) - cr * self.el.along(m, vxa, vya);
                }
            }
            f[4] = -kz * st.z - cz * st.vz;
            return (f, fc, 0);
        }
        for j in 0..2 {
            let [xa, ya] = dots(&self.amb_rows[j], [&st.ex, &st.ey]);
            for k in 0..2 {
                let m = 2 * j + k;
                let (fa, fx, n) = self.el.radial_force(m, xa, ya, self.geometric[j], cur);
                clamped += n;
                f[m] = fa;
                fc[m] = fx;
            }
        }
        let (fz, n) = self.el.magnets[4].force_n(st.z, cur[8], cur[9]);
        f[4] = fz;
        (f, fc, clamped + n)
    }

    /// Touchdown contact at a state: forces on the rotor at TDB1, TDB2
    /// (base axes) and along z, with the contact quantities.
    #[inline]
    fn contact_forces(&self, st: &St, spin_abs: f64, out: &mut ContactOut) -> ([[f64; 2]; 2], f64) {
        let mut f = [[0.0; 2]; 2];
        for (j, r) in self.tdb_rows.iter().enumerate() {
            let [x, y, vx, vy] = dots(r, [&st.ex, &st.ey, &st.vx, &st.vy]);
            let c = self
                .contact
                .radial(j, [x, y], [vx, vy], spin_abs, st.race[j]);
            f[j] = c.force_n;
            out.normal_n[j] = c.normal_n;
            out.penetration_m[j] = c.penetration_m;
            out.race_accel[j] = c.race_accel_rad_s2;
            out.spin_torque[j] = c.spin_torque_n_m;
            out.friction_power[j] = c.friction_power_w;
            out.damping_power[j] = c.damping_power_w;
            out.race_drag_power[j] = c.race_drag_power_w;
        }
        let (fz, pz) = self.contact.axial(st.z, st.vz);
        out.normal_n[2] = fz.abs();
        out.penetration_m[2] = pz;
        (f, fz)
    }

    /// The contact step level for a sub-step of `h` from this state: the
    /// coarsest that resolves both the contact period and the regularised
    /// friction's damping `mu Fn / v_eps` at the present normal force
    /// ([`Contact::friction_parts`]); `None` when the regular step does.
    fn contact_level(&self, st: &St, h: f64) -> Option<usize> {
        let mut out = ContactOut::default();
        self.contact_forces(st, 0.0, &mut out);
        let fmax = out.normal_n[0].max(out.normal_n[1]);
        let need = self
            .contact
            .steps_needed(h, self.tdb_mass_kg, fmax, self.free_spin.is_some());
        if need <= 1 {
            return None;
        }
        Some(
            self.fine_parts
                .iter()
                .position(|&p| p >= need)
                .unwrap_or(self.fine_parts.len() - 1),
        )
    }

    /// Whether any TDB may be touched within `h` from this state.
    #[inline]
    fn contact_near(&self, st: &St, h: f64) -> bool {
        let mut near = self.contact.axial_near(st.z, st.vz, h);
        for r in &self.tdb_rows {
            let [x, y, vx, vy] = dots(r, [&st.ex, &st.ey, &st.vx, &st.vy]);
            near |= self.contact.radial_near([x, y], [vx, vy], h);
        }
        near
    }

    /// Modal forces `fx, fy` and the axial acceleration at a state.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn forces(
        &self,
        st: &St,
        cur: &[f64; COILS],
        k: &mut Kin,
        base: &[[f64; 3]; 4],
        coupled: Coupling,
        sc: &mut Scratch,
        fx: &mut [f64],
        fy: &mut [f64],
        cont: &mut ContactOut,
        rates: &mut Rates,
    ) -> (f64, u32) {
        let n = self.n;
        let (f, fc, clamped) = self.actuator_forces(st, cur);
        let (fxa, fya) = self.el.plane_forces(&f, &fc);
        let [w, wd, ab, g] = *base;
        let (ftdb, fz_tdb) = self.contact_forces(st, k.spin + w[2], cont);
        let mut spin_torques = (0.0, 0.0);
        if let Some(sd) = &self.free_spin {
            // Ip (W' + wz') = T_drive + T_drag + T_contacts.
            let r = sd.rates(
                k.spin,
                st.drive_integral,
                cont.spin_torque[0] + cont.spin_torque[1],
                self.ip_kg_m2,
            );
            k.spin_rate = r.accel_rad_s2 - wd[2];
            rates.integral = r.integral_rate_rad_s;
            spin_torques = (r.drive_torque_n_m, r.drag_torque_n_m);
        }
        let (spin, spin_rate) = (k.spin, k.spin_rate);
        let a0 = ab[0] - g[0];
        let a1 = wd[1] + w[0] * w[2];
        let cpx = w[0] * w[2] + spin * w[0];
        let b0 = ab[1] - g[1];
        let b1 = w[1] * w[2] - wd[0];
        let cpy = w[1] * w[2] + spin * w[1];
        // Axial displacement lengthens the levers (z_i + u_z) and its rate
        // adds Coriolis terms 2 (wy u_z', -wx u_z') on every slice.
        let a0z = a0 + a1 * st.z + 2.0 * w[1] * st.vz;
        let b0z = b0 + b1 * st.z - 2.0 * w[0] * st.vz;
        // Every vector cut to `n`: the loops run without bounds checks.
        let (fx, fy) = (&mut fx[..n], &mut fy[..n]);
        let (ar0, ar1) = (&self.amb_rows[0][..n], &self.amb_rows[1][..n]);
        let (lt, lr, lp) = (&self.load_t[..n], &self.load_r[..n], &self.load_p[..n]);
        for i in 0..n {
            fx[i] = ar0[i] * fxa[0] + ar1[i] * fxa[1] - (a0z * lt[i] + a1 * lr[i]) + cpx * lp[i];
            fy[i] = ar0[i] * fya[0] + ar1[i] * fya[1] - (b0z * lt[i] + b1 * lr[i]) + cpy * lp[i];
        }
        for (r, &[cx, cy]) in self.tdb_rows.iter().zip(&ftdb) {
            if cx != 0.0 || cy != 0.0 {
                for i in 0..n {
                    fx[i] += r[i] * cx;
                    fy[i] += r[i] * cy;
                }
            }
        }
        if !self.unbalance.is_empty() {
            let ws = spin + w[2];
            let wsd = spin_rate + wd[2];
            for (row, me, phase) in &self.unbalance {
                let (s, c) = (k.phi + phase).sin_cos();
                let ux = me * (ws * ws * c + wsd * s);
                let uy = me * (ws * ws * s - wsd * c);
                for i in 0..n {
                    fx[i] += row[i] * ux;
                    fy[i] += row[i] * uy;
                }
            }
        }
        if coupled == Coupling::Compute {
            // With Tm = I - Rm: Kxx = -(wy^2 + wz^2) I + (wx^2 + wy^2) Rm
            // - (wx^2 - wz^2) Pm + W wz Pm, and likewise for y: six products.
            let [p_vy, p_vx, r_ex, p_ex, r_ey, p_ey, _, _] = &mut sc.v;
            matvec_many(
                n,
                &self.pm,
                [&st.vy, &st.vx, &st.ex, &st.ey],
                [p_vy, p_vx, p_ex, p_ey],
            );
            matvec_many(n, &self.rm, [&st.ex, &st.ey], [r_ex, r_ey]);
            let (wx2, wy2, wz2) = (w[0] * w[0], w[1] * w[1], w[2] * w[2]);
            let wxy = w[0] * w[1];
            let sw = spin + w[2];
            let swz = spin * w[2];
            let wzd = wd[2];
            let pz = wzd + spin_rate;
            let (kx_i, ky_i) = (-(wy2 + wz2), -(wx2 + wz2));
            let kr = wx2 + wy2;
            let (kx_p, ky_p) = (-(wx2 - wz2) + swz, -(wy2 - wz2) + swz);
            let (ex, ey, vx, vy) = (&st.ex[..n], &st.ey[..n], &st.vx[..n], &st.vy[..n]);
            let (p_vy, p_vx, r_ex, p_ex, r_ey, p_ey) = (
                &p_vy[..n],
                &p_vx[..n],
                &r_ex[..n],
                &p_ex[..n],
                &r_ey[..n],
                &p_ey[..n],
            );
            let (cx, cy) = (&mut sc.cx[..n], &mut sc.cy[..n]);
            for i in 0..n {
                let dxy_vy = -2.0 * w[2] * vy[i] + sw * p_vy[i];
                let dxy_vx = -2.0 * w[2] * vx[i] + sw * p_vx[i];
                let kxx = kx_i * ex[i] + kr * r_ex[i] + kx_p * p_ex[i];
                let kyy = ky_i * ey[i] + kr * r_ey[i] + ky_p * p_ey[i];
                let kxy = wxy * (ey[i] - p_ey[i]) - wzd * ey[i] + pz * p_ey[i];
                let kyx = wxy * (ex[i] - p_ex[i]) + wzd * ex[i] - pz * p_ex[i];
                cx[i] = -(dxy_vy + kxx + kxy);
                cy[i] = dxy_vx - kyy - kyx;
            }
        }
        if coupled != Coupling::Off {
            for i in 0..n {
                fx[i] += sc.cx[i];
                fy[i] += sc.cy[i];
            }
        }
        let mut az = (f[4] + fz_tdb) / self.mass_kg + g[2] - ab[2]
            + (w[0] * w[0] + w[1] * w[1]) * (self.com_z_m + st.z);
        if coupled != Coupling::Off {
            // Mass-weighted lateral displacement and momentum (the modal
            // loads of the rigid translation field) in the axial equation:
            // (w' x r)_z, (w x (w x r))_z and 2 (w x v)_z of every slice.
            let [sx, sy, px, py] = dots(&self.load_t, [&st.ex, &st.ey, &st.vx, &st.vy]);
            az -= (wd[0] * sy - wd[1] * sx
                + w[2] * (w[0] * sx + w[1] * sy)
                + 2.0 * (w[0] * py - w[1] * px))
                / self.mass_kg;
        }
        if self.free_spin.is_some() {
            let fl = LedgerForces {
                f: &f,
                fxa: &fxa,
                fya: &fya,
                lever: [a0z, a1, cpx, b0z, b1, cpy],
                ws: spin + w[2],
                wsd: spin_rate + wd[2],
                phi: k.phi,
                axial_loads_n: az * self.mass_kg - f[4] - fz_tdb,
                spin_torques,
            };
            self.ledger_powers(st, &fl, coupled, sc, cont, rates);
        }
        (az, clamped)
    }

    /// The energy ledger's powers and the races' temperature rates at a
    /// state (free spin only).
    fn ledger_powers(
        &self,
        st: &St,
        fl: &LedgerForces,
        coupled: Coupling,
        sc: &Scratch,
        cont: &ContactOut,
        rates: &mut Rates,
    ) {
        let n = self.n;
        let p = &mut rates.power;
        let mut amb = fl.f[4] * st.vz;
        for j in 0..2 {
            amb += fl.fxa[j] * dot(&self.amb_rows[j], &st.vx)
                + fl.fya[j] * dot(&self.amb_rows[j], &st.vy);
        }
        let [a0z, a1, cpx, b0z, b1, cpy] = fl.lever;
        let (mut loads, mut structure, mut coupling) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let lx = -(a0z * self.load_t[i] + a1 * self.load_r[i]) + cpx * self.load_p[i];
            let ly = -(b0z * self.load_t[i] + b1 * self.load_r[i]) + cpy * self.load_p[i];
            loads += lx * st.vx[i] + ly * st.vy[i];
            structure += self.damping[i] * (st.vx[i] * st.vx[i] + st.vy[i] * st.vy[i]);
        }
        loads += fl.axial_loads_n * st.vz;
        if coupled != Coupling::Off {
            coupling = dot(&sc.cx, &st.vx) + dot(&sc.cy, &st.vy);
        }
        let mut unbalance = 0.0;
        for (row, me, phase) in &self.unbalance {
            let (s, c) = (fl.phi + phase).sin_cos();
            let ux = me * (fl.ws * fl.ws * c + fl.wsd * s);
            let uy = me * (fl.ws * fl.ws * s - fl.wsd * c);
            unbalance += ux * dot(row, &st.vx) + uy * dot(row, &st.vy);
        }
        let (drive_t, drag_t) = fl.spin_torques;
        p[acc::DRIVE] = drive_t * st.spin;
        p[acc::SPIN_DRAG] = -drag_t * st.spin;
        p[acc::AMB] = amb;
        p[acc::LOADS] = loads;
        p[acc::UNBALANCE] = unbalance;
        p[acc::COUPLING] = coupling;
        p[acc::STRUCTURE] = structure;
        for j in 0..2 {
            p[acc::DAMPING + j] = cont.damping_power[j];
            p[acc::FRICTION + j] = cont.friction_power[j];
            p[acc::RACE_DRAG + j] = cont.race_drag_power[j];
            rates.temperature[j] = crate::energy::race_temperature_rate_k_s(
                &self.contact.p,
                st.temperature_c[j],
                cont.friction_power[j],
            );
        }
        p[acc::DAMPING + 2] = self.contact.axial_energy(st.z, st.vz).1;
    }

    /// The energy stored in a state (the ledger's `E`).
    fn stored(&self, st: &St) -> StoredEnergy {
        let n = self.n;
        let (mut kin, mut strain) = (0.5 * self.mass_kg * st.vz * st.vz, 0.0);
        for i in 0..n {
            kin += 0.5 * (st.vx[i] * st.vx[i] + st.vy[i] * st.vy[i]);
            strain += 0.5 * self.omega2[i] * (st.ex[i] * st.ex[i] + st.ey[i] * st.ey[i]);
        }
        let mut spring = [0.0; 3];
        for (j, r) in self.tdb_rows.iter().enumerate() {
            let (x, y) = (dot(r, &st.ex), dot(r, &st.ey));
            spring[j] = self
                .contact
                .radial_potential_j((x * x + y * y).sqrt() - self.contact.clearance_m);
        }
        spring[2] = self.contact.axial_energy(st.z, st.vz).0;
        let j_race = self.contact.p.race_inertia_kg_m2;
        StoredEnergy {
            rotor_kinetic_j: kin,
            spin_kinetic_j: 0.5 * self.ip_kg_m2 * st.spin * st.spin,
            strain_j: strain,
            race_kinetic_j: st.race.map(|w| 0.5 * j_race * w * w),
            contact_spring_j: spring,
        }
    }
}

/// The forces of one evaluation the ledger's powers need.
struct LedgerForces<'a> {
    f: &'a [f64; AXES],
    fxa: &'a [f64; 2],
    fya: &'a [f64; 2],
    /// `a0z, a1, cpx, b0z, b1, cpy` of the modal loads.
    lever: [f64; 6],
    /// Absolute spin and its rate, rad/s, rad/s^2, and the spin angle, rad.
    ws: f64,
    wsd: f64,
    phi: f64,
    /// Axial gravity and inertial loads, N.
    axial_loads_n: f64,
    /// Drive and drag torques, N m.
    spin_torques: (f64, f64),
}

/// Flexible-rotor plant on a moving base (module docs). Build with
/// [`FlexPlant::new`] from a rig whose `flexible` is set; drive through
/// [`PlantModel`].
#[derive(Clone, Debug)]
pub struct FlexPlant {
    rig: RigParams,
    model: Model,
    modes_hz: Vec<f64>,
    reduced: Reduced,
    period_s: f64,
    substeps: u32,
    tick: u64,
    st: St,
    pred: St,
    sc: Scratch,
    f0: [Vec<f64>; 2],
    f1: [Vec<f64>; 2],
    refs_a: [f64; COILS],
    /// The amplifiers are off ([`PlantModel::set_amplifiers_off`]).
    amps_off: bool,
    gap_clamped: u64,
    touchdown: TouchdownStats,
    motion: Option<Motion>,
    base_fn: Option<fn(f64) -> BaseState>,
    base_now: BaseState,
    base_next: BaseState,
    /// The energy stored at construction (the ledger's start).
    energy_start: StoredEnergy,
}

fn err(field: &str, reason: String) -> PlantError {
    PlantError::Inconsistent {
        field: field.to_string(),
        reason,
    }
}

impl FlexPlant {
    /// Validate the rig, assemble and reduce its FE rotor, and build the
    /// plant at rest on a stationary base (gravity from the rig): rotor
    /// undeformed and centred, zero currents and sensor filters, tick 0.
    pub fn new(rig: &RigParams) -> Result<Self, PlantError> {
        crate::validate_rig(rig)?;
        let fx = rig.flexible.as_ref().ok_or_else(|| {
            err(
                "flexible",
                "this rig has no finite-element rotor ([shaft] in the rig file)".into(),
            )
        })?;
        let (model, modes_hz, reduced) = build_model(rig, fx)?;
        let n = model.n;
        let period_s = rig.period_s();
        let mut base = BaseState::at_rest(0.0);
        base.gravity_b_m_s2 = rig.gravity_b_m_s2;
        let mut st = St::zeros(n);
        if model.free_spin.is_some() {
            st.spin = rig.spin.start_rpm * PI / 30.0;
            st.temperature_c = [rig.touchdown.contact.housing_temperature_c; 2];
        }
        let energy_start = model.stored(&st);
        Ok(Self {
            rig: rig.clone(),
            model,
            modes_hz,
            reduced,
            period_s,
            substeps: rig.substeps,
            tick: 0,
            st,
            pred: St::zeros(n),
            sc: Scratch {
                v: std::array::from_fn(|_| vec![0.0; n]),
                cx: vec![0.0; n],
                cy: vec![0.0; n],
            },
            f0: [vec![0.0; n], vec![0.0; n]],
            f1: [vec![0.0; n], vec![0.0; n]],
            refs_a: [0.0; COILS],
            amps_off: false,
            gap_clamped: 0,
            touchdown: TouchdownStats::new(),
            motion: None,
            base_fn: None,
            base_now: base,
            base_next: base,
            energy_start,
        })
    }

    /// Spin speed relative to the base, rad/s: the state when the spin is
    /// free ([`RigParams::spin_dynamics`]), else the profile's.
    pub fn spin_speed_rad_s(&self) -> f64 {
        self.kin_now().spin
    }

    /// Spin angle, rad (the profile's integral when prescribed).
    pub fn spin_angle_rad(&self) -> f64 {
        self.kin_now().phi
    }

    /// Race temperatures of TDB1, TDB2, deg C (the housing's while the
    /// spin is prescribed: the thermal model runs with the free spin).
    pub fn race_temperature_c(&self) -> [f64; 2] {
        if self.model.free_spin.is_some() {
            self.st.temperature_c
        } else {
            [self.rig.touchdown.contact.housing_temperature_c; 2]
        }
    }

    /// The energy balance so far ([`crate::energy`]); `None` while the spin
    /// is prescribed (the ledger runs with the free spin).
    pub fn energy_balance(&self) -> Option<EnergyBalance> {
        self.model.free_spin.as_ref()?;
        Some(EnergyBalance {
            start: self.energy_start,
            now: self.model.stored(&self.st),
            ledger: EnergyLedger::from_acc(&self.st.acc),
        })
    }

    /// Change the drive of a free spin from the next step on (a drive trip
    /// in a drop test: [`crate::spin::SpinDrive::Off`]); the drag stays.
    /// `Err` while the spin is prescribed (the rig's `spin_dynamics` decides
    /// that when the plant is built) or for [`crate::spin::SpinDrive::Prescribed`].
    pub fn set_spin_drive(&mut self, drive: crate::spin::SpinDrive) -> Result<(), PlantError> {
        match &mut self.model.free_spin {
            Some(sd) if drive != crate::spin::SpinDrive::Prescribed => {
                sd.drive = drive;
                Ok(())
            }
            _ => Err(crate::spin::drive_change_refused()),
        }
    }

    /// The spin now: the state, or the profile at the current time.
    fn kin_now(&self) -> Kin {
        self.kin_state(&self.st, self.time_s())
    }

    /// The spin of state `st` at time `t`: its own when free, else the
    /// profile's (W' of a free spin is left 0: the force evaluation sets it).
    #[inline]
    fn kin_state(&self, st: &St, t: f64) -> Kin {
        if self.model.free_spin.is_some() {
            Kin {
                spin: st.spin,
                phi: st.phi,
                ..Kin::default()
            }
        } else {
            self.kin(t)
        }
    }

    /// Move the base along `motion` from the current time on (gravity then
    /// comes from the motion, `R^T g_I`). `None`: stationary base with the
    /// rig's gravity.
    pub fn set_motion(&mut self, motion: Option<Motion>) {
        self.motion = motion;
        let t = self.time_s();
        self.base_now = self.base_at(t);
    }

    /// Drive the base with a function of time instead of a motion file (for
    /// tests and programmatic use; it must be a pure function of `t`, s).
    /// `None` goes back to the motion (or the stationary base).
    pub fn set_base_fn(&mut self, f: Option<fn(f64) -> BaseState>) {
        self.base_fn = f;
        let t = self.time_s();
        self.base_now = self.base_at(t);
    }

    /// TEST CONFIGURATION: the same rotor, amplifiers and sensors, but each
    /// radial actuator axis is a linear spring and dashpot to the base
    /// (`f = -k s - c s'` along the actuator axis at the AMB plane) and the
    /// axial AMB a spring/dashpot on `z`; coil currents have no effect.
    pub fn new_with_linear_springs(
        rig: &RigParams,
        radial_n_per_m: f64,
        radial_n_s_per_m: f64,
        axial_n_per_m: f64,
        axial_n_s_per_m: f64,
    ) -> Result<Self, PlantError> {
        let mut p = Self::new(rig)?;
        p.model.springs = Some([
            radial_n_per_m,
            radial_n_s_per_m,
            axial_n_per_m,
            axial_n_s_per_m,
        ]);
        Ok(p)
    }

    fn base_at(&self, t: f64) -> BaseState {
        if let Some(f) = self.base_fn {
            return f(t);
        }
        match &self.motion {
            Some(m) => m.state(t),
            None => {
                let mut b = BaseState::at_rest(t);
                b.gravity_b_m_s2 = self.rig.gravity_b_m_s2;
                b
            }
        }
    }

    /// The base state at the current time.
    pub fn base_state(&self) -> BaseState {
        self.base_now
    }

    /// The rig this plant was built from.
    pub fn rig(&self) -> &RigParams {
        &self.rig
    }

    /// Natural frequencies of the reduced model's planar modes, Hz
    /// (free-free, increasing; the static-correction modes last).
    pub fn modal_frequencies_hz(&self) -> &[f64] {
        &self.modes_hz
    }

    /// The reduced model and the nodes of its planes.
    pub fn reduced(&self) -> &Reduced {
        &self.reduced
    }

    /// Touchdown statistics so far.
    pub fn touchdown(&self) -> TouchdownStats {
        self.touchdown
    }

    /// Start the touchdown statistics afresh (a drop test's trip), the race
    /// speeds kept.
    pub fn clear_touchdown_stats(&mut self) {
        self.touchdown = TouchdownStats::restarted(self.st.race);
    }

    /// The rotor's mechanical state in the reduced model's coordinates, as
    /// `4 n + 2` numbers: x-plane modal displacements `eta_x` (n, m kg^0.5),
    /// y-plane `eta_y` (n), their rates (2 n, m kg^0.5 / s), and the TDB
    /// inner races' speeds (2, rad/s). Written into `out`
    /// (len [`FlexPlant::mechanical_dim`]).
    pub fn mechanical_state(&self, out: &mut [f64]) {
        let n = self.model.n;
        let s = &self.st;
        out[..n].copy_from_slice(&s.ex);
        out[n..2 * n].copy_from_slice(&s.ey);
        out[2 * n..3 * n].copy_from_slice(&s.vx);
        out[3 * n..4 * n].copy_from_slice(&s.vy);
        out[4 * n..4 * n + 2].copy_from_slice(&s.race);
    }

    /// Length of [`FlexPlant::mechanical_state`].
    pub fn mechanical_dim(&self) -> usize {
        4 * self.model.n + 2
    }

    /// Add `delta` (layout of [`FlexPlant::mechanical_state`]) to the
    /// rotor's mechanical state; everything else (time, currents, sensor
    /// filters, statistics) is left as it is. For perturbation analyses.
    pub fn displace_mechanical_state(&mut self, delta: &[f64]) {
        let n = self.model.n;
        let s = &mut self.st;
        for i in 0..n {
            s.ex[i] += delta[i];
            s.ey[i] += delta[n + i];
            s.vx[i] += delta[2 * n + i];
            s.vy[i] += delta[3 * n + i];
        }
        s.race[0] += delta[4 * n];
        s.race[1] += delta[4 * n + 1];
    }

    /// Contact sub-steps per regular sub-step while a TDB is in reach.
    pub fn contact_substeps(&self) -> u32 {
        self.model.fine_substeps
    }

    /// Number of modal coordinates per plane.
    pub fn modal_dofs(&self) -> usize {
        self.model.n
    }

    /// Exchange periods done so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Rotor translation at the AMB planes in base axes, m:
    /// `[x1, y1, x2, y2, z]`.
    pub fn amb_displacement_m(&self) -> [f64; AXES] {
        self.rows_xy(&self.model.amb_rows)
    }

    /// Rotor translation at the TDB planes in base axes, m:
    /// `[x at TDB1, y at TDB1, x at TDB2, y at TDB2, z]`.
    pub fn tdb_displacement_m(&self) -> [f64; AXES] {
        self.rows_xy(&self.model.tdb_rows)
    }

    fn rows_xy(&self, rows: &[Vec<f64>; 2]) -> [f64; AXES] {
        let s = &self.st;
        [
            dot(&rows[0], &s.ex),
            dot(&rows[0], &s.ey),
            dot(&rows[1], &s.ex),
            dot(&rows[1], &s.ey),
            s.z,
        ]
    }

    /// Sensor filter outputs before quantisation, m (x1, y1, x2, y2, z).
    pub fn sensor_filtered_m(&self) -> [f64; AXES] {
        self.st.sens
    }

    fn sensor_truth(&self, st: &St) -> [f64; AXES] {
        let mut out = [0.0; AXES];
        let (c0, c1) = (self.model.el.sensor_dir[0], self.model.el.sensor_dir[1]);
        for j in 0..2 {
            let [xs, ys] = dots(&self.model.sensor_rows[j], [&st.ex, &st.ey]);
            out[2 * j] = xs * c0.0 + ys * c0.1;
            out[2 * j + 1] = xs * c1.0 + ys * c1.1;
        }
        out[4] = st.z;
        out
    }

    fn kin(&self, t: f64) -> Kin {
        let (spin, spin_rate, phi) = self.rig.spin.at(t);
        Kin {
            spin,
            spin_rate,
            phi,
            ..Kin::default()
        }
    }

    /// One integration step of `c.h_s` from `ta` (base interpolation
    /// fraction `sa` of the period) to `tb` (`sb`).
    #[allow(clippy::too_many_arguments)]
    fn substep(
        &mut self,
        level: Option<usize>,
        t_period0: f64,
        t_period1: f64,
        sa: f64,
        sb: f64,
        b0: &Kin,
        b1: &Kin,
        coupling: Coupling,
    ) {
        let m = &self.model;
        let c = match level {
            Some(k) => &m.fine[k],
            None => &m.coarse,
        };
        let n = m.n;
        let h = c.h_s;
        let span = t_period1 - t_period0;
        let mut k0 = self.kin_state(&self.st, t_period0 + sa * span);
        let k1_prescribed = self.kin(t_period0 + sb * span);
        let base0 = Kin::lerp(b0, b1, sa);
        let base1 = Kin::lerp(b0, b1, sb);
        // Coil currents at the end of the sub-step (independent of the rotor).
        let mut cur1 = [0.0; COILS];
        for (k, c1) in cur1.iter_mut().enumerate() {
            let i0 = self.st.cur[k];
            if self.amps_off {
                // Bridge open: the coil current decays on L/R alone.
                *c1 = i0 * c.off_decay[k];
                continue;
            }
            let r = self.refs_a[k];
            let r_drop = m.el.coil_r_ohm[k] * i0;
            let lo = (-m.el.supply_v - r_drop) * m.el.coil_inv_l_per_h[k] * h;
            let hi = (m.el.supply_v - r_drop) * m.el.coil_inv_l_per_h[k] * h;
            let di = ((r + (i0 - r) * c.amp_decay) - i0).max(lo).min(hi);
            *c1 = (i0 + di).max(0.0).min(m.el.max_current_a);
        }
        let cur0 = self.st.cur;
        let truth0 = self.sensor_truth(&self.st);
        let [f0x, f0y] = &mut self.f0;
        let [f1x, f1y] = &mut self.f1;
        let c1 = coupling;
        let mut cont0 = ContactOut::default();
        let mut cont1 = ContactOut::default();
        let mut r0 = Rates::default();
        let mut r1 = Rates::default();
        let (az0, clamped) = m.forces(
            &self.st,
            &cur0,
            &mut k0,
            &base0,
            coupling,
            &mut self.sc,
            f0x,
            f0y,
            &mut cont0,
            &mut r0,
        );
        self.gap_clamped += clamped as u64;
        // Predict (ZOH), evaluate at the end, correct (FOH).
        let st = &self.st;
        let pred = &mut self.pred;
        {
            let (prop, f0x, f0y) = (&c.prop[..n], &f0x[..n], &f0y[..n]);
            let (ex, ey, vx, vy) = (&st.ex[..n], &st.ey[..n], &st.vx[..n], &st.vy[..n]);
            let (pex, pey) = (&mut pred.ex[..n], &mut pred.ey[..n]);
            let (pvx, pvy) = (&mut pred.vx[..n], &mut pred.vy[..n]);
            for i in 0..n {
                let p = &prop[i];
                (pex[i], pvx[i]) = p.apply(ex[i], vx[i], f0x[i], f0x[i]);
                (pey[i], pvy[i]) = p.apply(ey[i], vy[i], f0y[i], f0y[i]);
            }
        }
        pred.z = st.z + h * st.vz + 0.5 * h * h * az0;
        pred.vz = st.vz + h * az0;
        for j in 0..2 {
            pred.race[j] = st.race[j] + h * cont0.race_accel[j];
        }
        let free = m.free_spin.is_some();
        if free {
            pred.spin = st.spin + h * k0.spin_rate;
            pred.phi = st.phi + h * st.spin + 0.5 * h * h * k0.spin_rate;
            pred.drive_integral = st.drive_integral + h * r0.integral;
            for j in 0..2 {
                pred.temperature_c[j] = st.temperature_c[j] + h * r0.temperature[j];
            }
        }
        let mut k1 = if free {
            Kin {
                spin: pred.spin,
                phi: pred.phi,
                ..Kin::default()
            }
        } else {
            k1_prescribed
        };
        let (az1, _) = m.forces(
            pred,
            &cur1,
            &mut k1,
            &base1,
            c1,
            &mut self.sc,
            f1x,
            f1y,
            &mut cont1,
            &mut r1,
        );
        let st = &mut self.st;
        {
            let (prop, f0x, f0y, f1x, f1y) =
                (&c.prop[..n], &f0x[..n], &f0y[..n], &f1x[..n], &f1y[..n]);
            let (ex, ey) = (&mut st.ex[..n], &mut st.ey[..n]);
            let (vx, vy) = (&mut st.vx[..n], &mut st.vy[..n]);
            for i in 0..n {
                let p = &prop[i];
                (ex[i], vx[i]) = p.apply(ex[i], vx[i], f0x[i], f1x[i]);
                (ey[i], vy[i]) = p.apply(ey[i], vy[i], f0y[i], f1y[i]);
            }
        }
        st.z += h * st.vz + h * h * (az0 / 3.0 + az1 / 6.0);
        st.vz += 0.5 * h * (az0 + az1);
        for j in 0..2 {
            st.race[j] += 0.5 * h * (cont0.race_accel[j] + cont1.race_accel[j]);
        }
        if free {
            st.phi += h * st.spin + h * h * (k0.spin_rate / 3.0 + k1.spin_rate / 6.0);
            st.spin += 0.5 * h * (k0.spin_rate + k1.spin_rate);
            st.drive_integral += 0.5 * h * (r0.integral + r1.integral);
            for j in 0..2 {
                st.temperature_c[j] += 0.5 * h * (r0.temperature[j] + r1.temperature[j]);
            }
            for q in 0..acc::N {
                st.acc[q] += 0.5 * h * (r0.power[q] + r1.power[q]);
            }
        }
        st.cur = cur1;
        let truth1 = self.sensor_truth(&self.st);
        let (a, b0, b1) = c.sens_foh;
        for k in 0..AXES {
            self.st.sens[k] = a * self.st.sens[k] + b0 * truth0[k] + b1 * truth1[k];
        }
        // Contact statistics at the step's end state.
        let mut end = ContactOut::default();
        let spin_end = if free { self.st.spin } else { k1.spin };
        self.model
            .contact_forces(&self.st, spin_end + base1[0][2], &mut end);
        self.touchdown
            .record(t_period0 + sb * span, h, end.normal_n, end.penetration_m);
        if level.is_some() {
            self.touchdown.fine_steps += 1;
        }
        self.touchdown.race_speed_rad_s = self.st.race;
    }
}

fn kin_base(b: &BaseState) -> Kin {
    Kin {
        w: b.omega_b_rad_s,
        wd: b.omega_dot_b_rad_s2,
        a_b: b.accel_b_m_s2,
        g_b: b.gravity_b_m_s2,
        ..Kin::default()
    }
}

/// Assemble, reduce and precompute.
fn build_model(
    rig: &RigParams,
    fx: &crate::FlexParams,
) -> Result<(Model, Vec<f64>, Reduced), PlantError> {
    let mut rotor = fx.rotor.clone();
    let planes: Vec<f64> = rig
        .planes_z_m()
        .into_iter()
        .chain(fx.unbalance.iter().map(|u| u.z_m))
        .collect();
    rotor.stations_z_m.extend(planes.iter().copied());
    let asm = rotor
        .assemble()
        .map_err(|e| err(&format!("flexible.rotor.{}", e.field), e.message))?;
    let node = |z: f64, what: &str| {
        asm.node_at(z)
            .ok_or_else(|| err(what, format!("no FE node at z = {z} m")))
    };
    let amb_nodes = [
        node(planes[0], "radial_amb[0].z_m")?,
        node(planes[1], "radial_amb[1].z_m")?,
    ];
    let sensor_nodes = [
        node(planes[2], "sensors.plane_z_m[0]")?,
        node(planes[3], "sensors.plane_z_m[1]")?,
    ];
    let tdb_nodes = [
        node(planes[4], "touchdown.z_m[0]")?,
        node(planes[5], "touchdown.z_m[1]")?,
    ];
    // Static correction where forces enter: the AMB, TDB and unbalance
    // planes.
    let mut inputs = vec![amb_nodes[0], amb_nodes[1], tdb_nodes[0], tdb_nodes[1]];
    let mut unb_nodes = Vec::new();
    for (k, u) in fx.unbalance.iter().enumerate() {
        let nd = node(u.z_m, &format!("flexible.unbalance[{k}].z_m"))?;
        unb_nodes.push(nd);
        inputs.push(nd);
    }
    inputs.sort_unstable();
    inputs.dedup();
    let red: PlaneModel = amb_rotor::reduce(
        &asm,
        &Reduction {
            max_freq_hz: fx.reduction_max_freq_hz,
            input_nodes: inputs,
        },
    )
    .map_err(|e| err("flexible.reduction_max_freq_hz", e.to_string()))?;
    let (model, hz) = model_from_reduced(
        rig,
        &asm,
        &red,
        amb_nodes,
        sensor_nodes,
        tdb_nodes,
        &unb_nodes,
        fx,
    );
    Ok((
        model,
        hz,
        Reduced {
            model: red,
            amb_nodes,
            sensor_nodes,
            node_z_m: asm.node_z_m.clone(),
        },
    ))
}

/// The reduced model the plant integrates, with the nodes of its planes
/// (for offline checks against the full model).
#[derive(Clone, Debug)]
pub struct Reduced {
    /// The single-plane modal model.
    pub model: PlaneModel,
    /// FE nodes of the AMB planes (AMB1, AMB2).
    pub amb_nodes: [usize; 2],
    /// FE nodes of the sensor planes.
    pub sensor_nodes: [usize; 2],
    /// Axial position of every FE node, m (index = node).
    pub node_z_m: Vec<f64>,
}

impl Reduced {
    /// Translation row (modal coordinates to displacement) at the FE node
    /// at `z_m` (within 1e-9 m), if there is one.
    pub fn translation_row_at(&self, z_m: f64) -> Option<Vec<f64>> {
        let node = self.node_z_m.iter().position(|z| (z - z_m).abs() <= 1e-9)?;
        Some(self.model.translation_row(node))
    }
}

#[allow(clippy::too_many_arguments)]
fn model_from_reduced(
    rig: &RigParams,
    asm: &amb_rotor::Assembled,
    red: &PlaneModel,
    amb_nodes: [usize; 2],
    sensor_nodes: [usize; 2],
    tdb_nodes: [usize; 2],
    unb_nodes: &[usize],
    fx: &crate::FlexParams,
) -> (Model, Vec<f64>) {
    let n = red.n();
    let h = rig.period_s() / rig.substeps as f64;
    let flat = |m: &nalgebra::DMatrix<f64>| {
        let mut v = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                v[i * n + j] = m[(i, j)];
            }
        }
        v
    };
    let vecd = |d: &nalgebra::DVector<f64>| d.iter().copied().collect::<Vec<f64>>();
    let e = Electrics::new(rig);
    let wa = 2.0 * PI * rig.amplifier.cutoff_hz;
    let ws = 2.0 * PI * rig.sensors.cutoff_hz;
    let contact = Contact::new(rig);
    // The contact step must resolve the stiffest contact on the reduced
    // model: the TDB node's modal flexibility sum(phi^2) is the inverse of
    // its effective mass in the basis (rigid modes and the local static
    // correction included).
    let meff = tdb_nodes
        .iter()
        .map(|&k| {
            let row = red.translation_row(k);
            1.0 / row.iter().map(|p| p * p).sum::<f64>()
        })
        .fold(asm.mass_kg, f64::min);
    let fine_substeps = contact.fine_substeps(h, meff);
    let fine_parts: Vec<u32> = (0..FINE_LEVELS).map(|k| fine_substeps << k).collect();
    let model = Model {
        n,
        coarse: StepConsts::new(red, wa, ws, &e, h),
        fine: fine_parts
            .iter()
            .map(|&p| StepConsts::new(red, wa, ws, &e, h / p as f64))
            .collect(),
        fine_parts,
        fine_substeps,
        tdb_mass_kg: meff,
        contact,
        geometric: [
            rig.radial_amb[0].geometric_coupling,
            rig.radial_amb[1].geometric_coupling,
        ],
        rm: flat(&red.rm),
        pm: flat(&red.pm),
        load_t: vecd(&red.load_translation),
        load_r: vecd(&red.load_rotation),
        load_p: vecd(&red.load_polar),
        amb_rows: amb_nodes.map(|k| red.translation_row(k)),
        sensor_rows: sensor_nodes.map(|k| red.translation_row(k)),
        tdb_rows: tdb_nodes.map(|k| red.translation_row(k)),
        unbalance: fx
            .unbalance
            .iter()
            .zip(unb_nodes)
            .map(|(u, &k)| {
                (
                    red.translation_row(k),
                    u.mass_eccentricity_kg_m,
                    u.phase_deg.to_radians(),
                )
            })
            .collect(),
        el: e,
        mass_kg: asm.mass_kg,
        com_z_m: asm.center_of_mass_z_m,
        springs: None,
        ip_kg_m2: asm.polar_inertia_kg_m2,
        free_spin: rig.spin_dynamics.is_free().then_some(rig.spin_dynamics),
        omega2: red.omega_rad_s.iter().map(|w| w * w).collect(),
        damping: red.damping_per_s.clone(),
    };
    let hz = red.omega_rad_s.iter().map(|w| w / (2.0 * PI)).collect();
    (model, hz)
}

impl PlantModel for FlexPlant {
    crate::plant::plant_model_common!();

    fn read_sensors(&self) -> [i16; AXES] {
        let sc: Scaling = self.rig.scaling;
        self.st.sens.map(|y| sc.displacement_to_counts(y))
    }

    fn step(&mut self, cmd: &CurrentCommand) {
        self.model
            .el
            .coil_refs_a(cmd, &self.rig.scaling, &mut self.refs_a);
        self.advance_period();
    }

    fn inject_non_finite(&mut self) {
        self.st.ex[0] = f64::NAN;
    }

    fn observe(&self) -> Observation {
        let (amb_force_n, _, _) = self.model.actuator_forces(&self.st, &self.st.cur);
        let mut cont = ContactOut::default();
        let spin_abs = self.kin_now().spin + self.base_now.omega_b_rad_s[2];
        self.model.contact_forces(&self.st, spin_abs, &mut cont);
        Observation {
            sensor_displacement_m: self.sensor_truth(&self.st),
            coil_current_a: self.st.cur,
            amb_force_n,
            gap_clamped: self.gap_clamped,
            tdb_normal_force_n: cont.normal_n,
        }
    }
}

impl FlexPlant {
    /// [`PlantModel::step`] without the interface's quantisation: advance
    /// one period with these coil current references, A (order of
    /// `CurrentCommand::coil_counts`; clamped to `0 ..= max_current_a`).
    /// For offline analyses of the continuous loop
    /// (`amb_control::Controller::step_m`); read the sensors with
    /// [`FlexPlant::sensor_filtered_m`].
    pub fn step_currents(&mut self, refs_a: &[f64; COILS]) {
        for (r, &a) in self.refs_a.iter_mut().zip(refs_a) {
            *r = a.max(0.0).min(self.model.el.max_current_a);
        }
        self.advance_period();
    }

    fn advance_period(&mut self) {
        let t0 = self.time_s();
        let t1 = (self.tick + 1) as f64 * self.period_s;
        self.base_next = self.base_at(t1);
        let b0 = kin_base(&self.base_now);
        let b1 = kin_base(&self.base_next);
        let moving = self.motion.is_some() || self.base_fn.is_some();
        let coupled = moving || self.model.free_spin.is_some() || !self.rig.spin.is_still();
        let ns = self.substeps;
        let h = self.model.coarse.h_s;
        for j in 0..ns {
            let sa = j as f64 / ns as f64;
            let sb = (j + 1) as f64 / ns as f64;
            // Resolve contact: the fine step while a TDB is (or may come)
            // within reach in this sub-step.
            let level = if self.model.contact_near(&self.st, h) {
                self.model.contact_level(&self.st, h)
            } else {
                None
            };
            let parts = level.map_or(1, |k| self.model.fine_parts[k]);
            for q in 0..parts {
                let coupling = if coupled {
                    Coupling::Compute
                } else {
                    Coupling::Off
                };
                let fa = sa + (sb - sa) * q as f64 / parts as f64;
                let fb = if q + 1 == parts {
                    sb
                } else {
                    sa + (sb - sa) * (q + 1) as f64 / parts as f64
                };
                self.substep(level, t0, t1, fa, fb, &b0, &b1, coupling);
            }
        }
        self.base_now = self.base_next;
        self.tick += 1;
    }
}
