//! Touchdown (auxiliary) bearing contact (physics.md section 5), shared by
//! both plants.
//!
//! # Radial contact at one TDB
//!
//! With the rotor's translation `(x, y)` and velocity `(x', y')` at the TDB
//! plane (base axes), the radial clearance `g1`, the rotor's journal radius
//! `R_r`, its absolute spin `Ws` (relative spin plus base yaw rate) and the
//! inner race's speed `w_i` (radius `R_i = R_r + g1`):
//!
//! ```text
//! e = |(x, y)|,  delta = e - g1,  n = (x, y) / e,  t = (-n_y, n_x)
//! delta' = n . (x', y')
//! Fn = max(0, k_a delta + c_a delta')                  for delta > 0, else 0
//! v_s = R_r Ws + (x y' - y x') / e - R_i w_i          slip of the rotor surface on the race
//! Ft = mu Fn tanh(v_s / v_eps)                         regularised Coulomb
//! F_rotor = -Fn n - Ft t                               friction opposes the slip
//! J_i w_i' = Ft R_i - c_r w_i                          inner race spun up by the friction
//! ```
//!
//! The friction torque on the rotor's spin, `-Ft R_r`, decelerates a free
//! spin ([`crate::spin`]); a prescribed spin holds its speed profile
//! whatever the torque ([`crate::SpinProfile`]). The `max(0, ..)` keeps the dashpot from pulling
//! the rotor back into the race as it leaves (no sticking tension).
//!
//! Damping from a coefficient of restitution `r`: the linear spring-dashpot
//! with the rotor's rigid-body effective mass at the TDB plane, `m_eff =
//! 1 / (1/m + l^2/I_d)` (`l` the lever from the centre of mass), gets
//! `zeta = -ln r / sqrt(pi^2 + ln^2 r)` and `c_a = 2 zeta sqrt(k_a m_eff)`.
//! (The `max(0, ..)` makes the realised restitution slightly higher than
//! `r` for `r` below about 0.5.)
//!
//! # Axial contact
//!
//! The same law on `|z| - g_z` with the axial clearance and stiffness, the
//! rotor mass and the same restitution; no friction.
//!
//! # Resolution
//!
//! The contact period `2 pi sqrt(m_eff / k_a)` must be resolved by the
//! integrator: each plant sub-steps by [`Contact::fine_substeps`] while a
//! TDB is in contact or within reach of the clearance in the coming
//! sub-step, so a contact spans at least [`STEPS_PER_CONTACT_PERIOD`]
//! integration steps.

use crate::{PlantError, RigParams};
use std::f64::consts::PI;

/// Integration steps per contact period the plants keep while in contact.
pub const STEPS_PER_CONTACT_PERIOD: f64 = 40.0;

/// The contact law's parameters at one rig (both radial TDBs alike).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Radial contact stiffness `k_a` of each TDB (race, balls and their
    /// mount in series), N/m; 1e4..=1e10.
    pub stiffness_n_per_m: f64,
    /// Axial contact stiffness, N/m; 1e4..=1e10.
    pub axial_stiffness_n_per_m: f64,
    /// Coefficient of restitution of an impact, 0.05..=1 (1: undamped).
    pub restitution: f64,
    /// Coulomb friction coefficient `mu` rotor/race, 0..=1.
    pub friction_coefficient: f64,
    /// Slip speed `v_eps` of the friction's tanh regularisation, m/s;
    /// 1e-5..=10 (friction reaches 76 % of `mu Fn` at this slip).
    pub slip_regularisation_m_s: f64,
    /// Radius of the rotor's journal at the TDBs `R_r`, m; 1e-3..=1.
    pub journal_radius_m: f64,
    /// Polar inertia of each inner race `J_i`, kg m^2; 0..=10. 0: the race
    /// is not modelled as free to spin (it stays at rest: full slip).
    pub race_inertia_kg_m2: f64,
    /// Viscous drag of each inner race's bearing `c_r`, N m s/rad;
    /// 0..=100.
    pub race_drag_n_m_s: f64,
    /// Heat capacity of each TDB's lumped race (race, balls, the part of
    /// the housing that warms with them) `C_th`, J/K; 0.1..=1e6.
    pub race_heat_capacity_j_per_k: f64,
    /// Thermal conductance from the race to the housing `G_th`, W/K;
    /// 0..=1e4.
    pub race_conductance_w_per_k: f64,
    /// Housing (ambient) temperature `T_h`, deg C; -100..=500: the races
    /// start at it.
    pub housing_temperature_c: f64,
}

