//! The CAN bus load of a real-time run: the worst-case load of a layout at
//! a loop rate ([`amb_signals::can_timing`]), refused over the limit with
//! every number an operator needs ([`check_load`], [`BusOverload`]), and
//! the `amb can-load` report ([`load_report`]).
//!
//! Here rather than in `amb_config::can_link`: the link file gives the bit
//! rates and the limit, but the load is a property of a run (its rate, its
//! layout, a board profile's own limit), and a run over the limit is an
//! infeasible request, not a bad file.
use std::path::Path;

use serde_json::{json, Value};

use amb_config::can_link::{self, CanTiming, TimingOverrides};
use amb_signals::can::CanLayout;
use amb_signals::can_timing::{bus_load, BusLoad, DirectionLoad, StatusIntervals};

use crate::{refuse, BoardError};

/// A real-time configuration whose bus load is over the limit. Its
/// `Display` gives the numbers (the front end maps it to its exit code).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BusOverload(pub String);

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
        let fd = bus_load(
            &CanLayout::FD,
            t.bitrates,
            load.rate_hz,
            load.status_intervals(),
        );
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
         {kind}, {} frames per period (sample {} frame(s) of {} B, {}; command {} frame(s) of {} B, {}) \
         and a status frame of {} bits from each side every {} / {} periods, \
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
        load.sensor.status_frame_bits.worst(),
        load.sensor.status_every_periods,
        load.command.status_every_periods,
        load.wire_time_s() * 1e6,
        load.wire_time_unstuffed_s() * 1e6,
        load.period_s() * 1e6,
        load.rate_hz,
    )
}

/// The load of `layout` at `rate_hz` with the status frames every
/// `status` periods, refused ([`BusOverload`]) if over the limit of `t`;
/// `limit_source` names where the limit came from (e.g.
/// `configs/links/can.toml: max_bus_load_percent`).
pub fn check_load(
    layout: &CanLayout,
    t: &CanTiming,
    rate_hz: f64,
    status: StatusIntervals,
    limit_source: &str,
) -> Result<BusLoad, BusOverload> {
    let load = bus_load(layout, t.bitrates, rate_hz, status);
    if load.load() * 100.0 > t.max_bus_load_percent {
        return Err(BusOverload(overload_text(&load, layout, t, limit_source)));
    }
    Ok(load)
}

/// A DAQ list of XCP on CAN to count in the load: measurements of the
/// controller's A2L ([`amb_hil::xcp::measurements`]), in this order,
/// sampled at one of its events ([`amb_hil::xcp::EVENTS`]).
#[derive(Clone, Debug, PartialEq)]
pub struct XcpDaqSpec {
    /// Measurement names, e.g. `sensor_x1_counts`.
    pub measurements: Vec<String>,
    /// Event name: `loop_tick` or `loop_tick_10`.
    pub event: String,
}

/// The bus load of an XCP DAQ list: its DTO frames at its event's rate, on
/// the slave's id.
#[derive(Clone, Debug, PartialEq)]
pub struct XcpDaqLoad {
    /// DTO data lengths of one sample as sent, bytes (FD: padded to a
    /// valid length).
    pub dto_lens: Vec<usize>,
    /// Worst-case bits of the sample's frames, all ODTs.
    pub bits_worst: u32,
    /// Samples per second (the event's rate), Hz.
    pub samples_per_s: f64,
    /// Worst-case wire time of one sample's frames, s.
    pub wire_time_s: f64,
    /// `wire_time_s * samples_per_s` (1.0 = saturated).
    pub load: f64,
}

