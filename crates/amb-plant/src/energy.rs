//! Where the energy of a run goes (issue "drop tests"): the energy the
//! rotor and the races store, the work done on them and the energy the
//! contacts, the drag and the structure dissipate, per touchdown bearing.
//!
//! A plant whose spin is a state ([`crate::spin`]) integrates every power
//! below with the same scheme and sub-steps as its state, so the balance
//!
//! ```text
//! E(t) - E(0) = W_drive + W_amb + W_loads + W_unbalance + W_coupling
//!             - D_spin_drag - D_structure - sum_j (D_damping_j + D_friction_j + D_race_drag_j)
//! ```
//!
//! closes to the integrator's accuracy ([`EnergyBalance::residual_j`]).
//! `E` is the rotor's kinetic energy (translation and tilt of every slice,
//! axial motion, spin), its strain energy, the races' kinetic energy and
//! the contact springs' energy. The loads are gravity and, on a moving
//! base, the inertial loads of the base's motion; the unbalance's forcing
//! is an applied load of the model (its reaction on the spin is not
//! modelled), so its work is an input; the coupling is the linear model's
//! spin-tilt term `W' Pm` and the base-motion coupling (zero on a still base
//! at constant speed, as the gyroscopic term does no work).

/// The integrated work and dissipation since the plant was built, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyLedger {
    /// Work of the spin drive's torque.
    pub drive_work_j: f64,
    /// Work of the magnetic bearings' forces (radial and axial).
    pub amb_work_j: f64,
    /// Work of gravity and the base motion's inertial loads.
    pub loads_work_j: f64,
    /// Work of the unbalance forcing.
    pub unbalance_work_j: f64,
    /// Work of the linear model's coupling terms (spin-tilt `W' Pm`, base
    /// motion).
    pub coupling_work_j: f64,
    /// Dissipated by the spin's drag (viscous and windage).
    pub spin_drag_j: f64,
    /// Dissipated by the rotor's structural (modal) damping.
    pub structure_j: f64,
    /// Dissipated by the contact dashpots: TDB1, TDB2, the axial stop.
    pub contact_damping_j: [f64; 3],
    /// Dissipated by friction at TDB1, TDB2 (the heat the races take).
    pub friction_j: [f64; 2],
    /// Dissipated by the races' own bearing drag, TDB1, TDB2.
    pub race_drag_j: [f64; 2],
}

impl EnergyLedger {
    /// The work done on the rotor and races, J.
    pub fn work_in_j(&self) -> f64 {
        self.drive_work_j
            + self.amb_work_j
            + self.loads_work_j
            + self.unbalance_work_j
            + self.coupling_work_j
    }

    /// Everything dissipated, J.
    pub fn dissipated_j(&self) -> f64 {
        self.spin_drag_j
            + self.structure_j
            + self.contact_damping_j.iter().sum::<f64>()
            + self.friction_j.iter().sum::<f64>()
            + self.race_drag_j.iter().sum::<f64>()
    }

    /// Dissipated at touchdown bearing `j` (0, 1): its dashpot, its
    /// friction and its race's drag, J.
    pub fn tdb_dissipated_j(&self, j: usize) -> f64 {
        self.contact_damping_j[j] + self.friction_j[j] + self.race_drag_j[j]
    }
}

/// The energy stored at one instant, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StoredEnergy {
    /// Kinetic energy of the rotor's lateral motion (translation and tilt
    /// of every slice) and axial motion.
    pub rotor_kinetic_j: f64,
    /// Kinetic energy of the spin, `Ip W^2 / 2`.
    pub spin_kinetic_j: f64,
    /// The rotor's strain energy (0 for a rigid rotor).
    pub strain_j: f64,
    /// Kinetic energy of the races, TDB1, TDB2.
    pub race_kinetic_j: [f64; 2],
    /// Energy in the contact springs: TDB1, TDB2, the axial stop.
    pub contact_spring_j: [f64; 3],
}

impl StoredEnergy {
    /// All of it, J.
    pub fn total_j(&self) -> f64 {
        self.rotor_kinetic_j
            + self.spin_kinetic_j
            + self.strain_j
            + self.race_kinetic_j.iter().sum::<f64>()
            + self.contact_spring_j.iter().sum::<f64>()
    }
}

/// The balance of a run: what was stored at the start, what is stored now,
/// and the ledger in between.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyBalance {
    /// Stored when the plant was built.
    pub start: StoredEnergy,
    /// Stored now.
    pub now: StoredEnergy,
    /// Work and dissipation in between.
    pub ledger: EnergyLedger,
}

impl EnergyBalance {
    /// What the balance leaves unexplained, J: `E(t) - E(0) - (work in -
    /// dissipated)`. The integrator's error, nothing else.
    pub fn residual_j(&self) -> f64 {
        self.now.total_j()
            - self.start.total_j()
            - (self.ledger.work_in_j() - self.ledger.dissipated_j())
    }

    /// The energy that went through the run, J: the larger of the stored
    /// energy at the start plus the work in, and the dissipated energy
    /// (the scale of [`EnergyBalance::relative_residual`]).
    pub fn throughput_j(&self) -> f64 {
        (self.start.total_j() + self.ledger.work_in_j().abs()).max(self.ledger.dissipated_j())
    }

    /// `|residual| / throughput` (0 when nothing went through).
    pub fn relative_residual(&self) -> f64 {
        let t = self.throughput_j();
        if t > 0.0 {
            self.residual_j().abs() / t
        } else {
            0.0
        }
    }
}

/// Indices of the integrated powers in a plant's accumulator array.
pub(crate) mod acc {
    pub const DRIVE: usize = 0;
    pub const AMB: usize = 1;
    pub const LOADS: usize = 2;
    pub const UNBALANCE: usize = 3;
    pub const COUPLING: usize = 4;
    pub const SPIN_DRAG: usize = 5;
    pub const STRUCTURE: usize = 6;
    /// TDB1, TDB2, axial stop.
    pub const DAMPING: usize = 7;
    /// TDB1, TDB2.
    pub const FRICTION: usize = 10;
    /// TDB1, TDB2.
    pub const RACE_DRAG: usize = 12;
    pub const N: usize = 14;
}

impl EnergyLedger {
    /// From a plant's accumulator array (layout of [`acc`]).
    pub(crate) fn from_acc(a: &[f64; acc::N]) -> Self {
        Self {
            drive_work_j: a[acc::DRIVE],
            amb_work_j: a[acc::AMB],
            loads_work_j: a[acc::LOADS],
            unbalance_work_j: a[acc::UNBALANCE],
            coupling_work_j: a[acc::COUPLING],
            spin_drag_j: a[acc::SPIN_DRAG],
            structure_j: a[acc::STRUCTURE],
            contact_damping_j: [a[acc::DAMPING], a[acc::DAMPING + 1], a[acc::DAMPING + 2]],
            friction_j: [a[acc::FRICTION], a[acc::FRICTION + 1]],
            race_drag_j: [a[acc::RACE_DRAG], a[acc::RACE_DRAG + 1]],
        }
    }
}

/// A lumped race temperature: `C dT/dt = P_friction - G (T - T_h)`, the
/// rate, K/s.
#[inline]
pub(crate) fn race_temperature_rate_k_s(
    p: &crate::ContactParams,
    temperature_c: f64,
    friction_power_w: f64,
) -> f64 {
    (friction_power_w - p.race_conductance_w_per_k * (temperature_c - p.housing_temperature_c))
        / p.race_heat_capacity_j_per_k
}
