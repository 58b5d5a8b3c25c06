//! The table of tunable parameters: what online tuning (the web panel,
//! `amb tune`, later XCP calibration) may change while the loop runs, named
//! by the controller file's own keys, so a value shown, tuned and saved has
//! one name everywhere.
//!
//! # Keys
//!
//! - `axis.<x1|y1|x2|y2|z>.<field>` ([`AxisField`]): `kp_a_per_m`,
//!   `ki_a_per_m_s`, `kd_a_s_per_m`, `d_filter_hz`, `bias_current_a`,
//!   `setpoint_m` (the position offset). Every axis, in both coordinate
//!   kinds (in COG coordinates the radial axes' gains are kept, and saved,
//!   but the radial loops run on the `cog.*` gains).
//! - `<radial|axial>.filter[K].<field>` ([`FilterField`]), `K` in
//!   `0 .. MAX_FILTERS`: `freq_hz`, `damping`, `depth` of a notch,
//!   `freq_hz`, `damping` of a lowpass2, `zero_hz`, `pole_hz` of a lead-lag.
//!   The file has the measurement filters per group ([`Group`]: `radial` =
//!   x1, y1, x2, y2; `axial` = z), so a filter key reads the group's first
//!   axis and sets the filter of every axis of the group. Only keys of
//!   filters that exist apply (a notch has no `zero_hz`, an empty slot has
//!   no key).
//! - `cog.<translation|tilt>.<field>` ([`GainField`]): `kp_a_per_m`,
//!   `ki_a_per_m_s`, `kd_a_s_per_m`, `d_filter_hz`; only with
//!   [`Coordinates::Cog`].
//!
//! # Ranges: one source
//!
//! [`Param::static_range`] gives the range [`validate`](crate::validate)
//! enforces for the value, and `validate` takes its ranges from the same
//! functions ([`GainField::range`], [`AxisField::range`],
//! [`FilterField::range`]): the numbers are written once. The controller
//! file adds checks against its rig (setpoints inside the touchdown
//! clearance, ...); amb-config's `check_tuned` applies those to a tuned set.
//!
//! # Use
//!
//! ```
//! use amb_control::{seed_controller, tunable::Param, validate};
//! use amb_signals::Scaling;
//! let mut p = seed_controller(1e-4, Scaling { sensor_m_per_count: 1e-7, current_a_per_count: 1e-3 });
//! let k = Param::parse("axis.y2.kp_a_per_m").unwrap();
//! assert_eq!(k.get(&p), Some(16_000.0));
//! assert_eq!(k.unit(), "A/m");
//! assert_eq!(k.static_range(&p), Some((0.0, 1e7)));
//! k.set(&mut p, 18_000.0).unwrap();
//! assert!(validate(&p).is_ok());
//! assert_eq!(p.axes[3].kp_a_per_m, 18_000.0);
//! ```
//!
//! No allocation: keys are parsed from `&str` and written to any
//! [`core::fmt::Write`] ([`Param::write_key`]; [`Param`] is
//! [`Display`](core::fmt::Display), so with `std` `param.to_string()` is
//! the key).
use crate::{AxisParams, ControllerParams, Coordinates, Filter, PidGains, MAX_FILTERS};
use amb_signals::{AXES, AXIS_NAMES};
use core::f64::consts::PI;
use core::fmt;

/// A PID gain of an axis or of a COG coordinate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GainField {
    /// `kp_a_per_m`: proportional gain, A/m; 0..=1e7.
    Kp,
    /// `ki_a_per_m_s`: integral gain, A/(m s); 0..=1e10.
    Ki,
    /// `kd_a_s_per_m`: derivative gain, A s/m; 0..=1e4.
    Kd,
    /// `d_filter_hz`: derivative filter cut-off, Hz; 1e-3 ..=
    /// `(1 - 1e-9) / (pi T)` (the Tustin pole stays positive).
    DFilterHz,
}

impl GainField {
    /// Every gain, in key order.
    pub const ALL: [GainField; 4] = [
        GainField::Kp,
        GainField::Ki,
        GainField::Kd,
        GainField::DFilterHz,
    ];

