//! The modal analysis of a finite-element rig (`amb modal`): the
//! free-free bending modes and their shapes at the AMB and sensor planes,
//! the reduced model the plant runs, and, with a controller, the modes
//! supported by the AMBs' equivalent stiffness `ki kp - ks` and damping
//! `ki kd`, and Campbell data.
//!
//! A [`ModalReport`] is plain serde data; serialised through
//! `serde_json::to_value` it is the JSON `amb modal --json` prints.
use std::collections::BTreeMap;
use std::f64::consts::PI;

use serde::Serialize;

use amb_control::ControllerParams;
use amb_plant::{FlexPlant, RigParams};
use amb_rotor::{Assembled, RotorError, Support};

/// What kind of [`ModalError`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModalErrorKind {
    /// The rig does not fit the analysis (bad input; `amb` exits with 2).
    Input,
    /// The finite-element computation failed.
    Failed,
}

/// Why no modal report.
#[derive(Debug, thiserror::Error)]
pub enum ModalError {
    /// The rig has a rigid rotor (`[rotor]`), not a finite-element one.
    #[error(
        "{rig}: this rig has a rigid rotor ([rotor]); modal analysis needs a finite-element rotor ([shaft])"
    )]
    RigidRotor {
        /// The rig file's name, as given.
        rig: String,
    },
    /// The plant refused the rig.
    #[error("{0}")]
    Config(#[source] amb_config::ConfigError),
    /// Assembly, eigenvalues or Campbell data failed.
    #[error("{rig}: {source}")]
    Rotor {
        /// The rig file's name, as given.
        rig: String,
        /// The rotor model's reason.
        source: RotorError,
    },
}

impl ModalError {
    /// Bad input or failed computation.
    pub fn kind(&self) -> ModalErrorKind {
        match self {
            ModalError::RigidRotor { .. } | ModalError::Config(_) => ModalErrorKind::Input,
            ModalError::Rotor { .. } => ModalErrorKind::Failed,
        }
    }
}

/// A bending mode's shape along the rotor.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModeShape {
    /// Natural frequency, Hz.
    pub freq_hz: f64,
    /// The shape at the stations `amb1`, `amb2`, `sensor1`, `sensor2` that
    /// are nodes (a sensor and its actuator on opposite sides of a node see
    /// the mode with opposite signs: non-collocation).
    pub at: BTreeMap<String, f64>,
    /// Translation at every node, scaled to a largest `|x|` of 1.
    pub x: Vec<f64>,
}

/// The reduced modal model the plant runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReducedModel {
    /// Modes per plane.
    pub modes_per_plane: usize,
    /// The rig's `reduction_max_freq_hz`, Hz.
    pub max_freq_hz: f64,
    /// The kept modes' frequencies, Hz.
    pub frequencies_hz: Vec<f64>,
}

/// One AMB as a linear support.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AmbSupport {
    /// Axial position, m.
    pub z_m: f64,
    /// Equivalent stiffness `ki kp - ks`, N/m (negative: unstable).
    pub stiffness_n_per_m: f64,
    /// Equivalent damping `ki kd`, N s/m.
    pub damping_n_s_per_m: f64,
}

/// The whirl frequencies at one speed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CampbellRow {
    /// Spin speed, r/min.
    pub speed_rpm: f64,
    /// Whirl frequencies, Hz, increasing.
    pub whirl_hz: Vec<f64>,
    /// Per whirl frequency: forward (true) or backward whirl.
    pub forward: Vec<bool>,
}

/// The report of `amb modal` (field names are the JSON keys).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModalReport {
    /// The rig's name.
    pub rig: String,
    /// Node positions, m.
    pub node_z_m: Vec<f64>,
    /// The listed bending modes' shapes.
    pub free_free_shapes: Vec<ModeShape>,
    /// Rotor mass, kg.
    pub mass_kg: f64,
    /// Rotor length, m.
    pub length_m: f64,
    /// Centre of mass, m.
    pub center_of_mass_z_m: f64,
    /// Diametral inertia about the centre of mass, kg m^2.
    pub diametral_inertia_kg_m2: f64,
    /// Polar inertia, kg m^2.
    pub polar_inertia_kg_m2: f64,
    /// Number of nodes.
    pub nodes: usize,
    /// Free-free bending frequencies (rigid-body modes left out), Hz.
    pub free_free_hz: Vec<f64>,
    /// The reduced model.
    pub reduced: ReducedModel,
    /// The AMBs as supports (with a controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supports: Option<Vec<AmbSupport>>,
    /// Supported natural frequencies (rigid-body modes included), Hz (with
    /// a controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supported_hz: Option<Vec<f64>>,
    /// Campbell data (with a controller and a top speed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub campbell: Option<Vec<CampbellRow>>,
}

/// The assembled rotor of a finite-element rig, ready for its reports.
pub struct ModalModel {
    rig: RigParams,
    rig_name: String,
    asm: Assembled,
    plant: FlexPlant,
}

impl ModalModel {
    /// Assembles the rotor of `rig` with nodes at the AMB, sensor and
    /// touchdown planes. `rig_name` names the file in messages (as given),
    /// `rig_origin` in the plant's configuration errors.
    pub fn new(rig: &RigParams, rig_name: &str, rig_origin: &str) -> Result<Self, ModalError> {
        let Some(fx) = &rig.flexible else {
            return Err(ModalError::RigidRotor {
                rig: rig_name.to_string(),
            });
        };
        let plant = FlexPlant::new(rig)
            .map_err(|e| ModalError::Config(amb_config::rig_error(rig_origin, &e)))?;
        let mut model = fx.rotor.clone();
        model.stations_z_m.extend(rig.planes_z_m());
        let asm = model.assemble().map_err(|source| ModalError::Rotor {
            rig: rig_name.to_string(),
            source,
        })?;
        Ok(ModalModel {
            rig: rig.clone(),
            rig_name: rig_name.to_string(),
            asm,
            plant,
        })
    }

