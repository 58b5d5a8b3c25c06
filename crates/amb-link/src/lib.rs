//! One transport interface between the plant (or a real amplifier board) and
//! the controller, and its implementations.
//!
//! # The contract every implementation keeps
//! - Messages are delivered unchanged (the same bits: every payload is integer
//!   counts) and in the order they were sent, or not at all.
//! - A message that fails an integrity check (CRC, alive counter, length) is
//!   never returned: it is rejected and counted in [`LinkStats`].
//! - Traffic the link does not own (foreign CAN ids, other services) is
//!   ignored and counted apart ([`LinkStats::foreign_ignored`]).
//! - Nothing is dropped silently: a message lost to a full buffer is counted
//!   ([`LinkStats::overflow_dropped`]) where the transport can tell.
//! - `send` and `try_recv` never block, never allocate after construction and
//!   take no lock shared with another real-time thread.
//!
//! The suite in `conformance.rs` checks this contract the same way on every
//! implementation (the same frame sequence, the same injected faults, the
//! same counters and digests).
//!
//! Implementations: [`inproc`] (crossbeam channels, one process),
//! [`iox`] (iceoryx2 publish-subscribe, shared memory), [`can`] (SocketCAN,
//! classic CAN or CAN FD, E2E-protected frames), [`serial`] (the CAN FD
//! frames over a byte stream: the firmware's UART in QEMU).
use std::time::{Duration, Instant};

use amb_signals::can::Status;
use amb_signals::{CurrentCommand, SensorSample};

#[cfg(feature = "can")]
pub mod can;
#[cfg(test)]
mod conformance;
pub mod faults;
pub mod inproc;
#[cfg(feature = "iceoryx2")]
pub mod iox;
pub mod serial;

/// Counters every link keeps. All counts since the link was opened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Messages handed to the transport.
    pub sent: u64,
    /// Messages accepted and returned by `try_recv`.
    pub received: u64,
    /// Frames rejected for a wrong CRC.
    pub rejected_crc: u64,
    /// Frames rejected for a repeated alive counter (stale data).
    pub rejected_repeated: u64,
    /// Frames rejected for a counter that skipped more than allowed.
    pub rejected_sequence: u64,
    /// Frames rejected for a wrong length / DLC or wrong frame kind.
    pub rejected_length: u64,
    /// Frames or messages the link does not own (foreign ids), ignored.
    pub foreign_ignored: u64,
    /// Messages lost because a buffer was full, where the transport reports it.
    pub overflow_dropped: u64,
    /// Frames this end did not send because an injected fault dropped them
    /// ([`faults::TxFaults`]).
    pub injected_dropped: u64,
    /// Frames this end sent with one bit flipped by an injected fault.
    pub injected_corrupted: u64,
    /// Classic CAN messages thrown away incomplete: a frame lost or
    /// rejected, or frames that disagree in alive counter or tick nibble
    /// (another byte order than the sender's shows as this). 0 on links
    /// that carry a message in one frame.
    pub groups_discarded: u64,
}

/// What an end heard of its peer's status frames (board status or
/// controller heartbeat, [`Status`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PeerStatus {
    /// The last status accepted.
    pub last: Option<Status>,
    /// Status frames accepted.
    pub received: u64,
    /// Status frames rejected (length, CRC, counter).
    pub rejected: u64,
}

impl LinkStats {
    /// The counters of an end that checks frames with an
    /// [`amb_signals::can::Decoder`] (CAN, the serial link): its own
    /// message counts, the decoder's rejections, the injected faults.
    pub fn framed(
        sent: u64,
        received: u64,
        d: &amb_signals::can::DecoderStats,
        overflow_dropped: u64,
        faults: &faults::TxFaults,
    ) -> Self {
        Self {
            sent,
            received,
            rejected_crc: d.rejected_crc,
            rejected_repeated: d.rejected_repeated,
            rejected_sequence: d.rejected_sequence,
            rejected_length: d.rejected_length,
            foreign_ignored: d.foreign_ignored,
            overflow_dropped,
            injected_dropped: faults.dropped,
            injected_corrupted: faults.corrupted,
            groups_discarded: d.groups_discarded,
        }
    }

