//! The E2E-protected CAN frames over a byte stream (a UART), as the
//! processor-in-the-loop link carries them between the plant and the
//! firmware (`crates/amb-firmware`).
//!
//! A UART has no frames of its own, so every packet is COBS-encoded
//! (Cheshire and Baker, "Consistent Overhead Byte Stuffing", IEEE/ACM
//! Trans. Networking 7(2), 1999) and ends with a zero byte: a receiver that
//! starts mid-stream, or meets a corrupted byte, is back in step at the next
//! zero. The packet's first byte is its [`kind`]:
//! - [`kind::FRAME`]: one CAN frame exactly as the CAN link sends it, id
//!   (`u32` little-endian, bit 31 set for a 29-bit id) then the data bytes
//!   with their CRC and alive counter ([`crate::can`], [`crate::e2e`]). The
//!   integrity check is the frame's own: a packet mangled in transit fails
//!   the CRC and is rejected and counted like a CAN frame.
//! - [`kind::PARAMS`], [`kind::PARAMS_ACK`]: the controller's parameters
//!   downloaded before a run, and the firmware's answer.
//! - [`kind::STATS`]: the firmware's step statistics, sent after the END
//!   sample.
//!
//! Bytes on the wire per packet: `len + 1 + ceil(len / 254)` for a packet
//! of `len` bytes (the COBS overhead and the delimiter).

/// The first byte of a packet: what it carries.
pub mod kind {
    /// A CAN frame: id `u32` LE (bit 31: extended), then the data.
    pub const FRAME: u8 = 0x01;
    /// The controller's parameters (a postcard blob of
    /// `amb_control::ControllerParams`), host to firmware.
    pub const PARAMS: u8 = 0x02;
    /// The firmware's answer to [`PARAMS`]: one status byte
    /// ([`super::params_status`]).
    pub const PARAMS_ACK: u8 = 0x03;
    /// The firmware's step statistics ([`super::StepStats`]).
    pub const STATS: u8 = 0x04;
}

/// The status byte of a [`kind::PARAMS_ACK`].
pub mod params_status {
    /// The parameters were accepted; the controller is built and answers
    /// samples.
    pub const OK: u8 = 0;
    /// The blob did not decode (wrong length or format).
    pub const UNDECODABLE: u8 = 1;
    /// The parameters decoded but the controller refused them (out of
    /// range).
    pub const REFUSED: u8 = 2;
}

/// Largest packet (decoded, with its kind byte), bytes.
pub const MAX_PACKET: usize = 2048;
/// Largest packet on the wire: COBS overhead and the delimiter included.
pub const MAX_WIRE: usize = MAX_PACKET + MAX_PACKET / 254 + 2;
/// Bit 31 of a frame packet's id: a 29-bit id.
pub const EXTENDED_BIT: u32 = 1 << 31;

