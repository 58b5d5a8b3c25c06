//! The controller file (`configs/controllers/*.toml`): its raw serde
//! form, validated for its rig into [`ControllerParams`] (see the crate
//! docs for the tables and the checks against the rig).

use crate::error::{format_number, parse_toml, read, ConfigError, ConfigErrorKind};
use amb_control::tunable::{FilterField, Group};
use amb_control::{
    AxisParams, CogParams, ControlError, ControllerParams, Coordinates, Filter, GainSchedule,
    LevitationParams, PidGains, SchedulePoint, StartMode, MAX_SCHEDULE_POINTS,
};
use amb_plant::RigParams;
use amb_signals::{AXES, AXIS_NAMES};
use serde::Deserialize;
use std::fmt::Write as _;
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
    checked(raw, origin, rig, false).map_err(|e| e.located_in(text))
}

/// The controller parameters of a file's raw form, validated for `rig`.
/// `index_filters`: a filter value out of range is named with its slot,
/// `radial.filter[2].freq_hz` ([`check_tuned`]), else by its group's key
/// alone, `radial.filter.freq_hz` (the file's errors as they always were).
fn checked(
    raw: RawController,
    origin: &str,
    rig: &RigParams,
    index_filters: bool,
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
            let key = match filter_slot(&params, k, field) {
                Some((slot, f)) if index_filters => {
                    format!("{}.filter[{slot}].{}", Group::of_axis(k).key(), f.key())
                }
                _ => key_of(k, field),
            };
            let mut e = ConfigError::out_of_range(origin, key, value, min, max);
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

/// The slot of axis `k`'s filter that [`amb_control::validate`] refused
/// with `field` (`filter.freq_hz`, ...): the first whose value of that
/// field is outside its range (validate checks slot by slot and stops at
/// the first refusal, with the same ranges).
fn filter_slot(p: &ControllerParams, k: usize, field: &str) -> Option<(usize, FilterField)> {
    let f = FilterField::of_key(field.strip_prefix("filter.")?)?;
    let slot = p.axes.get(k)?.filters.iter().position(|flt| {
        match (f.get(flt), f.range(flt, p.period_s)) {
            (Some(v), Some((min, max))) => !(v.is_finite() && v >= min && v <= max),
            _ => false,
        }
    })?;
    Some((slot, f))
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

/// The `file` of [`to_toml`]'s errors ([`check_tuned`] puts its `origin`
/// there).
pub const TUNED_ORIGIN: &str = "(controller parameters)";

/// A float as TOML reads it back to the same bits: Rust's shortest
/// round-trip form (`{:?}`: `16000.0`, `1e-7`, `1.5e300`, always with a
/// `.` or an exponent, so TOML sees a float, never an integer), `nan`,
/// `inf`, `-inf`.
pub fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{v:?}")
    }
}

