//! The CAN bus-timing flags of `amb can-load`. The link file is read by
//! [`amb_config::can_link`], the load computed by [`amb_board::bus_load`].
use amb_config::can_link;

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