/// COBS-encodes `packet` into `out` and appends the zero delimiter.
/// Returns the bytes written, or `None` when `out` is too small (it needs
/// `packet.len() + packet.len() / 254 + 2`).
pub fn encode(packet: &[u8], out: &mut [u8]) -> Option<usize> {
    if out.len() < packet.len() + packet.len() / 254 + 2 {
        return None;
    }
    let mut code_at = 0;
    let mut n = 1;
    let mut code = 1u8;
    for &b in packet {
        if b == 0 {
            out[code_at] = code;
            code_at = n;
            n += 1;
            code = 1;
        } else {
            out[n] = b;
            n += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = n;
                n += 1;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    out[n] = 0;
    Some(n + 1)
}

/// Writes a [`kind::FRAME`] packet for a CAN frame `id` with `data` (at
/// most 64 bytes) into `out`, COBS-encoded with its delimiter; returns the
/// bytes written.
pub fn encode_frame(id: crate::can::CanId, data: &[u8], out: &mut [u8; 80]) -> usize {
    let mut p = [0u8; 1 + 4 + crate::can::FD_MAX_LEN];
    let n = data.len().min(crate::can::FD_MAX_LEN);
    let raw = id.raw() | if id.is_extended() { EXTENDED_BIT } else { 0 };
    p[0] = kind::FRAME;
    p[1..5].copy_from_slice(&raw.to_le_bytes());
    p[5..5 + n].copy_from_slice(&data[..n]);
    // 69 bytes need 69 + 0 + 2 <= 80.
    encode(&p[..5 + n], out).unwrap_or(0)
}

/// Reads a [`kind::FRAME`] packet: the CAN id and the data.
pub fn frame_of(packet: &[u8]) -> Option<(crate::can::CanId, &[u8])> {
    if packet.len() < 5 || packet[0] != kind::FRAME || packet.len() > 5 + crate::can::FD_MAX_LEN {
        return None;
    }
    let raw = u32::from_le_bytes([packet[1], packet[2], packet[3], packet[4]]);
    let id = if raw & EXTENDED_BIT != 0 {
        crate::can::CanId::Extended(raw & !EXTENDED_BIT)
    } else {
        crate::can::CanId::Standard(u16::try_from(raw).ok()?)
    };
    Some((id, &packet[5..]))
}

/// Counters of a [`Deframer`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeframeStats {
    /// Packets completed.
    pub packets: u64,
    /// Packets thrown away: longer than [`MAX_PACKET`], or a COBS code that
    /// points past the delimiter (a byte lost or corrupted in transit).
    pub malformed: u64,
    /// Empty packets (two delimiters in a row; a receiver's resync).
    pub empty: u64,
}

/// Byte-at-a-time COBS decoder: feed it the stream, it hands out whole
/// packets. Allocation-free; one [`MAX_PACKET`] buffer.
pub struct Deframer {
    buf: [u8; MAX_PACKET],
    len: usize,
    /// Bytes left in the current COBS block (0: the next byte is a code).
    left: u8,
    /// The current block's code was 0xFF (no zero follows it).
    full_block: bool,
    /// The packet overflowed or went wrong: drop bytes until the delimiter.
    broken: bool,
    stats: DeframeStats,
}

impl Default for Deframer {
    fn default() -> Self {
        Self::new()
    }
}

impl Deframer {
    /// An empty deframer.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_PACKET],
            len: 0,
            left: 0,
            full_block: true,
            broken: false,
            stats: DeframeStats {
                packets: 0,
                malformed: 0,
                empty: 0,
            },
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> DeframeStats {
        self.stats
    }

    /// Feeds one byte; returns the decoded packet when `b` completed one.
    pub fn push(&mut self, b: u8) -> Option<&[u8]> {
        if b == 0 {
            let ok = !self.broken && self.left == 0;
            let n = self.len;
            let empty = n == 0 && !self.broken && self.full_block;
            self.len = 0;
            self.left = 0;
            self.full_block = true;
            self.broken = false;
            if empty {
                self.stats.empty += 1;
                return None;
            }
            if !ok {
                self.stats.malformed += 1;
                return None;
            }
            self.stats.packets += 1;
            return Some(&self.buf[..n]);
        }
        if self.broken {
            return None;
        }
        if self.left == 0 {
            // A code byte: the zero it stands for ends the previous block.
            if !self.full_block && !self.put(0) {
                return None;
            }
            self.left = b - 1;
            self.full_block = b == 0xFF;
            return None;
        }
        self.left -= 1;
        self.put(b);
        None
    }

    fn put(&mut self, b: u8) -> bool {
        if self.len == MAX_PACKET {
            self.broken = true;
            return false;
        }
        self.buf[self.len] = b;
        self.len += 1;
        true
    }
}

/// What the firmware measured of a run, sent as a [`kind::STATS`] packet
/// after the END sample. Times are in SysTick counts of the core clock the
/// machine model gives it; `calib_ticks` says how many counts
/// [`CALIB_INSTRUCTIONS`] instructions took, so the host converts counts to
/// instructions without assuming the clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepStats {
    /// Controller steps timed (samples answered, not counting resends).
    pub steps: u32,
    /// Sum of the controller steps' counts (`Controller::step` alone).
    pub step_ticks_total: u64,
    /// The longest controller step, counts.
    pub step_ticks_max: u32,
    /// The shortest controller step, counts.
    pub step_ticks_min: u32,
    /// Sum of the counts from a sample's packet complete to its command's
    /// packet encoded (frame decode, E2E check, step, encode; not the
    /// UART's byte time).
    pub sample_ticks_total: u64,
    /// The longest of those, counts.
    pub sample_ticks_max: u32,
    /// Repeated samples answered with the command already computed.
    pub resent: u32,
    /// The supervisor's state at the END sample: 0 idle, 1 levitate, 2
    /// run, 3 land, 4 fault (the heartbeat's code).
    pub state: u8,
    /// The deepest the stack went, bytes (a painted stack, read back).
    pub stack_peak_bytes: u32,
    /// Counts that [`CALIB_INSTRUCTIONS`] instructions (a loop of `subs`
    /// and `bne`) took at boot.
    pub calib_ticks: u32,
    /// Packets the firmware's deframer threw away.
    pub malformed: u32,
    /// Frames its decoder rejected (CRC, counter, length).
    pub rejected: u32,
}

