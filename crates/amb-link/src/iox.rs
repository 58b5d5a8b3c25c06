//! iceoryx2 link: two publish-subscribe services in shared memory, one per
//! direction, under `amb/<instance>/...` so two rigs or two test runs on one
//! machine never collide.
//!
//! - Payloads are the integrity-protected frames of [`amb_signals::shm`]
//!   (sequence number, sender session, message, CRC-32), wrapped in
//!   [`IoxSample`] / [`IoxCommand`] with a versioned type name, so a peer
//!   built from an incompatible layout cannot open the service. A
//!   corrupted frame is rejected (`rejected_crc`), a replayed one too
//!   (`rejected_repeated`), like a bad CAN frame; a restarted peer is a new
//!   session and is followed from its first frame.
//! - Safe overflow is off and the publisher's back-pressure strategy is
//!   `DiscardData`: a sample that finds the subscriber's buffer full is not
//!   delivered and is counted in `overflow_dropped` (iceoryx2's default would
//!   silently overwrite the oldest sample).
//! - Both ends remove the resources of dead nodes (a crashed earlier run)
//!   before opening the services.
//! - iceoryx2's own signal handling is disabled: the binaries handle SIGINT
//!   and SIGTERM themselves and flush their records.
use core::fmt::Debug;

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use amb_signals::shm::{self, ShmMessage, ShmRejection, ShmRx};
use amb_signals::{CurrentCommand, SensorSample};

use crate::faults::TxFaults;
use crate::{Endpoint, LinkError, LinkStats};

/// Settings of the iceoryx2 link (`configs/links/iceoryx2.toml`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IoxSettings {
    /// Instance name: services are `amb/<instance>/sensors` and
    /// `amb/<instance>/commands`. Letters, digits, `-`, `_`; 1..=64 chars.
    pub instance: String,
    /// Subscriber buffer, samples per direction; 1..=1024. The loop has at
    /// most two messages in flight per direction; the default 16 leaves room
    /// for a controller that stalls for a while without loss.
    pub buffer_size: usize,
}

impl Default for IoxSettings {
    fn default() -> Self {
        Self {
            instance: "default".into(),
            buffer_size: 16,
        }
    }
}

impl IoxSettings {
    /// Checks the instance name and buffer size; the error names the value
    /// and what is allowed.
    pub fn validate(&self) -> Result<(), LinkError> {
        let invalid = |reason: String| LinkError::Open {
            what: "iceoryx2 link".into(),
            reason,
        };
        let ok = !self.instance.is_empty()
            && self.instance.len() <= 64
            && self
                .instance
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(invalid(format!(
                "iceoryx2 instance name {:?} is invalid (allowed: 1..=64 of [A-Za-z0-9_-])",
                self.instance
            )));
        }
        if !(1..=1024).contains(&self.buffer_size) {
            return Err(invalid(format!(
                "iceoryx2 buffer_size = {} is out of range (allowed 1 ..= 1024)",
                self.buffer_size
            )));
        }
        Ok(())
    }
}

/// Shared-memory payload of the sensor direction: the integrity-protected
/// frame of [`amb_signals::shm`] (sequence number, message, CRC-32).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct IoxSample(pub [u8; shm::SAMPLE_FRAME_LEN]);
/// Shared-memory payload of the command direction (as [`IoxSample`]).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct IoxCommand(pub [u8; shm::COMMAND_FRAME_LEN]);

impl Default for IoxSample {
    fn default() -> Self {
        Self([0; shm::SAMPLE_FRAME_LEN])
    }
}
impl Default for IoxCommand {
    fn default() -> Self {
        Self([0; shm::COMMAND_FRAME_LEN])
    }
}

// SAFETY: both are `#[repr(C)]`, `Copy`, plain byte arrays (no pointers,
// no references, no heap); the type names carry a layout version.
unsafe impl ZeroCopySend for IoxSample {
    unsafe fn type_name() -> &'static str {
        "amb::SensorSample/v2-crc32"
    }
}
// SAFETY: as above.
unsafe impl ZeroCopySend for IoxCommand {
    unsafe fn type_name() -> &'static str {
        "amb::CurrentCommand/v2-crc32"
    }
}

