//! Board profiles (`configs/boards/<name>.toml`): what a real AMB drive
//! board speaks on CAN, as an interface control document the rig reads.
//!
//! A profile fixes the bus (classic or FD, bit rates, sample points, id
//! kind), the ids, the byte order, the scaling of the counts, the E2E
//! options, the status/heartbeat periods, the current limit, the command
//! watchdog and the loop rate. [`load`] checks every key (one error line
//! naming file, key, value and allowed range, exit code 2) and the bus load
//! at the loop rate (worst-case bit stuffing, [`amb_signals::can_timing`]).
//!
//! Both processes take `--board FILE`: the plant then emulates that board
//! ([`Profile::apply_to_rig`]: loop rate, scaling, watchdog; commands over
//! the current limit rejected and counted; the rotor starting on its
//! touchdown bearings), the controller speaks its frames and clamps every
//! coil current to the limit ([`Clamped`]).
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use serde::Deserialize;
use serde_json::{json, Value};

use amb_link::{Endpoint, LinkError, LinkStats, PeerStatus};
use amb_plant::RigParams;
use amb_signals::can::{CanId, CanLayout, DataIds, MessageKind, Status};
use amb_signals::can_timing::{bus_load, Bitrates, BusLoad};
use amb_signals::{CurrentCommand, Scaling, SensorSample, AXES, AXIS_NAMES};

use crate::refuse;
use crate::usage::refused;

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

    /// Worst-case bus load at the loop rate.
    pub fn bus_load(&self) -> BusLoad {
        bus_load(&self.layout, self.bitrates, self.loop_rate_hz)
    }

    /// Status frame interval in loop periods (at least 1).
    pub fn board_status_interval(&self) -> u64 {
        periods(self.board_status_period_ms, self.loop_rate_hz)
    }

    /// Controller heartbeat interval in loop periods (at least 1).
    pub fn heartbeat_interval(&self) -> u64 {
        periods(self.controller_heartbeat_period_ms, self.loop_rate_hz)
    }

    /// The rig as this board runs it: the loop rate (with the plant's
    /// sub-steps scaled to keep its integration step), the board's scaling
    /// and command watchdog. Checked again as a rig (errors name the
    /// profile).
    pub fn apply_to_rig(&self, rig: &mut RigParams, rig_origin: &str) -> Result<()> {
        let h_s = 1.0 / (rig.exchange_rate_hz * rig.substeps as f64);
        rig.exchange_rate_hz = self.loop_rate_hz;
        rig.substeps = ((1.0 / (self.loop_rate_hz * h_s)).round() as u32).clamp(1, 10_000);
        rig.scaling = self.scaling;
        rig.amplifier.command_watchdog_periods = self.command_watchdog_periods;
        amb_config::check_rig(rig, rig_origin).map_err(|e| {
            refused(format!(
                "{e} (with the board profile {}: timing.loop_rate_hz = {}, encoding.*_per_count)",
                self.origin, self.loop_rate_hz
            ))
        })?;
        Ok(())
    }

    /// The profile as JSON (for reports).
    pub fn to_json(&self) -> Value {
        let l = &self.layout;
        let load = self.bus_load();
        json!({
            "file": self.origin,
            "name": self.name,
            "vendor": self.vendor,
            "bus": self.bus_kind(),
            "nominal_bitrate_bps": self.bitrates.nominal_bps,
            "data_bitrate_bps": self.bitrates.data_bps,
            "bit_rate_switch": l.fd && l.fd_brs,
            "extended_ids": l.sensor_base_id.is_extended(),
            "byte_order": if l.big_endian { "big" } else { "little" },
            "sensor_ids": (0..l.frames(MessageKind::Sensor)).map(|k| l.frame_id(MessageKind::Sensor, k).to_string()).collect::<Vec<_>>(),
            "command_ids": (0..l.frames(MessageKind::Command)).map(|k| l.frame_id(MessageKind::Command, k).to_string()).collect::<Vec<_>>(),
            "board_status_id": l.status_id(MessageKind::Sensor).to_string(),
            "controller_heartbeat_id": l.status_id(MessageKind::Command).to_string(),
            "sensor_m_per_count": self.scaling.sensor_m_per_count,
            "current_a_per_count": self.scaling.current_a_per_count,
            "max_coil_current_a": self.max_coil_current_a,
            "max_coil_counts": self.max_coil_counts(),
            "command_watchdog_periods": self.command_watchdog_periods,
            "loop_rate_hz": self.loop_rate_hz,
            "bus_load_percent": load.load() * 100.0,
            "max_bus_load_percent": self.max_bus_load_percent,
            "max_rate_hz_at_limit": load.max_rate_hz(self.max_bus_load_percent / 100.0),
        })
    }
}

