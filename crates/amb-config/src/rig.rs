//! The rig file (`configs/rigs/*.toml`): its raw serde form, validated
//! into [`RigParams`] (see the crate docs for the tables and the checks).

use crate::error::{format_number, parse_toml, read, ConfigError, ConfigErrorKind};
use amb_plant::{
    AmplifierParams, AxialAmbParams, FlexParams, PlantError, RadialAmbParams, RigParams,
    RotorParams, SensorParams, SpinProfile, TouchdownParams, Unbalance,
};
use amb_signals::Scaling;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRig {
    name: Option<String>,
    interface: RawInterface,
    rotor: Option<RawRotor>,
    shaft: Option<RawShaft>,
    #[serde(default)]
    unbalance: Vec<RawUnbalance>,
    spin: Option<RawSpin>,
    drive: Option<RawDrive>,
    amb1: RawRadialAmb,
    amb2: RawRadialAmb,
    axial_amb: RawAxialAmb,
    sensors: RawSensors,
    amplifier: RawAmplifier,
    touchdown: RawTouchdown,
    #[serde(default)]
    environment: RawEnvironment,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInterface {
    exchange_rate_hz: f64,
    substeps: u32,
    sensor_resolution_m_per_count: f64,
    current_resolution_a_per_count: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRotor {
    mass_kg: f64,
    length_m: f64,
    left_end_z_m: f64,
    center_of_mass_z_m: f64,
    transverse_inertia_kg_m2: f64,
    polar_inertia_kg_m2: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMaterial {
    density_kg_m3: f64,
    youngs_modulus_pa: f64,
    poisson_ratio: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSection {
    length_m: f64,
    outer_diameter_m: f64,
    #[serde(default)]
    inner_diameter_m: f64,
    material: String,
    #[serde(default = "one")]
    elements: u32,
}

fn one() -> u32 {
    1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSleeve {
    name: String,
    z_start_m: f64,
    z_end_m: f64,
    outer_diameter_m: f64,
    inner_diameter_m: f64,
    material: String,
    #[serde(default)]
    stiffening: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDisk {
    name: String,
    z_m: f64,
    mass_kg: f64,
    diametral_inertia_kg_m2: f64,
    polar_inertia_kg_m2: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawShaft {
    left_end_z_m: f64,
    reduction_max_freq_hz: f64,
    damping_ratio: Option<f64>,
    rayleigh_alpha_per_s: Option<f64>,
    rayleigh_beta_s: Option<f64>,
    materials: std::collections::BTreeMap<String, RawMaterial>,
    section: Vec<RawSection>,
    #[serde(default)]
    sleeve: Vec<RawSleeve>,
    #[serde(default)]
    disk: Vec<RawDisk>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUnbalance {
    z_m: f64,
    mass_eccentricity_kg_m: f64,
    #[serde(default)]
    phase_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpin {
    speed_rpm: Option<f64>,
    start_rpm: Option<f64>,
    end_rpm: Option<f64>,
    ramp_s: Option<f64>,
}

/// `[drive]`: how the spin is driven (the spin a state of the plant), or
/// `kind = "prescribed"` (the default without the table): `[spin]` holds.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    kind: String,
    torque_n_m: Option<f64>,
    speed_rpm: Option<f64>,
    kp_n_m_s_per_rad: Option<f64>,
    ki_n_m_per_rad: Option<f64>,
    torque_limit_n_m: Option<f64>,
    #[serde(default)]
    viscous_drag_n_m_s_per_rad: f64,
    #[serde(default)]
    windage_n_m_s2_per_rad2: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRadialAmb {
    z_m: f64,
    air_gap_m: f64,
    pole_area_m2: f64,
    turns_per_coil: u32,
    pole_angle_deg: f64,
    #[serde(default)]
    axis_angle_deg: f64,
    coil_resistance_ohm: f64,
    coil_inductance_h: f64,
    #[serde(default)]
    geometric_coupling: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxialAmb {
    air_gap_m: f64,
    pole_area_m2: f64,
    turns_per_coil: u32,
    coil_resistance_ohm: f64,
    coil_inductance_h: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensors {
    plane1_z_m: f64,
    plane2_z_m: f64,
    #[serde(default)]
    axis_angle_deg: f64,
    cutoff_hz: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAmplifier {
    cutoff_hz: f64,
    supply_voltage_v: f64,
    max_current_a: f64,
    command_watchdog_periods: Option<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTouchdown {
    tdb1_z_m: f64,
    tdb2_z_m: f64,
    radial_clearance_m: f64,
    axial_clearance_m: f64,
    // Contact law (amb_plant::tdb); defaults of ContactParams::typical.
    contact_stiffness_n_per_m: Option<f64>,
    axial_contact_stiffness_n_per_m: Option<f64>,
    restitution: Option<f64>,
    friction_coefficient: Option<f64>,
    slip_regularisation_m_s: Option<f64>,
    journal_radius_m: Option<f64>,
    race_inertia_kg_m2: Option<f64>,
    race_drag_n_m_s: Option<f64>,
    race_heat_capacity_j_per_k: Option<f64>,
    race_conductance_w_per_k: Option<f64>,
    housing_temperature_c: Option<f64>,
}

impl RawTouchdown {
    /// The contact law; the journal radius defaults to the FE shaft's
    /// outer radius at TDB1 and is required for a rigid rotor.
    fn contact(
        &self,
        origin: &str,
        shaft: Option<&amb_rotor::RotorModel>,
    ) -> Result<amb_plant::ContactParams, ConfigError> {
        let radius = match (self.journal_radius_m, shaft) {
            (Some(r), _) => r,
            (None, Some(m)) => {
                let mut z = m.left_end_z_m;
                let mut r = None;
                for sec in &m.sections {
                    if self.tdb1_z_m >= z && self.tdb1_z_m <= z + sec.length_m {
                        r = Some(0.5 * sec.outer_diameter_m);
                        break;
                    }
                    z += sec.length_m;
                }
                r.ok_or_else(|| {
                    ConfigError::at_key(
                        origin,
                        "touchdown.journal_radius_m",
                        "missing, and TDB1 is not on a shaft section to take it from",
                    ).with_kind(ConfigErrorKind::MissingKey)
                })?
            }
            (None, None) => {
                return Err(ConfigError::at_key(
                    origin,
                    "touchdown.journal_radius_m",
                    "missing: the rotor's radius at the TDBs, m (1e-3 ..= 1), is required for a rigid rotor",
                ).with_kind(ConfigErrorKind::MissingKey))
            }
        };
        let d = amb_plant::ContactParams::typical(radius);
        Ok(amb_plant::ContactParams {
            stiffness_n_per_m: self
                .contact_stiffness_n_per_m
                .unwrap_or(d.stiffness_n_per_m),
            axial_stiffness_n_per_m: self
                .axial_contact_stiffness_n_per_m
                .unwrap_or(d.axial_stiffness_n_per_m),
            restitution: self.restitution.unwrap_or(d.restitution),
            friction_coefficient: self.friction_coefficient.unwrap_or(d.friction_coefficient),
            slip_regularisation_m_s: self
                .slip_regularisation_m_s
                .unwrap_or(d.slip_regularisation_m_s),
            journal_radius_m: radius,
            race_inertia_kg_m2: self.race_inertia_kg_m2.unwrap_or(d.race_inertia_kg_m2),
            race_drag_n_m_s: self.race_drag_n_m_s.unwrap_or(d.race_drag_n_m_s),
            race_heat_capacity_j_per_k: self
                .race_heat_capacity_j_per_k
                .unwrap_or(d.race_heat_capacity_j_per_k),
            race_conductance_w_per_k: self
                .race_conductance_w_per_k
                .unwrap_or(d.race_conductance_w_per_k),
            housing_temperature_c: self
                .housing_temperature_c
                .unwrap_or(d.housing_temperature_c),
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvironment {
    #[serde(default = "default_gravity", deserialize_with = "exactly_three")]
    gravity_b_m_s2: [f64; 3],
}

/// Three numbers, no more: serde's arrays take the first three of a longer
/// list and ignore the rest.
fn exactly_three<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v: Vec<f64> = Deserialize::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::invalid_length(v.len(), &"3 values (x, y, z in m/s^2)"))
}

impl Default for RawEnvironment {
    fn default() -> Self {
        Self {
            gravity_b_m_s2: default_gravity(),
        }
    }
}

fn default_gravity() -> [f64; 3] {
    [-9.81, 0.0, 0.0]
}

impl RawRadialAmb {
    fn into_params(self) -> RadialAmbParams {
        RadialAmbParams {
            z_m: self.z_m,
            air_gap_m: self.air_gap_m,
            pole_area_m2: self.pole_area_m2,
            turns_per_coil: self.turns_per_coil,
            pole_angle_deg: self.pole_angle_deg,
            axis_angle_deg: self.axis_angle_deg,
            coil_resistance_ohm: self.coil_resistance_ohm,
            coil_inductance_h: self.coil_inductance_h,
            geometric_coupling: self.geometric_coupling,
        }
    }
}

impl RawShaft {
    fn into_model(self, origin: &str) -> Result<amb_rotor::RotorModel, ConfigError> {
        let material = |name: &str, key: String| -> Result<amb_rotor::Material, ConfigError> {
            let m = self.materials.get(name).ok_or_else(|| {
                let known: Vec<&str> = self.materials.keys().map(|k| k.as_str()).collect();
                ConfigError::at_key(
                    origin,
                    &key,
                    format!("material \"{name}\" is not defined under [shaft.materials] (defined: {known:?})"),
                ).with_kind(ConfigErrorKind::Invalid)
            })?;
            Ok(amb_rotor::Material {
                name: name.to_string(),
                density_kg_m3: m.density_kg_m3,
                youngs_modulus_pa: m.youngs_modulus_pa,
                poisson_ratio: m.poisson_ratio,
            })
        };
        let damping = match (self.damping_ratio, self.rayleigh_alpha_per_s, self.rayleigh_beta_s) {
            (Some(r), None, None) => amb_rotor::Damping::Modal { ratio: r },
            (None, a, b) if a.is_some() || b.is_some() => amb_rotor::Damping::Rayleigh {
                alpha_per_s: a.unwrap_or(0.0),
                beta_s: b.unwrap_or(0.0),
            },
            _ => {
                return Err(ConfigError::at_key(
                    origin,
                    "shaft.damping_ratio",
                    "give either damping_ratio (modal, 0..=1) or rayleigh_alpha_per_s / rayleigh_beta_s, not both and not neither",
                ).with_kind(ConfigErrorKind::Inconsistent))
            }
        };
        let mut sections = Vec::new();
        for (k, s) in self.section.iter().enumerate() {
            sections.push(amb_rotor::ShaftSection {
                length_m: s.length_m,
                outer_diameter_m: s.outer_diameter_m,
                inner_diameter_m: s.inner_diameter_m,
                material: material(&s.material, format!("shaft.section[{k}].material"))?,
                elements: s.elements,
            });
        }
        let mut sleeves = Vec::new();
        for (k, s) in self.sleeve.iter().enumerate() {
            sleeves.push(amb_rotor::Sleeve {
                name: s.name.clone(),
                z_start_m: s.z_start_m,
                z_end_m: s.z_end_m,
                outer_diameter_m: s.outer_diameter_m,
                inner_diameter_m: s.inner_diameter_m,
                material: material(&s.material, format!("shaft.sleeve[{k}].material"))?,
                stiffening: s.stiffening,
            });
        }
        Ok(amb_rotor::RotorModel {
            left_end_z_m: self.left_end_z_m,
            sections,
            disks: self
                .disk
                .iter()
                .map(|d| amb_rotor::Disk {
                    name: d.name.clone(),
                    z_m: d.z_m,
                    mass_kg: d.mass_kg,
                    diametral_inertia_kg_m2: d.diametral_inertia_kg_m2,
                    polar_inertia_kg_m2: d.polar_inertia_kg_m2,
                })
                .collect(),
            sleeves,
            damping,
            stations_z_m: Vec::new(),
        })
    }
}

impl RawDrive {
    fn into_dynamics(self, origin: &str) -> Result<amb_plant::spin::SpinDynamics, ConfigError> {
        use amb_plant::spin::{SpinDrive, SpinDynamics};
        let inconsistent = |what: &str| {
            Err(ConfigError::at_key(origin, "drive", what).with_kind(ConfigErrorKind::Inconsistent))
        };
        let speed = (
            self.speed_rpm,
            self.kp_n_m_s_per_rad,
            self.ki_n_m_per_rad,
            self.torque_limit_n_m,
        );
        let drive = match (self.kind.as_str(), self.torque_n_m, speed) {
            ("prescribed", None, (None, None, None, None)) => SpinDrive::Prescribed,
            ("off", None, (None, None, None, None)) => SpinDrive::Off,
            ("torque", Some(t), (None, None, None, None)) => SpinDrive::Torque { torque_n_m: t },
            ("speed", None, (Some(w), Some(kp), Some(ki), Some(lim))) => SpinDrive::Speed {
                speed_rpm: w,
                kp_n_m_s_per_rad: kp,
                ki_n_m_per_rad: ki,
                torque_limit_n_m: lim,
            },
            ("prescribed" | "off" | "torque" | "speed", _, _) => {
                return inconsistent(
                    "kind = \"prescribed\" and \"off\" take no drive keys, \"torque\" takes torque_n_m, \"speed\" takes speed_rpm, kp_n_m_s_per_rad, ki_n_m_per_rad and torque_limit_n_m",
                )
            }
            (k, _, _) => {
                return Err(ConfigError::at_key(
                    origin,
                    "drive.kind",
                    format!("{k:?} is not a drive (allowed: \"prescribed\", \"off\", \"torque\", \"speed\")"),
                )
                .with_kind(ConfigErrorKind::OutOfRange)
                .with_value(k.to_string())
                .with_allowed("prescribed, off, torque, speed"))
            }
        };
        Ok(SpinDynamics {
            drive,
            viscous_drag_n_m_s_per_rad: self.viscous_drag_n_m_s_per_rad,
            windage_n_m_s2_per_rad2: self.windage_n_m_s2_per_rad2,
        })
    }
}

impl RawSpin {
    fn into_profile(self, origin: &str) -> Result<SpinProfile, ConfigError> {
        match (self.speed_rpm, self.start_rpm, self.end_rpm, self.ramp_s) {
            (Some(w), None, None, None) => Ok(SpinProfile {
                start_rpm: w,
                end_rpm: w,
                ramp_s: 0.0,
            }),
            (None, Some(a), Some(b), Some(t)) => Ok(SpinProfile {
                start_rpm: a,
                end_rpm: b,
                ramp_s: t,
            }),
            _ => Err(ConfigError::at_key(
                origin,
                "spin",
                "give either speed_rpm (constant) or start_rpm, end_rpm and ramp_s (linear ramp, then held)",
            ).with_kind(ConfigErrorKind::Inconsistent)),
        }
    }
}

/// The rig-file key of a material property in an `amb_rotor` field path
/// (`sections[0].material.density_kg_m3` is
/// `shaft.materials.<name>.density_kg_m3`), `None` for other fields.
fn material_key(model: &amb_rotor::RotorModel, field: &str) -> Option<String> {
    let (part, prop) = field.split_once(".material.")?;
    let (list, index) = part.split_once('[')?;
    let i: usize = index.strip_suffix(']')?.parse().ok()?;
    let name = match list {
        "sections" => &model.sections.get(i)?.material.name,
        "sleeves" => &model.sleeves.get(i)?.material.name,
        _ => return None,
    };
    Some(format!("shaft.materials.{name}.{prop}"))
}

/// Map an `amb_rotor` field path to its rig-file key.
fn shaft_key(field: &str) -> String {
    format!(
        "shaft.{}",
        field
            .replace("sections[", "section[")
            .replace("sleeves[", "sleeve[")
            .replace("disks[", "disk[")
    )
}

impl RawRig {
    fn into_params(self, origin: &str) -> Result<RigParams, ConfigError> {
        if let Some(n) = &self.name {
            ConfigError::check_name(origin, "name", n)?;
        }
        if let Some(n) = self.amplifier.command_watchdog_periods {
            let key = "amplifier.command_watchdog_periods";
            ConfigError::check_range(origin, key, n as f64, 1.0, 1e4)?;
        }
        let stem = Path::new(origin)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let (rotor, flexible) = match (self.rotor, self.shaft) {
            (Some(r), None) => (
                RotorParams {
                    mass_kg: r.mass_kg,
                    length_m: r.length_m,
                    left_end_z_m: r.left_end_z_m,
                    center_of_mass_z_m: r.center_of_mass_z_m,
                    transverse_inertia_kg_m2: r.transverse_inertia_kg_m2,
                    polar_inertia_kg_m2: r.polar_inertia_kg_m2,
                },
                None,
            ),
            (None, Some(sh)) => {
                let max_hz = sh.reduction_max_freq_hz;
                let model = sh.into_model(origin)?;
                let asm = model.assemble().map_err(|e| {
                    let key = material_key(&model, &e.field).unwrap_or_else(|| shaft_key(&e.field));
                    ConfigError::at_key(origin, &key, e.message)
                })?;
                (
                    RotorParams {
                        mass_kg: asm.mass_kg,
                        length_m: asm.length_m,
                        left_end_z_m: model.left_end_z_m,
                        center_of_mass_z_m: asm.center_of_mass_z_m,
                        transverse_inertia_kg_m2: asm.diametral_inertia_kg_m2,
                        polar_inertia_kg_m2: asm.polar_inertia_kg_m2,
                    },
                    Some(FlexParams {
                        rotor: model,
                        reduction_max_freq_hz: max_hz,
                        unbalance: self
                            .unbalance
                            .iter()
                            .map(|u| Unbalance {
                                z_m: u.z_m,
                                mass_eccentricity_kg_m: u.mass_eccentricity_kg_m,
                                phase_deg: u.phase_deg,
                            })
                            .collect(),
                    }),
                )
            }
            (Some(_), Some(_)) => {
                return Err(ConfigError::at_key(
                    origin,
                    "shaft",
                    "a rig has either [rotor] (rigid) or [shaft] (finite elements), not both",
                )
                .with_kind(ConfigErrorKind::Inconsistent))
            }
            (None, None) => {
                return Err(ConfigError::at_key(
                    origin,
                    "rotor",
                    "missing: give [rotor] (rigid rotor) or [shaft] (finite-element rotor)",
                )
                .with_kind(ConfigErrorKind::MissingKey))
            }
        };
        if flexible.is_none() && !self.unbalance.is_empty() {
            return Err(ConfigError::at_key(
                origin,
                "unbalance",
                "unbalance needs the finite-element rotor ([shaft])",
            )
            .with_kind(ConfigErrorKind::Inconsistent));
        }
        let spin = match self.spin {
            Some(s) => s.into_profile(origin)?,
            None => SpinProfile::default(),
        };
        let spin_dynamics = match self.drive {
            Some(d) => d.into_dynamics(origin)?,
            None => amb_plant::spin::SpinDynamics::default(),
        };
        Ok(RigParams {
            name: self.name.unwrap_or(stem),
            scaling: Scaling {
                sensor_m_per_count: self.interface.sensor_resolution_m_per_count,
                current_a_per_count: self.interface.current_resolution_a_per_count,
            },
            exchange_rate_hz: self.interface.exchange_rate_hz,
            substeps: self.interface.substeps,
            rotor,
            radial_amb: [self.amb1.into_params(), self.amb2.into_params()],
            axial_amb: AxialAmbParams {
                air_gap_m: self.axial_amb.air_gap_m,
                pole_area_m2: self.axial_amb.pole_area_m2,
                turns_per_coil: self.axial_amb.turns_per_coil,
                coil_resistance_ohm: self.axial_amb.coil_resistance_ohm,
                coil_inductance_h: self.axial_amb.coil_inductance_h,
            },
            sensors: SensorParams {
                plane_z_m: [self.sensors.plane1_z_m, self.sensors.plane2_z_m],
                axis_angle_deg: self.sensors.axis_angle_deg,
                cutoff_hz: self.sensors.cutoff_hz,
            },
            amplifier: AmplifierParams {
                cutoff_hz: self.amplifier.cutoff_hz,
                supply_voltage_v: self.amplifier.supply_voltage_v,
                max_current_a: self.amplifier.max_current_a,
                command_watchdog_periods: self.amplifier.command_watchdog_periods.unwrap_or(3)
                    as u32,
            },
            touchdown: TouchdownParams {
                z_m: [self.touchdown.tdb1_z_m, self.touchdown.tdb2_z_m],
                radial_clearance_m: self.touchdown.radial_clearance_m,
                axial_clearance_m: self.touchdown.axial_clearance_m,
                contact: self
                    .touchdown
                    .contact(origin, flexible.as_ref().map(|f| &f.rotor))?,
            },
            gravity_b_m_s2: self.environment.gravity_b_m_s2,
            flexible,
            spin,
            spin_dynamics,
        })
    }
}

/// The rig-file key of a [`RigParams`] field path used by the plant's
/// validation.
fn rig_key(field: &str) -> String {
    let direct = [
        (
            "scaling.sensor_m_per_count",
            "interface.sensor_resolution_m_per_count",
        ),
        (
            "scaling.current_a_per_count",
            "interface.current_resolution_a_per_count",
        ),
        ("exchange_rate_hz", "interface.exchange_rate_hz"),
        ("substeps", "interface.substeps"),
        ("sensors.plane_z_m[0]", "sensors.plane1_z_m"),
        ("sensors.plane_z_m[1]", "sensors.plane2_z_m"),
        ("touchdown.z_m[0]", "touchdown.tdb1_z_m"),
        ("touchdown.z_m[1]", "touchdown.tdb2_z_m"),
    ];
    if let Some((_, k)) = direct.iter().find(|(f, _)| *f == field) {
        return k.to_string();
    }
    if field == "touchdown.contact.stiffness_n_per_m" {
        return "touchdown.contact_stiffness_n_per_m".into();
    }
    if field == "touchdown.contact.axial_stiffness_n_per_m" {
        return "touchdown.axial_contact_stiffness_n_per_m".into();
    }
    if let Some(rest) = field.strip_prefix("touchdown.contact.") {
        return format!("touchdown.{rest}");
    }
    if let Some(rest) = field.strip_prefix("radial_amb[0].") {
        return format!("amb1.{rest}");
    }
    if let Some(rest) = field.strip_prefix("radial_amb[1].") {
        return format!("amb2.{rest}");
    }
    if field.starts_with("gravity_b_m_s2") {
        return format!("environment.{field}");
    }
    if let Some(rest) = field.strip_prefix("flexible.rotor.") {
        return shaft_key(rest);
    }
    if let Some(rest) = field
        .strip_prefix("spin_dynamics.drive.")
        .or_else(|| field.strip_prefix("spin_dynamics."))
    {
        return format!("drive.{rest}");
    }
    if let Some(rest) = field.strip_prefix("flexible.unbalance") {
        return format!("unbalance{rest}");
    }
    if field == "flexible.reduction_max_freq_hz" {
        return "shaft.reduction_max_freq_hz".into();
    }
    field.to_string()
}

/// A plant's refusal of the rig loaded from `origin`, in the rig file's
/// keys: `origin: key = value is out of range (allowed ...)` and the like
/// (for errors of [`amb_plant::Plant::new`] after [`load_rig`], e.g. the
/// finite-element reduction, or a rig changed after loading).
pub fn rig_error(origin: &str, e: &PlantError) -> ConfigError {
    let err = ConfigError::new(origin, rig_key(e.field()), e.message_with(&rig_key));
    match e {
        PlantError::OutOfRange {
            value, min, max, ..
        } => err
            .with_kind(ConfigErrorKind::OutOfRange)
            .with_value(format_number(*value))
            .with_allowed(format!(
                "{} ..= {}",
                format_number(*min),
                format_number(*max)
            )),
        PlantError::Bound { value, .. } => err
            .with_kind(ConfigErrorKind::Inconsistent)
            .with_value(format_number(*value)),
        _ => err.with_kind(ConfigErrorKind::Inconsistent),
    }
}

/// [`amb_plant::validate_rig`] with errors in the rig file's keys (for a
/// rig changed after loading, e.g. by a rate override).
pub fn check_rig(rig: &RigParams, origin: &str) -> Result<(), ConfigError> {
    amb_plant::validate_rig(rig).map_err(|e| rig_error(origin, &e))
}

/// Parse and validate a rig file's text. `origin` names the file in errors
/// (and gives the default rig name: its stem).
pub fn parse_rig(text: &str, origin: &str) -> Result<RigParams, ConfigError> {
    let raw: RawRig = parse_toml(text, origin)?;
    raw.into_params(origin)
        .and_then(|rig| check_rig(&rig, origin).map(|()| rig))
        .map_err(|e| e.located_in(text))
}

/// Read, parse and validate a rig file.
pub fn load_rig(path: &Path) -> Result<RigParams, ConfigError> {
    let text = read(path)?;
    parse_rig(&text, &path.display().to_string())
}