/// The load of `spec` on a bus of `layout`'s kind (classic, FD with or
/// without bit rate switch) with `rates`, the loop at `rate_hz`; `extended`:
/// 29-bit ids. First-fit ODT layout ([`amb_xcp::slave::dto_lengths`]),
/// MAX_DTO of the transport, a timestamp in ODT 0. The master's commands
/// (a few frames while DAQ runs) are not counted.
pub fn xcp_daq_load(
    spec: &XcpDaqSpec,
    layout: &CanLayout,
    extended: bool,
    rates: amb_signals::can_timing::Bitrates,
    rate_hz: f64,
) -> Result<XcpDaqLoad, BoardError> {
    let meas = amb_hil::xcp::measurements();
    let mut sizes = Vec::with_capacity(spec.measurements.len());
    for n in &spec.measurements {
        match meas.iter().find(|m| &m.name == n) {
            Some(m) => sizes.push(m.ty.size()),
            None => refuse!(
                "--xcp-daq {n}: no such measurement (the names are the A2L's, `amb a2l`: e.g. tick, sensor_x1_counts, sensor_x1_m)"
            ),
        }
    }
    let Some(&(_, _, every)) = amb_hil::xcp::EVENTS.iter().find(|e| e.0 == spec.event) else {
        let names: Vec<&str> = amb_hil::xcp::EVENTS.iter().map(|e| e.0).collect();
        refuse!(
            "--xcp-event {}: no such event (allowed {})",
            spec.event,
            names.join(", ")
        );
    };
    let transport = amb_xcp::Transport::Can {
        interface: String::new(),
        cmd_id: 0,
        resp_id: 0,
        baudrate: rates.nominal_bps,
        fd_data_baudrate: layout.fd.then_some(rates.data_bps),
    };
    let max_dto = amb_hil::xcp::packet_sizes(&transport).1 as usize;
    if let Some((n, size)) = spec
        .measurements
        .iter()
        .zip(&sizes)
        .find(|(_, &s)| 1 + s > max_dto)
    {
        refuse!(
            "--xcp-daq {n}: its {size} bytes and the PID do not fit a DTO of {max_dto} bytes \
             (classic CAN: use the i16 counts, e.g. sensor_x1_counts, or CAN FD)"
        );
    }
    let lens = match amb_xcp::slave::dto_lengths(&sizes, max_dto) {
        Ok(l) => l,
        Err(e) => refuse!("--xcp-daq: {e}"),
    };
    let mut dto_lens = Vec::with_capacity(lens.len());
    let (mut bits, mut wire) = (0, 0.0);
    for l in lens {
        let (sent, b) = if layout.fd {
            let sent = amb_signals::can_timing::fd_padded_len(l).unwrap_or(64);
            (
                sent,
                amb_signals::can_timing::fd_frame_bits(extended, sent, layout.fd_brs),
            )
        } else {
            (l, amb_signals::can_timing::classic_frame_bits(extended, l))
        };
        dto_lens.push(sent);
        bits += b.worst();
        wire += b.wire_time_s(rates);
    }
    let samples_per_s = rate_hz / every as f64;
    Ok(XcpDaqLoad {
        dto_lens,
        bits_worst: bits,
        samples_per_s,
        wire_time_s: wire,
        load: wire * samples_per_s,
    })
}