    /// The free-free report: the first `modes` bending modes and their
    /// shapes, the rotor's mass properties and the reduced model.
    pub fn free_free(&self, modes: usize) -> ModalReport {
        let (rig, asm) = (&self.rig, &self.asm);
        let ff = amb_rotor::free_free_modes(asm);
        // The two rigid-body modes come first (~0 Hz).
        let bending: Vec<f64> = ff.freq_hz.iter().skip(2).take(modes).copied().collect();
        let stations = [
            ("amb1", rig.radial_amb[0].z_m),
            ("amb2", rig.radial_amb[1].z_m),
            ("sensor1", rig.sensors.plane_z_m[0]),
            ("sensor2", rig.sensors.plane_z_m[1]),
        ];
        let shapes = (2..ff.freq_hz.len().min(modes + 2))
            .map(|m| {
                let x: Vec<f64> = (0..asm.node_z_m.len())
                    .map(|i| ff.shapes[(2 * i, m)])
                    .collect();
                let big = x.iter().fold(0.0f64, |b, v| b.max(v.abs())).max(1e-300);
                let x: Vec<f64> = x.iter().map(|v| v / big).collect();
                let at = stations
                    .iter()
                    .filter_map(|(n, z)| asm.node_at(*z).map(|i| (n.to_string(), x[i])))
                    .collect();
                ModeShape {
                    freq_hz: ff.freq_hz[m],
                    at,
                    x,
                }
            })
            .collect();
        let max_freq_hz = rig
            .flexible
            .as_ref()
            .map_or(f64::NAN, |f| f.reduction_max_freq_hz);
        ModalReport {
            rig: rig.name.clone(),
            node_z_m: asm.node_z_m.clone(),
            free_free_shapes: shapes,
            mass_kg: asm.mass_kg,
            length_m: asm.length_m,
            center_of_mass_z_m: asm.center_of_mass_z_m,
            diametral_inertia_kg_m2: asm.diametral_inertia_kg_m2,
            polar_inertia_kg_m2: asm.polar_inertia_kg_m2,
            nodes: asm.node_z_m.len(),
            free_free_hz: bending,
            reduced: ReducedModel {
                modes_per_plane: self.plant.modal_dofs(),
                max_freq_hz,
                frequencies_hz: self.plant.modal_frequencies_hz().to_vec(),
            },
            supports: None,
            supported_hz: None,
            campbell: None,
        }
    }

    /// Adds to `r` the supported modes (the lowest `modes + 2`, rigid-body
    /// modes included) with the AMBs of controller `p` as supports, and,
    /// when `campbell_max_rpm > 0`, Campbell data at `campbell_steps`
    /// (at least 2) speeds from 0 to `campbell_max_rpm`, r/min.
    pub fn add_supported(
        &self,
        r: &mut ModalReport,
        p: &ControllerParams,
        modes: usize,
        campbell_max_rpm: f64,
        campbell_steps: usize,
    ) -> Result<(), ModalError> {
        let rotor_err = |source| ModalError::Rotor {
            rig: self.rig_name.clone(),
            source,
        };
        let mut supports = Vec::new();
        let mut stiff = Vec::new();
        for j in 0..2 {
            let amb = &self.rig.radial_amb[j];
            let m = amb_plant::force::MagnetAxis::new(
                amb.air_gap_m,
                amb.pole_area_m2,
                amb.turns_per_coil,
                amb.pole_angle_deg,
            );
            let ax = &p.axes[2 * j];
            let k =
                m.ki_n_per_a(ax.bias_current_a) * ax.kp_a_per_m - m.ks_n_per_m(ax.bias_current_a);
            let c = m.ki_n_per_a(ax.bias_current_a) * ax.kd_a_s_per_m;
            stiff.push(AmbSupport {
                z_m: amb.z_m,
                stiffness_n_per_m: k,
                damping_n_s_per_m: c,
            });
            supports.push(Support {
                z_m: amb.z_m,
                stiffness_n_per_m: k,
                damping_n_s_per_m: c,
            });
        }
        let sm = amb_rotor::supported_modes(&self.asm, &supports).map_err(rotor_err)?;
        r.supports = Some(stiff);
        r.supported_hz = Some(sm.freq_hz.iter().take(modes + 2).copied().collect());
        if campbell_max_rpm > 0.0 {
            let n = campbell_steps.max(2);
            let speeds: Vec<f64> = (0..n)
                .map(|i| campbell_max_rpm * i as f64 / (n - 1) as f64 * PI / 30.0)
                .collect();
            let cd =
                amb_rotor::campbell(&self.asm, &supports, &speeds, modes + 2).map_err(rotor_err)?;
            r.campbell = Some(
                cd.iter()
                    .map(|p| CampbellRow {
                        speed_rpm: p.speed_rad_s * 30.0 / PI,
                        whirl_hz: p.whirl.iter().map(|w| w.0).collect(),
                        forward: p.whirl.iter().map(|w| w.1).collect(),
                    })
                    .collect(),
            );
        }
        Ok(())
    }
}
