//! The nonlinear AMB force law of one actuator axis (seed 000, eq. 2).
//!
//! ```text
//! f = 1/4 mu0 A N^2 cos(a0) [ (i+ / (C0 - s cos a0))^2 - (i- / (C0 + s cos a0))^2 ]
//! ```
//!
//! with the actual coil currents `i+` (the coil pulling towards `+s`) and
//! `i-`, the rotor displacement `s` along the axis at the actuator plane,
//! nominal gap `C0`, pole area `A`, turns `N`, pole angle `a0` (22.5 deg for
//! an 8-pole radial AMB, 0 for a thrust magnet). In the differential driving
//! mode `i+- = i0 +- ic`, which is the seed's form.
//!
//! Linearised at `s = 0, ic = 0` (physics.md section 4):
//! `ki = mu0 A N^2 i0 cos(a0) / C0^2`, `ks = mu0 A N^2 i0^2 cos^2(a0) / C0^3`,
//! and `f ~ ki ic + ks s`: the magnet is destabilising (`ks > 0` pushes away
//! from the centre).
//!
//! Gap guard: each gap `C0 -+ s cos a0` is clamped at
//! `MIN_GAP_FRACTION * C0` (see [`crate::MIN_GAP_FRACTION`]); the caller is
//! told how many were clamped. The force stays finite for any finite input.

use crate::{MIN_GAP_FRACTION, MU0_H_PER_M};

/// Constants of one magnet axis (a pair of opposing coils).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagnetAxis {
    /// `1/4 mu0 A N^2 cos(a0)`, N m^2 / A^2.
    pub k_n_m2_per_a2: f64,
    /// Nominal gap `C0`, m.
    pub air_gap_m: f64,
    /// `cos(a0)`.
    pub cos_alpha0: f64,
    /// `sin(a0)`.
    pub sin_alpha0: f64,
    /// Gap floor, m.
    pub min_gap_m: f64,
}

impl MagnetAxis {
    /// From the geometry: nominal gap (m), pole area (m^2), turns per coil,
    /// pole angle (deg).
    pub fn new(
        air_gap_m: f64,
        pole_area_m2: f64,
        turns_per_coil: u32,
        pole_angle_deg: f64,
    ) -> Self {
        let n = turns_per_coil as f64;
        let cos_alpha0 = pole_angle_deg.to_radians().cos();
        Self {
            k_n_m2_per_a2: 0.25 * MU0_H_PER_M * pole_area_m2 * n * n * cos_alpha0,
            air_gap_m,
            cos_alpha0,
            sin_alpha0: pole_angle_deg.to_radians().sin(),
            min_gap_m: MIN_GAP_FRACTION * air_gap_m,
        }
    }

    /// Geometric coupling (seed 001): the force along and across the axis,
    /// N, and the number of clamped gaps (0..=4), with each of the four
    /// poles of the two coils pulling along its own axis through its own
    /// gap. A coil's poles sit at `+-a0` from its magnet axis; a pole at
    /// angle `th` from the axis (`+-a0` for the `+` coil, `pi -+ a0` for
    /// the `-` coil) has the gap `C0 - (s cos th + t sin th)` for the
    /// displacement `s` along and `t` across the axis, and pulls with
    /// `1/8 mu0 A N^2 (i / gap)^2` along `(cos th, sin th)`. At `t = 0`
    /// this is exactly [`MagnetAxis::force_n`] with zero cross force; off
    /// the axis each pole pair's gaps differ and the magnet pushes across
    /// too (a cross stiffness of `ks tan^2(a0)` per magnet at the centre:
    /// the radial negative stiffness grows by `1/cos^2(a0)`, 17 % at
    /// 22.5 deg).
    #[inline]
    pub fn force_per_pole_n(
        &self,
        s_m: f64,
        t_m: f64,
        i_plus_a: f64,
        i_minus_a: f64,
    ) -> (f64, f64, u32) {
        // Per pole: 1/8 mu0 A N^2 = k / (2 cos a0).
        let kp = 0.5 * self.k_n_m2_per_a2 / self.cos_alpha0;
        let (c, sn) = (self.cos_alpha0, self.sin_alpha0);
        let mut clamped = 0;
        let mut gap = |g: f64| {
            if g.is_nan() || g < self.min_gap_m {
                clamped += 1;
                self.min_gap_m
            } else {
                g
            }
        };
        let (sc, ts) = (s_m * c, t_m * sn);
        // + coil: poles at +a0 and -a0.
        let ga = gap(self.air_gap_m - sc - ts);
        let gb = gap(self.air_gap_m - sc + ts);
        // - coil: poles at pi - a0 and pi + a0.
        let gc = gap(self.air_gap_m + sc - ts);
        let gd = gap(self.air_gap_m + sc + ts);
        let sq = |i: f64, g: f64| {
            let r = i / g;
            kp * r * r
        };
        let (fa, fb) = (sq(i_plus_a, ga), sq(i_plus_a, gb));
        let (fc, fd) = (sq(i_minus_a, gc), sq(i_minus_a, gd));
        (c * (fa + fb - fc - fd), sn * (fa - fb + fc - fd), clamped)
    }

