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
/// `refusal` (the message a real-time run would get, or null).
pub fn load_report(
    link_file: &Path,
    fd: bool,
    rate_hz: f64,
    overrides: &TimingOverrides,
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
    let refusal = check_load(&layout, &timing, rate_hz, status, &source)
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
        let r = load_report(&path, true, 5_000.0, &TimingOverrides::default()).unwrap();
        assert_eq!(r["fits"], true);
        assert_eq!(r["frames_per_period"], 2);
        assert!((r["load_percent"].as_f64().unwrap() - 63.91875).abs() < 1e-6);
        assert_eq!(r["sensor"]["status_every_periods"], 100);
        let r = load_report(&path, false, 10_000.0, &TimingOverrides::default()).unwrap();
        assert_eq!(r["fits"], false);
        assert_eq!(r["bits_per_period_worst"], 810);
        assert!(r["refusal"].as_str().unwrap().contains("812.7 %"));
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
