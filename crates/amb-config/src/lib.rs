//! TOML configuration: rig and controller files, validated at load with
//! errors naming file, key, value and allowed range.
//!
//! # Conventions
//!
//! - **Units: SI throughout** (m, kg, s, A, V, ohm, H, Hz, N), angles in
//!   degrees; every physical key carries its unit in its name
//!   (`air_gap_m`, `bias_current_a`, `cutoff_hz`, `pole_angle_deg`). Lengths
//!   are metres, never millimetres: `air_gap_m = 0.3e-3`.
//! - Every table is `deny_unknown_fields`: a misspelt key is an error that
//!   names it, never a silently ignored value.
//! - Each file is read into a raw serde form, then validated into the
//!   checked parameters ([`amb_plant::RigParams`],
//!   [`amb_control::ControllerParams`]); the ranges are the ones the plant
//!   and the controller enforce themselves (documented on their fields), so
//!   the file and the code cannot disagree about what is allowed.
//! - Errors ([`ConfigError`]) name the file, the dotted key
//!   (`amb1.air_gap_m`, `axis.x1.setpoint_m`), the value and the allowed
//!   range, e.g. `configs/rigs/x.toml: amb1.air_gap_m = -0.0003 is out of
//!   range (allowed 1e-5 ..= 0.01)`.
//!
//! # Rig file (`configs/rigs/*.toml`)
//!
//! Tables `[interface]` (exchange rate, sub-steps, resolutions), `[rotor]`,
//! `[amb1]`, `[amb2]`, `[axial_amb]`, `[sensors]`, `[amplifier]`,
//! `[touchdown]`, optional `[environment]`; top-level optional `name`. See
//! `configs/rigs/zhang2023-rigid.toml` for every key with comments.
//!
//! # Controller file (`configs/controllers/*.toml`)
//!
//! `[radial]` (applies to x1, y1, x2, y2) and `[axial]` (z) with the full
//! set of [`amb_control::AxisParams`] keys (`setpoint_m` optional, default
//! 0); optional `[axis.x1]` ... `[axis.z]` tables override single keys for
//! one axis; top-level optional `start = "run" | "idle" | "levitate"`
//! (default `"run"`; the older `start_enabled = true | false` means `"run"` /
//! `"idle"`, and giving both is an error) and `rig_name` (if given, must
//! equal the rig's `name`). Optional `[levitation]`: the lift-off and
//! landing ramp limits `ramp_velocity_m_s`, `ramp_accel_m_s2`,
//! `ramp_jerk_m_s3`, `settle_s` (defaults
//! [`amb_control::LevitationParams::DEFAULT`]) and the landing target for a
//! landing without a recorded resting position, `landing_target_x_m`
//! (x1, x2; default minus the rig's radial TDB clearance: x is up),
//! `landing_target_y_m` (y1, y2; default 0) and `landing_target_z_m`
//! (default 0); top-level optional `plant_timeout_periods` (real time:
//! no sample for this many periods puts the controller into its safe state;
//! default 20); `relevitate_after_amp_off_s`, how long an amplifier-off
//! report of the board is ridden through before the rotor is lifted again
//! (default 0.005 s). The exchange period and the scaling come from the rig. The
//! controller's coil current limit must not exceed the rig amplifier's.
//!
//! Filters (`[[radial.filter]]`, `[[axial.filter]]`, at most 4 per group):
//! `kind = "notch"` (`freq_hz`, `damping`, optional `depth`, default 0),
//! `"lowpass2"` (`freq_hz`, `damping`) or `"lead_lag"` (`zero_hz`,
//! `pole_hz`, each 1 ..< Nyquist; first order `(1 + s/wz)/(1 + s/wp)`);
//! a key the kind does not have is an error.
//!
//! Top-level optional `coordinates = "bearing" | "cog"` (default
//! `"bearing"`). `"cog"` needs `[cog.translation]` and `[cog.tilt]`, each
//! with `kp_a_per_m`, `ki_a_per_m_s`, `kd_a_s_per_m` and optional
//! `d_filter_hz` (default the radial one), ranges as the `[radial]` gains:
//! the translation at the centre of gravity in metres, the tilt as
//! displacement at the lever of half the sensor span (A/m there); the
//! geometry (sensor planes, AMB planes, centre of mass) comes from the rig
//! ([`amb_control::CogParams`]). `[cog]` with `"bearing"` is an error.
//!
//! Optional `[[schedule]]` points (at most
//! [`amb_control::MAX_SCHEDULE_POINTS`]): `speed_rpm` (0..=1e6, strictly
//! increasing) and optional inline tables `radial = { kp_scale, ki_scale,
//! kd_scale }` and `axial = { ... }`, multipliers 0..=10, each default 1
//! ([`amb_control::GainSchedule`]); errors name the point,
//! `schedule[2].radial.kd_scale`.
//!
//! # Consistency checks
//!
//! Beyond each key's range (documented on the fields of
//! [`amb_plant::RigParams`] and [`amb_control::AxisParams`]), values are
//! checked against each other; each error names the key, its value and the
//! limit with the key it comes from, e.g. `touchdown.radial_clearance_m =
//! 0.0006 must be smaller than the smallest radial AMB air gap 0.0005
//! (amb1.air_gap_m)`.
//!
//! Rig ([`amb_plant::validate_rig`]):
//! - the radial TDB clearance is below every radial AMB air gap, and a
//!   rotor tilted within it (touching TDB1 and TDB2 on opposite sides)
//!   stays clear of the poles of an AMB outboard of the TDBs: clearance <
//!   gap / (1 + 2 d / L), `d` the AMB's distance outboard of the TDB span
//!   `L`; the axial TDB clearance is below the axial AMB air gap; TDB2 lies
//!   beyond TDB1 (as AMB2 beyond AMB1);
//! - "sensor beyond the clearance": the sensors must see the rotor wherever
//!   the TDBs let it be, so their full scale (32767 counts x
//!   `sensor_resolution_m_per_count`) covers the axial TDB clearance and the
//!   rotor's radial reach at each sensor plane (the radial clearance between
//!   the TDBs, times the tilt lever `1 + 2 d / L` at a plane `d` outboard of
//!   them); the sensor planes themselves lie on the rotor;
//! - the command range (65535 counts x `current_resolution_a_per_count`)
//!   reaches the amplifier's `max_current_a`;
//! - rate and sub-steps: the sub-step is `1 / (exchange_rate_hz x
//!   substeps)` exactly (the period is a whole number of sub-steps by
//!   construction); a rigid rotor's RK4 sub-step must resolve the fastest
//!   lag (`2 pi f h <= 1`, sensor or amplifier cut-off); the
//!   finite-element plant integrates the lags exactly and adds contact
//!   sub-steps itself, so it has no such rule. A `--rate` override is
//!   checked the same way. A motion file's harmonic periods must span at
//!   least 10 exchange periods, its half-sine pulses 5
//!   (`amb_motion::Motion::check_sampling`): the plant interpolates the
//!   base state linearly over each period. Replays (cubic splines) and
//!   planned moves (piecewise-constant jerk) have no sampling relation;
//!   controller files give no period (it is the rig's).
//!
//! Controller against its rig ([`parse_controller`]): each trip limit above
//! the rotor's reach at that axis' sensor inside the TDBs (else a rotor
//! resting on its TDBs trips the controller, e.g. at a lift-off) and below
//! the sensors' full scale (a saturated reading never exceeds it); the
//! setpoints inside the TDB clearance (the rotor line through the x1/x2 and
//! y1/y2 setpoints, at both TDB planes; z within the axial clearance); the
//! landing targets within the clearances; coil current limits at most the
//! amplifier's.
#![forbid(unsafe_code)]