    /// Net force along the axis, N, and the number of gaps (0..=2) that hit
    /// the floor.
    #[inline]
    pub fn force_n(&self, s_m: f64, i_plus_a: f64, i_minus_a: f64) -> (f64, u32) {
        let d = s_m * self.cos_alpha0;
        let mut clamped = 0;
        let mut g_plus = self.air_gap_m - d;
        if g_plus.is_nan() || g_plus < self.min_gap_m {
            g_plus = self.min_gap_m;
            clamped += 1;
        }
        let mut g_minus = self.air_gap_m + d;
        if g_minus.is_nan() || g_minus < self.min_gap_m {
            g_minus = self.min_gap_m;
            clamped += 1;
        }
        let a = i_plus_a / g_plus;
        let b = i_minus_a / g_minus;
        (self.k_n_m2_per_a2 * (a * a - b * b), clamped)
    }

    /// Force/current factor `ki` at bias `i0` (closed form), N/A.
    pub fn ki_n_per_a(&self, bias_a: f64) -> f64 {
        4.0 * self.k_n_m2_per_a2 * bias_a / (self.air_gap_m * self.air_gap_m)
    }

    /// Negative stiffness `ks` at bias `i0` (closed form, positive number =
    /// destabilising), N/m.
    pub fn ks_n_per_m(&self, bias_a: f64) -> f64 {
        4.0 * self.k_n_m2_per_a2 * bias_a * bias_a * self.cos_alpha0
            / (self.air_gap_m * self.air_gap_m * self.air_gap_m)
    }
}

/// The actuators' and sensors' geometry, the coils' electrical constants
/// and the amplifiers' supply and limit of a rig, as both plants use them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Electrics {
    /// Magnet axes, order x1 y1 x2 y2 z.
    pub(crate) magnets: [MagnetAxis; amb_signals::AXES],
    /// Unit vector (cos, sin) of each radial magnet axis, order x1 y1 x2 y2.
    pub(crate) amb_dir: [(f64, f64); 4],
    /// Unit vectors of the sensor axes "x" and "y".
    pub(crate) sensor_dir: [(f64, f64); 2],
    /// Amplifier supply voltage, V.
    pub(crate) supply_v: f64,
    /// Amplifier current limit, A.
    pub(crate) max_current_a: f64,
    /// Coil resistance, ohm, order of the coils.
    pub(crate) coil_r_ohm: [f64; amb_signals::COILS],
    /// Inverse coil inductance, 1/H.
    pub(crate) coil_inv_l_per_h: [f64; amb_signals::COILS],
}