    /// All rejected frames, whatever the reason.
    pub fn rejected(&self) -> u64 {
        self.rejected_crc + self.rejected_repeated + self.rejected_sequence + self.rejected_length
    }
}

/// Transport failure. Integrity failures are not errors (they are counted);
/// these are failures of the transport itself.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The transport could not be opened; `what` says which resource and why.
    #[error("cannot open {what}: {reason}")]
    Open { what: String, reason: String },
    /// Sending failed at the OS / middleware level.
    #[error("link send failed: {0}")]
    Send(String),
    /// Receiving failed at the OS / middleware level.
    #[error("link receive failed: {0}")]
    Recv(String),
    /// Valid frames arrived on the ids this end sends on: a second rig with
    /// the same ids is on the bus (a CAN bus shared by two machines; on one
    /// machine the claims refuse it before it starts). The end stops rather
    /// than mix two rigs' data.
    #[error(
        "another rig is on CAN bus {iface}: {frames} valid frames arrived on id {id}, which this \
         end ({role}) sends on; two rigs with the same ids on one bus mix their data. One rig per \
         bus, or give each rig its own ids in the link file"
    )]
    SecondRig {
        /// The interface.
        iface: String,
        /// The id the frames came on (as `0x100`).
        id: String,
        /// Valid frames seen on this end's own ids so far.
        frames: u64,
        /// `plant` or `controller`: which end saw them.
        role: &'static str,
    },
}

/// One end of a link: sends `Tx`, receives `Rx`.
///
/// The plant end is `Endpoint<Tx = SensorSample, Rx = CurrentCommand>`
/// ([`PlantEnd`]); the controller end is the reverse ([`CtrlEnd`]).
pub trait Endpoint {
    /// What this end sends.
    type Tx: Copy;
    /// What this end receives.
    type Rx: Copy;

    /// Sends one message without blocking.
    fn send(&mut self, msg: &Self::Tx) -> Result<(), LinkError>;

    /// Returns the next valid received message, if any, without blocking.
    /// Invalid or foreign frames met on the way are consumed and counted.
    fn try_recv(&mut self) -> Result<Option<Self::Rx>, LinkError>;

    /// Waits for the next valid message until `deadline`. The default polls
    /// [`try_recv`](Self::try_recv), spinning briefly and then yielding, so
    /// that two lockstep processes can share two cores. Transports with a
    /// blocking receive (CAN) override it.
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<Self::Rx>, LinkError> {
        let mut spins = 0u32;
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(Some(m));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            spins = spins.saturating_add(1);
            if spins < 2_000 {
                std::hint::spin_loop();
            } else if spins < 20_000 {
                std::thread::yield_now();
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        }
    }

    /// Counters of this end.
    fn stats(&self) -> LinkStats;

    /// Short name for reports: `inproc`, `iceoryx2`, `can`, `canfd`.
    fn name(&self) -> &'static str;

    /// Sends this end's status frame (the board's status, the controller's
    /// heartbeat) where the link carries one (CAN: `true` once on the bus);
    /// the other links carry the state in every message's flags and send
    /// nothing (`false`).
    fn send_status(&mut self, _status: &Status) -> Result<bool, LinkError> {
        Ok(false)
    }

    /// The peer's status frames so far; `None` on links without them.
    fn peer_status(&self) -> Option<PeerStatus> {
        None
    }

    /// Injects faults into what this end sends from now on: frames dropped
    /// or sent with a bit flipped after the integrity protection
    /// ([`faults::TxFaults`]). Links without a wire format (inproc) refuse.
    fn set_tx_faults(&mut self, f: faults::TxFaults) -> Result<(), LinkError> {
        if f.active() {
            return Err(LinkError::Open {
                what: format!("{} link", self.name()),
                reason: "it has no wire frames to drop or corrupt: use iceoryx2 or can".into(),
            });
        }
        Ok(())
    }
}

/// The two ends of a transport whose end type is `$end<Tx, Rx>`: `$plant`
/// sends samples and receives commands, `$ctrl` the reverse.
macro_rules! end_aliases {
    ($end:ident: $plant:ident, $ctrl:ident) => {
        /// The plant's (or board's) end: sends samples, receives commands.
        pub type $plant = $end<amb_signals::SensorSample, amb_signals::CurrentCommand>;
        /// The controller's end: sends commands, receives samples.
        pub type $ctrl = $end<amb_signals::CurrentCommand, amb_signals::SensorSample>;
    };
}
pub(crate) use end_aliases;