/// Instructions of the firmware's boot-time calibration loop.
pub const CALIB_INSTRUCTIONS: u32 = 1_000_000;

impl StepStats {
    /// Bytes of the packet, the kind byte included.
    pub const LEN: usize = 1 + 4 + 8 + 4 + 4 + 8 + 4 + 4 + 1 + 4 + 4 + 4 + 4;

    /// The packet.
    pub fn to_packet(&self) -> [u8; Self::LEN] {
        let mut p = [0u8; Self::LEN];
        p[0] = kind::STATS;
        let mut at = 1;
        let mut put = |b: &[u8]| {
            p[at..at + b.len()].copy_from_slice(b);
            at += b.len();
        };
        put(&self.steps.to_le_bytes());
        put(&self.step_ticks_total.to_le_bytes());
        put(&self.step_ticks_max.to_le_bytes());
        put(&self.step_ticks_min.to_le_bytes());
        put(&self.sample_ticks_total.to_le_bytes());
        put(&self.sample_ticks_max.to_le_bytes());
        put(&self.resent.to_le_bytes());
        put(&[self.state]);
        put(&self.stack_peak_bytes.to_le_bytes());
        put(&self.calib_ticks.to_le_bytes());
        put(&self.malformed.to_le_bytes());
        put(&self.rejected.to_le_bytes());
        p
    }

