//! Decimated telemetry of the plant and of the controller: one message
//! every Nth tick, on `amb/<instance>/tap/plant` and `.../tap/ctrl`.
use core::fmt::Debug;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use amb_signals::{AXES, COILS};

use crate::hist::Histogram;
use crate::service::{self, io_err, TapError};

/// The plant's counters, as its summary reports them at the end of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct PlantCounters {
    /// Ticks run.
    pub steps: u64,
    /// Ticks whose command had not arrived (the last one was held).
    pub late_commands: u64,
    /// Commands older than the one applied, ignored.
    pub stale_commands: u64,
    /// Commands with values out of range, rejected.
    pub rejected_range: u64,
    /// Frames the link rejected (CRC, length, counter, ...).
    pub rejected_frames: u64,
    /// Deadline overruns (real time).
    pub overruns: u64,
    /// Deadlines skipped by the overrun policy.
    pub skipped: u64,
    /// Samples resent in lockstep.
    pub resent_samples: u64,
    /// Trace rows lost to a full record queue.
    pub records_dropped: u64,
    /// Telemetry messages no reader could take (all readers' buffers full,
    /// or none listening is not counted).
    pub telemetry_dropped: u64,
    /// Command-watchdog trips (amplifiers off).
    pub watchdog_trips: u64,
    /// Ticks with the amplifiers off.
    pub amplifiers_off_ticks: u64,
}

impl PlantCounters {
    /// Names and values, in declaration order (the metrics' names).
    pub fn named(&self) -> [(&'static str, u64); 12] {
        [
            ("steps", self.steps),
            ("late_commands", self.late_commands),
            ("stale_commands", self.stale_commands),
            ("rejected_range", self.rejected_range),
            ("rejected_frames", self.rejected_frames),
            ("overruns", self.overruns),
            ("skipped", self.skipped),
            ("resent_samples", self.resent_samples),
            ("records_dropped", self.records_dropped),
            ("telemetry_dropped", self.telemetry_dropped),
            ("watchdog_trips", self.watchdog_trips),
            ("amplifiers_off_ticks", self.amplifiers_off_ticks),
        ]
    }
}

/// Flag bits of [`PlantTelemetry::flags`].
pub mod plant_flags {
    /// The amplifiers were off (watchdog tripped, or landing).
    pub const AMPLIFIERS_OFF: u32 = 1;
    /// A touchdown bearing was in contact.
    pub const CONTACT: u32 = 2;
    /// Every sensor axis inside the levitation band (half the touchdown
    /// clearance).
    pub const IN_BAND: u32 = 4;
    /// The last message of the run: the counters are the summary's.
    pub const FINAL: u32 = 8;
    /// Real-time mode (else lockstep).
    pub const REALTIME: u32 = 16;
}

/// One plant telemetry message: the state at one tick, the counters and
/// the latency histograms so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct PlantTelemetry {
    /// Message number of this run, from 0; a gap is messages lost.
    pub seq: u64,
    /// Tick of the state.
    pub tick: u64,
    /// Plant time, s.
    pub time_s: f64,
    /// Exchange rate, Hz.
    pub rate_hz: f64,
    /// One message every this many ticks.
    pub decimation: u64,
    /// Sensor displacement per axis (x1, y1, x2, y2, z), m.
    pub disp_m: [f64; AXES],
    /// Coil currents, A (x1+, x1-, y1+, ...).
    pub coil_a: [f64; COILS],
    /// Normal contact force at TDB1, TDB2 and the axial stop, N.
    pub tdb_force_n: [f64; 3],
    /// Radial and axial touchdown clearance, m (for the orbit's circle).
    pub clearance_m: [f64; 2],
    /// [`plant_flags`].
    pub flags: u32,
    /// Padding (0).
    pub reserved: u32,
    /// The counters so far.
    pub counters: PlantCounters,
    /// Wake-up latency past each deadline so far (real time).
    pub wakeup: Histogram,
    /// Sample sent to its answer received so far (real time).
    pub loop_latency: Histogram,
}

// SAFETY: `#[repr(C)]`, `Copy`, only integers and floats (no pointers,
// references or heap); the type name carries a layout version.
unsafe impl ZeroCopySend for PlantTelemetry {
    unsafe fn type_name() -> &'static str {
        "amb::tap::PlantTelemetry/v1"
    }
}

/// The controller's counters, as its summary reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct CtrlCounters {
    /// Samples answered.
    pub samples: u64,
    /// Ticks missing between consecutive samples.
    pub missed_samples: u64,
    /// Samples with values out of range, rejected.
    pub rejected_range: u64,
    /// Frames the link rejected.
    pub rejected_frames: u64,
    /// Samples answered again (the plant resent them).
    pub resent_commands: u64,
    /// Samples reporting the amplifiers off.
    pub amp_off_samples: u64,
    /// Parameter sets applied by online tuning.
    pub retunes: u64,
    /// Telemetry snapshots lost to a full queue inside the process.
    pub telemetry_dropped: u64,
}