/// Wraps a message into its shared-memory payload and back.
pub trait Wire: ShmMessage + Debug + 'static {
    /// The shared-memory payload type.
    type Payload: ZeroCopySend + Copy + Debug + Default + 'static;
    /// Frame to payload.
    fn wrap(frame: Self::Frame) -> Self::Payload;
    /// The payload's bytes.
    fn bytes(p: &Self::Payload) -> &[u8];
}
/// `Wire` for a message whose payload type wraps its frame.
macro_rules! impl_wire {
    ($msg:ty, $payload:ident) => {
        impl Wire for $msg {
            type Payload = $payload;
            fn wrap(frame: Self::Frame) -> $payload {
                $payload(frame)
            }
            fn bytes(p: &$payload) -> &[u8] {
                &p.0
            }
        }
    };
}
impl_wire!(SensorSample, IoxSample);
impl_wire!(CurrentCommand, IoxCommand);

/// A session number that differs between two starts of a sender: process
/// id and clock mixed.
fn new_session() -> u32 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let x = (t ^ ((std::process::id() as u64) << 32)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    (x ^ (x >> 32)) as u32
}

/// One end of the iceoryx2 link.
pub struct IoxEnd<Tx: Wire, Rx: Wire> {
    // Field order matters for drop: ports before the node.
    publisher: Publisher<ipc::Service, Tx::Payload, ()>,
    subscriber: Subscriber<ipc::Service, Rx::Payload, ()>,
    _node: Node<ipc::Service>,
    stats: LinkStats,
    /// Set once a send reached a subscriber; undelivered sends before that
    /// are the peer not being up yet, not losses.
    peer_seen: bool,
    /// Dead nodes whose resources were removed at start.
    pub cleaned_dead_nodes: u64,
    /// Sequence number of the next message sent.
    tx_seq: u32,
    /// This end's session (differs between two starts of a process).
    session: u32,
    rx: ShmRx,
    faults: TxFaults,
}

crate::end_aliases!(IoxEnd: IoxPlantEnd, IoxCtrlEnd);

fn open_err(what: impl Into<String>, e: impl Debug) -> LinkError {
    LinkError::Open {
        what: what.into(),
        reason: format!("{e:?}"),
    }
}

fn service<P: ZeroCopySend + Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    settings: &IoxSettings,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, P, ()>,
    LinkError,
> {
    let sname: ServiceName = name
        .try_into()
        .map_err(|e| open_err(format!("iceoryx2 service name {name}"), e))?;
    node.service_builder(&sname)
        .publish_subscribe::<P>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(settings.buffer_size)
        .history_size(0)
        .max_publishers(2)
        .max_subscribers(2)
        .max_nodes(4)
        .open_or_create()
        .map_err(|e| {
            open_err(
                format!("iceoryx2 service {name}"),
                format!(
                    "{e:?} (a peer with other settings or an incompatible build may hold it; \
                     stop it or use another --instance)"
                ),
            )
        })
}

/// Removes what dead iceoryx2 nodes on this machine left behind (a
/// process killed by a signal cannot remove its own node and services):
/// their node folders and the services no live node uses. Returns how
/// many nodes were cleaned. The launcher calls it when a child died.
pub fn cleanup_dead_nodes() -> Result<u64, LinkError> {
    if std::env::var_os("AMB_IOX_LOG").is_none() {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
    }
    let name = format!("amb-sweep-{}", std::process::id());
    let name_v: NodeName = name
        .as_str()
        .try_into()
        .map_err(|e| open_err(format!("node name {name}"), e))?;
    let node = NodeBuilder::new()
        .name(&name_v)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| open_err("iceoryx2 node", e))?;
    Ok(node.try_cleanup_dead_nodes().cleanups)
}

