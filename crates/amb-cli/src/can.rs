//! The CAN link file (`configs/links/can.toml`), the bus-load check of a
//! real-time run, and opening the SocketCAN ends from the command line.
use std::path::Path;

use anyhow::Result;

use crate::refuse;
use crate::usage::refused;
use serde::Deserialize;
use serde_json::{json, Value};

use amb_hil::Mode;
use amb_link::can::{CanCtrlEnd, CanPlantEnd};
use amb_signals::can::{CanId, CanLayout};
use amb_signals::can_timing::{bus_load, Bitrates, BusLoad, DirectionLoad};

use crate::{CommonArgs, LinkKind};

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

/// Command-line overrides of the file's bus timing (all optional; the file,
/// then the defaults, give the rest).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct TimingOverrides {
    /// CAN nominal (arbitration) bit rate, bit/s; overrides the link file's
    /// `nominal_bitrate_bps`.
    #[arg(long = "can-bitrate")]
    pub nominal_bitrate_bps: Option<u32>,
    /// CAN FD data-phase bit rate, bit/s; overrides `data_bitrate_bps`.
    #[arg(long = "can-data-bitrate")]
    pub data_bitrate_bps: Option<u32>,
    /// Bus-load limit of a real-time run, %; overrides
    /// `max_bus_load_percent`.
    #[arg(long = "max-bus-load-percent")]
    pub max_bus_load_percent: Option<f64>,
}