fn periods(ms: f64, rate_hz: f64) -> u64 {
    ((ms * 1e-3 * rate_hz).round() as u64).max(1)
}

fn num(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e7) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn in_range(origin: &str, key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        refuse!(
            "{origin}: {key} = {} is out of range (allowed {} ..= {} {unit})",
            num(v),
            num(lo),
            num(hi)
        );
    }
    Ok(())
}

/// Parses a profile's text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<Profile> {
    let raw: RawProfile = amb_config::parse_toml(text, origin)?;
    let o = origin;
    if raw.board.name.trim().is_empty() {
        refuse!("{o}: board.name = \"\" is empty (allowed: a non-empty name)");
    }
    let b = &raw.bus;
    let fd = match b.kind.as_str() {
        "classic" => false,
        "fd" => true,
        k => refuse!("{o}: bus.kind = \"{k}\" is not a bus kind (allowed: \"classic\", \"fd\")"),
    };
    let (lo, hi) = (
        *crate::can::NOMINAL_BITRATE_RANGE.start(),
        *crate::can::NOMINAL_BITRATE_RANGE.end(),
    );
    if !(lo..=hi).contains(&b.nominal_bitrate_bps) {
        refuse!(
            "{o}: bus.nominal_bitrate_bps = {} is out of range (allowed {lo} ..= {hi} bit/s)",
            b.nominal_bitrate_bps
        );
    }
    let data = match (fd, b.data_bitrate_bps) {
        (true, Some(d)) => {
            if !(b.nominal_bitrate_bps..=crate::can::MAX_DATA_BITRATE).contains(&d) {
                refuse!(
                    "{o}: bus.data_bitrate_bps = {d} is out of range (allowed {} ..= {} bit/s: at least the nominal bit rate)",
                    b.nominal_bitrate_bps,
                    crate::can::MAX_DATA_BITRATE
                );
            }
            d
        }
        (true, None) => refuse!("{o}: bus.data_bitrate_bps is missing (required for bus.kind = \"fd\", {} ..= {} bit/s)", b.nominal_bitrate_bps, crate::can::MAX_DATA_BITRATE),
        (false, Some(d)) => refuse!("{o}: bus.data_bitrate_bps = {d} is not allowed for bus.kind = \"classic\" (classic CAN has one bit rate)"),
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
                refuse!("{o}: {key} is not allowed for bus.kind = \"classic\" (CAN FD only)");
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
            "{o}: bus.max_bus_load_percent = {} is out of range (allowed > 0 ..= 100 %)",
            b.max_bus_load_percent
        );
    }

    let max_id = if b.extended_ids { 0x1FFF_FFFF } else { 0x7FF };
    let id = |key: &str, v: u32| -> Result<CanId> {
        if v > max_id {
            refuse!(
                "{o}: ids.{key} = {v:#x} is out of range (allowed 0x0 ..= {max_id:#x} with bus.extended_ids = {})",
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
        refuse!("{o}: e2e.enabled = false is not supported (allowed: true; every frame of this codec carries CRC and alive counter in bytes 0-1)");
    }
    if !(1..=14).contains(&e.max_delta_counter) {
        refuse!(
            "{o}: e2e.max_delta_counter = {} is out of range (allowed 1 ..= 14)",
            e.max_delta_counter
        );
    }
    let data_ids = match (
        e.data_id.as_str(),
        e.sensor_data_id_base,
        e.command_data_id_base,
    ) {
        ("frame-id", None, None) => DataIds::FromFrameIds,
        ("frame-id", _, _) => refuse!("{o}: e2e.sensor_data_id_base / command_data_id_base are only allowed with e2e.data_id = \"explicit\""),
        ("explicit", Some(s), Some(c)) => DataIds::Explicit {
            sensor_base: s,
            command_base: c,
        },
        ("explicit", _, _) => refuse!("{o}: e2e.data_id = \"explicit\" needs e2e.sensor_data_id_base and e2e.command_data_id_base (0 ..= 0xFFFF)"),
        (d, _, _) => refuse!("{o}: e2e.data_id = \"{d}\" is not a data-id rule (allowed: \"frame-id\", \"explicit\")"),
    };
    let enc = &raw.encoding;
    let big_endian = match enc.byte_order.as_str() {
        "little" => false,
        "big" => true,
        x => refuse!(
            "{o}: encoding.byte_order = \"{x}\" is not a byte order (allowed: \"little\", \"big\")"
        ),
    };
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
        .map_err(|err| refused(format!("{o}: [ids]: {err}")))?;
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
            refuse!(
                "{o}: ids.{key} = {v:#x} must be {want} (allowed: the id after the {} frames, {}_base_id + {})",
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
        refuse!(
            "{o}: enable.mode = \"{}\" is not supported (allowed: \"enable-flag\": bit 5 of byte 1 of the first command frame in every command)",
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
            "{o}: limits.command_watchdog_periods = {} is out of range (allowed 1 ..= 10000)",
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
        refuse!(
            "{o}: timing.loop_rate_hz = {} is out of range (allowed 10 ..= {:.0} Hz: the worst-case bus load there is {:.1} %, over bus.max_bus_load_percent = {} with {} frames of {} us per period)",
            p.loop_rate_hz,
            load.max_rate_hz(limit).floor(),
            load.load() * 100.0,
            p.max_bus_load_percent,
            load.frames_per_period(),
            (load.wire_time_s() * 1e6 * 10.0).round() / 10.0
        );
    }
    Ok(p)
}

/// Where a `--board` value points: a path as given, or a profile name
/// under `configs/boards/` (`amb-ref-fd` = `configs/boards/amb-ref-fd.toml`).
pub fn profile_path(board: &Path) -> PathBuf {
    let direct = crate::resolve(board);
    if direct.exists() || board.extension().is_some() || board.components().count() > 1 {
        return direct;
    }
    crate::resolve(&Path::new("configs/boards").join(format!("{}.toml", board.display())))
}

/// Loads and checks the profile `--board` names.
pub fn load(board: &Path) -> Result<Profile> {
    let path = profile_path(board);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        refused(format!(
            "{}: cannot read the board profile: {e}",
            path.display()
        ))
    })?;
    parse(&text, &path.display().to_string())
}