pub mod board;
pub mod can_link;
mod paths;
pub use paths::resolve;

use amb_control::{
    AxisParams, CogParams, ControlError, ControllerParams, Coordinates, GainSchedule,
    LevitationParams, PidGains, StartMode,
};
use amb_plant::{
    AmplifierParams, AxialAmbParams, FlexParams, PlantError, RadialAmbParams, RigParams,
    RotorParams, SensorParams, SpinProfile, TouchdownParams, Unbalance,
};
use amb_signals::{Scaling, AXES, AXIS_NAMES};
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// A configuration file that could not be loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file (as given, or the `origin` passed to the parse functions).
    pub file: String,
    /// Dotted key path, e.g. `amb1.air_gap_m`; empty when the error is not
    /// about one key (unreadable file, TOML syntax).
    pub key: String,
    /// What is wrong, a complete sentence naming key, value and allowed
    /// range where there is one.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Format a number as an operator would write it: plain decimals in the
/// usual range, exponent notation for very small or large magnitudes.
fn num(v: f64) -> String {
    amb_plant::format_number(v)
}

fn range_error(file: &str, key: String, value: f64, min: f64, max: f64) -> ConfigError {
    let message = format!(
        "{key} = {} is out of range (allowed {} ..= {})",
        num(value),
        num(min),
        num(max)
    );
    ConfigError {
        file: file.to_string(),
        key,
        message,
    }
}

// ---------------------------------------------------------------- TOML errors

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The dotted key at a byte offset: the enclosing `[table]` header plus the
/// key of that line (when the line is a `key = value` line).
fn key_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = &text[line_start..line_end];
    let header_of = |l: &str| -> Option<String> {
        let t = l.trim();
        if t.starts_with('[') {
            let inner = t.trim_start_matches('[');
            let end = inner.find(']')?;
            Some(inner[..end].trim().replace(' ', ""))
        } else {
            None
        }
    };
    if let Some(h) = header_of(line) {
        return h;
    }
    let table = text[..line_start]
        .lines()
        .rev()
        .find_map(header_of)
        .unwrap_or_default();
    // A comment line has no key, whatever it holds.
    let code = if line.trim_start().starts_with('#') {
        ""
    } else {
        line
    };
    let key = code
        .split('=')
        .next()
        .map(str::trim)
        .filter(|k| !k.is_empty() && code.contains('='))
        .unwrap_or("");
    match (table.is_empty(), key.is_empty()) {
        (_, true) => table,
        (true, false) => key.to_string(),
        (false, false) => format!("{table}.{key}"),
    }
}

/// The first backquoted name in a serde message (`unknown field `x``).
fn quoted(msg: &str) -> Option<&str> {
    let a = msg.find('`')? + 1;
    let b = msg[a..].find('`')? + a;
    Some(&msg[a..b])
}