    /// The file key (`kp_a_per_m`, ...).
    pub const fn key(self) -> &'static str {
        match self {
            GainField::Kp => "kp_a_per_m",
            GainField::Ki => "ki_a_per_m_s",
            GainField::Kd => "kd_a_s_per_m",
            GainField::DFilterHz => "d_filter_hz",
        }
    }

    /// The unit: `A/m`, `A/(m s)`, `A s/m`, `Hz`.
    pub const fn unit(self) -> &'static str {
        match self {
            GainField::Kp => "A/m",
            GainField::Ki => "A/(m s)",
            GainField::Kd => "A s/m",
            GainField::DFilterHz => "Hz",
        }
    }

    /// The allowed range `(min, max)` at the exchange period `period_s`
    /// (s), both ends included; the one source of [`crate::validate`]'s
    /// gain ranges.
    pub fn range(self, period_s: f64) -> (f64, f64) {
        match self {
            GainField::Kp => (0.0, 1e7),
            GainField::Ki => (0.0, 1e10),
            GainField::Kd => (0.0, 1e4),
            GainField::DFilterHz => (1e-3, 1.0 / (PI * period_s) * (1.0 - 1e-9)),
        }
    }

    /// The value in `g`.
    pub fn get(self, g: &PidGains) -> f64 {
        match self {
            GainField::Kp => g.kp_a_per_m,
            GainField::Ki => g.ki_a_per_m_s,
            GainField::Kd => g.kd_a_s_per_m,
            GainField::DFilterHz => g.d_filter_hz,
        }
    }

    /// Set the value in `g`.
    pub fn set(self, g: &mut PidGains, v: f64) {
        match self {
            GainField::Kp => g.kp_a_per_m = v,
            GainField::Ki => g.ki_a_per_m_s = v,
            GainField::Kd => g.kd_a_s_per_m = v,
            GainField::DFilterHz => g.d_filter_hz = v,
        }
    }
}

/// A tunable field of one axis ([`AxisParams`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AxisField {
    /// `kp_a_per_m`, A/m; 0..=1e7.
    Kp,
    /// `ki_a_per_m_s`, A/(m s); 0..=1e10.
    Ki,
    /// `kd_a_s_per_m`, A s/m; 0..=1e4.
    Kd,
    /// `d_filter_hz`, Hz; 1e-3 ..= `(1 - 1e-9) / (pi T)`.
    DFilterHz,
    /// `bias_current_a`, A; 0 ..= the axis' `max_coil_current_a`.
    BiasCurrentA,
    /// `setpoint_m`, the position offset, m; `-trip ..= trip` (the axis'
    /// `trip_displacement_m`).
    SetpointM,
}

impl AxisField {
    /// Every field, in key order.
    pub const ALL: [AxisField; 6] = [
        AxisField::Kp,
        AxisField::Ki,
        AxisField::Kd,
        AxisField::DFilterHz,
        AxisField::BiasCurrentA,
        AxisField::SetpointM,
    ];

    /// The PID gain this field is, if it is one.
    pub const fn gain(self) -> Option<GainField> {
        match self {
            AxisField::Kp => Some(GainField::Kp),
            AxisField::Ki => Some(GainField::Ki),
            AxisField::Kd => Some(GainField::Kd),
            AxisField::DFilterHz => Some(GainField::DFilterHz),
            AxisField::BiasCurrentA | AxisField::SetpointM => None,
        }
    }