/// The plant's (or board's) end of a link.
pub trait PlantEnd: Endpoint<Tx = SensorSample, Rx = CurrentCommand> {}
impl<T: Endpoint<Tx = SensorSample, Rx = CurrentCommand>> PlantEnd for T {}

/// The controller's end of a link.
pub trait CtrlEnd: Endpoint<Tx = CurrentCommand, Rx = SensorSample> {}
impl<T: Endpoint<Tx = CurrentCommand, Rx = SensorSample>> CtrlEnd for T {}

impl<E: Endpoint + ?Sized> Endpoint for Box<E> {
    type Tx = E::Tx;
    type Rx = E::Rx;
    crate::forward_endpoint!(
        **self => send, try_recv, recv_until, stats, name, set_tx_faults, send_status, peer_status
    );
}

#[doc(hidden)]
pub mod __forward {
    pub use amb_signals::can::Status;
}

/// Writes [`Endpoint`] methods that pass straight through to a wrapped end,
/// inside an `impl Endpoint for ...` block: `forward_endpoint!(self.inner
/// => stats, name)` forwards to the field `inner`, `forward_endpoint!(**self
/// => ...)` through a pointer. The names are the trait's methods (`send`,
/// `try_recv`, `recv_until`, `stats`, `name`, `set_tx_faults`,
/// `send_status`, `peer_status`); each is written `#[inline]`. The ones not
/// named keep their own (or the trait's default) body.
#[macro_export]
macro_rules! forward_endpoint {
    (self . $field:ident => $($method:ident),+ $(,)?) => {
        $( $crate::forward_endpoint!(@method [field $field] $method); )+
    };
    (* * self => $($method:ident),+ $(,)?) => {
        $( $crate::forward_endpoint!(@method [deref] $method); )+
    };
    // `$s` is the `self` of the method being written (one hygiene context).
    (@to $s:ident [field $field:ident]) => { $s.$field };
    (@to $s:ident [deref]) => { (**$s) };
    (@method $to:tt send) => {
        #[inline]
        fn send(&mut self, msg: &Self::Tx) -> ::core::result::Result<(), $crate::LinkError> {
            $crate::forward_endpoint!(@to self $to).send(msg)
        }
    };
    (@method $to:tt try_recv) => {
        #[inline]
        fn try_recv(
            &mut self,
        ) -> ::core::result::Result<::core::option::Option<Self::Rx>, $crate::LinkError> {
            $crate::forward_endpoint!(@to self $to).try_recv()
        }
    };
    (@method $to:tt recv_until) => {
        #[inline]
        fn recv_until(
            &mut self,
            deadline: ::std::time::Instant,
        ) -> ::core::result::Result<::core::option::Option<Self::Rx>, $crate::LinkError> {
            $crate::forward_endpoint!(@to self $to).recv_until(deadline)
        }
    };
    (@method $to:tt stats) => {
        #[inline]
        fn stats(&self) -> $crate::LinkStats {
            $crate::forward_endpoint!(@to self $to).stats()
        }
    };
    (@method $to:tt name) => {
        #[inline]
        fn name(&self) -> &'static str {
            $crate::forward_endpoint!(@to self $to).name()
        }
    };
    (@method $to:tt set_tx_faults) => {
        #[inline]
        fn set_tx_faults(
            &mut self,
            f: $crate::faults::TxFaults,
        ) -> ::core::result::Result<(), $crate::LinkError> {
            $crate::forward_endpoint!(@to self $to).set_tx_faults(f)
        }
    };
    (@method $to:tt send_status) => {
        #[inline]
        fn send_status(
            &mut self,
            status: &$crate::__forward::Status,
        ) -> ::core::result::Result<bool, $crate::LinkError> {
            $crate::forward_endpoint!(@to self $to).send_status(status)
        }
    };
    (@method $to:tt peer_status) => {
        #[inline]
        fn peer_status(&self) -> ::core::option::Option<$crate::PeerStatus> {
            $crate::forward_endpoint!(@to self $to).peer_status()
        }
    };
}
