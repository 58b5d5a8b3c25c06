//! The CAN side of a run: its layout (from the board profile or the link
//! file) and the bus-load check of a real-time run.
use amb_config::can_link::{CanTiming, XcpCanIds};
use amb_hil::Mode;
use amb_signals::can::CanLayout;

use crate::args::{CommonArgs, LinkKind};
use crate::Result;

/// The layout of the run: the board profile's, or the link file's
/// (`--can-config`, classic or `--can-fd`).
pub fn layout(args: &CommonArgs) -> Result<CanLayout> {
    if let Some(b) = &args.board {
        return Ok(amb_config::board::load(b)?.layout);
    }
    let (text, origin) = amb_config::can_link::read_link_file(&args.can_config)?;
    Ok(amb_config::can_link::parse_layout(
        &text,
        &origin,
        args.can_fd,
    )?)
}

/// The XCP-on-CAN ids of the run (the link file's `[xcp]`, checked
/// against the run's loop layout: the board profile's or the file's), the
/// link file's bus timing and the loop layout (XCP sends frames of its
/// kind: classic, or FD with its bit rate switch).
pub fn xcp_ids(args: &CommonArgs) -> Result<(XcpCanIds, CanTiming, CanLayout)> {
    let loop_layout = layout(args)?;
    let (text, origin) = amb_config::can_link::read_link_file(&args.can_config)?;
    let ids = amb_config::can_link::parse_xcp_ids(&text, &origin, &loop_layout)?;
    let timing = amb_config::can_link::parse_timing(&text, &origin)?;
    Ok((ids, timing, loop_layout))
}

/// The bus-load check of a run: a real-time run over CAN whose worst-case
/// load at `rate_hz` is over the limit (the profile's, or the link file's
/// `max_bus_load_percent`) is refused. Other links and lockstep runs pass
/// (vcan and lockstep do not depend on wire time).
pub fn check_bus_load(args: &CommonArgs, mode: Mode, rate_hz: f64) -> Result<()> {
    if args.link != LinkKind::Can || mode != Mode::Realtime {
        return Ok(());
    }
    if let Some(b) = &args.board {
        let p = amb_config::board::load(b)?;
        let t = CanTiming {
            bitrates: p.bitrates,
            max_bus_load_percent: p.max_bus_load_percent,
        };
        let source = format!("{}: bus.max_bus_load_percent", p.origin);
        amb_board::bus_load::check_load(&p.layout, &t, rate_hz, p.status_intervals(), &source)?;
        return Ok(());
    }
    let (layout, timing, origin) = amb_config::can_link::load(&args.can_config, args.can_fd)?;
    let source = format!("{origin}: max_bus_load_percent");
    let status = amb_signals::can_timing::StatusIntervals::DEFAULT;
    amb_board::bus_load::check_load(&layout, &timing, rate_hz, status, &source)?;
    Ok(())
}