    /// Reads a packet written by [`to_packet`](Self::to_packet).
    pub fn from_packet(p: &[u8]) -> Option<Self> {
        if p.len() != Self::LEN || p[0] != kind::STATS {
            return None;
        }
        let mut at = 1;
        let mut take = |n: usize| {
            let mut b = [0u8; 8];
            b[..n].copy_from_slice(&p[at..at + n]);
            at += n;
            u64::from_le_bytes(b)
        };
        let steps = take(4) as u32;
        let step_ticks_total = take(8);
        let step_ticks_max = take(4) as u32;
        let step_ticks_min = take(4) as u32;
        let sample_ticks_total = take(8);
        let sample_ticks_max = take(4) as u32;
        let resent = take(4) as u32;
        let state = take(1) as u8;
        Some(Self {
            steps,
            step_ticks_total,
            step_ticks_max,
            step_ticks_min,
            sample_ticks_total,
            sample_ticks_max,
            resent,
            state,
            stack_peak_bytes: take(4) as u32,
            calib_ticks: take(4) as u32,
            malformed: take(4) as u32,
            rejected: take(4) as u32,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::CanId;

    fn enc(p: &[u8]) -> ([u8; MAX_WIRE], usize) {
        let mut out = [0u8; MAX_WIRE];
        let n = encode(p, &mut out).unwrap();
        (out, n)
    }

    fn dec(wire: &[u8]) -> Option<([u8; MAX_PACKET], usize)> {
        let mut d = Deframer::new();
        let mut got = None;
        for &b in wire {
            if let Some(p) = d.push(b) {
                let mut buf = [0u8; MAX_PACKET];
                buf[..p.len()].copy_from_slice(p);
                got = Some((buf, p.len()));
            }
        }
        got
    }

    /// The examples of the COBS paper (and its Wikipedia page), delimiter
    /// appended.
    #[test]
    fn the_published_examples_encode_and_decode() {
        let cases: [(&[u8], &[u8]); 6] = [
            (&[0x00], &[0x01, 0x01, 0x00]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01, 0x00]),
            (&[0x00, 0x11, 0x00], &[0x01, 0x02, 0x11, 0x01, 0x00]),
            (
                &[0x11, 0x22, 0x00, 0x33],
                &[0x03, 0x11, 0x22, 0x02, 0x33, 0x00],
            ),
            (
                &[0x11, 0x22, 0x33, 0x44],
                &[0x05, 0x11, 0x22, 0x33, 0x44, 0x00],
            ),
            (
                &[0x11, 0x00, 0x00, 0x00],
                &[0x02, 0x11, 0x01, 0x01, 0x01, 0x00],
            ),
        ];
        for (raw, wire) in cases {
            let (out, n) = enc(raw);
            assert_eq!(&out[..n], wire, "{raw:02x?}");
            let (buf, m) = dec(wire).unwrap();
            assert_eq!(&buf[..m], raw);
        }
    }

    /// 254 and 255 non-zero bytes: the 0xFF block code, with and without a
    /// block after it (the paper's long-run cases).
    #[test]
    fn long_runs_use_full_blocks() {
        for len in [253usize, 254, 255, 508, 509, 1000] {
            let raw: [u8; 1000] = core::array::from_fn(|i| (i % 255 + 1) as u8);
            let raw = &raw[..len];
            let (out, n) = enc(raw);
            assert_eq!(n, len + len / 254 + 2, "len {len}");
            assert!(out[..n - 1].iter().all(|&b| b != 0));
            let (buf, m) = dec(&out[..n]).unwrap();
            assert_eq!(&buf[..m], raw, "len {len}");
        }
    }

    /// A receiver that starts mid-packet, or meets a lost byte, throws that
    /// packet away (counted) and reads the next one whole.
    #[test]
    fn a_broken_packet_is_dropped_and_the_next_one_read() {
        let mut d = Deframer::new();
        let (a, na) = enc(&[1, 2, 0, 3, 4, 5]);
        let (b, nb) = enc(&[9, 8, 7]);
        // Packet a = [03 01 02 04 03 04 05 00] with a byte of its last
        // block lost: that block runs into the delimiter.
        let mut a = a;
        a.copy_within(7..na, 6);
        let na = na - 1;
        let mut got = 0;
        for &x in a[..na].iter().chain(&b[..nb]) {
            if let Some(p) = d.push(x) {
                assert_eq!(p, &[9, 8, 7]);
                got += 1;
            }
        }
        assert_eq!(got, 1);
        assert_eq!(d.stats().malformed, 1);
        assert_eq!(d.stats().packets, 1);
    }

    #[test]
    fn a_frame_packet_round_trips_its_id_and_data() {
        let mut out = [0u8; 80];
        for id in [CanId::Standard(0x110), CanId::Extended(0x1ABC_DEF0)] {
            let data = [0x00, 0x42, 0, 0, 7, 0xFF, 0, 1, 2, 3, 0, 0, 0, 0, 0, 9];
            let n = encode_frame(id, &data, &mut out);
            let (buf, m) = dec(&out[..n]).unwrap();
            let (id2, d2) = frame_of(&buf[..m]).unwrap();
            assert_eq!(id2, id);
            assert_eq!(d2, &data);
        }
    }

    #[test]
    fn stats_round_trip() {
        let s = StepStats {
            steps: 20000,
            step_ticks_total: 1 << 40,
            step_ticks_max: 123,
            step_ticks_min: 45,
            sample_ticks_total: (1 << 41) + 3,
            sample_ticks_max: 456,
            resent: 7,
            state: 2,
            stack_peak_bytes: 5000,
            calib_ticks: 25000,
            malformed: 1,
            rejected: 2,
        };
        assert_eq!(StepStats::from_packet(&s.to_packet()), Some(s));
    }
}