/// A TOML error's message on one line; the toml crate says nothing for
/// some lexer errors (a control character in a comment): then
/// `unexpected character`.
fn toml_message(e: &toml::de::Error) -> String {
    let msg = e.message().trim().replace('\n', "; ");
    if msg.is_empty() {
        "unexpected character".into()
    } else {
        msg
    }
}

fn toml_error(file: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let msg = toml_message(e);
    let Some(span) = e.span() else {
        return ConfigError {
            file: file.to_string(),
            key: String::new(),
            message: format!("invalid TOML: {msg}"),
        };
    };
    let (line, col) = line_col(text, span.start);
    let mut key = key_at(text, span.start);
    let message = if msg.starts_with("unknown field") {
        format!("line {line}: unknown key `{key}` ({msg})")
    } else if msg.starts_with("missing field") {
        // The span covers the table that lacks the field: a `[header]`
        // section, an inline `{ ... }` table, or (otherwise) the root.
        let field = quoted(&msg).unwrap_or("?");
        let spanned = text.get(span.clone()).unwrap_or("").trim_start();
        key = if spanned.starts_with('[') || spanned.starts_with('{') {
            format!("{key}.{field}")
        } else {
            field.to_string()
        };
        format!("missing key `{key}`")
    } else if key.is_empty() {
        format!("TOML syntax error at line {line}, column {col}: {msg}")
    } else {
        format!("line {line}: {key}: {msg}")
    };
    ConfigError {
        file: file.to_string(),
        key,
        message,
    }
}

/// Read a configuration file; the error names it.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.display().to_string(),
        key: String::new(),
        message: format!("cannot read the file: {e}"),
    })
}

/// Parse a TOML file's text into `T` (a `deny_unknown_fields` serde form);
/// errors on one line naming the file, the line and the dotted key
/// (unknown key, missing key, wrong type, TOML syntax), as for rig and
/// controller files. For other configuration files of the rig (the CAN
/// link file).
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
) -> Result<T, ConfigError> {
    // Syntax first: a syntax error is reported as one, not as a bad value
    // of the key on its line.
    if let Err(e) = text.parse::<toml::Table>() {
        let msg = toml_message(&e);
        let (message, key) = match e.span() {
            Some(span) => {
                let (line, col) = line_col(text, span.start);
                let key = key_at(text, span.start);
                let at = if key.is_empty() {
                    String::new()
                } else {
                    format!(" ({key})")
                };
                (
                    format!("TOML syntax error at line {line}, column {col}{at}: {msg}"),
                    key,
                )
            }
            None => (format!("TOML syntax error: {msg}"), String::new()),
        };
        return Err(ConfigError {
            file: origin.to_string(),
            key,
            message,
        });
    }
    toml::from_str(text).map_err(|e| toml_error(origin, text, &e))
}