/// The controller's end with the board's current limit: every coil
/// reference above `max_counts` is clamped to it before it is sent (the
/// board would reject the whole command); the clamped commands are counted
/// in a shared counter. No allocation, no lock.
pub struct Clamped<L> {
    inner: L,
    max_counts: u16,
    clamped: Arc<AtomicU64>,
}

impl<L> Clamped<L> {
    /// Wraps `inner`; `clamped` counts the commands that needed it.
    pub fn new(inner: L, max_counts: u16, clamped: Arc<AtomicU64>) -> Self {
        Self {
            inner,
            max_counts,
            clamped,
        }
    }
}

impl<L: Endpoint<Tx = CurrentCommand, Rx = SensorSample>> Endpoint for Clamped<L> {
    type Tx = CurrentCommand;
    type Rx = SensorSample;
    #[inline]
    fn send(&mut self, msg: &CurrentCommand) -> Result<(), LinkError> {
        if msg.coil_counts.iter().any(|&c| c > self.max_counts) {
            let mut m = *msg;
            for c in m.coil_counts.iter_mut() {
                *c = (*c).min(self.max_counts);
            }
            self.clamped.fetch_add(1, Ordering::Relaxed);
            return self.inner.send(&m);
        }
        self.inner.send(msg)
    }
    fn try_recv(&mut self) -> Result<Option<SensorSample>, LinkError> {
        self.inner.try_recv()
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<SensorSample>, LinkError> {
        self.inner.recv_until(deadline)
    }
    fn stats(&self) -> LinkStats {
        self.inner.stats()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn set_tx_faults(&mut self, f: amb_link::faults::TxFaults) -> Result<(), LinkError> {
        self.inner.set_tx_faults(f)
    }
    fn send_status(&mut self, status: &Status) -> Result<bool, LinkError> {
        self.inner.send_status(status)
    }
    fn peer_status(&self) -> Option<PeerStatus> {
        self.inner.peer_status()
    }
}

/// Axis index of a name (`x1`, `y1`, `x2`, `y2`, `z`).
pub fn axis_index(name: &str) -> Result<usize> {
    AXIS_NAMES.iter().position(|a| *a == name).ok_or_else(|| {
        refused(format!(
            "axis \"{name}\" is not an axis (allowed: {})",
            AXIS_NAMES.join(", ")
        ))
    })
}

/// The emulated board's wiring fault: the listed axes are wired mirrored,
/// sensor and coil pair both reversed (the sensor reports minus the
/// displacement, the + and - coil commands are swapped), as a board whose
/// axis connector is turned round. The loop still closes, so a controller
/// still levitates; only the world's reference (gravity at rest) shows it.
/// Wraps the plant's end; no allocation.
pub struct Miswired<L> {
    inner: L,
    flip: [bool; AXES],
}

impl<L> Miswired<L> {
    /// Wraps `inner`, flipping the axes set in `flip`.
    pub fn new(inner: L, flip: [bool; AXES]) -> Self {
        Self { inner, flip }
    }
    #[inline]
    fn swap(&self, mut c: CurrentCommand) -> CurrentCommand {
        for (k, f) in self.flip.iter().enumerate() {
            if *f {
                c.coil_counts.swap(2 * k, 2 * k + 1);
            }
        }
        c
    }
}

impl<L: Endpoint<Tx = SensorSample, Rx = CurrentCommand>> Endpoint for Miswired<L> {
    type Tx = SensorSample;
    type Rx = CurrentCommand;
    #[inline]
    fn send(&mut self, msg: &SensorSample) -> Result<(), LinkError> {
        let mut m = *msg;
        for (c, f) in m.adc_counts.iter_mut().zip(self.flip) {
            if f {
                *c = c.saturating_neg();
            }
        }
        self.inner.send(&m)
    }
    fn try_recv(&mut self) -> Result<Option<CurrentCommand>, LinkError> {
        Ok(self.inner.try_recv()?.map(|c| self.swap(c)))
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<CurrentCommand>, LinkError> {
        Ok(self.inner.recv_until(deadline)?.map(|c| self.swap(c)))
    }
    fn stats(&self) -> LinkStats {
        self.inner.stats()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn set_tx_faults(&mut self, f: amb_link::faults::TxFaults) -> Result<(), LinkError> {
        self.inner.set_tx_faults(f)
    }
    fn send_status(&mut self, status: &Status) -> Result<bool, LinkError> {
        self.inner.send_status(status)
    }
    fn peer_status(&self) -> Option<PeerStatus> {
        self.inner.peer_status()
    }
}

/// The plant as this board: the rotor starts resting on its touchdown
/// bearings, commands with a coil above the board's limit are rejected and
/// counted (`rejected_range`), the status frame goes out at the profile's
/// period.
pub fn emulate(
    p: &Profile,
    plant: &mut amb_plant::Plant,
    cfg: &mut amb_hil::plant_loop::PlantLoopConfig,
) -> Result<(), amb_plant::PlantError> {
    plant.rest_on_touchdown_bearings()?;
    cfg.max_coil_counts = cfg.max_coil_counts.min(p.max_coil_counts());
    cfg.status_interval = p.board_status_interval();
    Ok(())
}

/// `--miswire` as a mask; refused without `--board` or for a bad axis.
pub fn miswire_mask(axes: &[String], board: bool) -> Result<[bool; AXES]> {
    let mut m = [false; AXES];
    if !axes.is_empty() && !board {
        refuse!("--miswire emulates a miswired board: it needs --board PROFILE");
    }
    for a in axes {
        m[axis_index(a.trim()).map_err(|e| refused(format!("--miswire: {e}")))?] = true;
    }
    Ok(m)
}

/// The emulator's part of the plant summary: the profile and what the
/// board counted.
pub fn emulator_json(
    p: &Profile,
    rep: &amb_hil::plant_loop::PlantLoopReport,
    miswire: &[String],
) -> Value {
    let s = rep.link;
    json!({
        "name": p.name,
        "file": p.origin,
        "bus": p.bus_kind(),
        "loop_rate_hz": p.loop_rate_hz,
        "bus_load_percent": p.bus_load().load() * 100.0,
        "commands_received": s.received,
        "samples_sent": s.sent,
        "rejected_over_limit_or_range": rep.rejected_range,
        "rejected_frames": s.rejected(),
        "rejected_crc": s.rejected_crc,
        "rejected_length": s.rejected_length,
        "rejected_counter": s.rejected_repeated + s.rejected_sequence,
        "foreign_ignored": s.foreign_ignored,
        "watchdog_trips": rep.watchdog.trips,
        "miswired_axes": miswire,
    })
}

#[cfg(test)]
mod tests;
