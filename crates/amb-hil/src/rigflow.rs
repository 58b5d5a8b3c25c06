//! A rig's closed loop (finite-element plant + controller, one period of
//! computation delay, exactly as `amb sim`) as an [`amb_dynamics::Flow`]:
//! one interval per revolution, for Poincaré sections, Lyapunov exponents
//! and sweeps over any rig (`amb lyapunov --system rig`, `amb sweep
//! --system rig`).
//!
//! # Sampling once per revolution
//!
//! A Poincaré sample must land on a plant step: the exchange rate is set to
//! a whole number of steps per revolution, `N = round(f_nominal / f_rev)`
//! (at least 16), `f = N f_rev`. At the seed rigs' 10 kHz and 3000 r/min
//! that is exactly 200 steps and 10 kHz; elsewhere the rate moves by at
//! most `f_rev / 2` (0.25 % at 200 steps), and the controller is built for
//! the rate used.
//!
//! # The continuous loop
//!
//! The analyses close the loop without the interface's quantisation: the
//! controller reads the sensor filters' outputs in metres and the plant
//! takes the coil references in amperes ([`Controller::step_m`],
//! [`FlexPlant::step_currents`]). With 0.1 um sensor counts and 1 mA
//! command counts the loop is a discontinuous map: two trajectories 1e-12 m
//! apart get different commands whenever a count flips, and a Lyapunov
//! exponent measured on that is the flip rate, not the dynamics. Everything
//! else (the one-period delay, amplifiers, sensor filters, contact) is as in
//! `amb sim`.
//!
//! # Scaled state
//!
//! `[x, y at TDB1, x, y at TDB2, x, y at the first disk (or mid-span)] / g1`
//! (the reported coordinates, in units of the touchdown clearance `g1`),
//! then the mechanical state of [`FlexPlant::mechanical_state`]: modal
//! displacements over `g1 sqrt(m)`, modal rates over `W g1 sqrt(m)`, race
//! speeds over `W` (`m` the rotor mass, `W` the spin speed). The first six
//! are linear in the modal displacements, so a displacement of the modal
//! part moves them consistently (Benettin's renormalisation keeps its
//! meaning). [`Flow::displace_from`] copies the reference (controller,
//! filters, coil currents, time) and moves only the rotor's mechanical
//! state: the controller's and the electrics' states of the perturbed copy
//! are the reference's after every renormalisation.

use amb_control::{ControlError, Controller};
use amb_dynamics::Flow;
use amb_plant::{FlexPlant, RigParams, SpinProfile};
use amb_signals::COILS;

/// Names of the reported coordinates (the first entries of the state).
pub const RIG_COORDS: [&str; 6] = ["tdb1_x", "tdb1_y", "tdb2_x", "tdb2_y", "disk_x", "disk_y"];

/// The swept parameters a rig takes.
pub const RIG_PARAMS: [&str; 5] = [
    "speed_rpm",
    "tdb_stiffness_n_per_m",
    "unbalance_kg_m",
    "friction_coefficient",
    "tdb_clearance_m",
];