// ------------------------------------------------------------------ rig file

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
                    cfg_err(
                        origin,
                        "touchdown.journal_radius_m",
                        "missing, and TDB1 is not on a shaft section to take it from".into(),
                    )
                })?
            }
            (None, None) => {
                return Err(cfg_err(
                    origin,
                    "touchdown.journal_radius_m",
                    "missing: the rotor's radius at the TDBs, m (1e-3 ..= 1), is required for a rigid rotor".into(),
                ))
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
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvironment {
    #[serde(default = "default_gravity")]
    gravity_b_m_s2: [f64; 3],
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

fn cfg_err(origin: &str, key: &str, message: String) -> ConfigError {
    ConfigError {
        file: origin.to_string(),
        key: key.to_string(),
        message: format!("{key}: {message}"),
    }
}

impl RawShaft {
    fn into_model(self, origin: &str) -> Result<amb_rotor::RotorModel, ConfigError> {
        let material = |name: &str, key: String| -> Result<amb_rotor::Material, ConfigError> {
            let m = self.materials.get(name).ok_or_else(|| {
                let known: Vec<&str> = self.materials.keys().map(|k| k.as_str()).collect();
                cfg_err(
                    origin,
                    &key,
                    format!("material \"{name}\" is not defined under [shaft.materials] (defined: {known:?})"),
                )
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
                return Err(cfg_err(
                    origin,
                    "shaft.damping_ratio",
                    "give either damping_ratio (modal, 0..=1) or rayleigh_alpha_per_s / rayleigh_beta_s, not both and not neither".into(),
                ))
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
            _ => Err(cfg_err(
                origin,
                "spin",
                "give either speed_rpm (constant) or start_rpm, end_rpm and ramp_s (linear ramp, then held)".into(),
            )),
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
        if let Some(n) = self.amplifier.command_watchdog_periods {
            if !(1..=10_000).contains(&n) {
                return Err(range_error(
                    origin,
                    "amplifier.command_watchdog_periods".into(),
                    n as f64,
                    1.0,
                    1e4,
                ));
            }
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
                    cfg_err(origin, &key, e.message)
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
                return Err(cfg_err(
                    origin,
                    "shaft",
                    "a rig has either [rotor] (rigid) or [shaft] (finite elements), not both"
                        .into(),
                ))
            }
            (None, None) => {
                return Err(cfg_err(
                    origin,
                    "rotor",
                    "missing: give [rotor] (rigid rotor) or [shaft] (finite-element rotor)".into(),
                ))
            }
        };
        if flexible.is_none() && !self.unbalance.is_empty() {
            return Err(cfg_err(
                origin,
                "unbalance",
                "unbalance needs the finite-element rotor ([shaft])".into(),
            ));
        }
        let spin = match self.spin {
            Some(s) => s.into_profile(origin)?,
            None => SpinProfile::default(),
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
    ConfigError {
        file: origin.to_string(),
        key: rig_key(e.field()),
        message: e.message_with(&rig_key),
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
    let rig = raw.into_params(origin)?;
    check_rig(&rig, origin)?;
    Ok(rig)
}

/// Read, parse and validate a rig file.
pub fn load_rig(path: &Path) -> Result<RigParams, ConfigError> {
    let text = read(path)?;
    parse_rig(&text, &path.display().to_string())
}

// ----------------------------------------------------------- controller file

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    rig_name: Option<String>,
    /// The older spelling of `start` (true: "run", false: "idle").
    start_enabled: Option<bool>,
    start: Option<String>,
    radial: RawAxis,
    axial: RawAxis,
    #[serde(default)]
    axis: RawOverrides,
    #[serde(default)]
    levitation: RawLevitation,
    plant_timeout_periods: Option<i64>,
    coordinates: Option<String>,
    cog: Option<RawCog>,
    #[serde(default)]
    schedule: Vec<RawSchedulePoint>,
}

/// `[cog]`: `[cog.translation]` and `[cog.tilt]` gain sets.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCog {
    translation: RawGains,
    tilt: RawGains,
}

/// A COG coordinate's gains (`d_filter_hz` optional: the radial one).
#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawGains {
    kp_a_per_m: f64,
    ki_a_per_m_s: f64,
    kd_a_s_per_m: f64,
    d_filter_hz: Option<f64>,
}

/// One `[[schedule]]` point.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSchedulePoint {
    speed_rpm: f64,
    #[serde(default)]
    radial: RawScale,
    #[serde(default)]
    axial: RawScale,
}

/// Gain multipliers of a group at a schedule point; each default 1.
#[derive(Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawScale {
    kp_scale: Option<f64>,
    ki_scale: Option<f64>,
    kd_scale: Option<f64>,
}

/// `coordinates` and `[cog]`: the COG geometry comes from the rig (sensor
/// planes, AMB planes, centre of mass).
fn coordinates_of(
    raw: &RawController,
    rig: &RigParams,
    origin: &str,
) -> Result<Coordinates, ConfigError> {
    let cog = match raw.coordinates.as_deref() {
        None | Some("bearing") => {
            if raw.cog.is_some() {
                return Err(cfg_err(
                    origin,
                    "cog",
                    "[cog] gains are given but coordinates is \"bearing\" (the default); set coordinates = \"cog\" or drop [cog]".into(),
                ));
            }
            return Ok(Coordinates::Bearing);
        }
        Some("cog") => match &raw.cog {
            Some(c) => c,
            None => {
                return Err(cfg_err(
                    origin,
                    "cog",
                    "coordinates = \"cog\" needs [cog.translation] and [cog.tilt] gain tables"
                        .into(),
                ))
            }
        },
        Some(other) => {
            return Err(cfg_err(
                origin,
                "coordinates",
                format!("\"{other}\" is not a coordinate choice (allowed: \"bearing\", \"cog\")"),
            ))
        }
    };
    let gains = |g: &RawGains| PidGains {
        kp_a_per_m: g.kp_a_per_m,
        ki_a_per_m_s: g.ki_a_per_m_s,
        kd_a_s_per_m: g.kd_a_s_per_m,
        d_filter_hz: g.d_filter_hz.unwrap_or(raw.radial.d_filter_hz),
    };
    Ok(Coordinates::Cog(CogParams {
        sensor_z_m: rig.sensors.plane_z_m,
        bearing_z_m: [rig.radial_amb[0].z_m, rig.radial_amb[1].z_m],
        cog_z_m: rig.rotor.center_of_mass_z_m,
        translation: gains(&cog.translation),
        tilt: gains(&cog.tilt),
    }))
}

/// `[[schedule]]`: at most `MAX_SCHEDULE_POINTS` points by strictly
/// increasing `speed_rpm` (0..=1e6), multipliers 0..=10 (default 1).
fn schedule_of(raw: &RawController, origin: &str) -> Result<GainSchedule, ConfigError> {
    use amb_control::{GainScale, SchedulePoint, MAX_SCHEDULE_POINTS};
    let n = raw.schedule.len();
    if n > MAX_SCHEDULE_POINTS {
        return Err(cfg_err(
            origin,
            "schedule",
            format!("{n} schedule points given; at most {MAX_SCHEDULE_POINTS}"),
        ));
    }
    let mut out = GainSchedule::NONE;
    out.len = n;
    for (i, p) in raw.schedule.iter().enumerate() {
        let key = format!("schedule[{i}].speed_rpm");
        let v = p.speed_rpm;
        if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
            return Err(range_error(origin, key, v, 0.0, 1e6));
        }
        if i > 0 && v <= raw.schedule[i - 1].speed_rpm {
            return Err(cfg_err(
                origin,
                &key,
                format!(
                    "{} must be larger than schedule[{}].speed_rpm = {} (points by strictly increasing speed)",
                    num(v),
                    i - 1,
                    num(raw.schedule[i - 1].speed_rpm)
                ),
            ));
        }
        let mut scales = [GainScale::ONE; 2];
        for (g, (group, r)) in [("radial", &p.radial), ("axial", &p.axial)]
            .into_iter()
            .enumerate()
        {
            for (name, val, slot) in [
                ("kp_scale", r.kp_scale, 0),
                ("ki_scale", r.ki_scale, 1),
                ("kd_scale", r.kd_scale, 2),
            ] {
                let x = val.unwrap_or(1.0);
                if !(x.is_finite() && (0.0..=10.0).contains(&x)) {
                    return Err(range_error(
                        origin,
                        format!("schedule[{i}].{group}.{name}"),
                        x,
                        0.0,
                        10.0,
                    ));
                }
                match slot {
                    0 => scales[g].kp = x,
                    1 => scales[g].ki = x,
                    _ => scales[g].kd = x,
                }
            }
        }
        out.points[i] = SchedulePoint {
            speed_rpm: v,
            radial: scales[0],
            axial: scales[1],
        };
    }
    Ok(out)
}

/// `[levitation]`: every key optional.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawLevitation {
    ramp_velocity_m_s: Option<f64>,
    ramp_accel_m_s2: Option<f64>,
    ramp_jerk_m_s3: Option<f64>,
    settle_s: Option<f64>,
    landing_target_x_m: Option<f64>,
    landing_target_y_m: Option<f64>,
    landing_target_z_m: Option<f64>,
    relevitate_after_amp_off_s: Option<f64>,
}