/// A TOML basic string (quoted, `"` `\` and control characters escaped).
fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Bit-for-bit equality of two values made of floats (their `{:?}` forms:
/// the shortest round-trip representation, distinct for distinct bits
/// except NaN payloads).
fn same_bits<T: std::fmt::Debug>(a: &T, b: &T) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

/// `key = value` lines of one axis table (every [`AxisParams`] key but the
/// filters).
fn write_axis(out: &mut String, a: &AxisParams) {
    for (key, v) in [
        ("kp_a_per_m", a.kp_a_per_m),
        ("ki_a_per_m_s", a.ki_a_per_m_s),
        ("kd_a_s_per_m", a.kd_a_s_per_m),
        ("d_filter_hz", a.d_filter_hz),
        ("bias_current_a", a.bias_current_a),
        ("max_control_current_a", a.max_control_current_a),
        ("max_coil_current_a", a.max_coil_current_a),
        ("setpoint_m", a.setpoint_m),
        ("trip_displacement_m", a.trip_displacement_m),
    ] {
        let _ = writeln!(out, "{key} = {}", toml_float(v));
    }
}

/// `[[<group>.filter]]` tables of one group (the filters of its first
/// axis); an error for a filter list the file cannot express (the axes of
/// the group differ, or an empty slot before a filter).
fn write_filters(out: &mut String, p: &ControllerParams, group: Group) -> Result<(), ConfigError> {
    let axes = group.axes();
    let first = &p.axes[axes.start].filters;
    for k in axes.clone().skip(1) {
        if !same_bits(&p.axes[k].filters, first) {
            return Err(ConfigError::at_key(
                TUNED_ORIGIN,
                format!("{}.filter", group.key()),
                format!(
                    "the measurement filters of axis {} differ from those of axis {}; a controller file has one filter list per group ([[{}.filter]] for {}), so this set cannot be written",
                    AXIS_NAMES[k],
                    AXIS_NAMES[axes.start],
                    group.key(),
                    axes.clone().map(|k| AXIS_NAMES[k]).collect::<Vec<_>>().join(", "),
                ),
            )
            .with_kind(ConfigErrorKind::Inconsistent));
        }
    }
    let used = first
        .iter()
        .rposition(|f| *f != Filter::None)
        .map_or(0, |i| i + 1);
    for (i, f) in first[..used].iter().enumerate() {
        let _ = writeln!(out, "\n[[{}.filter]]", group.key());
        let (kind, fields): (&str, &[FilterField]) = match f {
            Filter::None => {
                return Err(ConfigError::at_key(
                    TUNED_ORIGIN,
                    format!("{}.filter[{i}]", group.key()),
                    format!(
                        "an empty filter slot before slot {}; a controller file lists the filters from the first slot on without gaps, so this set cannot be written",
                        used - 1
                    ),
                )
                .with_kind(ConfigErrorKind::Inconsistent));
            }
            Filter::Notch { .. } => (
                "notch",
                &[
                    FilterField::FreqHz,
                    FilterField::Damping,
                    FilterField::Depth,
                ],
            ),
            Filter::LowPass2 { .. } => ("lowpass2", &[FilterField::FreqHz, FilterField::Damping]),
            Filter::LeadLag { .. } => ("lead_lag", &[FilterField::ZeroHz, FilterField::PoleHz]),
        };
        let _ = writeln!(out, "kind = \"{kind}\"");
        for field in fields {
            if let Some(v) = field.get(f) {
                let _ = writeln!(out, "{} = {}", field.key(), toml_float(v));
            }
        }
    }
    Ok(())
}

/// The controller file of a parameter set for the rig named `rig_name`:
/// complete and explicit, so that [`parse_controller`] reads it back, for
/// that rig, to a [`ControllerParams`] equal to `p` bit for bit (the
/// period, the scaling and the COG geometry come from the rig, as for any
/// controller file; the schedule's unused slots read back as
/// [`SchedulePoint::ONE`]).
///
/// Written: a header comment (written by `amb tune --save`, the rig, a
/// complete parameter set), `rig_name`, `start`, `coordinates`,
/// `plant_timeout_periods`; `[radial]` with x1's values and its
/// `[[radial.filter]]` list, `[axial]` with z's and `[[axial.filter]]`;
/// `[axis.x1]` .. `[axis.z]` with every per-axis key of every axis (so an
/// error about a per-axis value names `axis.<name>.<key>`); `[levitation]`
/// with every key; `[cog.translation]` and `[cog.tilt]` in COG
/// coordinates; every `[[schedule]]` point with both groups' multipliers.
/// Floats in their shortest round-trip form ([`toml_float`]).
///
/// Errors (file [`TUNED_ORIGIN`]) for what a controller file cannot
/// express: radial axes whose filters differ (`radial.filter`), an empty
/// filter slot before a filter (`radial.filter[1]`), landing targets of x1
/// and x2 (or y1 and y2) that differ (`levitation.landing_target_x_m`).
pub fn to_toml(p: &ControllerParams, rig_name: &str) -> Result<String, ConfigError> {
    let lev = &p.levitation;
    for (key, a, b) in [("x", 0, 2), ("y", 1, 3)] {
        let (va, vb) = (lev.landing_target_m[a], lev.landing_target_m[b]);
        if !same_bits(&va, &vb) {
            return Err(ConfigError::at_key(
                TUNED_ORIGIN,
                format!("levitation.landing_target_{key}_m"),
                format!(
                    "the landing targets of {} ({}) and {} ({}) differ; a controller file has one for both, so this set cannot be written",
                    AXIS_NAMES[a],
                    format_number(va),
                    AXIS_NAMES[b],
                    format_number(vb)
                ),
            )
            .with_kind(ConfigErrorKind::Inconsistent));
        }
    }
    let mut out = String::with_capacity(8 * 1024);
    let _ = writeln!(
        out,
        "# Controller parameters written by `amb tune --save` for the rig {}.\n\
         # A complete parameter set: every key is written explicitly (no\n\
         # defaults apply) and every axis has all its values in its own\n\
         # [axis.<name>] table ([radial] holds x1's, [axial] z's), so this\n\
         # file reads back to exactly the parameters that were running.\n",
        toml_string(rig_name)
    );
    let _ = writeln!(out, "rig_name = {}", toml_string(rig_name));
    let start = match p.start {
        StartMode::Run => "run",
        StartMode::Idle => "idle",
        StartMode::Levitate => "levitate",
    };
    let _ = writeln!(out, "start = \"{start}\"");
    let coordinates = match p.coordinates {
        Coordinates::Bearing => "bearing",
        Coordinates::Cog(_) => "cog",
    };
    let _ = writeln!(out, "coordinates = \"{coordinates}\"");
    let _ = writeln!(out, "plant_timeout_periods = {}", p.plant_timeout_periods);
    for group in Group::ALL {
        let _ = writeln!(out, "\n[{}]", group.key());
        write_axis(&mut out, &p.axes[group.axes().start]);
        write_filters(&mut out, p, group)?;
    }
    for (k, a) in p.axes.iter().enumerate() {
        let _ = writeln!(out, "\n[axis.{}]", AXIS_NAMES[k]);
        write_axis(&mut out, a);
    }
    let _ = writeln!(out, "\n[levitation]");
    for (key, v) in [
        ("ramp_velocity_m_s", lev.ramp_velocity_m_s),
        ("ramp_accel_m_s2", lev.ramp_accel_m_s2),
        ("ramp_jerk_m_s3", lev.ramp_jerk_m_s3),
        ("settle_s", lev.settle_s),
        ("landing_target_x_m", lev.landing_target_m[0]),
        ("landing_target_y_m", lev.landing_target_m[1]),
        ("landing_target_z_m", lev.landing_target_m[4]),
        ("relevitate_after_amp_off_s", lev.relevitate_after_amp_off_s),
    ] {
        let _ = writeln!(out, "{key} = {}", toml_float(v));
    }
    if let Coordinates::Cog(c) = &p.coordinates {
        for (name, g) in [("translation", &c.translation), ("tilt", &c.tilt)] {
            let _ = writeln!(out, "\n[cog.{name}]");
            for (key, v) in [
                ("kp_a_per_m", g.kp_a_per_m),
                ("ki_a_per_m_s", g.ki_a_per_m_s),
                ("kd_a_s_per_m", g.kd_a_s_per_m),
                ("d_filter_hz", g.d_filter_hz),
            ] {
                let _ = writeln!(out, "{key} = {}", toml_float(v));
            }
        }
    }
    let n = p.schedule.len.min(MAX_SCHEDULE_POINTS);
    for pt in &p.schedule.points[..n] {
        let _ = writeln!(out, "\n[[schedule]]");
        let _ = writeln!(out, "speed_rpm = {}", toml_float(pt.speed_rpm));
        for (name, s) in [("radial", &pt.radial), ("axial", &pt.axial)] {
            let _ = writeln!(
                out,
                "{name} = {{ kp_scale = {}, ki_scale = {}, kd_scale = {} }}",
                toml_float(s.kp),
                toml_float(s.ki),
                toml_float(s.kd)
            );
        }
    }
    Ok(out)
}

/// Check a tuned parameter set (from [`amb_control::tunable::Param::set`])
/// against exactly the checks of a controller file for `rig`: it is written
/// with [`to_toml`] (as `rig_name`, which must be the rig's name) and read
/// back with the controller file's parser, so an error names the key
/// (`axis.y2.kp_a_per_m`, `radial.filter[0].freq_hz`), the value and the
/// allowed range as a file's would, with `origin` as its file. One
/// difference: a filter value is named with its slot
/// (`radial.filter[0].freq_hz`), where a file's error says
/// `radial.filter.freq_hz`. The errors carry no span (the text is not a
/// file anyone wrote).
///
/// `Ok`: the parameters as read back, equal to `p` bit for bit (unused
/// schedule slots as [`SchedulePoint::ONE`]). Also an error
/// ([`ConfigErrorKind::Inconsistent`]) when what the rig gives (period,
/// scaling, COG geometry) is not what `p` has, and for a set
/// [`to_toml`] cannot write.
pub fn check_tuned(
    p: &ControllerParams,
    rig: &RigParams,
    rig_name: &str,
    origin: &str,
) -> Result<ControllerParams, ConfigError> {
    let text = to_toml(p, rig_name).map_err(|e| ConfigError {
        file: origin.to_string(),
        ..e
    })?;
    let raw: RawController = parse_toml(&text, origin)?;
    let q = checked(raw, origin, rig, true)?;
    let of_rig = |key: &str, what: &str, tuned: String, from_rig: String| {
        ConfigError::at_key(
            origin,
            key,
            format!(
                "the tuned set has {tuned} but the rig \"{}\" gives {from_rig}; {what} is not tunable: tune the parameters loaded for this rig",
                rig.name
            ),
        )
        .with_kind(ConfigErrorKind::Inconsistent)
    };
    if !same_bits(&p.period_s, &q.period_s) {
        return Err(of_rig(
            "period_s",
            "the exchange period",
            format!("period_s = {}", format_number(p.period_s)),
            format!(
                "{} (1 / interface.exchange_rate_hz)",
                format_number(q.period_s)
            ),
        ));
    }
    if !same_bits(&p.scaling, &q.scaling) {
        return Err(of_rig(
            "scaling",
            "the interface scaling",
            format!("{:?}", p.scaling),
            format!("{:?}", q.scaling),
        ));
    }
    if let (Coordinates::Cog(a), Coordinates::Cog(b)) = (&p.coordinates, &q.coordinates) {
        if !same_bits(
            &(a.sensor_z_m, a.bearing_z_m, a.cog_z_m),
            &(b.sensor_z_m, b.bearing_z_m, b.cog_z_m),
        ) {
            return Err(of_rig(
                "cog",
                "the COG geometry",
                format!(
                    "sensor planes {:?} m, AMBs {:?} m, centre of mass {} m",
                    a.sensor_z_m, a.bearing_z_m, a.cog_z_m
                ),
                format!(
                    "sensor planes {:?} m, AMBs {:?} m, centre of mass {} m",
                    b.sensor_z_m, b.bearing_z_m, b.cog_z_m
                ),
            ));
        }
    }
    let mut expected = *p;
    for pt in &mut expected.schedule.points[p.schedule.len.min(MAX_SCHEDULE_POINTS)..] {
        *pt = SchedulePoint::ONE;
    }
    if !same_bits(&expected, &q) {
        return Err(ConfigError::new(
            origin,
            "",
            "the tuned parameter set does not read back as written (a bug of to_toml): not applied",
        )
        .with_kind(ConfigErrorKind::Inconsistent));
    }
    Ok(q)
}
