//! Board profiles (`configs/boards/<name>.toml`): what a real AMB drive
//! board speaks on CAN, as an interface control document the rig reads.
//!
//! A profile fixes the bus (classic or FD, bit rates, sample points, id
//! kind), the ids, the byte order, the scaling of the counts, the E2E
//! options, the status/heartbeat periods, the current limit, the command
//! watchdog and the loop rate. [`load`] checks every key (one error naming
//! file, key, value and allowed range) and the bus load at the loop rate
//! (worst-case bit stuffing, [`amb_signals::can_timing`]).
//!
//! What the processes do with a profile (the emulated board, the clamped
//! controller end, the bring-up steps) is the `amb-board` crate's.
use std::path::{Path, PathBuf};

use serde::Deserialize;

use amb_plant::RigParams;
use amb_signals::can::{CanId, CanLayout, DataIds, MessageKind};
use amb_signals::can_timing::{bus_load, Bitrates, BusLoad, StatusIntervals};
use amb_signals::Scaling;

use crate::can_link::{refusal, MAX_DATA_BITRATE, NOMINAL_BITRATE_RANGE};
use crate::ConfigError;

/// Returns early with a [`ConfigError`] of `file`'s `key`, the message
/// built like `format!`.
macro_rules! refuse {
    ($file:expr, $key:expr, $($arg:tt)*) => {
        return Err(refusal($file, &$key, format!($($arg)*)))
    };
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawBoard {
    name: String,
    #[serde(default)]
    vendor: Option<String>,
    #[serde(default)]
    note: Option<String>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawBus {
    kind: String,
    nominal_bitrate_bps: u32,
    #[serde(default)]
    data_bitrate_bps: Option<u32>,
    #[serde(default)]
    sample_point_percent: Option<f64>,
    #[serde(default)]
    data_sample_point_percent: Option<f64>,
    #[serde(default)]
    bit_rate_switch: Option<bool>,
    extended_ids: bool,
    max_bus_load_percent: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawIds {
    sensor_base_id: u32,
    command_base_id: u32,
    board_status_id: u32,
    controller_heartbeat_id: u32,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawEncoding {
    byte_order: String,
    sensor_m_per_count: f64,
    current_a_per_count: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawE2e {
    enabled: bool,
    max_delta_counter: u8,
    data_id: String,
    #[serde(default)]
    sensor_data_id_base: Option<u16>,
    #[serde(default)]
    command_data_id_base: Option<u16>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawHeartbeat {
    board_status_period_ms: f64,
    controller_heartbeat_period_ms: f64,
    controller_heartbeat_timeout_ms: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawEnable {
    mode: String,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    max_coil_current_a: f64,
    command_watchdog_periods: u32,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawTiming {
    loop_rate_hz: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    board: RawBoard,
    bus: RawBus,
    ids: RawIds,
    encoding: RawEncoding,
    e2e: RawE2e,
    heartbeat: RawHeartbeat,
    enable: RawEnable,
    limits: RawLimits,
    timing: RawTiming,
}

/// A loaded and checked board profile. Units in every name.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// Where it was read from (for messages).
    pub origin: String,
    /// Board name, e.g. `amb-ref-classic`.
    pub name: String,
    /// Vendor / part note, free text.
    pub vendor: String,
    /// Free-text note.
    pub note: String,
    /// The frame layout: classic or FD, ids, byte order, E2E data ids.
    pub layout: CanLayout,
    /// Nominal and data bit rates, bit/s.
    pub bitrates: Bitrates,
    /// Nominal-phase sample point, % of the bit time; 50..=95.
    pub sample_point_percent: f64,
    /// FD data-phase sample point, %; 50..=95.
    pub data_sample_point_percent: f64,
    /// Worst-case bus load the board allows at its loop rate, %; > 0..=100.
    pub max_bus_load_percent: f64,
    /// Sensor m/count and current A/count of the board's counts.
    pub scaling: Scaling,
    /// Board status frame period, ms; 0.1..=10000.
    pub board_status_period_ms: f64,
    /// Controller heartbeat period, ms; 0.1..=10000.
    pub controller_heartbeat_period_ms: f64,
    /// Controller heartbeat timeout of the board, ms; 2 heartbeat periods
    /// ..= 60000.
    pub controller_heartbeat_timeout_ms: f64,
    /// Largest coil current the board accepts, A; 0.01..=1000 and at most
    /// 65535 counts.
    pub max_coil_current_a: f64,
    /// Command watchdog: periods without a valid command before the
    /// amplifiers go off; 1..=10000.
    pub command_watchdog_periods: u32,
    /// The board's loop (sample / command exchange) rate, Hz; 10..=1e6.
    pub loop_rate_hz: f64,
}

/// Sample points a profile may give, %.
pub const SAMPLE_POINT_RANGE: std::ops::RangeInclusive<f64> = 50.0..=95.0;

impl Profile {
    /// Bus kind as written in the profile: `classic` or `fd`.
    pub fn bus_kind(&self) -> &'static str {
        if self.layout.fd {
            "fd"
        } else {
            "classic"
        }
    }

    /// Largest coil current in counts (the controller's clamp, the board's
    /// rejection threshold).
    pub fn max_coil_counts(&self) -> u16 {
        (self.max_coil_current_a / self.scaling.current_a_per_count * (1.0 + 1e-12))
            .floor()
            .min(u16::MAX as f64) as u16
    }

    /// Worst-case bus load at the loop rate, the board status and the
    /// controller heartbeat at this profile's periods included.
    pub fn bus_load(&self) -> BusLoad {
        bus_load(
            &self.layout,
            self.bitrates,
            self.loop_rate_hz,
            self.status_intervals(),
        )
    }

    /// The highest loop rate at which this profile's bus load stays within
    /// `limit` (a fraction), Hz (10 ..= 1e6). Its status and heartbeat
    /// periods are in ms, so their share of the bus does not grow with the
    /// rate as the messages' does: the rate is searched (bisection on the
    /// load at each rate), not scaled.
    pub fn max_rate_hz(&self, limit: f64) -> f64 {
        let load_at = |rate_hz: f64| {
            let status = StatusIntervals {
                sensor_periods: periods(self.board_status_period_ms, rate_hz),
                command_periods: periods(self.controller_heartbeat_period_ms, rate_hz),
            };
            bus_load(&self.layout, self.bitrates, rate_hz, status).load()
        };
        let (mut lo, mut hi) = (10.0, 1e6);
        if load_at(lo) > limit {
            return lo;
        }
        for _ in 0..64 {
            let mid = 0.5 * (lo + hi);
            if load_at(mid) <= limit {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The board status and controller heartbeat intervals, loop periods.
    pub fn status_intervals(&self) -> StatusIntervals {
        StatusIntervals {
            sensor_periods: self.board_status_interval(),
            command_periods: self.heartbeat_interval(),
        }
    }

    /// Status frame interval in loop periods (at least 1).
    pub fn board_status_interval(&self) -> u64 {
        periods(self.board_status_period_ms, self.loop_rate_hz)
    }

    /// Controller heartbeat interval in loop periods (at least 1).
    pub fn heartbeat_interval(&self) -> u64 {
        periods(self.controller_heartbeat_period_ms, self.loop_rate_hz)
    }

    /// The board's controller-heartbeat timeout in loop periods (at
    /// least 1).
    pub fn heartbeat_timeout_periods(&self) -> u64 {
        periods(self.controller_heartbeat_timeout_ms, self.loop_rate_hz)
    }

    /// The rig as this board runs it: the loop rate (with the plant's
    /// sub-steps scaled to keep its integration step), the board's scaling
    /// and command watchdog. Checked again as a rig (errors name the
    /// profile).
    pub fn apply_to_rig(&self, rig: &mut RigParams, rig_origin: &str) -> Result<(), ConfigError> {
        let h_s = 1.0 / (rig.exchange_rate_hz * rig.substeps as f64);
        rig.exchange_rate_hz = self.loop_rate_hz;
        rig.substeps = ((1.0 / (self.loop_rate_hz * h_s)).round() as u32).clamp(1, 10_000);
        rig.scaling = self.scaling;
        rig.amplifier.command_watchdog_periods = self.command_watchdog_periods;
        crate::check_rig(rig, rig_origin).map_err(|e| {
            refusal(
                &e.file,
                &e.key,
                format!(
                    "{} (with the board profile {}: timing.loop_rate_hz = {}, encoding.*_per_count)",
                    e.message, self.origin, self.loop_rate_hz
                ),
            )
        })?;
        Ok(())
    }
}

/// `value` of `key`, one of two `names`: false for the first, true for the
/// second; else `{key} = "{value}" is not {what} (allowed: "a", "b")`.
fn one_of_two(
    o: &str,
    key: &str,
    value: &str,
    what: &str,
    names: [&str; 2],
) -> Result<bool, ConfigError> {
    match names.iter().position(|n| *n == value) {
        Some(i) => Ok(i == 1),
        None => refuse!(
            o,
            key,
            "{key} = \"{value}\" is not {what} (allowed: \"{}\", \"{}\")",
            names[0],
            names[1]
        ),
    }
}

fn periods(ms: f64, rate_hz: f64) -> u64 {
    ((ms * 1e-3 * rate_hz).round() as u64).max(1)
}

/// A number for a message, unrounded: plain for moderate magnitudes, else
/// `1e8` style.
fn num(v: f64) -> String {
    crate::format_number_in(v, 1e-3..1e7)
}

fn in_range(
    origin: &str,
    key: &str,
    v: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) -> Result<(), ConfigError> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        refuse!(
            origin,
            key,
            "{key} = {} is out of range (allowed {} ..= {} {unit})",
            num(v),
            num(lo),
            num(hi)
        );
    }
    Ok(())
}

/// Parses a profile's text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<Profile, ConfigError> {
    let raw: RawProfile = crate::parse_toml(text, origin)?;
    let o = origin;
    if raw.board.name.trim().is_empty() {
        refuse!(
            o,
            "board.name",
            "board.name = \"\" is empty (allowed: a non-empty name)"
        );
    }
    let b = &raw.bus;
    let fd = one_of_two(o, "bus.kind", &b.kind, "a bus kind", ["classic", "fd"])?;
    let (lo, hi) = (*NOMINAL_BITRATE_RANGE.start(), *NOMINAL_BITRATE_RANGE.end());
    if !(lo..=hi).contains(&b.nominal_bitrate_bps) {
        refuse!(
            o,
            "bus.nominal_bitrate_bps",
            "bus.nominal_bitrate_bps = {} is out of range (allowed {lo} ..= {hi} bit/s)",
            b.nominal_bitrate_bps
        );
    }
    let data = match (fd, b.data_bitrate_bps) {
        (true, Some(d)) => {
            if !(b.nominal_bitrate_bps..=MAX_DATA_BITRATE).contains(&d) {
                refuse!(o, "bus.data_bitrate_bps", "bus.data_bitrate_bps = {d} is out of range (allowed {} ..= {} bit/s: at least the nominal bit rate)",
                    b.nominal_bitrate_bps,
                    MAX_DATA_BITRATE
                );
            }
            d
        }
        (true, None) => refuse!(o, "bus.data_bitrate_bps", "bus.data_bitrate_bps is missing (required for bus.kind = \"fd\", {} ..= {} bit/s)", b.nominal_bitrate_bps, MAX_DATA_BITRATE),
        (false, Some(d)) => refuse!(o, "bus.data_bitrate_bps", "bus.data_bitrate_bps = {d} is not allowed for bus.kind = \"classic\" (classic CAN has one bit rate)"),
        (false, None) => b.nominal_bitrate_bps,
    };
    if !fd {
        for (key, set) in [
            ("bus.bit_rate_switch", b.bit_rate_switch.is_some()),
            (
                "bus.data_sample_point_percent",
                b.data_sample_point_percent.is_some(),
            ),
        ] {
            if set {
                refuse!(
                    o,
                    key,
                    "{key} is not allowed for bus.kind = \"classic\" (CAN FD only)"
                );
            }
        }
    }
    let sp = b.sample_point_percent.unwrap_or(87.5);
    let dsp = b.data_sample_point_percent.unwrap_or(75.0);
    let (splo, sphi) = (*SAMPLE_POINT_RANGE.start(), *SAMPLE_POINT_RANGE.end());
    in_range(o, "bus.sample_point_percent", sp, splo, sphi, "%")?;
    in_range(o, "bus.data_sample_point_percent", dsp, splo, sphi, "%")?;
    if !(b.max_bus_load_percent.is_finite()
        && b.max_bus_load_percent > 0.0
        && b.max_bus_load_percent <= 100.0)
    {
        refuse!(
            o,
            "bus.max_bus_load_percent",
            "bus.max_bus_load_percent = {} is out of range (allowed > 0 ..= 100 %)",
            b.max_bus_load_percent
        );
    }

    let max_id = if b.extended_ids { 0x1FFF_FFFF } else { 0x7FF };
    let id = |key: &str, v: u32| -> Result<CanId, ConfigError> {
        if v > max_id {
            refuse!(o, &format!("ids.{key}"), "ids.{key} = {v:#x} is out of range (allowed 0x0 ..= {max_id:#x} with bus.extended_ids = {})",
                b.extended_ids
            );
        }
        Ok(if b.extended_ids {
            CanId::Extended(v)
        } else {
            CanId::Standard(v as u16)
        })
    };
    let e = &raw.e2e;
    if !e.enabled {
        refuse!(o, "e2e.enabled", "e2e.enabled = false is not supported (allowed: true; every frame of this codec carries CRC and alive counter in bytes 0-1)");
    }
    if !(1..=14).contains(&e.max_delta_counter) {
        refuse!(
            o,
            "e2e.max_delta_counter",
            "e2e.max_delta_counter = {} is out of range (allowed 1 ..= 14)",
            e.max_delta_counter
        );
    }
    let data_ids = match (
        e.data_id.as_str(),
        e.sensor_data_id_base,
        e.command_data_id_base,
    ) {
        ("frame-id", None, None) => DataIds::FromFrameIds,
        ("frame-id", _, _) => refuse!(o, "e2e.sensor_data_id_base", "e2e.sensor_data_id_base / command_data_id_base are only allowed with e2e.data_id = \"explicit\""),
        ("explicit", Some(s), Some(c)) => DataIds::Explicit {
            sensor_base: s,
            command_base: c,
        },
        ("explicit", _, _) => refuse!(o, "e2e.data_id", "e2e.data_id = \"explicit\" needs e2e.sensor_data_id_base and e2e.command_data_id_base (0 ..= 0xFFFF)"),
        (d, _, _) => refuse!(o, "e2e.data_id", "e2e.data_id = \"{d}\" is not a data-id rule (allowed: \"frame-id\", \"explicit\")"),
    };
    let enc = &raw.encoding;
    let big_endian = one_of_two(
        o,
        "encoding.byte_order",
        &enc.byte_order,
        "a byte order",
        ["little", "big"],
    )?;
    let layout = CanLayout {
        fd,
        sensor_base_id: id("sensor_base_id", raw.ids.sensor_base_id)?,
        command_base_id: id("command_base_id", raw.ids.command_base_id)?,
        data_ids,
        max_delta_counter: e.max_delta_counter,
        fd_brs: b.bit_rate_switch.unwrap_or(true),
        big_endian,
    };
    layout
        .validate()
        .map_err(|err| refusal(o, "ids", format!("[ids]: {err}")))?;
    for (key, kind, v) in [
        (
            "board_status_id",
            MessageKind::Sensor,
            raw.ids.board_status_id,
        ),
        (
            "controller_heartbeat_id",
            MessageKind::Command,
            raw.ids.controller_heartbeat_id,
        ),
    ] {
        let want = layout.status_id(kind);
        if id(key, v)? != want {
            refuse!(o, &format!("ids.{key}"), "ids.{key} = {v:#x} must be {want} (allowed: the id after the {} frames, {}_base_id + {})",
                kind.name(),
                kind.name(),
                layout.frames(kind)
            );
        }
    }
    in_range(
        o,
        "encoding.sensor_m_per_count",
        enc.sensor_m_per_count,
        1e-9,
        1e-4,
        "m/count",
    )?;
    in_range(
        o,
        "encoding.current_a_per_count",
        enc.current_a_per_count,
        1e-6,
        0.1,
        "A/count",
    )?;
    let h = &raw.heartbeat;
    in_range(
        o,
        "heartbeat.board_status_period_ms",
        h.board_status_period_ms,
        0.1,
        10_000.0,
        "ms",
    )?;
    in_range(
        o,
        "heartbeat.controller_heartbeat_period_ms",
        h.controller_heartbeat_period_ms,
        0.1,
        10_000.0,
        "ms",
    )?;
    in_range(
        o,
        "heartbeat.controller_heartbeat_timeout_ms",
        h.controller_heartbeat_timeout_ms,
        2.0 * h.controller_heartbeat_period_ms,
        60_000.0,
        "ms: at least 2 heartbeat periods",
    )?;
    if raw.enable.mode != "enable-flag" {
        refuse!(o, "enable.mode", "enable.mode = \"{}\" is not supported (allowed: \"enable-flag\": bit 5 of byte 1 of the first command frame in every command)",
            raw.enable.mode
        );
    }
    let l = &raw.limits;
    let max_a = 65_535.0 * enc.current_a_per_count;
    in_range(
        o,
        "limits.max_coil_current_a",
        l.max_coil_current_a,
        0.01,
        max_a.min(1000.0),
        "A: at most 65535 counts of encoding.current_a_per_count",
    )?;
    if !(1..=10_000).contains(&l.command_watchdog_periods) {
        refuse!(
            o,
            "limits.command_watchdog_periods",
            "limits.command_watchdog_periods = {} is out of range (allowed 1 ..= 10000)",
            l.command_watchdog_periods
        );
    }
    in_range(
        o,
        "timing.loop_rate_hz",
        raw.timing.loop_rate_hz,
        10.0,
        1e6,
        "Hz",
    )?;
    ConfigError::check_name(o, "board.name", &raw.board.name)?;
    let p = Profile {
        origin: origin.to_string(),
        name: raw.board.name.clone(),
        vendor: raw.board.vendor.clone().unwrap_or_default(),
        note: raw.board.note.clone().unwrap_or_default(),
        layout,
        bitrates: Bitrates {
            nominal_bps: b.nominal_bitrate_bps,
            data_bps: data,
        },
        sample_point_percent: sp,
        data_sample_point_percent: dsp,
        max_bus_load_percent: b.max_bus_load_percent,
        scaling: Scaling {
            sensor_m_per_count: enc.sensor_m_per_count,
            current_a_per_count: enc.current_a_per_count,
        },
        board_status_period_ms: h.board_status_period_ms,
        controller_heartbeat_period_ms: h.controller_heartbeat_period_ms,
        controller_heartbeat_timeout_ms: h.controller_heartbeat_timeout_ms,
        max_coil_current_a: l.max_coil_current_a,
        command_watchdog_periods: l.command_watchdog_periods,
        loop_rate_hz: raw.timing.loop_rate_hz,
    };
    let load = p.bus_load();
    if load.load() * 100.0 > p.max_bus_load_percent {
        let limit = p.max_bus_load_percent / 100.0;
        refuse!(o, "timing.loop_rate_hz", "timing.loop_rate_hz = {} is out of range (allowed 10 ..= {:.0} Hz: the worst-case bus load there is {:.1} %, over bus.max_bus_load_percent = {}: {} frames per period and the status frames, {} us on the wire per period)",
            p.loop_rate_hz,
            p.max_rate_hz(limit).floor(),
            load.load() * 100.0,
            p.max_bus_load_percent,
            load.frames_per_period(),
            (load.wire_time_s() * 1e6 * 10.0).round() / 10.0
        );
    }
    Ok(p)
}

/// Where a `--board` value points: a path as given, or a profile name
/// under `configs/boards/` (`amb-ref-fd` = `configs/boards/amb-ref-fd.toml`),
/// each found with [`crate::resolve`].
pub fn profile_path(board: &Path) -> PathBuf {
    let direct = crate::resolve(board);
    if direct.exists() || board.extension().is_some() || board.components().count() > 1 {
        return direct;
    }
    crate::resolve(&Path::new("configs/boards").join(format!("{}.toml", board.display())))
}

/// Loads and checks the profile `--board` names ([`profile_path`]).
pub fn load(board: &Path) -> Result<Profile, ConfigError> {
    let path = profile_path(board);
    let origin = path.display().to_string();
    let text = crate::error::read_text(&path)
        .map_err(|e| refusal(&origin, "", format!("cannot read the board profile: {e}")))?;
    parse(&text, &origin)
}

#[cfg(test)]
mod tests {
    //! The shipped profiles load and differ; bad values are refused with
    //! file, key, value and range.
    use super::*;

    /// (path, text) of every shipped profile.
    fn shipped() -> Vec<(String, String)> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/boards");
        let mut v = Vec::new();
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                v.push((
                    p.display().to_string(),
                    std::fs::read_to_string(&p).unwrap(),
                ));
            }
        }
        v.sort();
        assert!(v.len() >= 2, "at least two board profiles");
        v
    }

    #[test]
    fn the_profiles_differ_and_fit_their_buses() {
        let ps: Vec<Profile> = shipped()
            .iter()
            .map(|(o, t)| parse(t, o).unwrap())
            .collect();
        let c = ps.iter().find(|p| p.name == "amb-ref-classic").unwrap();
        let f = ps.iter().find(|p| p.name == "amb-ref-fd").unwrap();
        assert!(!c.layout.fd && f.layout.fd);
        assert!(!c.layout.big_endian && f.layout.big_endian);
        assert!(!c.layout.sensor_base_id.is_extended() && f.layout.sensor_base_id.is_extended());
        assert_ne!(c.scaling, f.scaling);
        assert_eq!(c.layout.sensor_base_id, CanLayout::CLASSIC.sensor_base_id);
        for p in &ps {
            let l = p.bus_load().load() * 100.0;
            assert!(l <= p.max_bus_load_percent, "{}: {l} %", p.name);
        }
        // 6 frames of 135 bits per 1 ms period, and a 135-bit status frame
        // from each side every 10 periods: 837 us per 1000 us.
        assert!((c.bus_load().load() - 0.837).abs() < 1e-9);
        // Its status periods are in ms: at the highest rate the messages
        // take 85 % less the status frames' fixed 2.7 %.
        let m = c.max_rate_hz(0.85);
        assert!((m - (0.85 - 0.027) / 810e-6).abs() < 1.0, "{m}");
        assert_eq!(c.max_coil_counts(), 3000);
        assert_eq!(f.max_coil_counts(), 5600);
        assert_eq!(f.heartbeat_interval(), 6);
        assert_eq!(c.board_status_interval(), 10);
    }

    #[test]
    fn bad_profiles_name_file_key_value_and_range() {
        let (path, toml) = shipped()
            .into_iter()
            .find(|(p, _)| p.ends_with("amb-ref-classic.toml"))
            .unwrap();
        let _ = path;
        for (from, to, parts) in [
            (
                "loop_rate_hz = 1000.0",
                "loop_rate_hz = 10000.0",
                &["timing.loop_rate_hz = 10000", "10 ..= 1015 Hz", "812.7 %"][..],
            ),
            (
                "kind = \"classic\"",
                "kind = \"can2\"",
                &["bus.kind = \"can2\"", "\"classic\", \"fd\""],
            ),
            (
                "byte_order = \"little\"",
                "byte_order = \"middle\"",
                &["encoding.byte_order = \"middle\"", "\"little\", \"big\""],
            ),
            (
                "board_status_id = 0x102",
                "board_status_id = 0x103",
                &["ids.board_status_id = 0x103", "must be 0x102"],
            ),
            (
                "command_base_id = 0x200",
                "command_base_id = 0x101",
                &["[ids]", "overlap"],
            ),
            (
                "sensor_base_id = 0x100",
                "sensor_base_id = 0x900",
                &["ids.sensor_base_id = 0x900", "0x7ff"],
            ),
            (
                "max_coil_current_a = 3.0",
                "max_coil_current_a = 70.0",
                &["limits.max_coil_current_a = 70", "0.01 ..= 65.535"],
            ),
            (
                "command_watchdog_periods = 3",
                "command_watchdog_periods = 0",
                &["limits.command_watchdog_periods = 0", "1 ..= 10000"],
            ),
            (
                "max_delta_counter = 1",
                "max_delta_counter = 15",
                &["e2e.max_delta_counter = 15", "1 ..= 14"],
            ),
            (
                "enabled = true",
                "enabled = false",
                &["e2e.enabled = false", "allowed: true"],
            ),
            (
                "controller_heartbeat_timeout_ms = 50",
                "controller_heartbeat_timeout_ms = 15",
                &[
                    "heartbeat.controller_heartbeat_timeout_ms = 15",
                    "20 ..= 60000",
                ],
            ),
            (
                "sensor_m_per_count = 1e-7",
                "sensor_m_per_count = 0.01",
                &["encoding.sensor_m_per_count = 0.01", "1e-9 ..= 1e-4"],
            ),
            (
                "nominal_bitrate_bps = 1_000_000",
                "nominal_bitrate_bps = 2_000_000",
                &["bus.nominal_bitrate_bps = 2000000", "10000 ..= 1000000"],
            ),
            (
                "extended_ids = false",
                "extended_ids = false\ndata_bitrate_bps = 2_000_000",
                &["bus.data_bitrate_bps = 2000000", "not allowed"],
            ),
            (
                "mode = \"enable-flag\"",
                "mode = \"enable-frame\"",
                &["enable.mode = \"enable-frame\"", "\"enable-flag\""],
            ),
        ] {
            assert!(toml.contains(from), "{from}");
            let t = toml.replacen(from, to, 1);
            let e = parse(&t, "x.toml").unwrap_err().to_string();
            assert!(e.starts_with("x.toml: "), "{e}");
            for part in parts {
                assert!(e.contains(part), "{part:?} missing in: {e}");
            }
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }
}
