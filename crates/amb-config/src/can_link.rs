//! The CAN link file (`configs/links/can.toml`): the frame layouts (classic
//! and FD ids, E2E options) and the bus timing (bit rates, the bus-load
//! limit of a real-time run). Errors name the file, the key, the value and
//! the allowed range.
use std::path::Path;

use serde::Deserialize;

use amb_signals::can::{CanId, CanLayout};
use amb_signals::can_timing::Bitrates;

use crate::ConfigError;

/// A refusal of `file`'s `key`; `message` is the sentence after `file: `.
/// The one place the modules of this file build a [`ConfigError`].
pub(crate) fn refusal(file: &str, key: &str, message: String) -> ConfigError {
    ConfigError::new(file, key, message)
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawIds {
    sensor_base_id: u32,
    command_base_id: u32,
    #[serde(default)]
    bit_rate_switch: Option<bool>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawCanFile {
    max_delta_counter: u8,
    extended_ids: bool,
    classic: RawIds,
    fd: RawIds,
    #[serde(default)]
    nominal_bitrate_bps: Option<u32>,
    #[serde(default)]
    data_bitrate_bps: Option<u32>,
    #[serde(default)]
    max_bus_load_percent: Option<f64>,
    #[serde(default)]
    xcp: Option<RawXcp>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawXcp {
    can_id_master: u32,
    can_id_slave: u32,
}

/// The XCP-on-CAN ids of the link file's `[xcp]` table (ASAM's
/// `CAN_ID_MASTER` and `CAN_ID_SLAVE`), standard or extended as the file's
/// `extended_ids`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct XcpCanIds {
    /// The master's commands (CMD, STIM); default 0x7F0.
    pub master: CanId,
    /// The slave's answers, events and DTOs (RES, ERR, EV, DAQ); default
    /// 0x7F1.
    pub slave: CanId,
}

impl XcpCanIds {
    /// The shipped ids: 0x7F0 and 0x7F1, the two lowest-priority standard
    /// ids but the last, after every loop frame.
    pub const DEFAULT: Self = Self {
        master: CanId::Standard(0x7F0),
        slave: CanId::Standard(0x7F1),
    };
}

/// The id `v` of `origin`'s key `key` (e.g. `classic.sensor_base_id`):
/// 11-bit, or 29-bit with `extended`; out of range is refused naming the
/// key, the value and the range.
fn file_id(origin: &str, key: &str, v: u32, extended: bool) -> Result<CanId, ConfigError> {
    let max = if extended { 0x1FFF_FFFF } else { 0x7FF };
    if v > max {
        return Err(refusal(
            origin,
            key,
            format!("{key} = {v:#x} is out of range (allowed 0x0 ..= {max:#x} with extended_ids = {extended})"),
        ));
    }
    Ok(if extended {
        CanId::Extended(v)
    } else {
        CanId::Standard(v as u16)
    })
}

/// Parses the `[xcp]` table of a CAN link file and checks it against the
/// loop's `layout` (the file's own, or a board profile's): the two ids
/// must differ, be of the file's id kind and in range, be used by no frame
/// of the loop, and be numerically above every loop id so that XCP frames
/// lose arbitration to the loop's. Without the table: [`XcpCanIds::DEFAULT`]
/// (checked the same way).
pub fn parse_xcp_ids(
    text: &str,
    origin: &str,
    layout: &CanLayout,
) -> Result<XcpCanIds, ConfigError> {
    let raw: RawCanFile = crate::parse_toml(text, origin)?;
    let Some(x) = raw.xcp else {
        return check_xcp_ids(XcpCanIds::DEFAULT, origin, layout, raw.extended_ids);
    };
    let id = |key: &str, v: u32| file_id(origin, &format!("xcp.{key}"), v, raw.extended_ids);
    let ids = XcpCanIds {
        master: id("can_id_master", x.can_id_master)?,
        slave: id("can_id_slave", x.can_id_slave)?,
    };
    check_xcp_ids(ids, origin, layout, raw.extended_ids)
}

fn check_xcp_ids(
    ids: XcpCanIds,
    origin: &str,
    layout: &CanLayout,
    extended: bool,
) -> Result<XcpCanIds, ConfigError> {
    use amb_signals::can::MessageKind;
    if ids.master == ids.slave {
        return Err(refusal(
            origin,
            "xcp.can_id_slave",
            format!(
                "xcp.can_id_slave = {} is the master's id too (XCP on CAN needs two ids)",
                ids.slave
            ),
        ));
    }
    let mut loop_ids = Vec::new();
    for kind in [MessageKind::Sensor, MessageKind::Command] {
        loop_ids.extend((0..layout.frames(kind)).map(|k| layout.frame_id(kind, k)));
        loop_ids.push(layout.status_id(kind));
    }
    let highest = loop_ids.iter().map(|i| i.raw()).max().unwrap_or(0);
    for (key, id) in [("can_id_master", ids.master), ("can_id_slave", ids.slave)] {
        if id.is_extended() != extended || loop_ids.iter().any(|l| l.is_extended() != extended) {
            return Err(refusal(
                origin,
                &format!("xcp.{key}"),
                format!(
                    "xcp.{key} = {id} and the loop's frames must be of one id kind (extended_ids = {extended})"
                ),
            ));
        }
        if id.raw() <= highest {
            let clash = if loop_ids.contains(&id) {
                " and is a frame of the loop"
            } else {
                ""
            };
            return Err(refusal(
                origin,
                &format!("xcp.{key}"),
                format!(
                    "xcp.{key} = {id} is not above the loop's highest id {highest:#x}{clash}: XCP frames must lose arbitration to every loop frame (allowed {:#x} ..= {:#x})",
                    highest + 1,
                    if extended { 0x1FFF_FFFF } else { 0x7FF }
                ),
            ));
        }
    }
    Ok(ids)
}

/// Allowed nominal bit rates, bit/s (ISO 11898-2: up to 1 Mbit/s).
pub const NOMINAL_BITRATE_RANGE: std::ops::RangeInclusive<u32> = 10_000..=1_000_000;
/// Largest CAN FD data bit rate accepted, bit/s.
pub const MAX_DATA_BITRATE: u32 = 16_000_000;

/// Bus timing of the CAN link file: bit rates and the load limit of a
/// real-time run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanTiming {
    /// Nominal and data bit rates; defaults 1 Mbit/s and 8 Mbit/s.
    pub bitrates: Bitrates,
    /// Largest worst-case bus load a real-time run may put on the bus, %;
    /// default 80.
    pub max_bus_load_percent: f64,
}

impl Default for CanTiming {
    fn default() -> Self {
        CanTiming {
            bitrates: Bitrates::default(),
            max_bus_load_percent: 80.0,
        }
    }
}

/// Overrides of a link file's bus timing (e.g. from the command line), all
/// optional; [`CanTiming::with_overrides`] applies them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimingOverrides {
    /// Nominal (arbitration) bit rate, bit/s; 10000 ..= 1000000.
    pub nominal_bitrate_bps: Option<u32>,
    /// CAN FD data-phase bit rate, bit/s; nominal ..= 16000000.
    pub data_bitrate_bps: Option<u32>,
    /// Bus-load limit of a real-time run, %; > 0 ..= 100.
    pub max_bus_load_percent: Option<f64>,
}