impl Electrics {
    pub(crate) fn new(rig: &crate::RigParams) -> Self {
        let magnet = |a: &crate::RadialAmbParams| {
            MagnetAxis::new(
                a.air_gap_m,
                a.pole_area_m2,
                a.turns_per_coil,
                a.pole_angle_deg,
            )
        };
        let (m1, m2) = (magnet(&rig.radial_amb[0]), magnet(&rig.radial_amb[1]));
        let ax = &rig.axial_amb;
        let mz = MagnetAxis::new(ax.air_gap_m, ax.pole_area_m2, ax.turns_per_coil, 0.0);
        let dir = |deg: f64| {
            let t = deg.to_radians();
            [(t.cos(), t.sin()), (-t.sin(), t.cos())]
        };
        let d1 = dir(rig.radial_amb[0].axis_angle_deg);
        let d2 = dir(rig.radial_amb[1].axis_angle_deg);
        let mut coil_r_ohm = [0.0; amb_signals::COILS];
        let mut coil_inv_l_per_h = [0.0; amb_signals::COILS];
        for k in 0..amb_signals::COILS {
            let (r, l) = match k / 4 {
                0 => (
                    rig.radial_amb[0].coil_resistance_ohm,
                    rig.radial_amb[0].coil_inductance_h,
                ),
                1 => (
                    rig.radial_amb[1].coil_resistance_ohm,
                    rig.radial_amb[1].coil_inductance_h,
                ),
                _ => (ax.coil_resistance_ohm, ax.coil_inductance_h),
            };
            coil_r_ohm[k] = r;
            coil_inv_l_per_h[k] = 1.0 / l;
        }
        Self {
            magnets: [m1, m1, m2, m2, mz],
            amb_dir: [d1[0], d1[1], d2[0], d2[1]],
            sensor_dir: dir(rig.sensors.axis_angle_deg),
            supply_v: rig.amplifier.supply_voltage_v,
            max_current_a: rig.amplifier.max_current_a,
            coil_r_ohm,
            coil_inv_l_per_h,
        }
    }

    /// Displacement `(x, y)` at radial magnet axis `m`'s AMB plane (base
    /// axes) along that axis (x1 y1 x2 y2).
    #[inline]
    pub(crate) fn along(&self, m: usize, x: f64, y: f64) -> f64 {
        let (c, s) = self.amb_dir[m];
        x * c + y * s
    }

    /// Force of radial magnet axis `m` (x1 y1 x2 y2) with the rotor at
    /// `(x, y)` in its AMB plane (base axes) and the coil currents
    /// `currents` (order of the coils): along the axis, across it (with
    /// the geometric coupling, else 0), N; and the clamped gaps.
    #[inline]
    pub(crate) fn radial_force(
        &self,
        m: usize,
        x: f64,
        y: f64,
        geometric: bool,
        currents: &[f64],
    ) -> (f64, f64, u32) {
        let along = self.along(m, x, y);
        let (i_plus, i_minus) = (currents[2 * m], currents[2 * m + 1]);
        if geometric {
            let (c, s) = self.amb_dir[m];
            let across = -x * s + y * c;
            self.magnets[m].force_per_pole_n(along, across, i_plus, i_minus)
        } else {
            let (f, n) = self.magnets[m].force_n(along, i_plus, i_minus);
            (f, 0.0, n)
        }
    }

    /// The radial forces along and across the magnet axes (x1 y1 x2 y2,
    /// as [`Self::radial_force`] gives them) as base-axis forces at the two
    /// AMB planes: `(fx, fy)`, N.
    #[inline]
    pub(crate) fn plane_forces(
        &self,
        along: &[f64; amb_signals::AXES],
        across: &[f64; 4],
    ) -> ([f64; 2], [f64; 2]) {
        let mut fx = [0.0; 2];
        let mut fy = [0.0; 2];
        for j in 0..2 {
            for k in 0..2 {
                let m = 2 * j + k;
                let (c, s) = self.amb_dir[m];
                fx[j] += along[m] * c - across[m] * s;
                fy[j] += along[m] * s + across[m] * c;
            }
        }
        (fx, fy)
    }

    /// The coil current references `cmd` asks for, A: its counts through
    /// `scaling`, clamped to the amplifier's limit; zero without ENABLE.
    #[inline]
    pub(crate) fn coil_refs_a(
        &self,
        cmd: &amb_signals::CurrentCommand,
        scaling: &amb_signals::Scaling,
        refs_a: &mut [f64; amb_signals::COILS],
    ) {
        let enabled = cmd.flags & amb_signals::command_flags::ENABLE != 0;
        for (r, &counts) in refs_a.iter_mut().zip(&cmd.coil_counts) {
            *r = if enabled {
                scaling.counts_to_current_a(counts).min(self.max_current_a)
            } else {
                0.0
            };
        }
    }
}