impl RawLevitation {
    /// Defaults: [`LevitationParams::DEFAULT`]'s limits; the rotor lands
    /// where it rests on the TDBs at a level base, x (up) at minus the
    /// radial clearance, y and z at 0.
    fn into_params(self, rig: &RigParams) -> LevitationParams {
        let d = LevitationParams::DEFAULT;
        let x = self
            .landing_target_x_m
            .unwrap_or(-rig.touchdown.radial_clearance_m);
        let y = self.landing_target_y_m.unwrap_or(0.0);
        let z = self.landing_target_z_m.unwrap_or(0.0);
        LevitationParams {
            ramp_velocity_m_s: self.ramp_velocity_m_s.unwrap_or(d.ramp_velocity_m_s),
            ramp_accel_m_s2: self.ramp_accel_m_s2.unwrap_or(d.ramp_accel_m_s2),
            ramp_jerk_m_s3: self.ramp_jerk_m_s3.unwrap_or(d.ramp_jerk_m_s3),
            settle_s: self.settle_s.unwrap_or(d.settle_s),
            landing_target_m: [x, y, x, y, z],
            relevitate_after_amp_off_s: self
                .relevitate_after_amp_off_s
                .unwrap_or(d.relevitate_after_amp_off_s),
        }
    }
}

/// The start mode from `start` or the older `start_enabled`.
fn start_of(raw: &RawController, origin: &str) -> Result<StartMode, ConfigError> {
    match (&raw.start, raw.start_enabled) {
        (Some(_), Some(_)) => Err(cfg_err(
            origin,
            "start",
            "both `start` and `start_enabled` are given; keep only `start = \"run\" | \"idle\" | \"levitate\"` (`start_enabled` is its older spelling)".into(),
        )),
        (Some(s), None) => match s.as_str() {
            "run" => Ok(StartMode::Run),
            "idle" => Ok(StartMode::Idle),
            "levitate" => Ok(StartMode::Levitate),
            other => Err(cfg_err(
                origin,
                "start",
                format!("\"{other}\" is not a start mode (allowed: \"run\", \"idle\", \"levitate\")"),
            )),
        },
        (None, Some(true)) | (None, None) => Ok(StartMode::Run),
        (None, Some(false)) => Ok(StartMode::Idle),
    }
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    kp_a_per_m: f64,
    ki_a_per_m_s: f64,
    kd_a_s_per_m: f64,
    d_filter_hz: f64,
    bias_current_a: f64,
    max_control_current_a: f64,
    max_coil_current_a: f64,
    #[serde(default)]
    setpoint_m: f64,
    trip_displacement_m: f64,
    #[serde(default)]
    filter: Vec<RawFilter>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawFilter {
    kind: String,
    freq_hz: Option<f64>,
    damping: Option<f64>,
    depth: Option<f64>,
    zero_hz: Option<f64>,
    pole_hz: Option<f64>,
}

/// The measurement filters of a group (`radial` or `axial`).
fn filters_of(
    raw: &RawAxis,
    group: &str,
    origin: &str,
) -> Result<[amb_control::Filter; amb_control::MAX_FILTERS], ConfigError> {
    use amb_control::{Filter, MAX_FILTERS};
    if raw.filter.len() > MAX_FILTERS {
        return Err(cfg_err(
            origin,
            &format!("{group}.filter"),
            format!(
                "{} filters given; at most {MAX_FILTERS} per axis",
                raw.filter.len()
            ),
        ));
    }
    let mut out = [Filter::None; MAX_FILTERS];
    for (k, f) in raw.filter.iter().enumerate() {
        let at = |key: &str| format!("{group}.filter[{k}].{key}");
        // A key the kind does not have, or one it needs and lacks.
        let extra = |key: &str, kind: &str, keys: &str| {
            cfg_err(
                origin,
                &at(key),
                format!("a {kind} has no {key} (its keys: kind, {keys})"),
            )
        };
        let need = |v: Option<f64>, key: &str, kind: &str| {
            v.ok_or_else(|| cfg_err(origin, &at(key), format!("a {kind} needs {key}")))
        };
        out[k] = match f.kind.as_str() {
            "notch" | "lowpass2" => {
                let keys = if f.kind == "notch" {
                    "freq_hz, damping, depth"
                } else {
                    "freq_hz, damping"
                };
                if f.zero_hz.is_some() {
                    return Err(extra("zero_hz", &f.kind, keys));
                }
                if f.pole_hz.is_some() {
                    return Err(extra("pole_hz", &f.kind, keys));
                }
                let freq_hz = need(f.freq_hz, "freq_hz", &f.kind)?;
                let damping = need(f.damping, "damping", &f.kind)?;
                if f.kind == "notch" {
                    Filter::Notch {
                        freq_hz,
                        damping,
                        depth: f.depth.unwrap_or(0.0),
                    }
                } else if f.depth.is_none() {
                    Filter::LowPass2 { freq_hz, damping }
                } else {
                    return Err(cfg_err(
                        origin,
                        &at("depth"),
                        "a lowpass2 has no depth (only notches do)".into(),
                    ));
                }
            }
            "lead_lag" => {
                for (key, v) in [
                    ("freq_hz", f.freq_hz),
                    ("damping", f.damping),
                    ("depth", f.depth),
                ] {
                    if v.is_some() {
                        return Err(extra(key, "lead_lag", "zero_hz, pole_hz"));
                    }
                }
                Filter::LeadLag {
                    zero_hz: need(f.zero_hz, "zero_hz", "lead_lag")?,
                    pole_hz: need(f.pole_hz, "pole_hz", "lead_lag")?,
                }
            }
            other => {
                return Err(cfg_err(
                    origin,
                    &at("kind"),
                    format!("\"{other}\" is not a filter kind (allowed: \"notch\", \"lowpass2\", \"lead_lag\")"),
                ))
            }
        };
    }
    Ok(out)
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawAxisOverride {
    kp_a_per_m: Option<f64>,
    ki_a_per_m_s: Option<f64>,
    kd_a_s_per_m: Option<f64>,
    d_filter_hz: Option<f64>,
    bias_current_a: Option<f64>,
    max_control_current_a: Option<f64>,
    max_coil_current_a: Option<f64>,
    setpoint_m: Option<f64>,
    trip_displacement_m: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawOverrides {
    x1: Option<RawAxisOverride>,
    y1: Option<RawAxisOverride>,
    x2: Option<RawAxisOverride>,
    y2: Option<RawAxisOverride>,
    z: Option<RawAxisOverride>,
}

impl RawAxisOverride {
    /// Whether this override sets the given field.
    fn sets(&self, field: &str) -> bool {
        match field {
            "kp_a_per_m" => self.kp_a_per_m.is_some(),
            "ki_a_per_m_s" => self.ki_a_per_m_s.is_some(),
            "kd_a_s_per_m" => self.kd_a_s_per_m.is_some(),
            "d_filter_hz" => self.d_filter_hz.is_some(),
            "bias_current_a" => self.bias_current_a.is_some(),
            "max_control_current_a" => self.max_control_current_a.is_some(),
            "max_coil_current_a" => self.max_coil_current_a.is_some(),
            "setpoint_m" => self.setpoint_m.is_some(),
            "trip_displacement_m" => self.trip_displacement_m.is_some(),
            _ => false,
        }
    }

    fn apply(
        &self,
        b: &RawAxis,
        filters: [amb_control::Filter; amb_control::MAX_FILTERS],
    ) -> AxisParams {
        AxisParams {
            filters,
            kp_a_per_m: self.kp_a_per_m.unwrap_or(b.kp_a_per_m),
            ki_a_per_m_s: self.ki_a_per_m_s.unwrap_or(b.ki_a_per_m_s),
            kd_a_s_per_m: self.kd_a_s_per_m.unwrap_or(b.kd_a_s_per_m),
            d_filter_hz: self.d_filter_hz.unwrap_or(b.d_filter_hz),
            bias_current_a: self.bias_current_a.unwrap_or(b.bias_current_a),
            max_control_current_a: self
                .max_control_current_a
                .unwrap_or(b.max_control_current_a),
            max_coil_current_a: self.max_coil_current_a.unwrap_or(b.max_coil_current_a),
            setpoint_m: self.setpoint_m.unwrap_or(b.setpoint_m),
            trip_displacement_m: self.trip_displacement_m.unwrap_or(b.trip_displacement_m),
        }
    }
}

/// Parse and validate a controller file's text for `rig` (which gives the
/// exchange period and the scaling). `origin` names the file in errors.
pub fn parse_controller(
    text: &str,
    origin: &str,
    rig: &RigParams,
) -> Result<ControllerParams, ConfigError> {
    let raw: RawController = parse_toml(text, origin)?;
    let start = start_of(&raw, origin)?;
    let x_target_given = raw.levitation.landing_target_x_m.is_some();
    if let Some(name) = &raw.rig_name {
        if *name != rig.name {
            return Err(ConfigError {
                file: origin.to_string(),
                key: "rig_name".into(),
                message: format!("rig_name = \"{name}\" but the rig loaded with it is \"{}\"; pair the files right or fix the name", rig.name),
            });
        }
    }
    let ov = [
        raw.axis.x1,
        raw.axis.y1,
        raw.axis.x2,
        raw.axis.y2,
        raw.axis.z,
    ];
    let mut axes = [AxisParams {
        kp_a_per_m: 0.0,
        ki_a_per_m_s: 0.0,
        kd_a_s_per_m: 0.0,
        d_filter_hz: 0.0,
        bias_current_a: 0.0,
        max_control_current_a: 0.0,
        max_coil_current_a: 0.0,
        setpoint_m: 0.0,
        trip_displacement_m: 0.0,
        filters: [amb_control::Filter::None; amb_control::MAX_FILTERS],
    }; AXES];
    let radial_filters = filters_of(&raw.radial, "radial", origin)?;
    let axial_filters = filters_of(&raw.axial, "axial", origin)?;
    for k in 0..AXES {
        let (base, f) = if k < 4 {
            (&raw.radial, radial_filters)
        } else {
            (&raw.axial, axial_filters)
        };
        axes[k] = ov[k].unwrap_or_default().apply(base, f);
    }
    // Which file key holds the value of an axis' field.
    let key_of = |axis: usize, field: &str| -> String {
        if field == "levitation.landing_target_m" {
            format!(
                "levitation.landing_target_{}_m",
                ["x", "y", "x", "y", "z"][axis]
            )
        } else if ov[axis].is_some_and(|o| o.sets(field)) {
            format!("axis.{}.{field}", AXIS_NAMES[axis])
        } else if axis < 4 {
            format!("radial.{field}")
        } else {
            format!("axial.{field}")
        }
    };
    let amp_max = rig.amplifier.max_current_a;
    for (k, a) in axes.iter().enumerate() {
        let v = a.max_coil_current_a;
        if !(v.is_finite() && v > 0.0 && v <= amp_max) {
            let mut e = range_error(origin, key_of(k, "max_coil_current_a"), v, 1e-6, amp_max);
            if v.is_finite() && v > amp_max {
                e.message.pop();
                e.message += ": the rig's amplifier.max_current_a)";
            }
            return Err(e);
        }
    }
    let timeout = raw.plant_timeout_periods.unwrap_or(20);
    if !(1..=100_000).contains(&timeout) {
        return Err(range_error(
            origin,
            "plant_timeout_periods".into(),
            timeout as f64,
            1.0,
            1e5,
        ));
    }
    let coordinates = coordinates_of(&raw, rig, origin)?;
    let schedule = schedule_of(&raw, origin)?;
    let params = ControllerParams {
        period_s: rig.period_s(),
        scaling: rig.scaling,
        axes,
        start,
        levitation: raw.levitation.into_params(rig),
        plant_timeout_periods: timeout as u32,
        coordinates,
        schedule,
    };
    // Before the controller's own ranges: a limit set by the rig is the
    // one to report (a NaN passes here and is refused there).
    check_against_rig(&params, rig, origin, &key_of)?;
    amb_control::validate(&params).map_err(|e| match e {
        ControlError::OutOfRange { axis: Some(k), field, value, min, max } => {
            let mut e = range_error(origin, key_of(k, field), value, min, max);
            if e.key == "levitation.landing_target_x_m" && !x_target_given {
                e.message += " (not given: the default is minus the rig's touchdown.radial_clearance_m); set it in [levitation]";
            }
            e
        }
        ControlError::OutOfRange { axis: None, field, value, min, max } if field.starts_with("levitation.") || field.starts_with("cog.") || field.starts_with("schedule") => range_error(origin, field.to_string(), value, min, max),
        ControlError::OutOfRange { axis: None, field, value, min, max } => ConfigError {
            file: origin.to_string(),
            key: field.to_string(),
            message: format!(
                "the rig gives the controller {field} = {} which is out of range (allowed {} ..= {}); check the rig's [interface]",
                num(value),
                num(min),
                num(max)
            ),
        },
    })?;
    Ok(params)
}

/// The controller's limits against the rig's geometry: each trip limit
/// above the rotor's reach inside its touchdown bearings at that sensor
/// (else the rotor resting on them trips the controller) and below the
/// sensors' full scale (else it can never fire); the setpoints and landing
/// targets inside the touchdown clearances.
fn check_against_rig(
    p: &ControllerParams,
    rig: &RigParams,
    origin: &str,
    key_of: &dyn Fn(usize, &str) -> String,
) -> Result<(), ConfigError> {
    let td = &rig.touchdown;
    let c = td.radial_clearance_m;
    let of_rig = format!("of the rig \"{}\"", rig.name);
    let full_scale = amb_plant::SENSOR_FULL_SCALE_COUNTS * rig.scaling.sensor_m_per_count;
    let err = |k: usize, field: &str, tail: String| -> ConfigError {
        let key = key_of(k, field);
        ConfigError {
            file: origin.to_string(),
            message: format!("{key} = {tail}"),
            key,
        }
    };
    for (k, a) in p.axes.iter().enumerate() {
        // The rotor's reach at this axis' sensor inside the TDBs.
        let (reach, what) = if k < 4 {
            let plane = k / 2;
            let f = amb_plant::tdb_reach_factor(td.z_m, rig.sensors.plane_z_m[plane]);
            if f == 1.0 {
                (c, format!("touchdown.radial_clearance_m {of_rig}"))
            } else {
                (
                    c * f,
                    format!(
                        "{} x touchdown.radial_clearance_m {of_rig}: sensor plane {} lies outboard of the touchdown bearings",
                        num(amb_plant::round_significant(f, 4, true)),
                        plane + 1
                    ),
                )
            }
        } else {
            (
                td.axial_clearance_m,
                format!("touchdown.axial_clearance_m {of_rig}"),
            )
        };
        let trip = a.trip_displacement_m;
        if trip <= reach {
            return Err(err(
                k,
                "trip_displacement_m",
                format!(
                    "{} must be larger than {}, the rotor's reach at the sensor inside its touchdown bearings ({what}): the rotor resting on them would trip the controller",
                    num(trip),
                    num(amb_plant::round_significant(reach, 4, true))
                ),
            ));
        }
        if trip >= full_scale {
            return Err(err(
                k,
                "trip_displacement_m",
                format!(
                    "{} must be smaller than the sensors' full scale {} ({} counts x interface.sensor_resolution_m_per_count {of_rig}): a reading saturates there, so the trip could never fire",
                    num(trip),
                    num(full_scale),
                    amb_plant::SENSOR_FULL_SCALE_COUNTS
                ),
            ));
        }
    }
    // Setpoints: the rotor line through the radial setpoints (at the sensor
    // planes) must lie strictly inside the clearance at both TDBs.
    let zs = rig.sensors.plane_z_m;
    for pair in [[0usize, 2], [1, 3]] {
        let (v1, v2) = (p.axes[pair[0]].setpoint_m, p.axes[pair[1]].setpoint_m);
        for (j, &zt) in td.z_m.iter().enumerate() {
            let x = if (zs[1] - zs[0]).abs() < 1e-12 {
                v1.abs().max(v2.abs())
            } else {
                v1 + (v2 - v1) * (zt - zs[0]) / (zs[1] - zs[0])
            };
            if x.abs() >= c {
                let k = if v2.abs() > v1.abs() {
                    pair[1]
                } else {
                    pair[0]
                };
                return Err(err(
                    k,
                    "setpoint_m",
                    format!(
                        "{} puts the rotor outside its touchdown clearance: through the setpoints at both sensor planes it would sit at {} m at TDB{}; allowed strictly within +-{} m there (touchdown.radial_clearance_m {of_rig})",
                        num(p.axes[k].setpoint_m),
                        num(x),
                        j + 1,
                        num(c)
                    ),
                ));
            }
        }
    }
    let sz = p.axes[4].setpoint_m;
    if sz.abs() >= td.axial_clearance_m {
        return Err(err(
            4,
            "setpoint_m",
            format!(
                "{} puts the rotor outside its axial touchdown clearance; allowed strictly within +-{} m (touchdown.axial_clearance_m {of_rig})",
                num(sz),
                num(td.axial_clearance_m)
            ),
        ));
    }
    // Landing targets: where the rotor can be, on the TDBs at most.
    for (k, (lim, what)) in [
        (c, "radial"),
        (c, "radial"),
        (c, "radial"),
        (c, "radial"),
        (td.axial_clearance_m, "axial"),
    ]
    .into_iter()
    .enumerate()
    {
        let v = p.levitation.landing_target_m[k];
        if v.abs() > lim {
            let key = key_of(k, "levitation.landing_target_m");
            return Err(ConfigError {
                file: origin.to_string(),
                message: format!(
                    "{key} = {} is out of range (allowed {} ..= {}: within touchdown.{what}_clearance_m {of_rig})",
                    num(v),
                    num(-lim),
                    num(lim)
                ),
                key,
            });
        }
    }
    Ok(())
}

/// Read, parse and validate a controller file for `rig`.
pub fn load_controller(path: &Path, rig: &RigParams) -> Result<ControllerParams, ConfigError> {
    let text = read(path)?;
    parse_controller(&text, &path.display().to_string(), rig)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_like_an_operator_writes_them() {
        assert_eq!(num(-0.0003), "-0.0003");
        assert_eq!(num(1e-5), "1e-5");
        assert_eq!(num(0.01), "0.01");
        assert_eq!(num(10000.0), "10000");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1e7), "1e7");
    }

    #[test]
    fn key_at_finds_table_and_key() {
        let t = "name = \"x\"\n[amb1]\nz_m = 0.0\n  air_gap_m = 1\n[axis.x1]\nkp = 3\n";
        assert_eq!(key_at(t, t.find("air_gap").unwrap()), "amb1.air_gap_m");
        assert_eq!(key_at(t, t.find("\"x\"").unwrap()), "name");
        assert_eq!(key_at(t, t.find("kp").unwrap()), "axis.x1.kp");
        assert_eq!(key_at(t, t.find("[amb1]").unwrap()), "amb1");
    }
}
