//! The run specification: what a run of the pair is made of (files, link,
//! mode, duration, faults). The structs derive clap's `Args`, so the
//! binaries flatten them into their command lines; a Rust caller builds
//! them directly (`CommonArgs::default()` and struct update).
use std::path::PathBuf;

use clap::{Args, ValueEnum};

use amb_hil::faults::FaultSpec;
use amb_hil::Mode;

/// Which transport.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkKind {
    /// crossbeam channels, both ends in one process.
    Inproc,
    /// iceoryx2 shared memory.
    Iceoryx2,
    /// SocketCAN (classic, or FD with --can-fd).
    Can,
    /// Processor in the loop: the controller firmware (`--firmware IMAGE`)
    /// in QEMU's mps2-an386, over its emulated UART; `amb hil` only,
    /// lockstep.
    Pil,
}

impl LinkKind {
    /// Name used in reports.
    pub fn as_str(&self) -> &'static str {
        match self {
            LinkKind::Inproc => "inproc",
            LinkKind::Iceoryx2 => "iceoryx2",
            LinkKind::Can => "can",
            LinkKind::Pil => "pil",
        }
    }
}

/// The two files every run starts from: `--rig` and `--ctrl` (one
/// argument group, flattened into every command that takes them).
#[derive(Args, Clone, Debug, PartialEq, Eq)]
pub struct RigFiles {
    /// Rig file (TOML).
    #[arg(long, default_value = "configs/rigs/zhang2023-rigid.toml")]
    pub rig: PathBuf,
    /// Controller file (TOML).
    #[arg(
        long = "ctrl",
        default_value = "configs/controllers/zhang2023-rigid.toml"
    )]
    pub ctrl: PathBuf,
}

/// Options common to the plant and the controller processes.
#[derive(Args, Clone, Debug)]
pub struct CommonArgs {
    /// The rig and controller files.
    #[command(flatten)]
    pub files: RigFiles,
    /// Link configuration file for CAN (ids, E2E options).
    #[arg(long = "can-config", default_value = "configs/links/can.toml")]
    pub can_config: PathBuf,
    /// Transport.
    #[arg(long, value_enum, default_value_t = LinkKind::Iceoryx2)]
    pub link: LinkKind,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    pub iface: String,
    /// Use CAN FD frames instead of classic CAN.
    #[arg(long = "can-fd")]
    pub can_fd: bool,
    /// Board profile (`configs/boards/NAME.toml`, or a path): the CAN
    /// layout, bit rates, scaling, limits, watchdog and loop rate of a real
    /// drive board. The plant emulates it (rotor starting on its touchdown
    /// bearings), the controller speaks it; replaces `--can-config`,
    /// `--can-fd` and `--rate`.
    #[arg(long, value_name = "PROFILE")]
    pub board: Option<PathBuf>,
    /// iceoryx2 instance: services live under `amb/<instance>/`.
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// Exchange rate in Hz; overrides the rig file's `exchange_rate_hz`.
    #[arg(long = "rate")]
    pub rate_hz: Option<f64>,
    /// SCHED_FIFO priority (1-99) in real-time mode; 0 keeps the normal
    /// scheduler.
    #[arg(long = "rt-priority", default_value_t = 80,
          value_parser = clap::value_parser!(u8).range(0..=99))]
    pub rt_priority: u8,
    /// Pin the loop thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Real-time plant: sleep until this long before each deadline, then
    /// spin (lower wake-up latency; keeps one core busy), us.
    #[arg(long = "busy-tail-us", default_value_t = 0)]
    pub busy_tail_us: u64,
    /// Base motion file (TOML, `configs/motion/`); needs a finite-element
    /// rig. Without it the base stands still.
    #[arg(long)]
    pub motion: Option<PathBuf>,
    /// Inject a fault (repeatable): kill-ctrl@T, restart-ctrl@T,
    /// drop-frames=P, corrupt-frames=P, delay-us=D, mute-plant@T:D,
    /// drop-samples=P, corrupt-samples=P, delay-samples-us=D, nan@T (T
    /// plant time in s, P a probability per frame, D in us or, for
    /// mute-plant, s). Each process applies its own part.
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<FaultSpec>,
    /// Publish live telemetry (for `amb panel`, on the iceoryx2 services
    /// `amb/<instance>/tap/...`) every N ticks, 0 ..= 1000000; 0: none.
    /// The controller also serves `amb tune` on its instance.
    #[arg(long = "telemetry-every", value_name = "N", default_value_t = 10)]
    pub telemetry_every: u64,
    /// Serve XCP (measurement and calibration, for CANape, INCA, pyxcp) in
    /// the controller process: `udp:ADDR:PORT`, or `can:IFACE` (XCP on
    /// CAN, CAN FD with `--can-fd`, the ids of the link file's `[xcp]`).
    /// Its A2L: `amb a2l`.
    #[arg(long, value_name = "udp:ADDR:PORT | can:IFACE")]
    pub xcp: Option<amb_xcp::Endpoint>,
}