    /// The file key (`kp_a_per_m`, ..., `bias_current_a`, `setpoint_m`).
    pub const fn key(self) -> &'static str {
        match self {
            AxisField::BiasCurrentA => "bias_current_a",
            AxisField::SetpointM => "setpoint_m",
            AxisField::Kp => GainField::Kp.key(),
            AxisField::Ki => GainField::Ki.key(),
            AxisField::Kd => GainField::Kd.key(),
            AxisField::DFilterHz => GainField::DFilterHz.key(),
        }
    }

    /// The unit: the gains' (see [`GainField::unit`]), `A`, `m`.
    pub const fn unit(self) -> &'static str {
        match self {
            AxisField::BiasCurrentA => "A",
            AxisField::SetpointM => "m",
            AxisField::Kp => GainField::Kp.unit(),
            AxisField::Ki => GainField::Ki.unit(),
            AxisField::Kd => GainField::Kd.unit(),
            AxisField::DFilterHz => GainField::DFilterHz.unit(),
        }
    }

    /// The allowed range `(min, max)` for axis `a` at period `period_s`,
    /// both ends included; the one source of [`crate::validate`]'s ranges
    /// of these fields (the landing target shares the setpoint's).
    pub fn range(self, a: &AxisParams, period_s: f64) -> (f64, f64) {
        match self {
            AxisField::BiasCurrentA => (0.0, a.max_coil_current_a),
            AxisField::SetpointM => (-a.trip_displacement_m, a.trip_displacement_m),
            AxisField::Kp => GainField::Kp.range(period_s),
            AxisField::Ki => GainField::Ki.range(period_s),
            AxisField::Kd => GainField::Kd.range(period_s),
            AxisField::DFilterHz => GainField::DFilterHz.range(period_s),
        }
    }

    /// The value in `a`.
    pub fn get(self, a: &AxisParams) -> f64 {
        match self {
            AxisField::BiasCurrentA => a.bias_current_a,
            AxisField::SetpointM => a.setpoint_m,
            AxisField::Kp => a.kp_a_per_m,
            AxisField::Ki => a.ki_a_per_m_s,
            AxisField::Kd => a.kd_a_s_per_m,
            AxisField::DFilterHz => a.d_filter_hz,
        }
    }

    /// Set the value in `a`.
    pub fn set(self, a: &mut AxisParams, v: f64) {
        match self {
            AxisField::BiasCurrentA => a.bias_current_a = v,
            AxisField::SetpointM => a.setpoint_m = v,
            AxisField::Kp => a.kp_a_per_m = v,
            AxisField::Ki => a.ki_a_per_m_s = v,
            AxisField::Kd => a.kd_a_s_per_m = v,
            AxisField::DFilterHz => a.d_filter_hz = v,
        }
    }
}

/// A value of a measurement filter section ([`Filter`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FilterField {
    /// `freq_hz` of a notch or a lowpass2, Hz; 1 ..= Nyquist `(1 - 1e-9) /
    /// (2 T)`.
    FreqHz,
    /// `damping` of a notch (0.01..=2) or a lowpass2 (0.05..=2); 1.
    Damping,
    /// `depth` of a notch (gain at its centre), 0..=1; 1.
    Depth,
    /// `zero_hz` of a lead-lag, Hz; 1 ..= Nyquist.
    ZeroHz,
    /// `pole_hz` of a lead-lag, Hz; 1 ..= Nyquist.
    PoleHz,
}

impl FilterField {
    /// Every field, in key order (a filter's own fields come in this
    /// order too).
    pub const ALL: [FilterField; 5] = [
        FilterField::FreqHz,
        FilterField::Damping,
        FilterField::Depth,
        FilterField::ZeroHz,
        FilterField::PoleHz,
    ];