/// An override out of range. Its `Display` is the whole message, naming
/// the command-line flag (`--can-bitrate`, `--can-data-bitrate`,
/// `--max-bus-load-percent`), the value and the allowed range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct BadOverride {
    /// The flag (or, for a value not overridden, the link-file key).
    pub flag: String,
    /// The whole message.
    pub message: String,
}

/// Checks bit rates and limit; `name(key)` names where a value came from.
/// An error is `(key, message)`, the message starting with `name(key)`.
fn checked_timing(
    nominal: u32,
    data: u32,
    limit: f64,
    name: &dyn Fn(&str) -> String,
) -> Result<CanTiming, (&'static str, String)> {
    if !NOMINAL_BITRATE_RANGE.contains(&nominal) {
        let key = "nominal_bitrate_bps";
        return Err((
            key,
            format!(
                "{} = {nominal} is out of range (allowed {} ..= {} bit/s)",
                name(key),
                NOMINAL_BITRATE_RANGE.start(),
                NOMINAL_BITRATE_RANGE.end()
            ),
        ));
    }
    if !(nominal..=MAX_DATA_BITRATE).contains(&data) {
        let key = "data_bitrate_bps";
        return Err((key, format!(
            "{} = {data} is out of range (allowed {nominal} ..= {MAX_DATA_BITRATE} bit/s: at least the nominal bit rate)",
            name(key)
        )));
    }
    if !(limit.is_finite() && limit > 0.0 && limit <= 100.0) {
        let key = "max_bus_load_percent";
        return Err((
            key,
            format!(
                "{} = {limit} is out of range (allowed > 0 ..= 100 %)",
                name(key)
            ),
        ));
    }
    Ok(CanTiming {
        bitrates: Bitrates {
            nominal_bps: nominal,
            data_bps: data,
        },
        max_bus_load_percent: limit,
    })
}

