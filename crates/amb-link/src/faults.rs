//! Fault injection on a link, for testing what the loops do with a bad
//! transport: lost frames and corrupted frames at the sender (after the
//! integrity protection, so the receiver's checks see exactly what a bad
//! bus or a bad memory would hand them), and delayed messages at the
//! receiver ([`Delayed`]).
//!
//! Deterministic: every decision comes from a seeded splitmix64 stream, so
//! the same seed drops and corrupts the same frames in every run. No
//! allocation, no lock: [`TxFaults::roll`] is a few integer operations.
use std::time::{Duration, Instant};

use crate::{Endpoint, LinkError};

/// What happens to one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxFault {
    /// Sent as encoded.
    None,
    /// Not sent at all.
    Drop,
    /// Sent with one bit flipped: bit `bit % (8 * len)` of the frame.
    Flip {
        /// A uniform random number; the link reduces it to a bit position.
        bit: u32,
    },
}

/// A fault probability outside 0 ..= 1.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{name} probability {value} is out of range (allowed 0 ..= 1)")]
pub struct BadProbability {
    /// Which one: `drop` or `corrupt`.
    pub name: &'static str,
    /// The value given.
    pub value: f64,
}

/// Sender-side fault injection: per frame, drop with probability
/// `drop_p`, else flip one random bit with probability `corrupt_p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TxFaults {
    /// Probability that a frame is not sent, 0 ..= 1.
    pub drop_p: f64,
    /// Probability that a frame is sent with one bit flipped, 0 ..= 1.
    pub corrupt_p: f64,
    rng: u64,
    /// Frames dropped so far.
    pub dropped: u64,
    /// Frames corrupted so far.
    pub corrupted: u64,
}

impl TxFaults {
    /// No fault.
    pub const NONE: Self = Self {
        drop_p: 0.0,
        corrupt_p: 0.0,
        rng: 0,
        dropped: 0,
        corrupted: 0,
    };

    /// Faults with these probabilities (0 ..= 1 each) and seed.
    pub fn new(drop_p: f64, corrupt_p: f64, seed: u64) -> Result<Self, BadProbability> {
        for (name, p) in [("drop", drop_p), ("corrupt", corrupt_p)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(BadProbability { name, value: p });
            }
        }
        Ok(Self {
            drop_p,
            corrupt_p,
            rng: seed ^ 0x9E37_79B9_7F4A_7C15,
            dropped: 0,
            corrupted: 0,
        })
    }

    /// True if any fault can happen.
    pub fn active(&self) -> bool {
        self.drop_p > 0.0 || self.corrupt_p > 0.0
    }

    fn next(&mut self) -> u64 {
        // splitmix64
        self.rng = self.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Decides the fate of the next frame and counts it.
    pub fn roll(&mut self) -> TxFault {
        if !self.active() {
            return TxFault::None;
        }
        let u = self.uniform();
        if u < self.drop_p {
            self.dropped += 1;
            TxFault::Drop
        } else if u < self.drop_p + self.corrupt_p {
            self.corrupted += 1;
            TxFault::Flip {
                bit: (self.next() >> 32) as u32,
            }
        } else {
            TxFault::None
        }
    }

    /// Rolls the fate of `frame` ([`roll`](Self::roll)) and applies it:
    /// `false` when it is dropped, else `true` with any bit flipped.
    pub fn pass(&mut self, frame: &mut [u8]) -> bool {
        let fault = self.roll();
        Self::apply(fault, frame);
        fault != TxFault::Drop
    }

    /// Applies a [`TxFault::Flip`] to `frame` (no-op for the others).
    pub fn apply(fault: TxFault, frame: &mut [u8]) {
        if let TxFault::Flip { bit } = fault {
            if !frame.is_empty() {
                let b = bit as usize % (8 * frame.len());
                frame[b / 8] ^= 1 << (b % 8);
            }
        }
    }
}

impl Default for TxFaults {
    fn default() -> Self {
        Self::NONE
    }
}

/// Most messages a [`Delayed`] end holds at once; beyond it the oldest is
/// handed out early (order kept) and counted in [`Delayed::overflow`].
pub const DELAY_SLOTS: usize = 256;