    /// The file key (`freq_hz`, `damping`, `depth`, `zero_hz`, `pole_hz`).
    pub const fn key(self) -> &'static str {
        match self {
            FilterField::FreqHz => "freq_hz",
            FilterField::Damping => "damping",
            FilterField::Depth => "depth",
            FilterField::ZeroHz => "zero_hz",
            FilterField::PoleHz => "pole_hz",
        }
    }

    /// The field name in [`crate::ControlError`]s of
    /// [`crate::validate`] (`filter.freq_hz`, ...).
    pub const fn error_field(self) -> &'static str {
        match self {
            FilterField::FreqHz => "filter.freq_hz",
            FilterField::Damping => "filter.damping",
            FilterField::Depth => "filter.depth",
            FilterField::ZeroHz => "filter.zero_hz",
            FilterField::PoleHz => "filter.pole_hz",
        }
    }

    /// The field named `key` (`freq_hz`, ..., or its error field name
    /// `filter.freq_hz`, ...).
    pub fn of_key(key: &str) -> Option<FilterField> {
        Self::ALL
            .into_iter()
            .find(|f| f.key() == key || f.error_field() == key)
    }

    /// The unit: `Hz` for frequencies, `1` for `damping` and `depth`.
    pub const fn unit(self) -> &'static str {
        match self {
            FilterField::FreqHz | FilterField::ZeroHz | FilterField::PoleHz => "Hz",
            FilterField::Damping | FilterField::Depth => "1",
        }
    }

    /// The value in `f`; `None` when `f`'s kind has no such field.
    pub fn get(self, f: &Filter) -> Option<f64> {
        match (*f, self) {
            (Filter::Notch { freq_hz, .. }, FilterField::FreqHz)
            | (Filter::LowPass2 { freq_hz, .. }, FilterField::FreqHz) => Some(freq_hz),
            (Filter::Notch { damping, .. }, FilterField::Damping)
            | (Filter::LowPass2 { damping, .. }, FilterField::Damping) => Some(damping),
            (Filter::Notch { depth, .. }, FilterField::Depth) => Some(depth),
            (Filter::LeadLag { zero_hz, .. }, FilterField::ZeroHz) => Some(zero_hz),
            (Filter::LeadLag { pole_hz, .. }, FilterField::PoleHz) => Some(pole_hz),
            _ => None,
        }
    }

    /// Set the value in `f`; `false` (nothing changed) when `f`'s kind has
    /// no such field.
    pub fn set(self, f: &mut Filter, v: f64) -> bool {
        let slot = match (f, self) {
            (Filter::Notch { freq_hz, .. }, FilterField::FreqHz)
            | (Filter::LowPass2 { freq_hz, .. }, FilterField::FreqHz) => freq_hz,
            (Filter::Notch { damping, .. }, FilterField::Damping)
            | (Filter::LowPass2 { damping, .. }, FilterField::Damping) => damping,
            (Filter::Notch { depth, .. }, FilterField::Depth) => depth,
            (Filter::LeadLag { zero_hz, .. }, FilterField::ZeroHz) => zero_hz,
            (Filter::LeadLag { pole_hz, .. }, FilterField::PoleHz) => pole_hz,
            _ => return false,
        };
        *slot = v;
        true
    }

    /// The allowed range `(min, max)` of this field of `f` at period
    /// `period_s`, both ends included; `None` when `f`'s kind has no such
    /// field. The one source of [`crate::validate`]'s filter ranges.
    pub fn range(self, f: &Filter, period_s: f64) -> Option<(f64, f64)> {
        let nyquist = 0.5 / period_s * (1.0 - 1e-9);
        match (f, self) {
            (Filter::Notch { .. } | Filter::LowPass2 { .. }, FilterField::FreqHz) => {
                Some((1.0, nyquist))
            }
            (Filter::Notch { .. }, FilterField::Damping) => Some((0.01, 2.0)),
            (Filter::LowPass2 { .. }, FilterField::Damping) => Some((0.05, 2.0)),
            (Filter::Notch { .. }, FilterField::Depth) => Some((0.0, 1.0)),
            (Filter::LeadLag { .. }, FilterField::ZeroHz | FilterField::PoleHz) => {
                Some((1.0, nyquist))
            }
            _ => None,
        }
    }
}

/// A group of axes sharing the measurement filters in the controller file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Group {
    /// `radial`: x1, y1, x2, y2 (axes 0..4).
    Radial,
    /// `axial`: z (axis 4).
    Axial,
}

impl Group {
    /// Both groups, in key order.
    pub const ALL: [Group; 2] = [Group::Radial, Group::Axial];

    /// The file key, `radial` or `axial`.
    pub const fn key(self) -> &'static str {
        match self {
            Group::Radial => "radial",
            Group::Axial => "axial",
        }
    }

    /// The axes of the group (indices, order `x1, y1, x2, y2, z`).
    pub const fn axes(self) -> core::ops::Range<usize> {
        match self {
            Group::Radial => 0..4,
            Group::Axial => 4..AXES,
        }
    }

    /// The group of axis `axis` (0..=3 radial, else axial).
    pub const fn of_axis(axis: usize) -> Group {
        if axis < 4 {
            Group::Radial
        } else {
            Group::Axial
        }
    }
}

/// A coordinate of the centre-of-gravity controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CogCoord {
    /// `translation` at the centre of gravity.
    Translation,
    /// `tilt`, as displacement at the lever of half the sensor span.
    Tilt,
}