/// Parses the bus timing of a CAN link file (keys `nominal_bitrate_bps`,
/// `data_bitrate_bps`, `max_bus_load_percent`, each optional with the
/// [`CanTiming::default`] values). Errors name the file, the key, the value
/// and the allowed range.
pub fn parse_timing(text: &str, origin: &str) -> Result<CanTiming, ConfigError> {
    let raw: RawCanFile = crate::parse_toml(text, origin)?;
    let d = CanTiming::default();
    checked_timing(
        raw.nominal_bitrate_bps.unwrap_or(d.bitrates.nominal_bps),
        raw.data_bitrate_bps.unwrap_or(d.bitrates.data_bps),
        raw.max_bus_load_percent.unwrap_or(d.max_bus_load_percent),
        &|key| key.to_string(),
    )
    .map_err(|(key, message)| refusal(origin, key, message))
}

impl CanTiming {
    /// This timing with `o` applied; errors name the flag
    /// (`--can-bitrate`, `--can-data-bitrate`, `--max-bus-load-percent`).
    pub fn with_overrides(self, o: &TimingOverrides) -> Result<CanTiming, BadOverride> {
        let flag = |key: &str| -> String {
            let f = match key {
                "nominal_bitrate_bps" if o.nominal_bitrate_bps.is_some() => "--can-bitrate",
                "data_bitrate_bps" if o.data_bitrate_bps.is_some() => "--can-data-bitrate",
                "max_bus_load_percent" if o.max_bus_load_percent.is_some() => {
                    "--max-bus-load-percent"
                }
                _ => key,
            };
            f.to_string()
        };
        checked_timing(
            o.nominal_bitrate_bps.unwrap_or(self.bitrates.nominal_bps),
            o.data_bitrate_bps.unwrap_or(self.bitrates.data_bps),
            o.max_bus_load_percent.unwrap_or(self.max_bus_load_percent),
            &flag,
        )
        .map_err(|(key, message)| BadOverride {
            flag: flag(key),
            message,
        })
    }
}

/// Reads the link file `path` (resolved with [`crate::resolve`]): (text,
/// path for messages).
pub fn read_link_file(path: &Path) -> Result<(String, String), ConfigError> {
    let path = crate::resolve(path);
    let origin = path.display().to_string();
    let text = crate::error::read_text(&path)
        .map_err(|e| refusal(&origin, "", format!("cannot read the CAN link file: {e}")))?;
    Ok((text, origin))
}

/// Parses a CAN link file into the layout for classic (`fd = false`) or FD.
/// Errors name the file, the key, the value and the allowed range.
pub fn parse_layout(text: &str, origin: &str, fd: bool) -> Result<CanLayout, ConfigError> {
    let raw: RawCanFile = crate::parse_toml(text, origin)?;
    if !(1..=14).contains(&raw.max_delta_counter) {
        return Err(refusal(
            origin,
            "max_delta_counter",
            format!(
                "max_delta_counter = {} is out of range (allowed 1 ..= 14)",
                raw.max_delta_counter
            ),
        ));
    }
    let (section, ids) = if fd {
        ("fd", &raw.fd)
    } else {
        ("classic", &raw.classic)
    };
    let id = |key: &str, v: u32| file_id(origin, &format!("{section}.{key}"), v, raw.extended_ids);
    if !fd && ids.bit_rate_switch.is_some() {
        return Err(refusal(
            origin,
            "classic.bit_rate_switch",
            "classic.bit_rate_switch is not allowed (bit rate switching is CAN FD only)".into(),
        ));
    }
    let layout = CanLayout {
        sensor_base_id: id("sensor_base_id", ids.sensor_base_id)?,
        command_base_id: id("command_base_id", ids.command_base_id)?,
        max_delta_counter: raw.max_delta_counter,
        fd_brs: ids.bit_rate_switch.unwrap_or(true),
        ..CanLayout::preset(fd)
    };
    layout
        .validate()
        .map_err(|e| refusal(origin, section, format!("[{section}]: {e}")))?;
    Ok(layout)
}