/// Why a rig flow cannot be built or a parameter not set. Every variant is
/// a bad input (a parameter, the rig or the controller file).
#[derive(Debug, thiserror::Error)]
pub enum RigFlowError {
    /// The name is not one of [`RIG_PARAMS`].
    #[error("{name:?} is not a rig parameter (allowed: {})", RIG_PARAMS.join(", "))]
    UnknownParam {
        /// The name given.
        name: String,
    },
    /// `unbalance_kg_m` set on a rig without a finite-element rotor.
    #[error("the rig has no finite-element rotor")]
    NoFlexibleRotor,
    /// `unbalance_kg_m` set on a rig without `[[unbalance]]` entries.
    #[error("the rig has no [[unbalance]] to set")]
    NoUnbalance,
    /// The spin speed is outside 60 ..= 1e6 r/min in magnitude.
    #[error("speed_rpm {speed_rpm} is out of range (allowed 60 ..= 1e6 r/min in magnitude)")]
    SpeedOutOfRange {
        /// The speed given, r/min.
        speed_rpm: f64,
    },
    /// The rig or the controller file does not fit (the plant or the
    /// controller refused it).
    #[error("{0}")]
    Config(#[source] amb_config::ConfigError),
    /// The controller refused its parameters.
    #[error("{origin}: {source}")]
    Controller {
        /// The controller file's name.
        origin: String,
        /// The controller's reason.
        source: ControlError,
    },
    /// No finite-element node at a reported station.
    #[error("no FE node at the {what} (z = {z_m} m)")]
    NoNode {
        /// The station (`TDB1`, `TDB2`, `disk`, `mid-span`).
        what: &'static str,
        /// Its axial position, m.
        z_m: f64,
    },
}

/// What a rig flow is built from (cheap to clone; [`RigSpec::build`]
/// assembles and reduces the FE model).
#[derive(Clone, Debug)]
pub struct RigSpec {
    /// The rig (its `spin` is replaced by the constant `speed_rpm`).
    pub rig: RigParams,
    /// The controller file's text and its name (parsed per build: its
    /// discretisation depends on the rate).
    pub ctrl_text: String,
    /// The controller file's name, for errors.
    pub ctrl_origin: String,
    /// The rig file's name, for errors.
    pub rig_origin: String,
    /// Spin speed, r/min; 60 ..= 1e6 in magnitude.
    pub speed_rpm: f64,
    /// Exchange rate the steps per revolution are rounded from, Hz
    /// (default: the rig's).
    pub nominal_rate_hz: f64,
}

impl RigSpec {
    /// Set a swept parameter (one of [`RIG_PARAMS`]).
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<(), RigFlowError> {
        let c = &mut self.rig.touchdown.contact;
        match name {
            "speed_rpm" => self.speed_rpm = value,
            "tdb_stiffness_n_per_m" => c.stiffness_n_per_m = value,
            "friction_coefficient" => c.friction_coefficient = value,
            "tdb_clearance_m" => self.rig.touchdown.radial_clearance_m = value,
            "unbalance_kg_m" => {
                let fx = self
                    .rig
                    .flexible
                    .as_mut()
                    .ok_or(RigFlowError::NoFlexibleRotor)?;
                if fx.unbalance.is_empty() {
                    return Err(RigFlowError::NoUnbalance);
                }
                for u in &mut fx.unbalance {
                    u.mass_eccentricity_kg_m = value;
                }
            }
            _ => {
                return Err(RigFlowError::UnknownParam {
                    name: name.to_string(),
                })
            }
        }
        Ok(())
    }

    /// The parameters, for reports.
    pub fn params(&self) -> serde_json::Value {
        let c = &self.rig.touchdown.contact;
        serde_json::json!({
            "rig": self.rig.name,
            "speed_rpm": self.speed_rpm,
            "tdb_stiffness_n_per_m": c.stiffness_n_per_m,
            "friction_coefficient": c.friction_coefficient,
            "tdb_clearance_m": self.rig.touchdown.radial_clearance_m,
            "unbalance_kg_m": self.rig.flexible.as_ref()
                .and_then(|f| f.unbalance.first()).map(|u| u.mass_eccentricity_kg_m),
            "nominal_rate_hz": self.nominal_rate_hz,
        })
    }

    /// Build the closed loop at rest (rotor centred, controller reset).
    pub fn build(&self) -> Result<RigFlow, RigFlowError> {
        let rpm = self.speed_rpm;
        if !(rpm.is_finite() && rpm.abs() >= 60.0 && rpm.abs() <= 1e6) {
            return Err(RigFlowError::SpeedOutOfRange { speed_rpm: rpm });
        }
        let f_rev = rpm.abs() / 60.0;
        let steps_per_rev = ((self.nominal_rate_hz / f_rev).round() as u64).max(16);
        let mut rig = self.rig.clone();
        rig.spin = SpinProfile {
            start_rpm: rpm,
            end_rpm: rpm,
            ramp_s: 0.0,
        };
        rig.exchange_rate_hz = steps_per_rev as f64 * f_rev;
        let plant = FlexPlant::new(&rig)
            .map_err(|e| RigFlowError::Config(amb_config::rig_error(&self.rig_origin, &e)))?;
        let cp = amb_config::parse_controller(&self.ctrl_text, &self.ctrl_origin, &rig)
            .map_err(RigFlowError::Config)?;
        let ctrl = Controller::new(&cp).map_err(|source| RigFlowError::Controller {
            origin: self.ctrl_origin.clone(),
            source,
        })?;
        let red = plant.reduced();
        let disk_z = rig
            .flexible
            .as_ref()
            .and_then(|f| f.rotor.disks.first().map(|d| d.z_m))
            .unwrap_or(0.5 * (rig.radial_amb[0].z_m + rig.radial_amb[1].z_m));
        let row = |z: f64, what: &'static str| {
            red.translation_row_at(z)
                .ok_or(RigFlowError::NoNode { what, z_m: z })
        };
        // Nearest node to mid-span when there is no disk.
        let disk_row = row(disk_z, "disk").or_else(|_| {
            let z = red
                .node_z_m
                .iter()
                .copied()
                .min_by(|a, b| (a - disk_z).abs().total_cmp(&(b - disk_z).abs()))
                .unwrap_or(disk_z);
            row(z, "mid-span")
        })?;
        let rows = [
            row(rig.touchdown.z_m[0], "TDB1")?,
            row(rig.touchdown.z_m[1], "TDB2")?,
            disk_row,
        ];
        let g1 = rig.touchdown.radial_clearance_m;
        let w = rpm.abs() * std::f64::consts::PI / 30.0;
        let m = rig.rotor.mass_kg.sqrt();
        let mech = plant.mechanical_dim();
        let n = (mech - 2) / 4;
        let mut scale = vec![0.0; mech];
        for (i, s) in scale.iter_mut().enumerate() {
            *s = if i < 2 * n {
                g1 * m
            } else if i < 4 * n {
                w * g1 * m
            } else {
                w
            };
        }
        Ok(RigFlow {
            plant,
            ctrl,
            applied: [0.0; COILS],
            steps_per_rev,
            interval_s: steps_per_rev as f64 / rig.exchange_rate_hz,
            rows,
            g1,
            scale,
            mech: vec![0.0; mech],
        })
    }
}

