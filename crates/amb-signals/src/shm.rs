//! Integrity of the shared-memory (iceoryx2) link: every message travels as
//! a fixed-size byte frame with a sequence number and a CRC-32, so a
//! corrupted or replayed message is rejected and counted like a bad CAN
//! frame, never applied.
//!
//! # Frame
//!
//! ```text
//! bytes 0..4        sequence number, u32 little-endian (+1 per message sent)
//! bytes 4..8        sender session, u32 (new for every start of the sender)
//! bytes 8..8+L      the message body, little-endian (L = 16 sample, 26 command)
//! bytes 8+L..12+L   CRC-32 (IEEE 802.3, reflected, init and xor-out 0xFFFFFFFF)
//!                   over bytes 0..8+L and the 2-byte direction id
//! ```
//!
//! Body: [`SensorSample`] is `tick u32, flags u16, adc_counts 5 x i16`;
//! [`CurrentCommand`] is `answers_tick u32, flags u16, coil_counts 10 x u16`.
//! The direction id (0x5353 "SS" samples, 0x4343 "CC" commands) is part of
//! the CRC, so a frame of one direction can never pass as the other.
//!
//! # Reception ([`ShmRx::check`])
//!
//! A frame whose CRC does not match is rejected ([`ShmRejection::Crc`]); one
//! whose sequence number is not newer than the last accepted one (in
//! wrapping arithmetic, within half the range) is a replay
//! ([`ShmRejection::Repeated`]). A gap in the sequence is accepted: a
//! message lost to a full buffer is counted by the sender. A frame of
//! another session is a restarted sender: accepted, and its sequence is
//! followed from there on ([`ShmRx::sessions`] counts them).
use crate::{CurrentCommand, SensorSample, AXES, COILS};

/// A message that travels over shared memory.
pub trait ShmMessage: Copy + Sized {
    /// Body length in bytes.
    const BODY_LEN: usize;
    /// Direction id mixed into the CRC.
    const DIRECTION_ID: u16;
    /// A whole frame, `BODY_LEN + 12` bytes.
    type Frame: Copy + AsRef<[u8]> + AsMut<[u8]>;
    /// An all-zero frame.
    fn zero_frame() -> Self::Frame;
    /// Writes the body (`BODY_LEN` bytes).
    fn write_body(&self, out: &mut [u8]);
    /// Reads the body (`BODY_LEN` bytes).
    fn read_body(b: &[u8]) -> Self;
}

/// Frame length of a sensor sample, bytes.
pub const SAMPLE_FRAME_LEN: usize = 16 + 12;
/// Frame length of a command, bytes.
pub const COMMAND_FRAME_LEN: usize = 26 + 12;

/// `ShmMessage` for a message type with a tick field, `flags` and one
/// array of 16-bit counts: body = tick (4 bytes), flags (2), counts (2
/// each), little-endian.
macro_rules! impl_shm_message {
    ($ty:ident { $tick:ident, $counts:ident: [$el:ident; $n:expr] }, $body_len:expr, $direction:expr, $frame_len:expr) => {
        impl ShmMessage for $ty {
            const BODY_LEN: usize = $body_len;
            const DIRECTION_ID: u16 = $direction;
            type Frame = [u8; $frame_len];
            fn zero_frame() -> Self::Frame {
                [0; $frame_len]
            }
            fn write_body(&self, out: &mut [u8]) {
                out[0..4].copy_from_slice(&self.$tick.to_le_bytes());
                out[4..6].copy_from_slice(&self.flags.to_le_bytes());
                for (k, c) in self.$counts.iter().enumerate() {
                    out[6 + 2 * k..8 + 2 * k].copy_from_slice(&c.to_le_bytes());
                }
            }
            fn read_body(b: &[u8]) -> Self {
                let mut $counts = [0; $n];
                for (k, c) in $counts.iter_mut().enumerate() {
                    *c = $el::from_le_bytes([b[6 + 2 * k], b[7 + 2 * k]]);
                }
                $ty {
                    $tick: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                    flags: u16::from_le_bytes([b[4], b[5]]),
                    $counts,
                }
            }
        }
    };
}

impl_shm_message!(
    SensorSample {
        tick,
        adc_counts: [i16; AXES]
    },
    16,
    0x5353,
    SAMPLE_FRAME_LEN
);
impl_shm_message!(
    CurrentCommand {
        answers_tick,
        coil_counts: [u16; COILS]
    },
    26,
    0x4343,
    COMMAND_FRAME_LEN
);

/// CRC-32 (IEEE 802.3): reflected polynomial 0xEDB88320, init and final
/// xor 0xFFFFFFFF; `crc32(b"123456789") = 0xCBF43926`.
pub fn crc32(data: &[u8]) -> u32 {
    !crc32_update(0xFFFF_FFFF, data)
}

fn crc32_update(mut crc: u32, data: &[u8]) -> u32 {
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    crc
}

fn frame_crc<M: ShmMessage>(covered: &[u8]) -> u32 {
    let c = crc32_update(0xFFFF_FFFF, covered);
    !crc32_update(c, &M::DIRECTION_ID.to_le_bytes())
}