/// Checks bit rates and limit; `what(key)` names where a value came from.
fn checked_timing(
    nominal: u32,
    data: u32,
    limit: f64,
    what: &dyn Fn(&str) -> String,
) -> Result<CanTiming> {
    if !NOMINAL_BITRATE_RANGE.contains(&nominal) {
        refuse!(
            "{} = {nominal} is out of range (allowed {} ..= {} bit/s)",
            what("nominal_bitrate_bps"),
            NOMINAL_BITRATE_RANGE.start(),
            NOMINAL_BITRATE_RANGE.end()
        );
    }
    if !(nominal..=MAX_DATA_BITRATE).contains(&data) {
        refuse!(
            "{} = {data} is out of range (allowed {nominal} ..= {MAX_DATA_BITRATE} bit/s: at least the nominal bit rate)",
            what("data_bitrate_bps")
        );
    }
    if !(limit.is_finite() && limit > 0.0 && limit <= 100.0) {
        refuse!(
            "{} = {limit} is out of range (allowed > 0 ..= 100 %)",
            what("max_bus_load_percent")
        );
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
pub fn parse_timing(text: &str, origin: &str) -> Result<CanTiming> {
    let raw: RawCanFile = amb_config::parse_toml(text, origin)?;
    let d = CanTiming::default();
    checked_timing(
        raw.nominal_bitrate_bps.unwrap_or(d.bitrates.nominal_bps),
        raw.data_bitrate_bps.unwrap_or(d.bitrates.data_bps),
        raw.max_bus_load_percent.unwrap_or(d.max_bus_load_percent),
        &|key| format!("{origin}: {key}"),
    )
}

impl TimingOverrides {
    /// `base` with these overrides; errors name the flag.
    pub fn apply(&self, base: CanTiming) -> Result<CanTiming> {
        let flag = |key: &str| -> String {
            let f = match key {
                "nominal_bitrate_bps" if self.nominal_bitrate_bps.is_some() => "--can-bitrate",
                "data_bitrate_bps" if self.data_bitrate_bps.is_some() => "--can-data-bitrate",
                "max_bus_load_percent" if self.max_bus_load_percent.is_some() => {
                    "--max-bus-load-percent"
                }
                _ => key,
            };
            f.to_string()
        };
        checked_timing(
            self.nominal_bitrate_bps
                .unwrap_or(base.bitrates.nominal_bps),
            self.data_bitrate_bps.unwrap_or(base.bitrates.data_bps),
            self.max_bus_load_percent
                .unwrap_or(base.max_bus_load_percent),
            &flag,
        )
    }
}

/// A real-time configuration whose bus load is over the limit. Its
/// `Display` gives the numbers; [`crate::exit_with`] maps it to exit code 2
/// (configuration error).
#[derive(Debug)]
pub struct BusOverload(pub String);

impl std::fmt::Display for BusOverload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BusOverload {}

fn kbit(bps: u32) -> String {
    if bps.is_multiple_of(1_000_000) {
        format!("{} Mbit/s", bps / 1_000_000)
    } else {
        format!("{} kbit/s", bps as f64 / 1e3)
    }
}

fn bits_text(d: &DirectionLoad, fd_brs: bool) -> String {
    let b = d.frame_bits;
    if fd_brs {
        format!(
            "{} bits per frame worst case ({} nominal + {} data phase; {} without stuffing)",
            b.worst(),
            b.nominal.worst(),
            b.data.worst(),
            b.unstuffed()
        )
    } else {
        format!(
            "{} bits per frame worst case ({} without stuffing)",
            b.worst(),
            b.unstuffed()
        )
    }
}

/// The refusal text of `load` over `limit_percent` (see [`check_load`]).
fn overload_text(load: &BusLoad, layout: &CanLayout, t: &CanTiming, limit_source: &str) -> String {
    let limit = t.max_bus_load_percent / 100.0;
    let brs = layout.fd && layout.fd_brs;
    let kind = if !layout.fd {
        format!("classic CAN at {}", kbit(t.bitrates.nominal_bps))
    } else if brs {
        format!(
            "CAN FD at {} / {} (nominal / data)",
            kbit(t.bitrates.nominal_bps),
            kbit(t.bitrates.data_bps)
        )
    } else {
        format!(
            "CAN FD without bit rate switch at {}",
            kbit(t.bitrates.nominal_bps)
        )
    };
    let mut fit = format!(
        "at most {:.0} Hz keeps this bus within {:.0} %",
        load.max_rate_hz(limit).floor(),
        t.max_bus_load_percent
    );
    if !layout.fd {
        let fd = bus_load(&CanLayout::FD, t.bitrates, load.rate_hz);
        if fd.load() <= limit {
            fit += &format!(
                "; CAN FD (--can-fd) at {} / {} would carry {:.0} Hz at {:.1} %",
                kbit(t.bitrates.nominal_bps),
                kbit(t.bitrates.data_bps),
                load.rate_hz,
                fd.load() * 100.0
            );
        } else {
            fit += &format!(
                "; CAN FD (--can-fd) at {} / {} would fit up to {:.0} Hz ({:.1} % at {:.0} Hz)",
                kbit(t.bitrates.nominal_bps),
                kbit(t.bitrates.data_bps),
                fd.max_rate_hz(limit).floor(),
                fd.load() * 100.0,
                load.rate_hz
            );
        }
    } else {
        fit += &format!(
            "; a bus per direction would fit {:.0} Hz; otherwise a faster data phase, a lower --rate, or a lockstep run",
            load.max_rate_split_hz(limit).floor()
        );
    }
    format!(
        "CAN bus load {:.1} % is over the limit of {:.1} % ({limit_source}): \
         {kind}, {} frames per period (sample {} frame(s) of {} B, {}; command {} frame(s) of {} B, {}), \
         {:.1} us on the wire per period worst case ({:.1} us without stuffing) against a period of \
         {:.1} us at {} Hz; {fit}",
        load.load() * 100.0,
        t.max_bus_load_percent,
        load.frames_per_period(),
        load.sensor.frames,
        load.sensor.frame_len,
        bits_text(&load.sensor, brs),
        load.command.frames,
        load.command.frame_len,
        bits_text(&load.command, brs),
        load.wire_time_s() * 1e6,
        load.wire_time_unstuffed_s() * 1e6,
        load.period_s() * 1e6,
        load.rate_hz,
    )
}

/// The load of `layout` at `rate_hz`, refused ([`BusOverload`]) if over the
/// limit of `t`; `limit_source` names where the limit came from (e.g.
/// `configs/links/can.toml: max_bus_load_percent`).
pub fn check_load(
    layout: &CanLayout,
    t: &CanTiming,
    rate_hz: f64,
    limit_source: &str,
) -> Result<BusLoad> {
    let load = bus_load(layout, t.bitrates, rate_hz);
    if load.load() * 100.0 > t.max_bus_load_percent {
        return Err(BusOverload(overload_text(&load, layout, t, limit_source)).into());
    }
    Ok(load)
}

/// Reads the link file: (text, path for messages).
fn read_link_file(path: &Path) -> Result<(String, String)> {
    let path = crate::resolve(path);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        refused(format!(
            "{}: cannot read the CAN link file: {e}",
            path.display()
        ))
    })?;
    Ok((text, path.display().to_string()))
}