impl ContactParams {
    /// A typical ball-bearing TDB in a stiff mount: `k_a` 1e8 N/m, axial
    /// 1e8 N/m, restitution 0.6, `mu` 0.2, `v_eps` 0.01 m/s, a race of
    /// 2e-6 kg m^2 with 1e-5 N m s/rad drag on a journal of radius
    /// `journal_radius_m`.
    pub fn typical(journal_radius_m: f64) -> Self {
        Self {
            stiffness_n_per_m: 1e8,
            axial_stiffness_n_per_m: 1e8,
            restitution: 0.6,
            friction_coefficient: 0.2,
            slip_regularisation_m_s: 0.01,
            journal_radius_m,
            race_inertia_kg_m2: 2e-6,
            race_drag_n_m_s: 1e-5,
            race_heat_capacity_j_per_k: 50.0,
            race_conductance_w_per_k: 0.5,
            housing_temperature_c: 20.0,
        }
    }

    /// Check every field against its range; `prefix` names the table
    /// (e.g. `touchdown.contact`).
    pub fn validate(&self, prefix: &str) -> Result<(), PlantError> {
        let checks = [
            ("stiffness_n_per_m", self.stiffness_n_per_m, 1e4, 1e10),
            (
                "axial_stiffness_n_per_m",
                self.axial_stiffness_n_per_m,
                1e4,
                1e10,
            ),
            ("restitution", self.restitution, 0.05, 1.0),
            ("friction_coefficient", self.friction_coefficient, 0.0, 1.0),
            (
                "slip_regularisation_m_s",
                self.slip_regularisation_m_s,
                1e-5,
                10.0,
            ),
            ("journal_radius_m", self.journal_radius_m, 1e-3, 1.0),
            ("race_inertia_kg_m2", self.race_inertia_kg_m2, 0.0, 10.0),
            ("race_drag_n_m_s", self.race_drag_n_m_s, 0.0, 100.0),
            (
                "race_heat_capacity_j_per_k",
                self.race_heat_capacity_j_per_k,
                0.1,
                1e6,
            ),
            (
                "race_conductance_w_per_k",
                self.race_conductance_w_per_k,
                0.0,
                1e4,
            ),
            (
                "housing_temperature_c",
                self.housing_temperature_c,
                -100.0,
                500.0,
            ),
        ];
        for (name, value, min, max) in checks {
            if !(value.is_finite() && value >= min && value <= max) {
                return Err(PlantError::OutOfRange {
                    field: format!("{prefix}.{name}"),
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

/// Damping ratio of a linear spring-dashpot impact with restitution `r`.
pub fn damping_ratio_from_restitution(r: f64) -> f64 {
    if r >= 1.0 {
        return 0.0;
    }
    let l = r.ln();
    -l / (PI * PI + l * l).sqrt()
}

/// What one radial contact does at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RadialContact {
    /// Force on the rotor, base axes, N.
    pub force_n: [f64; 2],
    /// Normal force `Fn`, N (>= 0).
    pub normal_n: f64,
    /// Penetration `e - g1`, m (<= 0 when clear).
    pub penetration_m: f64,
    /// Race acceleration `w_i'`, rad/s^2.
    pub race_accel_rad_s2: f64,
    /// Friction torque on the rotor's spin, N m.
    pub spin_torque_n_m: f64,
    /// Power the friction dissipates, `Ft v_s`, W (>= 0).
    pub friction_power_w: f64,
    /// Power the contact's dashpot dissipates, W (>= 0): the normal
    /// force's work beyond the spring's, `(Fn - k_a delta) delta'`.
    pub damping_power_w: f64,
    /// Power the race's bearing drag dissipates, `c_r w_i^2`, W.
    pub race_drag_power_w: f64,
}

/// The contact law with the rig's constants (radial TDB1, TDB2 and the
/// axial stop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Parameters.
    pub p: ContactParams,
    /// Radial clearance `g1`, m.
    pub clearance_m: f64,
    /// Axial clearance, m.
    pub axial_clearance_m: f64,
    /// Radial dashpot of each TDB, N s/m.
    pub damping_n_s_per_m: [f64; 2],
    /// Axial dashpot, N s/m.
    pub axial_damping_n_s_per_m: f64,
    /// Rigid-body effective mass at each TDB plane, kg.
    pub effective_mass_kg: [f64; 2],
    /// Race radius `R_i = R_r + g1`, m.
    pub race_radius_m: f64,
}

impl Contact {
    /// From the rig (its rigid-body mass properties give `m_eff`).
    pub fn new(rig: &RigParams) -> Self {
        let p = rig.touchdown.contact;
        let ro = &rig.rotor;
        let zeta = damping_ratio_from_restitution(p.restitution);
        let meff = rig.touchdown.z_m.map(|z| {
            let l = z - ro.center_of_mass_z_m;
            1.0 / (1.0 / ro.mass_kg + l * l / ro.transverse_inertia_kg_m2)
        });
        Self {
            p,
            clearance_m: rig.touchdown.radial_clearance_m,
            axial_clearance_m: rig.touchdown.axial_clearance_m,
            damping_n_s_per_m: meff.map(|m| 2.0 * zeta * (p.stiffness_n_per_m * m).sqrt()),
            axial_damping_n_s_per_m: 2.0 * zeta * (p.axial_stiffness_n_per_m * ro.mass_kg).sqrt(),
            effective_mass_kg: meff,
            race_radius_m: p.journal_radius_m + rig.touchdown.radial_clearance_m,
        }
    }

    /// Radial contact at TDB `j` (0 or 1).
    #[inline]
    pub fn radial(
        &self,
        j: usize,
        pos_m: [f64; 2],
        vel_m_s: [f64; 2],
        spin_abs_rad_s: f64,
        race_rad_s: f64,
    ) -> RadialContact {
        let [x, y] = pos_m;
        let e = (x * x + y * y).sqrt();
        let delta = e - self.clearance_m;
        let p = &self.p;
        let race_drag = if p.race_inertia_kg_m2 > 0.0 {
            -p.race_drag_n_m_s * race_rad_s / p.race_inertia_kg_m2
        } else {
            0.0
        };
        let race_drag_power_w = p.race_drag_n_m_s * race_rad_s * race_rad_s;
        if delta <= 0.0 || !delta.is_finite() {
            return RadialContact {
                penetration_m: delta,
                race_accel_rad_s2: race_drag,
                race_drag_power_w,
                ..RadialContact::default()
            };
        }
        let (nx, ny) = (x / e, y / e);
        let [vx, vy] = vel_m_s;
        let delta_rate = nx * vx + ny * vy;
        let normal =
            (p.stiffness_n_per_m * delta + self.damping_n_s_per_m[j] * delta_rate).max(0.0);
        let slip = p.journal_radius_m * spin_abs_rad_s + (x * vy - y * vx) / e
            - self.race_radius_m * race_rad_s;
        let ft = p.friction_coefficient * normal * (slip / p.slip_regularisation_m_s).tanh();
        let (tx, ty) = (-ny, nx);
        RadialContact {
            force_n: [-normal * nx - ft * tx, -normal * ny - ft * ty],
            normal_n: normal,
            penetration_m: delta,
            race_accel_rad_s2: if p.race_inertia_kg_m2 > 0.0 {
                ft * self.race_radius_m / p.race_inertia_kg_m2 + race_drag
            } else {
                0.0
            },
            spin_torque_n_m: -ft * p.journal_radius_m,
            friction_power_w: ft * slip,
            damping_power_w: (normal - p.stiffness_n_per_m * delta) * delta_rate,
            race_drag_power_w,
        }
    }

    /// The radial contact spring's energy at penetration `delta_m`,
    /// `k_a delta^2 / 2` (0 when clear), J.
    #[inline]
    pub fn radial_potential_j(&self, delta_m: f64) -> f64 {
        let d = delta_m.max(0.0);
        0.5 * self.p.stiffness_n_per_m * d * d
    }

    /// The axial stop at `z_m` moving at `vz_m_s`: its spring's energy, J,
    /// and the power its dashpot dissipates, W (both 0 when clear).
    #[inline]
    pub fn axial_energy(&self, z_m: f64, vz_m_s: f64) -> (f64, f64) {
        let delta = z_m.abs() - self.axial_clearance_m;
        if delta <= 0.0 || !delta.is_finite() {
            return (0.0, 0.0);
        }
        let k = self.p.axial_stiffness_n_per_m;
        let rate = z_m.signum() * vz_m_s;
        let normal = (k * delta + self.axial_damping_n_s_per_m * rate).max(0.0);
        (0.5 * k * delta * delta, (normal - k * delta) * rate)
    }

    /// Axial contact: force on the rotor along z, N, and penetration, m.
    #[inline]
    pub fn axial(&self, z_m: f64, vz_m_s: f64) -> (f64, f64) {
        let delta = z_m.abs() - self.axial_clearance_m;
        if delta <= 0.0 || !delta.is_finite() {
            return (0.0, delta);
        }
        let s = z_m.signum();
        let normal = (self.p.axial_stiffness_n_per_m * delta
            + self.axial_damping_n_s_per_m * s * vz_m_s)
            .max(0.0);
        (-s * normal, delta)
    }

    /// Fine sub-steps per integrator step of `h_s` seconds that give at
    /// least [`STEPS_PER_CONTACT_PERIOD`] steps per contact period for a
    /// mass of `mass_kg` on the stiffer of the radial and axial contacts
    /// (1 when `h_s` already does).
    pub fn fine_substeps(&self, h_s: f64, mass_kg: f64) -> u32 {
        let k = self.p.stiffness_n_per_m.max(self.p.axial_stiffness_n_per_m);
        let period = 2.0 * PI * (mass_kg / k).sqrt();
        ((STEPS_PER_CONTACT_PERIOD * h_s / period).ceil() as u32).max(1)
    }

    /// Integration steps per step of `h_s` that keep the regularised
    /// friction's damping `mu Fn / v_eps` on a mass `mass_kg` within the
    /// explicit integrators' comfort: `(mu Fn / v_eps) h / m <= 0.5`.
    pub fn friction_parts(&self, h_s: f64, mass_kg: f64, normal_n: f64) -> u32 {
        let c = self.p.friction_coefficient * normal_n / self.p.slip_regularisation_m_s;
        let z = c * h_s / mass_kg;
        if z.is_finite() {
            ((z / 0.5).ceil() as u32).max(1)
        } else {
            u32::MAX
        }
    }

    /// Integration steps per step of `h_s` while in reach of a TDB: enough
    /// for the contact period ([`Contact::fine_substeps`]) and for the
    /// friction's damping at the normal force `normal_n`
    /// ([`Contact::friction_parts`]) on a mass of `mass_kg` and, with
    /// `resolve_race`, on the race's mass at the contact `J_i / R_i^2`.
    /// Both plants choose their contact step by this; a free spin resolves
    /// the race (the energy ledger needs it: unresolved, a drop at `mu` 0.5
    /// misses its balance by 2e-3), a prescribed spin keeps the step (and
    /// the bits) it had before the spin could be a state.
    pub fn steps_needed(&self, h_s: f64, mass_kg: f64, normal_n: f64, resolve_race: bool) -> u32 {
        // The friction acts on the race too, whose mass at the contact
        // `J_i / R_i^2` is often the smaller (grams against kilograms).
        let j = self.p.race_inertia_kg_m2;
        let friction_mass_kg = if resolve_race && j > 0.0 {
            mass_kg.min(j / (self.race_radius_m * self.race_radius_m))
        } else {
            mass_kg
        };
        self.fine_substeps(h_s, mass_kg)
            .max(self.friction_parts(h_s, friction_mass_kg, normal_n))
    }

    /// Whether the rotor at `pos_m` moving at `vel_m_s` may reach the
    /// radial clearance within `h_s` (with a 2x margin on the travel).
    #[inline]
    pub fn radial_near(&self, pos_m: [f64; 2], vel_m_s: [f64; 2], h_s: f64) -> bool {
        let e = (pos_m[0] * pos_m[0] + pos_m[1] * pos_m[1]).sqrt();
        let v = (vel_m_s[0] * vel_m_s[0] + vel_m_s[1] * vel_m_s[1]).sqrt();
        e + 2.0 * v * h_s >= self.clearance_m || !e.is_finite()
    }

    /// Whether the axial stop may be reached within `h_s`.
    #[inline]
    pub fn axial_near(&self, z_m: f64, vz_m_s: f64, h_s: f64) -> bool {
        z_m.abs() + 2.0 * vz_m_s.abs() * h_s >= self.axial_clearance_m || !z_m.is_finite()
    }
}

/// Touchdown statistics of a run so far (updated once per plant step from
/// the state at the step's end and the largest values seen inside it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TouchdownStats {
    /// Contact events: transitions from clear to contact, per TDB
    /// (TDB1, TDB2, axial stop), counted per integration step.
    pub contacts: [u64; 3],
    /// Whether each is in contact now.
    pub in_contact: [bool; 3],
    /// Largest penetration past the clearance seen, m, per TDB (0 if none).
    pub max_penetration_m: [f64; 3],
    /// Largest normal contact force seen, N, per TDB.
    pub max_normal_force_n: [f64; 3],
    /// Plant time of the first contact, s (negative: none yet).
    pub first_contact_s: f64,
    /// Plant time of the last integration step in contact, s (negative:
    /// none yet).
    pub last_contact_s: f64,
    /// Integration time spent in contact (any TDB), s.
    pub contact_time_s: f64,
    /// Inner race speeds now, rad/s (TDB1, TDB2).
    pub race_speed_rad_s: [f64; 2],
    /// Integration steps taken with the fine contact step.
    pub fine_steps: u64,
}

impl TouchdownStats {
    /// Fresh statistics (no contact yet).
    pub fn new() -> Self {
        Self {
            first_contact_s: -1.0,
            last_contact_s: -1.0,
            ..Self::default()
        }
    }

    /// Fresh statistics that keep the races' speeds, rad/s (a drop test's
    /// trip starts them afresh).
    pub fn restarted(race_speed_rad_s: [f64; 2]) -> Self {
        Self {
            race_speed_rad_s,
            ..Self::new()
        }
    }

    /// Total contact events over all TDBs.
    pub fn total_contacts(&self) -> u64 {
        self.contacts.iter().sum()
    }

    /// Record one integration step ending at `t_s` lasting `h_s` with the
    /// normal forces and penetrations at its end.
    #[inline]
    pub(crate) fn record(
        &mut self,
        t_s: f64,
        h_s: f64,
        normal_n: [f64; 3],
        penetration_m: [f64; 3],
    ) {
        let mut any = false;
        for k in 0..3 {
            let touching = penetration_m[k] > 0.0;
            if touching && !self.in_contact[k] {
                self.contacts[k] += 1;
            }
            self.in_contact[k] = touching;
            if touching {
                any = true;
                self.max_penetration_m[k] = self.max_penetration_m[k].max(penetration_m[k]);
                self.max_normal_force_n[k] = self.max_normal_force_n[k].max(normal_n[k]);
            }
        }
        if any {
            if self.first_contact_s < 0.0 {
                self.first_contact_s = t_s;
            }
            self.last_contact_s = t_s;
            self.contact_time_s += h_s;
        }
    }
}
