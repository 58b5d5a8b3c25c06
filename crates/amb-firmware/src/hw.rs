//! The little hardware the firmware needs, as traits in the style of
//! `embedded-hal`: a byte port to the plant and a free-running counter to
//! time the controller step. The QEMU machine ([`crate::mps2`]) is one
//! implementation; a real board implements the same traits on its own
//! peripherals (docs/firmware.md, "On a real board").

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