/// The bus-load check of a run: a real-time run over CAN whose worst-case
/// load at `rate_hz` is over the link file's `max_bus_load_percent` is
/// refused with [`BusOverload`]. Other links and lockstep runs pass (vcan
/// and lockstep do not depend on wire time).
pub fn check_bus_load(args: &CommonArgs, mode: Mode, rate_hz: f64) -> Result<()> {
    if args.link != LinkKind::Can || mode != Mode::Realtime {
        return Ok(());
    }
    if let Some(b) = &args.board {
        let p = crate::board::load(b)?;
        let t = CanTiming {
            bitrates: p.bitrates,
            max_bus_load_percent: p.max_bus_load_percent,
        };
        let source = format!("{}: bus.max_bus_load_percent", p.origin);
        return check_load(&p.layout, &t, rate_hz, &source).map(|_| ());
    }
    let (text, origin) = read_link_file(&args.can_config)?;
    let layout = parse_layout(&text, &origin, args.can_fd)?;
    let timing = parse_timing(&text, &origin)?;
    let source = format!("{origin}: max_bus_load_percent");
    check_load(&layout, &timing, rate_hz, &source).map(|_| ())
}

fn direction_json(d: &DirectionLoad) -> Value {
    json!({
        "frames": d.frames,
        "frame_len_bytes": d.frame_len,
        "frame_bits_worst": d.frame_bits.worst(),
        "frame_bits_unstuffed": d.frame_bits.unstuffed(),
        "frame_bits_nominal_worst": d.frame_bits.nominal.worst(),
        "frame_bits_data_worst": d.frame_bits.data.worst(),
        "wire_time_us": d.wire_time_s * 1e6,
        "wire_time_unstuffed_us": d.wire_time_unstuffed_s * 1e6,
        "load_percent": d.load * 100.0,
    })
}

/// The `amb can-load` report: the bus load of the link file's layout
/// (`fd`: CAN FD) at `rate_hz`, with `overrides` applied to the file's
/// bit rates and limit. JSON: `link_file`, `fd`, `bit_rate_switch`,
/// `rate_hz`, `period_us`, `nominal_bitrate_bps`, `data_bitrate_bps`,
/// `frames_per_period`, `bits_per_period_worst`,
/// `bits_per_period_unstuffed`, `wire_time_us`, `wire_time_unstuffed_us`,
/// `load_percent`, `load_unstuffed_percent`, `max_bus_load_percent`,
/// `fits`, `max_rate_hz` (at the limit, one bus), `max_rate_split_hz` (a
/// bus per direction), `sensor` and `command` (per direction: `frames`,
/// `frame_len_bytes`, `frame_bits_worst`, ..., `load_percent`), and
/// `refusal` (the message a real-time run would get, or null).
pub fn load_report(
    link_file: &Path,
    fd: bool,
    rate_hz: f64,
    overrides: &TimingOverrides,
) -> Result<Value> {
    if !(rate_hz.is_finite() && (10.0..=1e6).contains(&rate_hz)) {
        refuse!("--rate {rate_hz} is out of range (allowed 10 ..= 1000000 Hz)");
    }
    let (text, origin) = read_link_file(link_file)?;
    let layout = parse_layout(&text, &origin, fd)?;
    let timing = overrides.apply(parse_timing(&text, &origin)?)?;
    let load = bus_load(&layout, timing.bitrates, rate_hz);
    let limit = timing.max_bus_load_percent / 100.0;
    let source = if overrides.max_bus_load_percent.is_some() {
        "--max-bus-load-percent".to_string()
    } else {
        format!("{origin}: max_bus_load_percent")
    };
    let refusal = check_load(&layout, &timing, rate_hz, &source)
        .err()
        .map(|e| e.to_string());
    let bits = load.bits_per_period();
    Ok(json!({
        "link_file": origin,
        "fd": layout.fd,
        "bit_rate_switch": layout.fd && layout.fd_brs,
        "rate_hz": rate_hz,
        "period_us": load.period_s() * 1e6,
        "nominal_bitrate_bps": timing.bitrates.nominal_bps,
        "data_bitrate_bps": timing.bitrates.data_bps,
        "frames_per_period": load.frames_per_period(),
        "bits_per_period_worst": bits.worst(),
        "bits_per_period_unstuffed": bits.unstuffed(),
        "wire_time_us": load.wire_time_s() * 1e6,
        "wire_time_unstuffed_us": load.wire_time_unstuffed_s() * 1e6,
        "load_percent": load.load() * 100.0,
        "load_unstuffed_percent": load.load_unstuffed() * 100.0,
        "max_bus_load_percent": timing.max_bus_load_percent,
        "fits": refusal.is_none(),
        "max_rate_hz": load.max_rate_hz(limit),
        "max_rate_split_hz": load.max_rate_split_hz(limit),
        "sensor": direction_json(&load.sensor),
        "command": direction_json(&load.command),
        "refusal": refusal,
    }))
}