/// The closed loop advanced one revolution at a time (module docs).
#[derive(Clone, Debug)]
pub struct RigFlow {
    plant: FlexPlant,
    ctrl: Controller,
    /// Coil references applied in the current period, A.
    applied: [f64; COILS],
    steps_per_rev: u64,
    interval_s: f64,
    rows: [Vec<f64>; 3],
    g1: f64,
    /// Divisors of the mechanical state's entries.
    scale: Vec<f64>,
    /// Scratch: the mechanical state.
    mech: Vec<f64>,
}

impl RigFlow {
    /// Plant steps per revolution.
    pub fn steps_per_rev(&self) -> u64 {
        self.steps_per_rev
    }

    /// The plant.
    pub fn plant(&self) -> &FlexPlant {
        &self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctrl
    }

    /// One plant period of the closed loop, without the interface's
    /// quantisation (the module docs say why).
    fn tick(&mut self) {
        let y = self.plant.sensor_filtered_m();
        let (answer, _) = self.ctrl.step_m(&y, false);
        self.plant.step_currents(&self.applied);
        self.applied = answer;
    }
}

impl Flow for RigFlow {
    fn dim(&self) -> usize {
        RIG_COORDS.len() + self.scale.len()
    }

    fn state(&self, out: &mut [f64]) {
        let mut mech = vec![0.0; self.scale.len()];
        self.plant.mechanical_state(&mut mech);
        let n = (mech.len() - 2) / 4;
        for (j, r) in self.rows.iter().enumerate() {
            let (mut x, mut y) = (0.0, 0.0);
            for i in 0..n {
                x += r[i] * mech[i];
                y += r[i] * mech[n + i];
            }
            out[2 * j] = x / self.g1;
            out[2 * j + 1] = y / self.g1;
        }
        for (i, v) in mech.iter().enumerate() {
            out[RIG_COORDS.len() + i] = v / self.scale[i];
        }
    }

    fn advance(&mut self) {
        for _ in 0..self.steps_per_rev {
            self.tick();
        }
    }

    fn interval(&self) -> f64 {
        self.interval_s
    }

    fn displace_from(&mut self, reference: &Self, delta: &[f64]) {
        self.clone_from(reference);
        let k = RIG_COORDS.len();
        for (i, d) in self.mech.iter_mut().enumerate() {
            *d = delta[k + i] * self.scale[i];
        }
        let d = std::mem::take(&mut self.mech);
        self.plant.displace_mechanical_state(&d);
        self.mech = d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_read_as_before_the_move() {
        let e = RigFlowError::UnknownParam { name: "foo".into() };
        assert_eq!(
            e.to_string(),
            "\"foo\" is not a rig parameter (allowed: speed_rpm, tdb_stiffness_n_per_m, unbalance_kg_m, friction_coefficient, tdb_clearance_m)"
        );
        let e = RigFlowError::SpeedOutOfRange { speed_rpm: 0.0 };
        assert_eq!(
            e.to_string(),
            "speed_rpm 0 is out of range (allowed 60 ..= 1e6 r/min in magnitude)"
        );
    }
}
