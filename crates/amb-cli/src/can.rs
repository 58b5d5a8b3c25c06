//! The CAN link from the command line: the bus-timing flags, the bus-load
//! check of a run, and opening the SocketCAN ends. The link file is read
//! by [`amb_config::can_link`], the load computed by [`amb_board::bus_load`].
use std::path::Path;

use anyhow::Result;
use serde_json::Value;

use amb_board::bus_load::check_load;
use amb_config::can_link::{self, CanTiming};
use amb_hil::Mode;
use amb_link::can::{CanCtrlEnd, CanPlantEnd};
use amb_signals::can::CanLayout;

use crate::{CommonArgs, LinkKind};

pub use amb_board::bus_load::BusOverload;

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

impl TimingOverrides {
    /// The overrides as plain values.
    pub fn plain(&self) -> can_link::TimingOverrides {
        can_link::TimingOverrides {
            nominal_bitrate_bps: self.nominal_bitrate_bps,
            data_bitrate_bps: self.data_bitrate_bps,
            max_bus_load_percent: self.max_bus_load_percent,
        }
    }
}

/// The `amb can-load` report ([`amb_board::bus_load::load_report`]) with
/// these flags.
pub fn load_report(
    link_file: &Path,
    fd: bool,
    rate_hz: f64,
    overrides: &TimingOverrides,
) -> Result<Value> {
    amb_board::bus_load::load_report(link_file, fd, rate_hz, &overrides.plain())
        .map_err(crate::board_cmd::into_anyhow)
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
        check_load(&p.layout, &t, rate_hz, &source)?;
        return Ok(());
    }
    let (layout, timing, origin) = can_link::load(&args.can_config, args.can_fd)?;
    let source = format!("{origin}: max_bus_load_percent");
    check_load(&layout, &timing, rate_hz, &source)?;
    Ok(())
}

/// Loads the layout from the link file named in `args`.
pub fn layout(args: &CommonArgs) -> Result<CanLayout> {
    if let Some(b) = &args.board {
        return Ok(crate::board::load(b)?.layout);
    }
    let (text, origin) = can_link::read_link_file(&args.can_config)?;
    Ok(can_link::parse_layout(&text, &origin, args.can_fd)?)
}

/// Opens the plant end on `args.iface`.
pub fn open_plant(args: &CommonArgs) -> Result<CanPlantEnd> {
    Ok(amb_link::can::open_plant(&args.iface, &layout(args)?)?)
}

/// Opens the controller end on `args.iface`.
pub fn open_ctrl(args: &CommonArgs) -> Result<CanCtrlEnd> {
    Ok(amb_link::can::open_ctrl(&args.iface, &layout(args)?)?)
}