impl CogCoord {
    /// Both coordinates, in key order.
    pub const ALL: [CogCoord; 2] = [CogCoord::Translation, CogCoord::Tilt];

    /// The file key, `translation` or `tilt`.
    pub const fn key(self) -> &'static str {
        match self {
            CogCoord::Translation => "translation",
            CogCoord::Tilt => "tilt",
        }
    }
}

/// Why a key or a value was refused by the table (ranges are not checked
/// here: that is [`crate::validate`]'s job).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// The key names no tunable parameter (or a [`Param`] built by hand
    /// has an axis or a filter index out of range); the message lists the
    /// key patterns ([`write_key_patterns`]).
    UnknownKey,
    /// The parameter exists but does not apply to this parameter set; the
    /// reason.
    NotApplicable {
        /// Why, a sentence fragment (`cog.* keys apply only with
        /// coordinates = "cog"`, ...).
        why: &'static str,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::UnknownKey => {
                f.write_str("not a tunable key; the tunable keys are ")?;
                write_key_patterns(f)
            }
            ParamError::NotApplicable { why } => {
                write!(f, "does not apply to this parameter set: {why}")
            }
        }
    }
}

impl core::error::Error for ParamError {}

/// Write the tunable key patterns, e.g. `axis.<x1|y1|x2|y2|z>.<kp_a_per_m|
/// ...>, <radial|axial>.filter[<0..3>].<freq_hz|...>, cog.<translation|
/// tilt>.<kp_a_per_m|...> (COG coordinates only)`, built from the same
/// lists [`Param::parse`] reads.
pub fn write_key_patterns(out: &mut impl fmt::Write) -> fmt::Result {
    fn alt(out: &mut impl fmt::Write, items: impl Iterator<Item = &'static str>) -> fmt::Result {
        out.write_char('<')?;
        for (i, s) in items.enumerate() {
            if i > 0 {
                out.write_char('|')?;
            }
            out.write_str(s)?;
        }
        out.write_char('>')
    }
    out.write_str("axis.")?;
    alt(out, AXIS_NAMES.into_iter())?;
    out.write_char('.')?;
    alt(out, AxisField::ALL.into_iter().map(AxisField::key))?;
    out.write_str(", ")?;
    alt(out, Group::ALL.into_iter().map(Group::key))?;
    write!(out, ".filter[<0..{}>].", MAX_FILTERS - 1)?;
    alt(out, FilterField::ALL.into_iter().map(FilterField::key))?;
    out.write_str(" (the fields of the filter in that slot: a notch has freq_hz, damping, depth; a lowpass2 freq_hz, damping; a lead_lag zero_hz, pole_hz), cog.")?;
    alt(out, CogCoord::ALL.into_iter().map(CogCoord::key))?;
    out.write_char('.')?;
    alt(out, GainField::ALL.into_iter().map(GainField::key))?;
    out.write_str(" (COG coordinates only)")
}

/// One tunable parameter (see the module docs for the keys).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Param {
    /// `axis.<name>.<field>`.
    Axis {
        /// Axis index, order `x1, y1, x2, y2, z` (0..5).
        axis: usize,
        /// The field.
        field: AxisField,
    },
    /// `<group>.filter[<index>].<field>`: the filter in slot `index` of
    /// every axis of `group`.
    Filter {
        /// The group.
        group: Group,
        /// The slot, 0..[`MAX_FILTERS`].
        index: usize,
        /// The field.
        field: FilterField,
    },
    /// `cog.<coord>.<field>` (COG coordinates only).
    Cog {
        /// The coordinate.
        coord: CogCoord,
        /// The gain.
        field: GainField,
    },
}

impl Param {
    /// The parameter of a key. Exactly the controller file's key text (no
    /// surrounding spaces; the filter index in decimal without leading
    /// zeros). An unknown key is [`ParamError::UnknownKey`], whose message
    /// lists the key patterns.
    pub fn parse(key: &str) -> Result<Param, ParamError> {
        Self::parse_opt(key).ok_or(ParamError::UnknownKey)
    }

