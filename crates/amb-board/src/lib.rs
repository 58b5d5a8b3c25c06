//! Board profiles in use ([`amb_config::board`] reads them): what the rig
//! does with a real AMB drive board, or with the plant emulating one.
//!
//! - [`emulator`]: the plant as the board ([`emulator::emulate`], the
//!   miswired board [`emulator::Miswired`]) and the controller's end with
//!   the board's current limit ([`emulator::Clamped`]).
//! - [`bringup`]: the `amb board` steps against a board on a CAN
//!   interface: [`bringup::check`], [`bringup::load`],
//!   [`bringup::sensors`], [`bringup::pulse`], [`bringup::levitate`]; each
//!   returns a [`Report`] (JSON and readable text).
//! - [`dbc`]: a DBC file checked against a profile and the codec.
//! - [`bus_load`]: the worst-case CAN bus load of a layout at a rate,
//!   refused over its limit ([`bus_load::BusOverload`]), and the
//!   `amb can-load` report.
//!
//! Errors are a [`BoardError`]; its [`BoardError::kind`] says whether the
//! input was bad, a check failed or the link failed.
#![forbid(unsafe_code)]

use serde_json::{json, Value};

use amb_config::board::Profile;
use amb_signals::can::MessageKind;

pub mod bringup;
pub mod bus_load;
pub mod dbc;
pub mod emulator;
mod predict;

/// What kind of failure a [`BoardError`] is (the front end maps it to an
/// exit code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Bad input: a configuration file (profile, rig, controller, CAN link
    /// file) or an argument out of range; nothing was run.
    BadInput,
    /// A bring-up step ran and its criteria failed.
    CheckFailed,
    /// The link failed: the interface, the socket, or a board that stays
    /// silent.
    Link,
}

/// An error of this crate: its kind and the whole message (file, key,
/// value and allowed range for bad input; the interface and what to check
/// for a link failure), on one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct BoardError {
    kind: ErrorKind,
    message: String,
    /// Boxed: a `Result` of this error stays small.
    config: Option<Box<amb_config::ConfigError>>,
}

impl BoardError {
    /// A [`ErrorKind::BadInput`] error.
    pub fn bad_input(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::BadInput, message)
    }

    /// A [`ErrorKind::Link`] error.
    pub fn link(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Link, message)
    }

    /// An error of `kind`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        BoardError {
            kind,
            message: message.into(),
            config: None,
        }
    }

    /// A link error with `context` before it, as `context: error: cause`.
    pub fn link_in(context: &str, e: &dyn std::error::Error) -> Self {
        Self::link(format!("{context}: {}", chain(e)))
    }

    /// What kind of failure this is.
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The configuration error behind a bad input, if a file was refused.
    pub fn config_error(&self) -> Option<&amb_config::ConfigError> {
        self.config.as_deref()
    }
}

/// `e` and its sources, joined by `: `.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s += ": ";
        s += &c.to_string();
        src = c.source();
    }
    s
}

impl From<amb_config::ConfigError> for BoardError {
    fn from(e: amb_config::ConfigError) -> Self {
        BoardError {
            kind: ErrorKind::BadInput,
            message: e.to_string(),
            config: Some(Box::new(e)),
        }
    }
}

impl From<amb_config::can_link::BadOverride> for BoardError {
    fn from(e: amb_config::can_link::BadOverride) -> Self {
        Self::bad_input(e.message)
    }
}

impl From<amb_link::LinkError> for BoardError {
    fn from(e: amb_link::LinkError) -> Self {
        Self::link(chain(&e))
    }
}

/// Returns early with a [`BoardError::bad_input`] built like `format!`.
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::BoardError::bad_input(format!($($arg)*)))
    };
}
pub(crate) use refuse;

/// A bring-up step's result: the JSON report (one line with `--json`) and
/// the readable text.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The report; `pass` says whether the step's criteria held.
    pub json: Value,
    /// The same for a reader, ending in a newline.
    pub text: String,
}

impl Report {
    /// Whether the step passed (its `pass` is not `false`).
    pub fn passed(&self) -> bool {
        self.json["pass"] != false
    }
}

/// The profile as JSON (for reports).
pub fn profile_json(p: &Profile) -> Value {
    let l = &p.layout;
    let load = p.bus_load();
    json!({
        "file": p.origin,
        "name": p.name,
        "vendor": p.vendor,
        "bus": p.bus_kind(),
        "nominal_bitrate_bps": p.bitrates.nominal_bps,
        "data_bitrate_bps": p.bitrates.data_bps,
        "bit_rate_switch": l.fd && l.fd_brs,
        "extended_ids": l.sensor_base_id.is_extended(),
        "byte_order": if l.big_endian { "big" } else { "little" },
        "sensor_ids": (0..l.frames(MessageKind::Sensor)).map(|k| l.frame_id(MessageKind::Sensor, k).to_string()).collect::<Vec<_>>(),
        "command_ids": (0..l.frames(MessageKind::Command)).map(|k| l.frame_id(MessageKind::Command, k).to_string()).collect::<Vec<_>>(),
        "board_status_id": l.status_id(MessageKind::Sensor).to_string(),
        "controller_heartbeat_id": l.status_id(MessageKind::Command).to_string(),
        "sensor_m_per_count": p.scaling.sensor_m_per_count,
        "current_a_per_count": p.scaling.current_a_per_count,
        "max_coil_current_a": p.max_coil_current_a,
        "max_coil_counts": p.max_coil_counts(),
        "command_watchdog_periods": p.command_watchdog_periods,
        "loop_rate_hz": p.loop_rate_hz,
        "bus_load_percent": load.load() * 100.0,
        "max_bus_load_percent": p.max_bus_load_percent,
        "max_rate_hz_at_limit": p.max_rate_hz(p.max_bus_load_percent / 100.0),
    })
}