fn direction_json(d: &DirectionLoad) -> Value {
    json!({
        "frames": d.frames,
        "frame_len_bytes": d.frame_len,
        "status_every_periods": d.status_every_periods,
        "status_frame_bits_worst": d.status_frame_bits.worst(),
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
/// `refusal` (the message a real-time run would get, or null; with `xcp`,
/// also when the loop and the DAQ list together are over the limit),
/// `xcp` (with `xcp`: `event`, `measurements`, `can_id_slave`,
/// `dto_frames_per_sample`, `dto_len_bytes`, `bits_per_sample_worst`,
/// `samples_per_s`, `wire_time_per_sample_us`, `load_percent`; else null)
/// and `total_load_percent` (the loop's and XCP's).
pub fn load_report(
    link_file: &Path,
    fd: bool,
    rate_hz: f64,
    overrides: &TimingOverrides,
    xcp: Option<&XcpDaqSpec>,
) -> Result<Value, BoardError> {
    if !(rate_hz.is_finite() && (10.0..=1e6).contains(&rate_hz)) {
        refuse!("--rate {rate_hz} is out of range (allowed 10 ..= 1000000 Hz)");
    }
    let (text, origin) = can_link::read_link_file(link_file)?;
    let layout = can_link::parse_layout(&text, &origin, fd)?;
    let timing = can_link::parse_timing(&text, &origin)?.with_overrides(overrides)?;
    let status = StatusIntervals::DEFAULT;
    let load = bus_load(&layout, timing.bitrates, rate_hz, status);
    let limit = timing.max_bus_load_percent / 100.0;
    let source = if overrides.max_bus_load_percent.is_some() {
        "--max-bus-load-percent".to_string()
    } else {
        format!("{origin}: max_bus_load_percent")
    };
    let mut refusal = check_load(&layout, &timing, rate_hz, status, &source)
        .err()
        .map(|e| e.to_string());
    let xcp_load = match xcp {
        None => None,
        Some(spec) => {
            let ids = can_link::parse_xcp_ids(&text, &origin, &layout)?;
            let x = xcp_daq_load(
                spec,
                &layout,
                ids.slave.is_extended(),
                timing.bitrates,
                rate_hz,
            )?;
            let total = (load.load() + x.load) * 100.0;
            if refusal.is_none() && total > timing.max_bus_load_percent {
                refusal = Some(format!(
                    "CAN bus load {total:.1} % with the XCP DAQ list is over the limit of {:.1} % ({source}): \
                     the loop {:.1} %, XCP {:.1} % ({} DTO frame(s) of {:?} B per sample, {} bits worst case, \
                     at {:.0} Hz on id {}); {:.1} % is left for XCP beside this loop: fewer measurements, \
                     or the event loop_tick_10",
                    timing.max_bus_load_percent,
                    load.load() * 100.0,
                    x.load * 100.0,
                    x.dto_lens.len(),
                    x.dto_lens,
                    x.bits_worst,
                    x.samples_per_s,
                    ids.slave,
                    (timing.max_bus_load_percent - load.load() * 100.0).max(0.0),
                ));
            }
            Some((x, ids))
        }
    };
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
        "xcp": xcp_load.as_ref().map(|(x, ids)| json!({
            "event": xcp.map(|s| s.event.clone()),
            "measurements": xcp.map(|s| s.measurements.clone()),
            "can_id_slave": ids.slave.to_string(),
            "dto_frames_per_sample": x.dto_lens.len(),
            "dto_len_bytes": x.dto_lens,
            "bits_per_sample_worst": x.bits_worst,
            "samples_per_s": x.samples_per_s,
            "wire_time_per_sample_us": x.wire_time_s * 1e6,
            "load_percent": x.load * 100.0,
        })),
        "total_load_percent": (load.load() + xcp_load.as_ref().map_or(0.0, |(x, _)| x.load)) * 100.0,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn link_file() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/links/can.toml")
    }

    /// The shipped link file's layout (`fd`: CAN FD) and timing.
    const ST: StatusIntervals = StatusIntervals::DEFAULT;

    fn shipped(fd: bool) -> (CanLayout, CanTiming) {
        let (layout, timing, _) = can_link::load(&link_file(), fd).unwrap();
        (layout, timing)
    }

    #[test]
    fn classic_at_10_khz_is_refused_with_its_load() {
        let (layout, t) = shipped(false);
        let e =
            check_load(&layout, &t, 10_000.0, ST, "can.toml: max_bus_load_percent").unwrap_err();
        assert_eq!(
            e.to_string(),
            "CAN bus load 812.7 % is over the limit of 80.0 % (can.toml: max_bus_load_percent): \
             classic CAN at 1 Mbit/s, 6 frames per period (sample 2 frame(s) of 8 B, 135 bits per \
             frame worst case (111 without stuffing); command 4 frame(s) of 8 B, 135 bits per frame \
             worst case (111 without stuffing)) and a status frame of 135 bits from each side every \
             100 / 100 periods, 812.7 us on the wire per period worst case (668.2 us without \
             stuffing) against a period of 100.0 us at 10000 Hz; at most 984 Hz keeps this bus \
             within 80 %; CAN FD (--can-fd) at 1 Mbit/s / 8 Mbit/s would fit up to 6257 Hz (127.8 % \
             at 10000 Hz)"
        );
    }

    #[test]
    fn can_fd_within_the_budget_is_accepted() {
        let (fd, t) = shipped(true);
        // 1 / 8 Mbit/s: 58.125 + 68.75 us per period worst case, and a
        // 48.125 us status frame from each side every 100 periods.
        let l = check_load(&fd, &t, 5_000.0, ST, "limit").unwrap();
        assert!((l.load() - 0.6391875).abs() < 1e-9);
        assert!(check_load(&fd, &t, 6_250.0, ST, "limit").is_ok());
        // 10 kHz is 127.8 % even on CAN FD: refused, with what would fit.
        let m = check_load(&fd, &t, 10_000.0, ST, "limit")
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("127.8 %") && m.contains("at most 6257 Hz"),
            "{m}"
        );
        assert!(
            m.contains("227 bits per frame worst case (34 nominal + 193 data phase"),
            "{m}"
        );
        // The JSON report says the same.
        let path = link_file();
        let r = load_report(&path, true, 5_000.0, &TimingOverrides::default(), None).unwrap();
        assert_eq!(r["fits"], true);
        assert_eq!(r["frames_per_period"], 2);
        assert!((r["load_percent"].as_f64().unwrap() - 63.91875).abs() < 1e-6);
        assert_eq!(r["sensor"]["status_every_periods"], 100);
        let r = load_report(&path, false, 10_000.0, &TimingOverrides::default(), None).unwrap();
        assert_eq!(r["fits"], false);
        assert_eq!(r["bits_per_period_worst"], 810);
        assert!(r["refusal"].as_str().unwrap().contains("812.7 %"));
        // A wider limit from the command line accepts it.
        let o = TimingOverrides {
            max_bus_load_percent: Some(100.0),
            nominal_bitrate_bps: None,
            data_bitrate_bps: Some(8_000_000),
        };
        let r = load_report(&path, true, 7_000.0, &o, None).unwrap();
        assert_eq!(r["fits"], true, "{r}");
    }

    /// Worst-case bits of a classic frame of `n` data bytes with an 11-bit
    /// id, in the closed form of Davis, Burns, Bril and Lukkien (2007):
    /// 47 + 8n fixed bits and floor((34 + 8n - 1) / 4) stuff bits.
    fn classic_worst_bits(n: u32) -> u32 {
        47 + 8 * n + (34 + 8 * n - 1) / 4
    }

    fn spec(names: &[&str], event: &str) -> XcpDaqSpec {
        XcpDaqSpec {
            measurements: names.iter().map(|n| n.to_string()).collect(),
            event: event.into(),
        }
    }

    #[test]
    fn an_xcp_daq_list_adds_its_dto_frames_to_the_load() {
        let path = link_file();
        let none = TimingOverrides::default();
        // Classic at 500 Hz: the loop's load, and a DAQ list of the tick
        // (u32) and two counts (i16): ODT 0 = PID, timestamp, x1 counts
        // (7 B); ODT 1 = PID, tick, y1 counts (7 B).
        let list = spec(
            &["tick", "sensor_x1_counts", "sensor_y1_counts"],
            "loop_tick",
        );
        let r = load_report(&path, false, 500.0, &none, Some(&list)).unwrap();
        let x = &r["xcp"];
        assert_eq!(x["dto_len_bytes"], json!([7, 7]), "{x}");
        assert_eq!(x["bits_per_sample_worst"], 2 * classic_worst_bits(7));
        let xcp_pct = 2.0 * classic_worst_bits(7) as f64 * 1e-6 * 500.0 * 100.0;
        assert!(
            (x["load_percent"].as_f64().unwrap() - xcp_pct).abs() < 1e-9,
            "{x}"
        );
        let loop_pct = r["load_percent"].as_f64().unwrap();
        let total = r["total_load_percent"].as_f64().unwrap();
        assert!((total - loop_pct - xcp_pct).abs() < 1e-9);
        assert_eq!(r["fits"], true);
        assert_eq!(x["can_id_slave"], "0x7F1");
        // At 800 Hz the loop alone fits (65 %), with the list not: refused,
        // naming both shares; the decimated event fits.
        let r = load_report(&path, false, 800.0, &none, Some(&list)).unwrap();
        assert!(r["load_percent"].as_f64().unwrap() < 80.0);
        assert_eq!(r["fits"], false, "{r}");
        let m = r["refusal"].as_str().unwrap();
        assert!(
            m.contains("with the XCP DAQ list") && m.contains("loop_tick_10"),
            "{m}"
        );
        let list10 = spec(
            &["tick", "sensor_x1_counts", "sensor_y1_counts"],
            "loop_tick_10",
        );
        let r = load_report(&path, false, 800.0, &none, Some(&list10)).unwrap();
        assert_eq!(r["fits"], true, "{r}");
        assert_eq!(r["xcp"]["samples_per_s"], 80.0);
        // CAN FD: one DTO of 4 + 5 * 8 bytes after PID and timestamp: 49 B
        // sent as 64 (the next valid FD length).
        let fd = spec(
            &[
                "tick",
                "sensor_x1_m",
                "sensor_y1_m",
                "sensor_x2_m",
                "sensor_y2_m",
                "p_x1_a",
            ],
            "loop_tick",
        );
        let r = load_report(&path, true, 1_000.0, &none, Some(&fd)).unwrap();
        assert_eq!(r["xcp"]["dto_len_bytes"], json!([64]), "{r}");
        // Refusals name what is wrong.
        for (s, fd, want) in [
            (
                spec(&["sensor_x1_m"], "loop_tick"),
                false,
                "sensor_x1_m: its 8 bytes",
            ),
            (
                spec(&["nope"], "loop_tick"),
                true,
                "nope: no such measurement",
            ),
            (
                spec(&["tick"], "sometimes"),
                true,
                "no such event (allowed loop_tick, loop_tick_10)",
            ),
        ] {
            let e = load_report(&path, fd, 1_000.0, &none, Some(&s))
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e}");
        }
    }
}
