//! The controller file (`configs/controllers/*.toml`): its raw serde
//! form, validated for its rig into [`ControllerParams`] (see the crate
//! docs for the tables and the checks against the rig).

use crate::error::{format_number, parse_toml, read, ConfigError, ConfigErrorKind};
use amb_control::{
    AxisParams, CogParams, ControlError, ControllerParams, Coordinates, GainSchedule,
    LevitationParams, PidGains, StartMode,
};
use amb_plant::RigParams;
use amb_signals::{AXES, AXIS_NAMES};
use serde::Deserialize;
use std::path::Path;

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
                return Err(ConfigError::at_key(
                    origin,
                    "cog",
                    "[cog] gains are given but coordinates is \"bearing\" (the default); set coordinates = \"cog\" or drop [cog]",
                ).with_kind(ConfigErrorKind::Inconsistent));
            }
            return Ok(Coordinates::Bearing);
        }
        Some("cog") => match &raw.cog {
            Some(c) => c,
            None => {
                return Err(ConfigError::at_key(
                    origin,
                    "cog",
                    "coordinates = \"cog\" needs [cog.translation] and [cog.tilt] gain tables",
                )
                .with_kind(ConfigErrorKind::MissingKey))
            }
        },
        Some(other) => {
            return Err(ConfigError::at_key(
                origin,
                "coordinates",
                format!("\"{other}\" is not a coordinate choice (allowed: \"bearing\", \"cog\")"),
            )
            .with_kind(ConfigErrorKind::Invalid))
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
        return Err(ConfigError::at_key(
            origin,
            "schedule",
            format!("{n} schedule points given; at most {MAX_SCHEDULE_POINTS}"),
        )
        .with_kind(ConfigErrorKind::OutOfRange));
    }
    let mut out = GainSchedule::NONE;
    out.len = n;
    for (i, p) in raw.schedule.iter().enumerate() {
        let key = format!("schedule[{i}].speed_rpm");
        let v = p.speed_rpm;
        ConfigError::check_range(origin, &key, v, 0.0, 1e6)?;
        if i > 0 && v <= raw.schedule[i - 1].speed_rpm {
            return Err(ConfigError::at_key(
                origin,
                &key,
                format!(
                    "{} must be larger than schedule[{}].speed_rpm = {} (points by strictly increasing speed)",
                    format_number(v),
                    i - 1,
                    format_number(raw.schedule[i - 1].speed_rpm)
                ),
            ).with_kind(ConfigErrorKind::Inconsistent));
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
                let key = format!("schedule[{i}].{group}.{name}");
                ConfigError::check_range(origin, key, x, 0.0, 10.0)?;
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
        (Some(_), Some(_)) => Err(ConfigError::at_key(
            origin,
            "start",
            "both `start` and `start_enabled` are given; keep only `start = \"run\" | \"idle\" | \"levitate\"` (`start_enabled` is its older spelling)",
        ).with_kind(ConfigErrorKind::Inconsistent)),
        (Some(s), None) => match s.as_str() {
            "run" => Ok(StartMode::Run),
            "idle" => Ok(StartMode::Idle),
            "levitate" => Ok(StartMode::Levitate),
            other => Err(ConfigError::at_key(
                origin,
                "start",
                format!("\"{other}\" is not a start mode (allowed: \"run\", \"idle\", \"levitate\")"),
            ).with_kind(ConfigErrorKind::Invalid)),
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
        return Err(ConfigError::at_key(
            origin,
            format!("{group}.filter"),
            format!(
                "{} filters given; at most {MAX_FILTERS} per axis",
                raw.filter.len()
            ),
        )
        .with_kind(ConfigErrorKind::OutOfRange));
    }
    let mut out = [Filter::None; MAX_FILTERS];
    for (k, f) in raw.filter.iter().enumerate() {
        let at = |key: &str| format!("{group}.filter[{k}].{key}");
        // A key the kind does not have, or one it needs and lacks.
        let extra = |key: &str, kind: &str, keys: &str| {
            ConfigError::at_key(
                origin,
                at(key),
                format!("a {kind} has no {key} (its keys: kind, {keys})"),
            )
            .with_kind(ConfigErrorKind::UnknownKey)
        };
        let need = |v: Option<f64>, key: &str, kind: &str| {
            v.ok_or_else(|| {
                ConfigError::at_key(origin, at(key), format!("a {kind} needs {key}"))
                    .with_kind(ConfigErrorKind::MissingKey)
            })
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
                    return Err(ConfigError::at_key(
                        origin,
                        at("depth"),
                        "a lowpass2 has no depth (only notches do)",
                    ).with_kind(ConfigErrorKind::UnknownKey));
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
                return Err(ConfigError::at_key(
                    origin,
                    at("kind"),
                    format!("\"{other}\" is not a filter kind (allowed: \"notch\", \"lowpass2\", \"lead_lag\")"),
                ).with_kind(ConfigErrorKind::Invalid))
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
    checked(raw, origin, rig).map_err(|e| e.located_in(text))
}

/// The controller parameters of a file's raw form, validated for `rig`.
fn checked(
    raw: RawController,
    origin: &str,
    rig: &RigParams,
) -> Result<ControllerParams, ConfigError> {
    let start = start_of(&raw, origin)?;
    let x_target_given = raw.levitation.landing_target_x_m.is_some();
    if let Some(name) = &raw.rig_name {
        ConfigError::check_name(origin, "rig_name", name)?;
        if *name != rig.name {
            return Err(ConfigError::new(
                origin,
                "rig_name",
                format!("rig_name = \"{name}\" but the rig loaded with it is \"{}\"; pair the files right or fix the name", rig.name),
            )
            .with_kind(ConfigErrorKind::Inconsistent)
            .with_value(format!("\"{name}\"")));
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
            let mut e = ConfigError::out_of_range(
                origin,
                key_of(k, "max_coil_current_a"),
                v,
                1e-6,
                amp_max,
            );
            if v.is_finite() && v > amp_max {
                e = e.with_kind(ConfigErrorKind::Inconsistent);
                e.message.pop();
                e.message += ": the rig's amplifier.max_current_a)";
            }
            return Err(e);
        }
    }
    let timeout = raw.plant_timeout_periods.unwrap_or(20);
    ConfigError::check_range(origin, "plant_timeout_periods", timeout as f64, 1.0, 1e5)?;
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
            let mut e = ConfigError::out_of_range(origin, key_of(k, field), value, min, max);
            if e.key == "levitation.landing_target_x_m" && !x_target_given {
                e.message += " (not given: the default is minus the rig's touchdown.radial_clearance_m); set it in [levitation]";
            }
            e
        }
        ControlError::OutOfRange { axis: None, field, value, min, max } if field.starts_with("levitation.") || field.starts_with("cog.") || field.starts_with("schedule") => ConfigError::out_of_range(origin, field.to_string(), value, min, max),
        ControlError::OutOfRange { axis: None, field, value, min, max } => {
            let e = ConfigError::out_of_range(origin, field, value, min, max);
            let message = format!(
                "the rig gives the controller {field} = {} which is out of range (allowed {}); check the rig's [interface]",
                e.value.as_deref().unwrap_or_default(),
                e.allowed.as_deref().unwrap_or_default(),
            );
            ConfigError { message, ..e }
        }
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
        ConfigError::new(origin, &key, format!("{key} = {tail}"))
            .with_kind(ConfigErrorKind::Inconsistent)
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
                        format_number(amb_plant::round_significant(f, 4, true)),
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
                    format_number(trip),
                    format_number(amb_plant::round_significant(reach, 4, true))
                ),
            ));
        }
        if trip >= full_scale {
            return Err(err(
                k,
                "trip_displacement_m",
                format!(
                    "{} must be smaller than the sensors' full scale {} ({} counts x interface.sensor_resolution_m_per_count {of_rig}): a reading saturates there, so the trip could never fire",
                    format_number(trip),
                    format_number(full_scale),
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
                        format_number(p.axes[k].setpoint_m),
                        format_number(x),
                        j + 1,
                        format_number(c)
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
                format_number(sz),
                format_number(td.axial_clearance_m)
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
            let e = ConfigError::out_of_range(origin, key, v, -lim, lim);
            let message = format!(
                "{} = {} is out of range (allowed {}: within touchdown.{what}_clearance_m {of_rig})",
                e.key,
                e.value.as_deref().unwrap_or_default(),
                e.allowed.as_deref().unwrap_or_default(),
            );
            return Err(ConfigError { message, ..e }.with_kind(ConfigErrorKind::Inconsistent));
        }
    }
    Ok(())
}

/// Read, parse and validate a controller file for `rig`.
pub fn load_controller(path: &Path, rig: &RigParams) -> Result<ControllerParams, ConfigError> {
    let text = read(path)?;
    parse_controller(&text, &path.display().to_string(), rig)
}