impl CtrlCounters {
    /// Names and values, in declaration order (the metrics' names).
    pub fn named(&self) -> [(&'static str, u64); 8] {
        [
            ("samples", self.samples),
            ("missed_samples", self.missed_samples),
            ("rejected_range", self.rejected_range),
            ("rejected_frames", self.rejected_frames),
            ("resent_commands", self.resent_commands),
            ("amp_off_samples", self.amp_off_samples),
            ("retunes", self.retunes),
            ("telemetry_dropped", self.telemetry_dropped),
        ]
    }
}

/// The controller's supervisor state in [`CtrlTelemetry::state`].
pub const CTRL_STATES: [&str; 6] = ["idle", "levitate", "run", "land", "fault", "safe"];

/// One controller telemetry message.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct CtrlTelemetry {
    /// Message number of this run, from 0.
    pub seq: u64,
    /// Tick of the sample answered.
    pub tick: u64,
    /// Supervisor state, an index into [`CTRL_STATES`].
    pub state: u32,
    /// 1 on the last message of the run.
    pub final_flag: u32,
    /// Setpoint per axis in use, m.
    pub setpoint_m: [f64; AXES],
    /// Control current per axis (PID output), A.
    pub control_a: [f64; AXES],
    /// Integral term per axis, A.
    pub integral_a: [f64; AXES],
    /// Bias current per axis, A.
    pub bias_a: [f64; AXES],
    /// The counters so far.
    pub counters: CtrlCounters,
    /// Controller step time so far.
    pub compute: Histogram,
}

// SAFETY: as for `PlantTelemetry`.
unsafe impl ZeroCopySend for CtrlTelemetry {
    unsafe fn type_name() -> &'static str {
        "amb::tap::CtrlTelemetry/v1"
    }
}

/// A message type of the side channel: which service it goes on.
pub trait TapMessage: ZeroCopySend + Debug + Copy + Default + 'static {
    /// The service leaf under `amb/<instance>/`.
    const LEAF: &'static str;
    /// The message's sequence number.
    fn seq(&self) -> u64;
    /// Sets the sequence number.
    fn set_seq(&mut self, seq: u64);
    /// Which publisher's numbering the message follows (0..4; several
    /// processes publish events on one service).
    fn stream(&self) -> usize {
        0
    }
}

impl TapMessage for PlantTelemetry {
    const LEAF: &'static str = "tap/plant";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}

impl TapMessage for CtrlTelemetry {
    const LEAF: &'static str = "tap/ctrl";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}

/// Publishes messages of type `M` with consecutive sequence numbers.
pub struct TapPublisher<M: TapMessage> {
    // Ports before the service, the service before the node.
    publisher: Publisher<ipc::Service, M, ()>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, M, ()>,
    _node: Node<ipc::Service>,
    seq: u64,
    failed: u64,
}

impl<M: TapMessage> TapPublisher<M> {
    /// Opens the publisher of `M` on `instance` for process `role`.
    pub fn open(role: &str, instance: &str) -> Result<Self, TapError> {
        Self::open_on(role, instance, M::LEAF)
    }

    /// [`TapPublisher::open`] on the service `leaf` (events: one service
    /// per source, [`crate::events::leaf`]).
    pub fn open_on(role: &str, instance: &str, leaf: &str) -> Result<Self, TapError> {
        let node = service::node(role, instance)?;
        let svc = service::pubsub::<M>(&node, instance, leaf)?;
        let publisher = service::publisher_of(&svc, instance, leaf)?;
        Ok(Self {
            publisher,
            service: svc,
            _node: node,
            seq: 0,
            failed: 0,
        })
    }

    /// Publishes `m` with the next sequence number; never waits.
    pub fn publish(&mut self, mut m: M) {
        m.set_seq(self.seq);
        self.seq += 1;
        if !service::send(&self.publisher, m) {
            self.failed += 1;
        }
    }

    /// Messages published.
    pub fn published(&self) -> u64 {
        self.seq
    }

    /// Sends that failed (no shared memory left for a sample).
    pub fn failed(&self) -> u64 {
        self.failed
    }

    /// Readers subscribed now.
    pub fn readers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// Reads messages of type `M` and counts those lost (gaps in the
/// sequence numbers; a new run, whose numbers start again, is followed).
pub struct TapReader<M: TapMessage> {
    subscriber: Subscriber<ipc::Service, M, ()>,
    _node: Node<ipc::Service>,
    next_seq: [Option<u64>; 4],
    /// Messages lost so far (gaps).
    pub lost: u64,
    /// Messages received so far.
    pub received: u64,
}

impl<M: TapMessage> TapReader<M> {
    /// Opens a reader of `M` on `instance` for process `role`.
    pub fn open(role: &str, instance: &str) -> Result<Self, TapError> {
        Self::open_on(role, instance, M::LEAF)
    }

    /// [`TapReader::open`] on the service `leaf`.
    pub fn open_on(role: &str, instance: &str, leaf: &str) -> Result<Self, TapError> {
        let node = service::node(role, instance)?;
        let subscriber = service::subscriber::<M>(&node, instance, leaf)?;
        Ok(Self {
            subscriber,
            _node: node,
            next_seq: [None; 4],
            lost: 0,
            received: 0,
        })
    }

    /// The next message waiting, if any.
    pub fn try_recv(&mut self) -> Result<Option<M>, TapError> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                let m = *s.payload();
                let seq = m.seq();
                let next = &mut self.next_seq[m.stream() % 4];
                match *next {
                    Some(n) if seq > n => self.lost += seq - n,
                    _ => {}
                }
                *next = Some(seq + 1);
                self.received += 1;
                Ok(Some(m))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(io_err(format!("receiving on {}", M::LEAF), e)),
        }
    }
}