/// Options of the plant process (`amb-plant`, `amb plant`, and the core of
/// `amb hil`).
#[derive(Args, Clone, Debug)]
pub struct PlantArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// lockstep (deterministic) or realtime (absolute-deadline clock).
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
    /// Plant time to run, s.
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// Write the plant trace as CSV to this file.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Process id of the controller, for `--fault kill-ctrl@T`; `amb hil`
    /// passes it, and a later one as a `ctrl-pid N` line on stdin after a
    /// restart.
    #[arg(long = "ctrl-pid")]
    pub ctrl_pid: Option<i32>,
    /// Board emulation (with `--board`): these sensor axes report the wrong
    /// sign, as a miswired board would (comma-separated, e.g. `x1`).
    #[arg(long, value_delimiter = ',', value_name = "AXES")]
    pub miswire: Vec<String>,
    /// Seconds to wait for the controller's READY before giving up.
    #[arg(long = "handshake-timeout", default_value_t = 60.0)]
    pub handshake_timeout_s: f64,
    /// The controller firmware image for `--link pil` (an ELF for
    /// thumbv7em-none-eabihf: crates/amb-firmware, `cargo build
    /// --release`).
    #[arg(long, value_name = "IMAGE")]
    pub firmware: Option<PathBuf>,
    /// Record every trace column at full rate, with units and the events,
    /// to this MDF4 file (read by asammdf, CANape; `amb panel --file`).
    #[arg(long, value_name = "FILE.mf4")]
    pub record: Option<PathBuf>,
    /// Keep a drop log: the last seconds at full rate, saved to this
    /// directory when a touchdown, a watchdog trip, a fault, a threshold
    /// or the panel triggers it.
    #[arg(long = "drop-log", value_name = "DIR")]
    pub drop_log: Option<PathBuf>,
    /// Drop log: time kept before the trigger, s (0 ..= 60).
    #[arg(long = "drop-pre-s", default_value_t = 1.0)]
    pub drop_pre_s: f64,
    /// Drop log: time recorded after the trigger, s (0 ..= 60).
    #[arg(long = "drop-post-s", default_value_t = 1.0)]
    pub drop_post_s: f64,
    /// Drop log: also trigger when a sensor axis' |displacement| exceeds
    /// this, um (> 0).
    #[arg(long = "drop-threshold-um")]
    pub drop_threshold_um: Option<f64>,
}

/// Options of the controller process (`amb-ctrl`, `amb ctrl`).
#[derive(Args, Clone, Debug)]
pub struct CtrlArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// realtime applies the RT setup and paces polling by the plant's
    /// period; the controller is always driven by the plant's samples.
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
}

/// Parses `CommonArgs` from an empty command line: the defaults are the
/// clap attributes above, written once.
#[derive(clap::Parser)]
struct Defaults<T: Args> {
    #[command(flatten)]
    inner: T,
}

impl Default for CommonArgs {
    /// The command line's defaults (the rigid seed rig, iceoryx2, instance
    /// `default`, priority 80).
    fn default() -> Self {
        <Defaults<CommonArgs> as clap::Parser>::parse_from(["amb"]).inner
    }
}

impl Default for PlantArgs {
    /// The command line's defaults (lockstep, 2 s).
    fn default() -> Self {
        <Defaults<PlantArgs> as clap::Parser>::parse_from(["amb"]).inner
    }
}

impl PlantArgs {
    /// A run of `duration_s` with `common`, the other options as on the
    /// command line by default.
    pub fn with(common: CommonArgs, mode: Mode, duration_s: f64) -> Self {
        PlantArgs {
            common,
            mode,
            duration: duration_s,
            ..Default::default()
        }
    }
}