/// Parses a CAN link file into the layout for classic (`fd = false`) or FD.
/// Errors name the file, the key, the value and the allowed range.
pub fn parse_layout(text: &str, origin: &str, fd: bool) -> Result<CanLayout> {
    let raw: RawCanFile = amb_config::parse_toml(text, origin)?;
    if !(1..=14).contains(&raw.max_delta_counter) {
        refuse!(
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
            refuse!(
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
        refuse!(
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
        .map_err(|e| refused(format!("{origin}: [{section}]: {e}")))?;
    Ok(layout)
}

/// Loads the layout from the link file named in `args`.
pub fn layout(args: &CommonArgs) -> Result<CanLayout> {
    if let Some(b) = &args.board {
        return Ok(crate::board::load(b)?.layout);
    }
    let (text, origin) = read_link_file(&args.can_config)?;
    parse_layout(&text, &origin, args.can_fd)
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
        let e = o.apply(CanTiming::default()).unwrap_err().to_string();
        assert!(e.contains("--max-bus-load-percent = 0"), "{e}");
    }

    #[test]
    fn classic_at_10_khz_is_refused_with_its_load() {
        let t = parse_timing(&shipped(), "can.toml").unwrap();
        let layout = parse_layout(&shipped(), "can.toml", false).unwrap();
        let e = check_load(&layout, &t, 10_000.0, "can.toml: max_bus_load_percent").unwrap_err();
        assert!(e.downcast_ref::<BusOverload>().is_some());
        assert_eq!(crate::exit_code_of(&e), 2);
        let m = e.to_string();
        for part in [
            "CAN bus load 810.0 %",
            "limit of 80.0 %",
            "classic CAN at 1 Mbit/s",
            "6 frames per period",
            "135 bits per frame worst case (111 without stuffing)",
            "810.0 us on the wire per period",
            "period of 100.0 us at 10000 Hz",
            "at most 987 Hz",
            "up to 6305 Hz",
        ] {
            assert!(m.contains(part), "{part:?} missing in {m}");
        }
    }

    #[test]
    fn can_fd_within_the_budget_is_accepted() {
        let t = parse_timing(&shipped(), "can.toml").unwrap();
        let fd = parse_layout(&shipped(), "can.toml", true).unwrap();
        // 1 / 8 Mbit/s: 58.125 + 68.75 us per period worst case.
        let l = check_load(&fd, &t, 5_000.0, "limit").unwrap();
        assert!((l.load() - 0.634375).abs() < 1e-9);
        assert!(check_load(&fd, &t, 6_300.0, "limit").is_ok());
        // 10 kHz is 126.9 % even on CAN FD: refused, with what would fit.
        let m = check_load(&fd, &t, 10_000.0, "limit")
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("126.9 %") && m.contains("at most 6305 Hz"),
            "{m}"
        );
        assert!(
            m.contains("227 bits per frame worst case (34 nominal + 193 data phase"),
            "{m}"
        );
        // The JSON report says the same.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/links/can.toml");
        let r = load_report(&path, true, 5_000.0, &TimingOverrides::default()).unwrap();
        assert_eq!(r["fits"], true);
        assert_eq!(r["frames_per_period"], 2);
        assert!((r["load_percent"].as_f64().unwrap() - 63.4375).abs() < 1e-6);
        let r = load_report(&path, false, 10_000.0, &TimingOverrides::default()).unwrap();
        assert_eq!(r["fits"], false);
        assert_eq!(r["bits_per_period_worst"], 810);
        assert!(r["refusal"].as_str().unwrap().contains("810.0 %"));
        // A wider limit from the command line accepts it.
        let o = TimingOverrides {
            max_bus_load_percent: Some(100.0),
            nominal_bitrate_bps: None,
            data_bitrate_bps: Some(8_000_000),
        };
        let r = load_report(&path, true, 7_000.0, &o).unwrap();
        assert_eq!(r["fits"], true, "{r}");
    }
}