impl<Tx: Wire, Rx: Wire> IoxEnd<Tx, Rx> {
    fn open(
        settings: &IoxSettings,
        role: &str,
        tx_dir: &str,
        rx_dir: &str,
    ) -> Result<Self, LinkError> {
        settings.validate()?;
        let node_name = format!("amb-{role}-{}", settings.instance);
        let node_name_v: NodeName = node_name
            .as_str()
            .try_into()
            .map_err(|e| open_err(format!("node name {node_name}"), e))?;
        // iceoryx2 runs on its built-in defaults (no config file); its log
        // goes to stderr from warnings up only when AMB_IOX_LOG is set.
        if std::env::var_os("AMB_IOX_LOG").is_none() {
            iceoryx2::prelude::set_log_level(LogLevel::Error);
        }
        let node = NodeBuilder::new()
            .name(&node_name_v)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| open_err("iceoryx2 node", e))?;
        let cleaned = node.try_cleanup_dead_nodes().cleanups;
        let base = format!("amb/{}", settings.instance);
        let tx_service = service::<Tx::Payload>(&node, &format!("{base}/{tx_dir}"), settings)?;
        let rx_service = service::<Rx::Payload>(&node, &format!("{base}/{rx_dir}"), settings)?;
        let publisher = tx_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| open_err(format!("iceoryx2 publisher on {base}/{tx_dir}"), e))?;
        let subscriber = rx_service
            .subscriber_builder()
            .buffer_size(settings.buffer_size)
            .create()
            .map_err(|e| open_err(format!("iceoryx2 subscriber on {base}/{rx_dir}"), e))?;
        Ok(Self {
            publisher,
            subscriber,
            _node: node,
            stats: LinkStats::default(),
            peer_seen: false,
            cleaned_dead_nodes: cleaned,
            tx_seq: 0,
            session: new_session(),
            rx: ShmRx::new(),
            faults: TxFaults::NONE,
        })
    }
}

impl IoxPlantEnd {
    /// Opens the plant's end of instance `settings.instance`.
    pub fn plant(settings: &IoxSettings) -> Result<Self, LinkError> {
        Self::open(settings, "plant", "sensors", "commands")
    }
}

impl IoxCtrlEnd {
    /// Opens the controller's end of instance `settings.instance`.
    pub fn ctrl(settings: &IoxSettings) -> Result<Self, LinkError> {
        Self::open(settings, "ctrl", "commands", "sensors")
    }
}

impl<Tx: Wire, Rx: Wire> Endpoint for IoxEnd<Tx, Rx> {
    type Tx = Tx;
    type Rx = Rx;

    fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        let mut frame = shm::encode(self.session, self.tx_seq, msg);
        self.tx_seq = self.tx_seq.wrapping_add(1);
        self.stats.sent += 1;
        if !self.faults.pass(frame.as_mut()) {
            return Ok(());
        }
        let delivered = self
            .publisher
            .send_copy(Tx::wrap(frame))
            .map_err(|e| LinkError::Send(format!("iceoryx2: {e:?}")))?;
        if delivered > 0 {
            self.peer_seen = true;
        } else if self.peer_seen {
            self.stats.overflow_dropped += 1;
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Rx>, LinkError> {
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => match self.rx.check::<Rx>(Rx::bytes(s.payload())) {
                    Ok(m) => {
                        self.stats.received += 1;
                        return Ok(Some(m));
                    }
                    Err(ShmRejection::Crc) => self.stats.rejected_crc += 1,
                    Err(ShmRejection::Repeated) => self.stats.rejected_repeated += 1,
                    Err(ShmRejection::Length) => self.stats.rejected_length += 1,
                },
                Ok(None) => return Ok(None),
                Err(e) => return Err(LinkError::Recv(format!("iceoryx2: {e:?}"))),
            }
        }
    }

    fn stats(&self) -> LinkStats {
        LinkStats {
            injected_dropped: self.faults.dropped,
            injected_corrupted: self.faults.corrupted,
            ..self.stats
        }
    }

    fn name(&self) -> &'static str {
        "iceoryx2"
    }

    fn set_tx_faults(&mut self, f: TxFaults) -> Result<(), LinkError> {
        self.faults = f;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::TxFaults;
    use std::time::{Duration, Instant};

    fn unique(tag: &str) -> IoxSettings {
        IoxSettings {
            instance: format!("t-{tag}-{}", std::process::id()),
            buffer_size: 4,
        }
    }

    #[test]
    fn round_trip_in_one_process() {
        let s = unique("rt");
        let mut plant = IoxPlantEnd::plant(&s).unwrap();
        let mut ctrl = IoxCtrlEnd::ctrl(&s).unwrap();
        let sample = SensorSample {
            tick: 7,
            flags: 1,
            adc_counts: [1, -2, 3, -4, 5],
        };
        plant.send(&sample).unwrap();
        let got = ctrl
            .recv_until(Instant::now() + Duration::from_secs(2))
            .unwrap();
        assert_eq!(got, Some(sample));
        let mut coil_counts = [0; amb_signals::COILS];
        coil_counts[3] = 1300;
        let cmd = CurrentCommand {
            answers_tick: 7,
            coil_counts,
            ..Default::default()
        };
        ctrl.send(&cmd).unwrap();
        assert_eq!(
            plant
                .recv_until(Instant::now() + Duration::from_secs(2))
                .unwrap(),
            Some(cmd)
        );
    }

    #[test]
    fn overflow_is_counted_not_silent() {
        let s = unique("ovf");
        let mut plant = IoxPlantEnd::plant(&s).unwrap();
        let mut ctrl = IoxCtrlEnd::ctrl(&s).unwrap();
        for t in 0..10u32 {
            plant
                .send(&SensorSample {
                    tick: t,
                    ..Default::default()
                })
                .unwrap();
        }
        // Buffer of 4: 4 delivered, 6 counted as dropped.
        assert_eq!(plant.stats().overflow_dropped, 6);
        let mut n = 0;
        while let Some(m) = ctrl.try_recv().unwrap() {
            assert_eq!(m.tick, n);
            n += 1;
        }
        assert_eq!(n, 4);
    }

    #[test]
    fn corrupted_frames_are_rejected_and_counted_never_returned() {
        let s = unique("corrupt");
        let mut plant = IoxPlantEnd::plant(&s).unwrap();
        let mut ctrl = IoxCtrlEnd::ctrl(&s).unwrap();
        ctrl.set_tx_faults(TxFaults::new(0.1, 0.3, 11).unwrap())
            .unwrap();
        let cmd = |t: u32| CurrentCommand {
            answers_tick: t,
            flags: amb_signals::command_flags::ENABLE,
            coil_counts: [t as u16; amb_signals::COILS],
        };
        let mut got = Vec::new();
        for t in 0..400u32 {
            ctrl.send(&cmd(t)).unwrap();
            while let Some(c) = plant.try_recv().unwrap() {
                got.push(c);
            }
        }
        let (tx, rx) = (ctrl.stats(), plant.stats());
        assert_eq!(tx.sent, 400);
        assert!(
            tx.injected_corrupted > 80 && tx.injected_dropped > 20,
            "{tx:?}"
        );
        assert_eq!(rx.rejected_crc, tx.injected_corrupted, "{rx:?}");
        assert_eq!(
            rx.received,
            tx.sent - tx.injected_corrupted - tx.injected_dropped
        );
        // What came through is exactly what was sent, in order.
        assert!(got.iter().all(|c| *c == cmd(c.answers_tick)));
        assert!(got
            .windows(2)
            .all(|w| w[0].answers_tick < w[1].answers_tick));
    }

    #[test]
    fn instances_do_not_collide() {
        let a = unique("a");
        let b = unique("b");
        let mut pa = IoxPlantEnd::plant(&a).unwrap();
        let mut _pb = IoxPlantEnd::plant(&b).unwrap();
        let mut cb = IoxCtrlEnd::ctrl(&b).unwrap();
        pa.send(&SensorSample {
            tick: 1,
            ..Default::default()
        })
        .unwrap();
        std::thread::sleep(Duration::from_millis(10));
        assert_eq!(cb.try_recv().unwrap(), None);
    }

    #[test]
    fn bad_instance_name_is_a_clear_error() {
        let s = IoxSettings {
            instance: "a/b".into(),
            buffer_size: 4,
        };
        let err = IoxPlantEnd::plant(&s).err().unwrap().to_string();
        assert!(err.contains("instance name"), "{err}");
    }
}
