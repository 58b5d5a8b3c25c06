//! The CAN link file (`configs/links/can.toml`) and opening the SocketCAN
//! ends from the command line.
use anyhow::{anyhow, bail, Result};
use serde::Deserialize;

use amb_link::can::{CanCtrlEnd, CanPlantEnd};
use amb_signals::can::{CanId, CanLayout};

use crate::CommonArgs;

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
}

/// Parses a CAN link file into the layout for classic (`fd = false`) or FD.
/// Errors name the file, the key, the value and the allowed range.
pub fn parse_layout(text: &str, origin: &str, fd: bool) -> Result<CanLayout> {
    let raw: RawCanFile =
        toml::from_str(text).map_err(|e| anyhow!("{origin}: {}", e.to_string().trim_end()))?;
    if !(1..=14).contains(&raw.max_delta_counter) {
        bail!(
            "{origin}: max_delta_counter = {} is out of range (allowed 1 ..= 14)",
            raw.max_delta_counter
        );
    }
    let (section, ids) = if fd {
        ("fd", &raw.fd)
    } else {
        ("classic", &raw.classic)
    };
    let max = if raw.extended_ids { 0x1FFF_FFFF } else { 0x7FF };
    let id = |key: &str, v: u32| -> Result<CanId> {
        if v > max {
            bail!(
                "{origin}: {section}.{key} = {v:#x} is out of range (allowed 0x0 ..= {max:#x} with extended_ids = {})",
                raw.extended_ids
            );
        }
        Ok(if raw.extended_ids {
            CanId::Extended(v)
        } else {
            CanId::Standard(v as u16)
        })
    };
    if !fd && ids.bit_rate_switch.is_some() {
        bail!(
            "{origin}: classic.bit_rate_switch is not allowed (bit rate switching is CAN FD only)"
        );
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
        .map_err(|e| anyhow!("{origin}: [{section}]: {e}"))?;
    Ok(layout)
}

/// Loads the layout from the link file named in `args`.
pub fn layout(args: &CommonArgs) -> Result<CanLayout> {
    let path = crate::resolve(&args.can_config);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow!("cannot read CAN link file {}: {e}", path.display()))?;
    parse_layout(&text, &path.display().to_string(), args.can_fd)
}

/// Opens the plant end on `args.iface`.
pub fn open_plant(args: &CommonArgs) -> Result<CanPlantEnd> {
    Ok(amb_link::can::open_plant(&args.iface, &layout(args)?)?)
}

/// Opens the controller end on `args.iface`.
pub fn open_ctrl(args: &CommonArgs) -> Result<CanCtrlEnd> {
    Ok(amb_link::can::open_ctrl(&args.iface, &layout(args)?)?)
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
}