/// Receiver-side delay: every valid message is handed out `delay` after
/// this end first saw it (the transport's own latency plus `delay`).
/// Fixed-size ring, no allocation after construction.
pub struct Delayed<E: Endpoint> {
    inner: E,
    delay: Duration,
    ring: Box<[(Instant, Option<E::Rx>)]>,
    head: usize,
    len: usize,
    /// Messages delayed so far.
    pub delayed: u64,
    /// Messages handed out early because the ring was full.
    pub overflow: u64,
}

impl<E: Endpoint> Delayed<E> {
    /// Wraps `inner`, delaying what it receives by `delay`.
    pub fn new(inner: E, delay: Duration) -> Self {
        let now = Instant::now();
        Self {
            inner,
            delay,
            ring: (0..DELAY_SLOTS).map(|_| (now, None)).collect(),
            head: 0,
            len: 0,
            delayed: 0,
            overflow: 0,
        }
    }

    /// The wrapped end.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// The wrapped end, mutable.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }
}

impl<E: Endpoint> Endpoint for Delayed<E> {
    type Tx = E::Tx;
    type Rx = E::Rx;

    crate::forward_endpoint!(self.inner => send);

    fn try_recv(&mut self) -> Result<Option<E::Rx>, LinkError> {
        let now = Instant::now();
        while let Some(m) = self.inner.try_recv()? {
            if self.len == DELAY_SLOTS {
                // Full: the oldest goes out early, so the order is kept (a
                // receiver may take a message older than one it has seen for
                // another rig's).
                self.overflow += 1;
                let oldest = self.ring[self.head].1.take();
                self.ring[self.head] = (now + self.delay, Some(m));
                self.head = (self.head + 1) % DELAY_SLOTS;
                return Ok(oldest);
            }
            let at = (self.head + self.len) % DELAY_SLOTS;
            self.ring[at] = (now + self.delay, Some(m));
            self.len += 1;
            self.delayed += 1;
        }
        if self.len > 0 && self.ring[self.head].0 <= now {
            let m = self.ring[self.head].1.take();
            self.head = (self.head + 1) % DELAY_SLOTS;
            self.len -= 1;
            return Ok(m);
        }
        Ok(None)
    }

    crate::forward_endpoint!(self.inner => stats, name, set_tx_faults, send_status, peer_status);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_match_the_probabilities_and_are_deterministic() {
        let mut a = TxFaults::new(0.02, 0.01, 7).unwrap();
        let mut b = a;
        let n = 1_000_000;
        for _ in 0..n {
            assert_eq!(a.roll(), b.roll());
        }
        // Binomial: 5 sigma bands.
        let band = |p: f64| 5.0 * (n as f64 * p * (1.0 - p)).sqrt();
        assert!(
            (a.dropped as f64 - 0.02 * n as f64).abs() < band(0.02),
            "{a:?}"
        );
        assert!(
            (a.corrupted as f64 - 0.01 * n as f64).abs() < band(0.01),
            "{a:?}"
        );
        assert!(TxFaults::new(1.5, 0.0, 0).is_err());
        assert!(TxFaults::new(0.0, -0.1, 0).is_err());
        assert_eq!(TxFaults::NONE.clone().roll(), TxFault::None);
    }

    #[test]
    fn a_flip_changes_exactly_one_bit() {
        let mut f = TxFaults::new(0.0, 1.0, 3).unwrap();
        for _ in 0..1000 {
            let fault = f.roll();
            let mut frame = [0u8; 8];
            TxFaults::apply(fault, &mut frame);
            let ones: u32 = frame.iter().map(|b| b.count_ones()).sum();
            assert_eq!(ones, 1);
        }
    }

    #[test]
    fn delayed_messages_come_out_in_order_after_the_delay() {
        let (p, c) = crate::inproc::pair(8);
        let mut p = p;
        let mut c = Delayed::new(c, Duration::from_millis(20));
        let t0 = Instant::now();
        for t in 0..3u32 {
            p.send(&amb_signals::SensorSample {
                tick: t,
                ..Default::default()
            })
            .unwrap();
        }
        let mut got = Vec::new();
        while got.len() < 3 {
            if let Some(m) = c.try_recv().unwrap() {
                assert!(t0.elapsed() >= Duration::from_millis(20));
                got.push(m.tick);
            }
            assert!(t0.elapsed() < Duration::from_secs(2));
        }
        assert_eq!(got, [0, 1, 2]);
        assert_eq!(c.delayed, 3);
    }
}