/// Builds the frame of message `m` with sender session `session` and
/// sequence number `seq`.
pub fn encode<M: ShmMessage>(session: u32, seq: u32, m: &M) -> M::Frame {
    let mut f = M::zero_frame();
    let b = f.as_mut();
    b[0..4].copy_from_slice(&seq.to_le_bytes());
    b[4..8].copy_from_slice(&session.to_le_bytes());
    m.write_body(&mut b[8..8 + M::BODY_LEN]);
    let crc = frame_crc::<M>(&b[..8 + M::BODY_LEN]);
    b[8 + M::BODY_LEN..12 + M::BODY_LEN].copy_from_slice(&crc.to_le_bytes());
    f
}

/// Why a frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShmRejection {
    /// Wrong length.
    Length,
    /// CRC mismatch.
    Crc,
    /// Sequence number not newer than the last accepted one.
    Repeated,
}

/// Receiver state: the session and last accepted sequence number.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShmRx {
    last: Option<(u32, u32)>,
    /// Sender sessions seen (1 after the first frame; +1 per restart).
    pub sessions: u32,
}

impl ShmRx {
    /// A receiver that accepts any session and sequence number first.
    pub const fn new() -> Self {
        Self {
            last: None,
            sessions: 0,
        }
    }

    /// Checks one frame; returns its message if it is intact and new.
    pub fn check<M: ShmMessage>(&mut self, frame: &[u8]) -> Result<M, ShmRejection> {
        if frame.len() != M::BODY_LEN + 12 {
            return Err(ShmRejection::Length);
        }
        let n = 8 + M::BODY_LEN;
        let got = u32::from_le_bytes([frame[n], frame[n + 1], frame[n + 2], frame[n + 3]]);
        if got != frame_crc::<M>(&frame[..n]) {
            return Err(ShmRejection::Crc);
        }
        let seq = u32::from_le_bytes([frame[0], frame[1], frame[2], frame[3]]);
        let session = u32::from_le_bytes([frame[4], frame[5], frame[6], frame[7]]);
        match self.last {
            Some((s, last)) if s == session => {
                let step = seq.wrapping_sub(last);
                if step == 0 || step > u32::MAX / 2 {
                    return Err(ShmRejection::Repeated);
                }
            }
            _ => self.sessions += 1,
        }
        self.last = Some((session, seq));
        Ok(M::read_body(&frame[8..n]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    fn cmd(t: u32) -> CurrentCommand {
        let mut coil_counts = [0u16; COILS];
        for (k, c) in coil_counts.iter_mut().enumerate() {
            *c = (t as u16).wrapping_mul(31).wrapping_add(k as u16 * 977);
        }
        CurrentCommand {
            answers_tick: t,
            flags: 2,
            coil_counts,
        }
    }

    #[test]
    fn round_trip_and_every_single_bit_flip_is_rejected() {
        let mut rx = ShmRx::new();
        for t in 0..50u32 {
            let f = encode(77, t, &cmd(t));
            for bit in 0..f.len() * 8 {
                let mut g = f;
                g[bit / 8] ^= 1 << (bit % 8);
                let mut probe = rx;
                assert_eq!(
                    probe.check::<CurrentCommand>(&g),
                    Err(ShmRejection::Crc),
                    "bit {bit}"
                );
            }
            assert_eq!(rx.check::<CurrentCommand>(&f), Ok(cmd(t)));
        }
    }

    #[test]
    fn replays_are_rejected_gaps_accepted() {
        let mut rx = ShmRx::new();
        let s = |t| SensorSample {
            tick: t,
            flags: 0,
            adc_counts: [t as i16, -1, 2, -3, 4],
        };
        assert!(rx.check::<SensorSample>(&encode(1, 5, &s(5))).is_ok());
        assert_eq!(
            rx.check::<SensorSample>(&encode(1, 5, &s(5))),
            Err(ShmRejection::Repeated)
        );
        assert_eq!(
            rx.check::<SensorSample>(&encode(1, 3, &s(3))),
            Err(ShmRejection::Repeated)
        );
        assert_eq!(rx.check::<SensorSample>(&encode(1, 9, &s(9))), Ok(s(9)));
        assert_eq!(rx.sessions, 1);
        // A restarted sender (new session) starts again from 0.
        assert_eq!(rx.check::<SensorSample>(&encode(2, 0, &s(0))), Ok(s(0)));
        assert_eq!(
            rx.check::<SensorSample>(&encode(2, 0, &s(0))),
            Err(ShmRejection::Repeated)
        );
        assert_eq!(rx.sessions, 2);
        // A command frame never passes as a sample (direction id in the CRC,
        // different length).
        let c = encode(1, 10, &cmd(10));
        assert_eq!(
            rx.check::<SensorSample>(&c[..SAMPLE_FRAME_LEN]),
            Err(ShmRejection::Crc)
        );
        assert_eq!(rx.check::<SensorSample>(&c), Err(ShmRejection::Length));
    }
}