    fn parse_opt(key: &str) -> Option<Param> {
        if let Some(rest) = key.strip_prefix("axis.") {
            let (name, field) = rest.split_once('.')?;
            let axis = AXIS_NAMES.iter().position(|n| *n == name)?;
            let field = AxisField::ALL.into_iter().find(|f| f.key() == field)?;
            return Some(Param::Axis { axis, field });
        }
        if let Some(rest) = key.strip_prefix("cog.") {
            let (coord, field) = rest.split_once('.')?;
            let coord = CogCoord::ALL.into_iter().find(|c| c.key() == coord)?;
            let field = GainField::ALL.into_iter().find(|f| f.key() == field)?;
            return Some(Param::Cog { coord, field });
        }
        let group = Group::ALL.into_iter().find(|g| key.starts_with(g.key()))?;
        let rest = key[group.key().len()..].strip_prefix(".filter[")?;
        let (index, field) = rest.split_once("].")?;
        let canonical = !index.is_empty()
            && index.bytes().all(|b| b.is_ascii_digit())
            && (index == "0" || !index.starts_with('0'));
        if !canonical {
            return None;
        }
        let index: usize = index.parse().ok()?;
        if index >= MAX_FILTERS {
            return None;
        }
        let field = FilterField::ALL.into_iter().find(|f| f.key() == field)?;
        Some(Param::Filter {
            group,
            index,
            field,
        })
    }

    /// Write the key (`axis.y2.kp_a_per_m`, `radial.filter[0].freq_hz`,
    /// `cog.tilt.kd_a_s_per_m`); [`fmt::Error`] for a hand-built `Param`
    /// with an axis or index out of range. [`Param`]'s `Display` writes
    /// the same.
    pub fn write_key(&self, out: &mut impl fmt::Write) -> fmt::Result {
        match *self {
            Param::Axis { axis, field } => {
                let name = AXIS_NAMES.get(axis).ok_or(fmt::Error)?;
                write!(out, "axis.{name}.{}", field.key())
            }
            Param::Filter {
                group,
                index,
                field,
            } => {
                if index >= MAX_FILTERS {
                    return Err(fmt::Error);
                }
                write!(out, "{}.filter[{index}].{}", group.key(), field.key())
            }
            Param::Cog { coord, field } => write!(out, "cog.{}.{}", coord.key(), field.key()),
        }
    }

