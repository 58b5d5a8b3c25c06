//! The little hardware the firmware needs, as traits in the style of
//! `embedded-hal`: the link to the plant ([`PlantLink`]), a byte port that
//! carries it on QEMU ([`SerialPort`]) and a free-running counter to time
//! the controller step ([`StepTimer`]). The QEMU machine ([`crate::mps2`],
//! [`crate::uart_link`]) is one implementation; a real board implements
//! the same traits on its own peripherals (docs/firmware.md, "On a real
//! board").
use amb_signals::can::CanId;
use amb_signals::serial::{StepStats, MAX_PACKET};

/// A byte-wide serial port (a UART): the link to the plant.
pub trait SerialPort {
    /// The next received byte, if one is waiting.
    fn read(&mut self) -> Option<u8>;
    /// Sends one byte, waiting while the transmitter is full.
    fn write(&mut self, byte: u8);
    /// Sends every byte of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write(b);
        }
    }
}

/// A free-running down-counter of the core clock (SysTick on every
/// Cortex-M), to time the controller step.
pub trait StepTimer {
    /// The counter now; it counts down and wraps at [`period`](Self::period).
    fn now(&self) -> u32;
    /// Counts per wrap.
    fn period(&self) -> u32;
    /// Counts from `start` to `end` (one wrap at most).
    fn elapsed(&self, start: u32, end: u32) -> u32 {
        if start >= end {
            start - end
        } else {
            start + self.period() - end
        }
    }
}

/// What arrives from the plant's side.
pub enum Incoming<'b> {
    /// A CAN FD frame of the loop (id, data with its E2E header).
    Frame(CanId, &'b [u8]),
    /// The controller's parameters (a postcard `ControllerParams`).
    Params(&'b [u8]),
}

/// The link to the plant: the loop's E2E-protected CAN FD frames
/// (`amb_signals::can`) both ways, and the run's bookkeeping. On QEMU it is
/// [`crate::uart_link::UartLink`] (COBS packets over a [`SerialPort`]); on a
/// board wired to the rig's CAN FD bus, the part's FDCAN peripheral carries
/// the same frames, and the parameters come from flash rather than over the
/// link.
pub trait PlantLink {
    /// The next item received, copied into `buf`, if one is complete.
    fn next<'b>(&mut self, buf: &'b mut [u8; MAX_PACKET]) -> Option<Incoming<'b>>;
    /// Sends one frame.
    fn send_frame(&mut self, id: CanId, data: &[u8]);
    /// Answers a parameter download (`amb_signals::serial::params_status`).
    fn answer_params(&mut self, status: u8);
    /// Reports the run's figures after its END sample.
    fn report(&mut self, stats: &StepStats);
    /// Items that arrived damaged and were thrown away.
    fn malformed(&self) -> u32;
}
