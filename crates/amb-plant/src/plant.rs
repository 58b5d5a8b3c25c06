//! The plant a rig file asks for: rigid or finite-element rotor.

use crate::{FlexPlant, Observation, PlantError, PlantModel, RigParams, RigidPlant};
use amb_motion::Motion;
use amb_signals::{CurrentCommand, AXES};

/// The [`PlantModel`] methods both plants write the same, inside their
/// `impl PlantModel`: the period, the time from the tick count and the
/// amplifiers' off switch (fields `period_s`, `tick`, `amps_off`).
macro_rules! plant_model_common {
    () => {
        fn period_s(&self) -> f64 {
            self.period_s
        }

        fn time_s(&self) -> f64 {
            self.tick as f64 * self.period_s
        }

        fn set_amplifiers_off(&mut self, off: bool) {
            self.amps_off = off;
        }
    };
}
pub(crate) use plant_model_common;

/// Either plant behind one type (no allocation, no dynamic dispatch in the
/// loop): [`FlexPlant`] when the rig has a finite-element rotor, else
/// [`RigidPlant`].
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Plant {
    /// Rigid rotor, static base.
    Rigid(RigidPlant),
    /// Finite-element rotor, moving base.
    Flex(FlexPlant),
}

impl Plant {
    /// Build the plant the rig describes.
    pub fn new(rig: &RigParams) -> Result<Self, PlantError> {
        Ok(if rig.flexible.is_some() {
            Plant::Flex(FlexPlant::new(rig)?)
        } else {
            Plant::Rigid(RigidPlant::new(rig)?)
        })
    }

    /// Put the base in motion. Only the finite-element plant models base
    /// motion; the rigid plant refuses any motion.
    pub fn set_motion(&mut self, motion: Option<Motion>) -> Result<(), PlantError> {
        match self {
            Plant::Flex(p) => {
                p.set_motion(motion);
                Ok(())
            }
            Plant::Rigid(_) if motion.is_none() => Ok(()),
            Plant::Rigid(_) => Err(PlantError::Inconsistent {
                field: "flexible".into(),
                reason: "base motion needs a finite-element rotor ([shaft] in the rig file); this rig is rigid".into(),
            }),
        }
    }

    /// Touchdown statistics so far.
    pub fn touchdown(&self) -> crate::TouchdownStats {
        match self {
            Plant::Rigid(p) => p.touchdown(),
            Plant::Flex(p) => p.touchdown(),
        }
    }

    /// Starts the rotor at rest on its touchdown bearings
    /// ([`RigidPlant::rest_on_touchdown_bearings`]); rigid rotor only
    /// (`Err` naming the reason for a finite-element rotor).
    pub fn rest_on_touchdown_bearings(&mut self) -> Result<(), PlantError> {
        match self {
            Plant::Rigid(p) => {
                p.rest_on_touchdown_bearings();
                Ok(())
            }
            Plant::Flex(_) => Err(PlantError::Inconsistent {
                field: "flexible".into(),
                reason: "starting on the touchdown bearings is implemented for a rigid rotor only"
                    .into(),
            }),
        }
    }

    /// Spin speed relative to the base, rad/s.
    pub fn spin_speed_rad_s(&self) -> f64 {
        match self {
            Plant::Rigid(p) => p.spin_speed_rad_s(),
            Plant::Flex(p) => p.spin_speed_rad_s(),
        }
    }

    /// Change the drive of a free spin ([`FlexPlant::set_spin_drive`]).
    pub fn set_spin_drive(&mut self, drive: crate::spin::SpinDrive) -> Result<(), PlantError> {
        match self {
            Plant::Rigid(p) => p.set_spin_drive(drive),
            Plant::Flex(p) => p.set_spin_drive(drive),
        }
    }

    /// Race temperatures of TDB1, TDB2, deg C.
    pub fn race_temperature_c(&self) -> [f64; 2] {
        match self {
            Plant::Rigid(p) => p.race_temperature_c(),
            Plant::Flex(p) => p.race_temperature_c(),
        }
    }

    /// The energy balance so far; `None` while the spin is prescribed.
    pub fn energy_balance(&self) -> Option<crate::energy::EnergyBalance> {
        match self {
            Plant::Rigid(p) => p.energy_balance(),
            Plant::Flex(p) => p.energy_balance(),
        }
    }

    /// Start the touchdown statistics afresh, the race speeds kept.
    pub fn clear_touchdown_stats(&mut self) {
        match self {
            Plant::Rigid(p) => p.clear_touchdown_stats(),
            Plant::Flex(p) => p.clear_touchdown_stats(),
        }
    }

    /// Rotor translation at the TDB planes in base axes, m.
    pub fn tdb_displacement_m(&self) -> [f64; AXES] {
        match self {
            Plant::Rigid(p) => p.tdb_displacement_m(),
            Plant::Flex(p) => p.tdb_displacement_m(),
        }
    }
}

impl PlantModel for Plant {
    fn period_s(&self) -> f64 {
        match self {
            Plant::Rigid(p) => p.period_s(),
            Plant::Flex(p) => p.period_s(),
        }
    }
    fn time_s(&self) -> f64 {
        match self {
            Plant::Rigid(p) => p.time_s(),
            Plant::Flex(p) => p.time_s(),
        }
    }
    fn read_sensors(&self) -> [i16; AXES] {
        match self {
            Plant::Rigid(p) => p.read_sensors(),
            Plant::Flex(p) => p.read_sensors(),
        }
    }
    fn step(&mut self, cmd: &CurrentCommand) {
        match self {
            Plant::Rigid(p) => p.step(cmd),
            Plant::Flex(p) => p.step(cmd),
        }
    }
    fn observe(&self) -> Observation {
        match self {
            Plant::Rigid(p) => p.observe(),
            Plant::Flex(p) => p.observe(),
        }
    }
    fn set_amplifiers_off(&mut self, off: bool) {
        match self {
            Plant::Rigid(p) => p.set_amplifiers_off(off),
            Plant::Flex(p) => p.set_amplifiers_off(off),
        }
    }
    fn inject_non_finite(&mut self) {
        match self {
            Plant::Rigid(p) => p.inject_non_finite(),
            Plant::Flex(p) => p.inject_non_finite(),
        }
    }
}