    /// The unit of the value: `A/m`, `A/(m s)`, `A s/m`, `Hz`, `A`, `m`, or
    /// `1` (dimensionless).
    pub fn unit(&self) -> &'static str {
        match *self {
            Param::Axis { field, .. } => field.unit(),
            Param::Filter { field, .. } => field.unit(),
            Param::Cog { field, .. } => field.unit(),
        }
    }

    /// Whether the parameter applies to `p`; the reason if not.
    fn applies(&self, p: &ControllerParams) -> Result<(), ParamError> {
        match *self {
            Param::Axis { axis, .. } => {
                if axis < AXES {
                    Ok(())
                } else {
                    Err(ParamError::UnknownKey)
                }
            }
            Param::Filter {
                group,
                index,
                field,
            } => {
                if index >= MAX_FILTERS {
                    return Err(ParamError::UnknownKey);
                }
                let mut kinds = group.axes().map(|k| p.axes[k].filters[index]);
                let first = kinds.next().unwrap_or_default();
                if matches!(first, Filter::None) {
                    return Err(ParamError::NotApplicable {
                        why: "the filter slot is empty",
                    });
                }
                if kinds.any(|f| core::mem::discriminant(&f) != core::mem::discriminant(&first)) {
                    return Err(ParamError::NotApplicable {
                        why: "the axes of the group hold filters of different kinds in this slot",
                    });
                }
                if field.get(&first).is_none() {
                    return Err(ParamError::NotApplicable {
                        why: "the filter in this slot has no such key (a notch has freq_hz, damping, depth; a lowpass2 freq_hz, damping; a lead_lag zero_hz, pole_hz)",
                    });
                }
                Ok(())
            }
            Param::Cog { .. } => match p.coordinates {
                Coordinates::Cog(_) => Ok(()),
                Coordinates::Bearing => Err(ParamError::NotApplicable {
                    why: "cog.* keys apply only with coordinates = \"cog\"",
                }),
            },
        }
    }

    /// The range `(min, max)`, both ends included, that
    /// [`crate::validate`] enforces for the value in `p` (derived from the
    /// same functions): e.g. `bias_current_a` 0 ..= that axis'
    /// `max_coil_current_a`, `setpoint_m` `-trip ..= trip`, `d_filter_hz`
    /// 1e-3 ..= `(1 - 1e-9) / (pi T)`, a filter frequency 1 ..= Nyquist.
    /// `None` when the parameter does not apply to `p` (as [`Param::get`]).
    /// The controller file's checks against the rig may be stricter.
    pub fn static_range(&self, p: &ControllerParams) -> Option<(f64, f64)> {
        self.applies(p).ok()?;
        let t = p.period_s;
        match *self {
            Param::Axis { axis, field } => Some(field.range(&p.axes[axis], t)),
            Param::Filter {
                group,
                index,
                field,
            } => field.range(&p.axes[group.axes().start].filters[index], t),
            Param::Cog { field, .. } => Some(field.range(t)),
        }
    }

    /// The value in `p`; `None` when the parameter does not apply (a COG
    /// key in bearing coordinates, a filter slot empty or of a kind without
    /// the field). A filter key reads the group's first axis (x1 or z).
    pub fn get(&self, p: &ControllerParams) -> Option<f64> {
        self.applies(p).ok()?;
        match *self {
            Param::Axis { axis, field } => Some(field.get(&p.axes[axis])),
            Param::Filter {
                group,
                index,
                field,
            } => field.get(&p.axes[group.axes().start].filters[index]),
            Param::Cog { coord, field } => match &p.coordinates {
                Coordinates::Cog(c) => Some(field.get(match coord {
                    CogCoord::Translation => &c.translation,
                    CogCoord::Tilt => &c.tilt,
                })),
                Coordinates::Bearing => None,
            },
        }
    }

    /// Set the value in `p` (a filter key: on every axis of its group).
    /// Refuses, with no change, a parameter that does not apply to `p`; the
    /// value's range is not checked here ([`crate::validate`] does, with
    /// [`Param::static_range`]'s ranges).
    pub fn set(&self, p: &mut ControllerParams, v: f64) -> Result<(), ParamError> {
        self.applies(p)?;
        match *self {
            Param::Axis { axis, field } => field.set(&mut p.axes[axis], v),
            Param::Filter {
                group,
                index,
                field,
            } => {
                for k in group.axes() {
                    field.set(&mut p.axes[k].filters[index], v);
                }
            }
            Param::Cog { coord, field } => {
                if let Coordinates::Cog(c) = &mut p.coordinates {
                    field.set(
                        match coord {
                            CogCoord::Translation => &mut c.translation,
                            CogCoord::Tilt => &mut c.tilt,
                        },
                        v,
                    );
                }
            }
        }
        Ok(())
    }
}

impl fmt::Display for Param {
    /// The key ([`Param::write_key`]).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_key(f)
    }
}

/// Every parameter that applies to `p` ([`Param::get`] is `Some`), in this
/// fixed order: the axes `x1, y1, x2, y2, z`, each with its fields in
/// [`AxisField::ALL`] order (`kp_a_per_m`, `ki_a_per_m_s`, `kd_a_s_per_m`,
/// `d_filter_hz`, `bias_current_a`, `setpoint_m`); then the `radial`
/// filters, then the `axial` ones, by slot, each slot's fields in
/// [`FilterField::ALL`] order; then (COG coordinates only) `cog.translation`
/// and `cog.tilt`, each in [`GainField::ALL`] order. At most `5 * 6 + 2 *
/// MAX_FILTERS * 3 + 2 * 4` = 62 parameters. No allocation.
pub fn for_each(p: &ControllerParams, mut f: impl FnMut(Param)) {
    let mut visit = |q: Param| {
        if q.get(p).is_some() {
            f(q);
        }
    };
    for axis in 0..AXES {
        for field in AxisField::ALL {
            visit(Param::Axis { axis, field });
        }
    }
    for group in Group::ALL {
        for index in 0..MAX_FILTERS {
            for field in FilterField::ALL {
                visit(Param::Filter {
                    group,
                    index,
                    field,
                });
            }
        }
    }
    for coord in CogCoord::ALL {
        for field in GainField::ALL {
            visit(Param::Cog { coord, field });
        }
    }
}