/// Reads the link file `path` and parses its layout (`fd`: CAN FD) and
/// bus timing: (layout, timing, path for messages).
pub fn load(path: &Path, fd: bool) -> Result<(CanLayout, CanTiming, String), ConfigError> {
    let (text, origin) = read_link_file(path)?;
    let layout = parse_layout(&text, &origin, fd)?;
    let timing = parse_timing(&text, &origin)?;
    Ok((layout, timing, origin))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn shipped() -> String {
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/links/can.toml"),
        )
        .unwrap()
    }

    #[test]
    fn shipped_file_gives_the_dbc_defaults() {
        assert_eq!(
            parse_layout(&shipped(), "can.toml", false).unwrap(),
            CanLayout::CLASSIC
        );
        assert_eq!(
            parse_layout(&shipped(), "can.toml", true).unwrap(),
            CanLayout::FD
        );
    }

    #[test]
    fn bad_values_name_file_key_value_and_range() {
        let t = shipped().replace("sensor_base_id = 0x100", "sensor_base_id = 0x900");
        let e = parse_layout(&t, "x.toml", false).unwrap_err().to_string();
        assert!(
            e.contains("x.toml")
                && e.contains("classic.sensor_base_id")
                && e.contains("0x900")
                && e.contains("0x7ff"),
            "{e}"
        );
        let t = shipped().replace("max_delta_counter = 1", "max_delta_counter = 15");
        let e = parse_layout(&t, "x.toml", true).unwrap_err().to_string();
        assert!(
            e.contains("max_delta_counter = 15") && e.contains("1 ..= 14"),
            "{e}"
        );
        let t = shipped().replace("extended_ids = false", "extended_ids = false\nbogus = 1");
        let e = parse_layout(&t, "x.toml", true).unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("bogus"), "{e}");
        // Overlapping ids are the codec's own check.
        let t = shipped().replace("command_base_id = 0x200", "command_base_id = 0x101");
        assert!(parse_layout(&t, "x.toml", false).is_err());
    }

    #[test]
    fn xcp_ids_default_and_bad_ones_name_the_key() {
        for fd in [false, true] {
            let l = parse_layout(&shipped(), "can.toml", fd).unwrap();
            assert_eq!(
                parse_xcp_ids(&shipped(), "can.toml", &l).unwrap(),
                XcpCanIds::DEFAULT
            );
        }
        let l = CanLayout::CLASSIC;
        let t = shipped().replace("can_id_master = 0x7F0", "can_id_master = 0x200");
        let e = parse_xcp_ids(&t, "x.toml", &l).unwrap_err().to_string();
        assert!(
            e.contains("x.toml")
                && e.contains("xcp.can_id_master")
                && e.contains("0x200")
                && e.contains("is a frame of the loop")
                && e.contains("0x205 ..= 0x7ff"),
            "{e}"
        );
        // Below the loop's ids without being one of them: still refused.
        let t = shipped().replace("can_id_slave = 0x7F1", "can_id_slave = 0x50");
        let e = parse_xcp_ids(&t, "x.toml", &l).unwrap_err().to_string();
        assert!(
            e.contains("xcp.can_id_slave") && !e.contains("is a frame"),
            "{e}"
        );
        let t = shipped().replace("can_id_slave = 0x7F1", "can_id_slave = 0x7F0");
        let e = parse_xcp_ids(&t, "x.toml", &l).unwrap_err().to_string();
        assert!(e.contains("two ids"), "{e}");
        let t = shipped().replace("can_id_slave = 0x7F1", "can_id_slave = 0x800");
        let e = parse_xcp_ids(&t, "x.toml", &l).unwrap_err().to_string();
        assert!(e.contains("0x800") && e.contains("0x0 ..= 0x7ff"), "{e}");
        let t = shipped().replace("can_id_slave = 0x7F1", "can_id_slave = 0x7F1\nbogus = 2");
        let e = parse_xcp_ids(&t, "x.toml", &l).unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn shipped_timing_and_bad_timing_values() {
        assert_eq!(
            parse_timing(&shipped(), "can.toml").unwrap(),
            CanTiming::default()
        );
        // Keys are optional: the defaults are the shipped values.
        let t: String = shipped()
            .lines()
            .filter(|l| !l.contains("_bitrate_bps =") && !l.contains("max_bus_load_percent ="))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(parse_timing(&t, "x.toml").unwrap(), CanTiming::default());
        for (from, to, key, value, range) in [
            (
                "nominal_bitrate_bps = 1_000_000",
                "nominal_bitrate_bps = 2_000_000",
                "nominal_bitrate_bps",
                "2000000",
                "10000 ..= 1000000",
            ),
            (
                "data_bitrate_bps = 8_000_000",
                "data_bitrate_bps = 500_000",
                "data_bitrate_bps",
                "500000",
                "1000000 ..= 16000000",
            ),
            (
                "max_bus_load_percent = 80.0",
                "max_bus_load_percent = 120.0",
                "max_bus_load_percent",
                "120",
                "> 0 ..= 100",
            ),
        ] {
            let t = shipped().replace(from, to);
            let e = parse_timing(&t, "x.toml").unwrap_err().to_string();
            assert!(
                e.contains("x.toml") && e.contains(key) && e.contains(value) && e.contains(range),
                "{e}"
            );
        }
        let o = TimingOverrides {
            max_bus_load_percent: Some(0.0),
            ..Default::default()
        };
        let e = CanTiming::default()
            .with_overrides(&o)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--max-bus-load-percent = 0"), "{e}");
    }
}
