//! CAN bus timing: exact frame lengths in bits (classic CAN and CAN FD, ISO
//! 11898-1:2015), the wire time of a frame, and the bus load of a loop that
//! exchanges one [`crate::SensorSample`] and one [`crate::CurrentCommand`]
//! per period over a [`CanLayout`].
//!
//! `no_std`, no allocation, arithmetic only: nothing here is measured.
//!
//! # Frame lengths
//!
//! Every figure counts the whole frame up to and including the 3-bit
//! intermission, i.e. the distance between the starts of two back-to-back
//! frames on a saturated bus. Bit stuffing is counted as the *worst case*:
//! a run of 5 equal bits is followed by a complementary stuff bit, and that
//! stuff bit can start the next run, so over `L` stuffable bits at most
//! `floor((L - 1) / 4)` stuff bits are inserted (the first after 5 bits, then
//! one every 4). The `unstuffed` figures are the frame without any stuff bit
//! (the fixed stuff bits of a CAN FD CRC field are always there and are part
//! of them).
//!
//! **Classic CAN** (`n` data bytes, `0..=8`):
//!
//! | field | 11-bit id | 29-bit id | stuffed |
//! |---|---|---|---|
//! | SOF | 1 | 1 | yes |
//! | identifier (+ SRR, IDE, ext. id) | 11 + RTR 1 + IDE 1 | 11 + SRR 1 + IDE 1 + 18 + RTR 1 | yes |
//! | control: reserved, DLC | r0 1 + DLC 4 | r1 1 + r0 1 + DLC 4 | yes |
//! | data | 8n | 8n | yes |
//! | CRC-15 | 15 | 15 | yes |
//! | CRC delimiter, ACK slot, ACK delimiter | 3 | 3 | no |
//! | EOF, intermission | 7 + 3 | 7 + 3 | no |
//!
//! Stuffable `g + 8n` bits with `g` = 34 (11-bit) or 54 (29-bit), 13 more
//! unstuffed: `unstuffed = g + 8n + 13`, `worst = unstuffed +
//! floor((g + 8n - 1) / 4)`. 8 bytes, 11-bit id: 111 and 135 bits.
//!
//! **CAN FD** (ISO 11898-1:2015 frame with the stuff count; `n` rounded up
//! to a valid FD length 0..=8, 12, 16, 20, 24, 32, 48, 64). With bit rate
//! switch (BRS = 1) the bit rate switches to the data bit rate at the sample
//! point of the BRS bit and back at the sample point of the CRC delimiter;
//! this module counts BRS and the CRC delimiter at the *nominal* bit rate
//! (the slower side of each switch, so the time is an upper bound):
//!
//! - nominal phase: SOF 1, identifier 11 (29-bit: 11 + SRR 1 + IDE 1 + 18),
//!   RRS 1, IDE 1 (11-bit only; the 29-bit IDE is counted with the id), FDF
//!   1, res 1, BRS 1 = `a` = 17 (11-bit) or 36 (29-bit) bits, dynamically
//!   stuffed; then CRC delimiter 1, ACK slot 1, ACK delimiter 1, EOF 7,
//!   intermission 3 = 13 bits, not stuffed.
//! - data phase: ESI 1, DLC 4, data 8n, dynamically stuffed; then the stuff
//!   count (3-bit Gray-coded count + parity = 4), the CRC (17 bits for
//!   `n <= 16`, 21 above) and the fixed stuff bits of the CRC field: one
//!   before the stuff count and one after every 4 further bits, 6 (CRC-17) or
//!   7 (CRC-21), always present.
//! - dynamic stuffing runs from SOF to the end of the data field: `a + 5 +
//!   8n` bits, at most `floor((a + 4 + 8n) / 4)` stuff bits, of which
//!   `floor((a - 1) / 4)` (4 or 8) are counted in the nominal phase and the
//!   rest in the data phase.
//!
//! Without BRS every bit is at the nominal bit rate. 16 bytes, 11-bit id:
//! 30 + 4 nominal and 160 + 33 data-phase bits (unstuffed + worst-case
//! stuff), 50.0-58.1 us at 1/8 Mbit/s; 24 bytes: 30 + 4 and 229 + 49,
//! 58.6-68.8 us.
//!
//! # Bus load
//!
//! [`BusLoad`] of a real-time loop at `rate_hz`: per period the sample's
//! frames (plant -> controller) and the command's frames (controller ->
//! plant) each cross the bus once; their worst-case wire time over the
//! period is the load. Both directions share one bus in every layout here;
//! the per-direction figures ([`BusLoad::sensor`], [`BusLoad::command`]) are
//! what each of two buses would carry if the directions were ever split.
use crate::can::{CanId, CanLayout, MessageKind, CLASSIC_LEN, FD_MAX_LEN};

/// Bits of one frame (or one group of frames) in one bit-rate phase.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PhaseBits {
    /// Bits always sent (including CAN FD fixed stuff bits).
    pub fixed: u32,
    /// Dynamic stuff bits in the worst case.
    pub stuff_max: u32,
}

impl PhaseBits {
    /// `fixed + stuff_max`.
    pub const fn worst(&self) -> u32 {
        self.fixed + self.stuff_max
    }
    const fn add(self, o: PhaseBits) -> PhaseBits {
        PhaseBits {
            fixed: self.fixed + o.fixed,
            stuff_max: self.stuff_max + o.stuff_max,
        }
    }
    const fn times(self, k: u32) -> PhaseBits {
        PhaseBits {
            fixed: self.fixed * k,
            stuff_max: self.stuff_max * k,
        }
    }
}

/// The bits of a frame: those sent at the nominal (arbitration) bit rate and
/// those at the data bit rate (CAN FD with BRS only; zero otherwise).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameBits {
    /// At the nominal bit rate.
    pub nominal: PhaseBits,
    /// At the data bit rate.
    pub data: PhaseBits,
}

impl FrameBits {
    /// All bits, worst-case stuffing.
    pub const fn worst(&self) -> u32 {
        self.nominal.worst() + self.data.worst()
    }
    /// All bits without dynamic stuff bits.
    pub const fn unstuffed(&self) -> u32 {
        self.nominal.fixed + self.data.fixed
    }
    /// Wire time with worst-case stuffing, s.
    pub fn wire_time_s(&self, rates: Bitrates) -> f64 {
        self.nominal.worst() as f64 / rates.nominal_bps as f64
            + self.data.worst() as f64 / rates.data_bps as f64
    }
    /// Wire time without dynamic stuff bits, s.
    pub fn wire_time_unstuffed_s(&self, rates: Bitrates) -> f64 {
        self.nominal.fixed as f64 / rates.nominal_bps as f64
            + self.data.fixed as f64 / rates.data_bps as f64
    }
    /// `k` such frames.
    pub const fn times(self, k: u32) -> FrameBits {
        FrameBits {
            nominal: self.nominal.times(k),
            data: self.data.times(k),
        }
    }
    /// These frames and `o`.
    pub const fn add(self, o: FrameBits) -> FrameBits {
        FrameBits {
            nominal: self.nominal.add(o.nominal),
            data: self.data.add(o.data),
        }
    }
}

/// Worst-case dynamic stuff bits over `stuffable` bits:
/// `floor((stuffable - 1) / 4)` (0 for none).
pub const fn max_stuff_bits(stuffable: u32) -> u32 {
    if stuffable == 0 {
        0
    } else {
        (stuffable - 1) / 4
    }
}

/// Bits after the CRC in every frame: CRC delimiter 1, ACK slot 1, ACK
/// delimiter 1, EOF 7, intermission 3.
pub const TAIL_BITS: u32 = 13;

/// A classic CAN data frame of `len` bytes (`len > 8` counts as 8, as DLC
/// 9..=15 does), 29-bit id if `extended`.
pub const fn classic_frame_bits(extended: bool, len: usize) -> FrameBits {
    let len = if len > CLASSIC_LEN { CLASSIC_LEN } else { len };
    // SOF + id + RTR + IDE + r0 + DLC (11-bit), or
    // SOF + base id + SRR + IDE + ext id + RTR + r1 + r0 + DLC (29-bit).
    let header: u32 = if extended {
        1 + 11 + 1 + 1 + 18 + 1 + 1 + 1 + 4
    } else {
        1 + 11 + 1 + 1 + 1 + 4
    };
    let stuffable = header + 8 * len as u32 + 15;
    FrameBits {
        nominal: PhaseBits {
            fixed: stuffable + TAIL_BITS,
            stuff_max: max_stuff_bits(stuffable),
        },
        data: PhaseBits {
            fixed: 0,
            stuff_max: 0,
        },
    }
}

/// The smallest valid CAN FD data length `>= len`, or `None` above 64.
pub const fn fd_padded_len(len: usize) -> Option<usize> {
    Some(match len {
        0..=8 => len,
        9..=12 => 12,
        13..=16 => 16,
        17..=20 => 20,
        21..=24 => 24,
        25..=32 => 32,
        33..=48 => 48,
        49..=FD_MAX_LEN => 64,
        _ => return None,
    })
}

/// A CAN FD data frame of `len` bytes (rounded up to a valid FD length;
/// more than 64 counts as 64), 29-bit id if `extended`, with bit rate
/// switch if `brs`. See the module docs for where each bit is counted.
pub const fn fd_frame_bits(extended: bool, len: usize, brs: bool) -> FrameBits {
    let len = match fd_padded_len(len) {
        Some(l) => l,
        None => FD_MAX_LEN,
    } as u32;
    // Nominal phase up to and including BRS: SOF + id + RRS + IDE + FDF + res
    // + BRS (11-bit), SOF + base id + SRR + IDE + ext id + RRS + FDF + res +
    // BRS (29-bit).
    let arb: u32 = if extended {
        1 + 11 + 1 + 1 + 18 + 1 + 1 + 1 + 1
    } else {
        1 + 11 + 1 + 1 + 1 + 1 + 1
    };
    // ESI + DLC + data: the dynamically stuffed part of the data phase.
    let data_dyn = 1 + 4 + 8 * len;
    let (crc, fixed_stuff) = if len <= 16 { (17, 6) } else { (21, 7) };
    let stuff_total = max_stuff_bits(arb + data_dyn);
    let stuff_arb = max_stuff_bits(arb);
    let nominal = PhaseBits {
        fixed: arb + TAIL_BITS,
        stuff_max: stuff_arb,
    };
    let data = PhaseBits {
        fixed: data_dyn + 4 + crc + fixed_stuff,
        stuff_max: stuff_total - stuff_arb,
    };
    if brs {
        FrameBits { nominal, data }
    } else {
        FrameBits {
            nominal: nominal.add(data),
            data: PhaseBits {
                fixed: 0,
                stuff_max: 0,
            },
        }
    }
}

/// Nominal (arbitration) and data bit rates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bitrates {
    /// Nominal bit rate, bit/s (classic CAN, and the CAN FD arbitration
    /// phase). Default 1 Mbit/s.
    pub nominal_bps: u32,
    /// CAN FD data-phase bit rate with BRS, bit/s; unused by classic CAN and
    /// by FD frames without BRS. Default 8 Mbit/s.
    pub data_bps: u32,
}

impl Default for Bitrates {
    fn default() -> Self {
        Bitrates {
            nominal_bps: 1_000_000,
            data_bps: 8_000_000,
        }
    }
}

/// Loop periods between two status frames of a sender when nothing else
/// sets it: the plant's board status and the controller's heartbeat in
/// `amb-hil`'s loops (a board profile sets its own periods).
pub const DEFAULT_STATUS_INTERVAL_PERIODS: u64 = 100;

/// How often each sender sends its status frame
/// ([`crate::can::encode_status`]), in loop periods (>= 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatusIntervals {
    /// The plant's (board's) status frame, periods.
    pub sensor_periods: u64,
    /// The controller's heartbeat frame, periods.
    pub command_periods: u64,
}

impl StatusIntervals {
    /// Both every [`DEFAULT_STATUS_INTERVAL_PERIODS`].
    pub const DEFAULT: Self = Self {
        sensor_periods: DEFAULT_STATUS_INTERVAL_PERIODS,
        command_periods: DEFAULT_STATUS_INTERVAL_PERIODS,
    };
}

/// One direction of the exchange: one message's frames per period, and
/// its sender's status frame every `status_every_periods` periods.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionLoad {
    /// Which message.
    pub kind: MessageKind,
    /// Frames per message.
    pub frames: usize,
    /// Data bytes per frame (as sent; FD lengths are valid DLC lengths).
    pub frame_len: usize,
    /// Bits of one frame.
    pub frame_bits: FrameBits,
    /// Bits of the sender's status frame (8 bytes).
    pub status_frame_bits: FrameBits,
    /// Loop periods between two status frames (>= 1).
    pub status_every_periods: u64,
    /// Worst-case wire time per period: all frames of one message plus
    /// the status frame's share (its wire time / `status_every_periods`),
    /// s.
    pub wire_time_s: f64,
    /// The same without dynamic stuff bits, s.
    pub wire_time_unstuffed_s: f64,
    /// `wire_time_s * rate_hz`: the load this direction alone puts on a bus,
    /// as a fraction (1.0 = saturated), status frames included.
    pub load: f64,
}

/// The bus load of a loop exchanging one sample and one command per period,
/// with each sender's status frame every few periods (averaged over them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BusLoad {
    /// `true`: CAN FD.
    pub fd: bool,
    /// The bit rates assumed.
    pub bitrates: Bitrates,
    /// Loop (exchange) rate, Hz.
    pub rate_hz: f64,
    /// Plant -> controller.
    pub sensor: DirectionLoad,
    /// Controller -> plant.
    pub command: DirectionLoad,
}

impl BusLoad {
    /// The status intervals this load was computed with.
    pub fn status_intervals(&self) -> StatusIntervals {
        StatusIntervals {
            sensor_periods: self.sensor.status_every_periods,
            command_periods: self.command.status_every_periods,
        }
    }
    /// Message frames per period, both directions (the status frames come
    /// every few periods: see [`DirectionLoad::status_every_periods`]).
    pub fn frames_per_period(&self) -> usize {
        self.sensor.frames + self.command.frames
    }
    /// Bits of the message frames of one period, both directions (without
    /// the status frames' share, which is not a whole number of bits).
    pub fn bits_per_period(&self) -> FrameBits {
        self.sensor
            .frame_bits
            .times(self.sensor.frames as u32)
            .add(self.command.frame_bits.times(self.command.frames as u32))
    }
    /// Worst-case wire time per period, both directions, s.
    pub fn wire_time_s(&self) -> f64 {
        self.sensor.wire_time_s + self.command.wire_time_s
    }
    /// Wire time per period without dynamic stuff bits, s.
    pub fn wire_time_unstuffed_s(&self) -> f64 {
        self.sensor.wire_time_unstuffed_s + self.command.wire_time_unstuffed_s
    }
    /// Loop period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
    /// Worst-case load of the one shared bus, as a fraction (1.0 =
    /// saturated): `wire_time_s * rate_hz`.
    pub fn load(&self) -> f64 {
        self.wire_time_s() * self.rate_hz
    }
    /// The same without dynamic stuff bits.
    pub fn load_unstuffed(&self) -> f64 {
        self.wire_time_unstuffed_s() * self.rate_hz
    }
    /// Highest loop rate at which the shared bus stays within `limit`
    /// (fraction), Hz.
    pub fn max_rate_hz(&self, limit: f64) -> f64 {
        limit / self.wire_time_s()
    }
    /// Highest loop rate within `limit` with one bus per direction, Hz.
    pub fn max_rate_split_hz(&self, limit: f64) -> f64 {
        limit / self.sensor.wire_time_s.max(self.command.wire_time_s)
    }
}

/// The bits of one frame of `kind` in `layout`.
pub fn layout_frame_bits(layout: &CanLayout, kind: MessageKind) -> FrameBits {
    let extended = CanId::is_extended(layout.base_id(kind));
    let len = layout.frame_len(kind);
    if layout.fd {
        fd_frame_bits(extended, len, layout.fd_brs)
    } else {
        classic_frame_bits(extended, len)
    }
}

/// The bits of the status frame of `kind`'s sender in `layout`.
pub fn status_frame_bits(layout: &CanLayout, kind: MessageKind) -> FrameBits {
    let extended = CanId::is_extended(layout.status_id(kind));
    if layout.fd {
        fd_frame_bits(extended, crate::can::STATUS_LEN, layout.fd_brs)
    } else {
        classic_frame_bits(extended, crate::can::STATUS_LEN)
    }
}

fn direction(
    layout: &CanLayout,
    kind: MessageKind,
    rates: Bitrates,
    rate_hz: f64,
    status_every_periods: u64,
) -> DirectionLoad {
    let frames = layout.frames(kind);
    let frame_bits = layout_frame_bits(layout, kind);
    let status_bits = status_frame_bits(layout, kind);
    let every = status_every_periods.max(1) as f64;
    let wire_time_s =
        frames as f64 * frame_bits.wire_time_s(rates) + status_bits.wire_time_s(rates) / every;
    DirectionLoad {
        kind,
        frames,
        frame_len: match fd_padded_len(layout.frame_len(kind)) {
            Some(l) if layout.fd => l,
            _ => layout.frame_len(kind),
        },
        frame_bits,
        status_frame_bits: status_bits,
        status_every_periods: status_every_periods.max(1),
        wire_time_s,
        wire_time_unstuffed_s: frames as f64 * frame_bits.wire_time_unstuffed_s(rates)
            + status_bits.wire_time_unstuffed_s(rates) / every,
        load: wire_time_s * rate_hz,
    }
}

/// The bus load of `layout` at `rate_hz` with `rates`, the senders' status
/// frames every `status` periods included.
pub fn bus_load(
    layout: &CanLayout,
    rates: Bitrates,
    rate_hz: f64,
    status: StatusIntervals,
) -> BusLoad {
    BusLoad {
        fd: layout.fd,
        bitrates: rates,
        rate_hz,
        sensor: direction(
            layout,
            MessageKind::Sensor,
            rates,
            rate_hz,
            status.sensor_periods,
        ),
        command: direction(
            layout,
            MessageKind::Command,
            rates,
            rate_hz,
            status.command_periods,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real bit stuffer: returns how many stuff bits the sender inserts
    /// into `bits` (5 equal bits in a row, counting earlier stuff bits, are
    /// followed by a complementary bit; a stuff bit may also follow the last
    /// bit of the region, as after the CRC of a classic frame).
    fn stuff_count(bits: &[bool]) -> u32 {
        let mut count = 0;
        let mut last = None;
        let mut run = 0;
        for &b in bits {
            if Some(b) == last {
                run += 1;
            } else {
                last = Some(b);
                run = 1;
            }
            if run == 5 {
                count += 1;
                // The stuff bit is the complement and starts a new run.
                last = Some(!b);
                run = 1;
            }
        }
        count
    }

    /// The bit pattern with the most stuff bits: 5 equal bits, then runs of
    /// 4 alternating (each completed to 5 by the previous stuff bit).
    fn worst_pattern(n: usize) -> [bool; 256] {
        let mut bits = [false; 256];
        let mut level = false;
        for (i, b) in bits.iter_mut().enumerate().take(n) {
            if i >= 5 && (i - 5) % 4 == 0 {
                level = !level;
            }
            *b = level;
        }
        bits
    }

    #[test]
    fn classic_8_bytes_is_111_to_135_bits() {
        let f = classic_frame_bits(false, 8);
        assert_eq!(f.unstuffed(), 111);
        assert_eq!(f.worst(), 135);
        assert_eq!(f.data, PhaseBits::default());
        let r = Bitrates::default();
        assert!((f.wire_time_s(r) - 135e-6).abs() < 1e-12);
        assert!((f.wire_time_unstuffed_s(r) - 111e-6).abs() < 1e-12);
    }

    #[test]
    fn classic_hand_counted_0_and_1_byte_and_29_bit() {
        // 0 bytes, 11-bit id: SOF 1 + id 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 +
        // CRC 15 = 34 stuffable, + CRC del 1 + ACK 2 + EOF 7 + IFS 3 = 47;
        // stuff <= (34 - 1) / 4 = 8 -> 55.
        let f = classic_frame_bits(false, 0);
        assert_eq!((f.unstuffed(), f.worst()), (47, 55));
        // 1 byte: 42 stuffable, 55 bits, stuff <= 41 / 4 = 10 -> 65.
        let f = classic_frame_bits(false, 1);
        assert_eq!((f.unstuffed(), f.worst()), (55, 65));
        // 8 bytes, 29-bit id: SOF 1 + 11 + SRR 1 + IDE 1 + 18 + RTR 1 + r1 1
        // + r0 1 + DLC 4 + 64 + CRC 15 = 118 stuffable, + 13 = 131; stuff <=
        // 117 / 4 = 29 -> 160 (the 160-bit figure of Davis et al. 2007,
        // "CAN schedulability analysis: refuted, revisited and revised").
        let f = classic_frame_bits(true, 8);
        assert_eq!((f.unstuffed(), f.worst()), (131, 160));
        // DLC 9..15 still carries 8 bytes.
        assert_eq!(classic_frame_bits(false, 12), classic_frame_bits(false, 8));
    }

    #[test]
    fn fd_hand_counted() {
        // 16 bytes, 11-bit id, BRS. Nominal: SOF 1 + id 11 + RRS 1 + IDE 1 +
        // FDF 1 + res 1 + BRS 1 = 17, + CRC del 1 + ACK 2 + EOF 7 + IFS 3 =
        // 30; dynamic stuff there <= (17 - 1) / 4 = 4. Data: ESI 1 + DLC 4 +
        // 128 + stuff count 4 + CRC-17 + 6 fixed stuff = 160; dynamic stuff
        // over 17 + 5 + 128 = 150 bits <= 149 / 4 = 37, 33 of them in the
        // data phase. At 1 / 8 Mbit/s: 30 + 160/8 = 50 us unstuffed, 34 +
        // 193/8 = 58.125 us worst (platform facts: "about 50-57 us").
        let f = fd_frame_bits(false, 16, true);
        assert_eq!(
            f.nominal,
            PhaseBits {
                fixed: 30,
                stuff_max: 4
            }
        );
        assert_eq!(
            f.data,
            PhaseBits {
                fixed: 160,
                stuff_max: 33
            }
        );
        let r = Bitrates::default();
        assert!((f.wire_time_unstuffed_s(r) - 50e-6).abs() < 1e-12);
        assert!((f.wire_time_s(r) - 58.125e-6).abs() < 1e-12);
        // 24 bytes: CRC-21 with 7 fixed stuff bits: data 5 + 192 + 4 + 21 + 7
        // = 229; stuff over 17 + 5 + 192 = 214 bits <= 213 / 4 = 53, 49 in the
        // data phase: 34 + 278/8 = 68.75 us worst.
        let f = fd_frame_bits(false, 24, true);
        assert_eq!(
            (f.nominal.worst(), f.data.fixed, f.data.stuff_max),
            (34, 229, 49)
        );
        assert!((f.wire_time_s(r) - 68.75e-6).abs() < 1e-12);
        // 0 bytes: data 5 + 4 + 17 + 6 = 32, stuff over 22 bits <= 5 (1 in
        // the data phase): 62 unstuffed, 67 worst.
        let f = fd_frame_bits(false, 0, true);
        assert_eq!((f.unstuffed(), f.worst()), (62, 67));
        // 64 bytes, 29-bit id: nominal 36 + 13 = 49, stuff (36-1)/4 = 8;
        // data 5 + 512 + 4 + 21 + 7 = 549, stuff over 36 + 517 = 553 bits <=
        // 138, 130 in the data phase.
        let f = fd_frame_bits(true, 64, true);
        assert_eq!((f.nominal.fixed, f.nominal.stuff_max), (49, 8));
        assert_eq!((f.data.fixed, f.data.stuff_max), (549, 130));
        // Without BRS the same bits, all at the nominal rate.
        let n = fd_frame_bits(false, 16, false);
        assert_eq!(n.worst(), fd_frame_bits(false, 16, true).worst());
        assert_eq!(n.data, PhaseBits::default());
        // Lengths round up to valid FD lengths.
        assert_eq!(
            fd_frame_bits(false, 13, true),
            fd_frame_bits(false, 16, true)
        );
        assert_eq!(fd_padded_len(65), None);
    }

    #[test]
    fn monotonic_in_length_and_id_size() {
        for ext in [false, true] {
            for len in 0..8 {
                let (a, b) = (
                    classic_frame_bits(ext, len),
                    classic_frame_bits(ext, len + 1),
                );
                assert!(b.unstuffed() > a.unstuffed() && b.worst() > a.worst());
                assert!(
                    classic_frame_bits(true, len).worst() > classic_frame_bits(false, len).worst()
                );
            }
            for brs in [false, true] {
                for len in 0..64 {
                    let (a, b) = (
                        fd_frame_bits(ext, len, brs),
                        fd_frame_bits(ext, len + 1, brs),
                    );
                    assert!(b.worst() >= a.worst() && b.unstuffed() >= a.unstuffed());
                    let r = Bitrates::default();
                    assert!(b.wire_time_s(r) >= a.wire_time_s(r));
                    assert!(a.wire_time_s(r) >= a.wire_time_unstuffed_s(r));
                }
            }
        }
        // A faster data phase never makes an FD frame longer.
        let f = fd_frame_bits(false, 24, true);
        let slow = Bitrates {
            nominal_bps: 1_000_000,
            data_bps: 2_000_000,
        };
        assert!(f.wire_time_s(slow) > f.wire_time_s(Bitrates::default()));
    }

    #[test]
    fn worst_case_stuffing_formula_matches_a_real_stuffer() {
        // The constructed worst pattern reaches the formula at every length.
        for n in 0..=200 {
            let bits = worst_pattern(n);
            assert_eq!(stuff_count(&bits[..n]), max_stuff_bits(n as u32), "n = {n}");
        }
        // And no bit string exceeds it (exhaustive up to 18 bits).
        for n in 1..=18usize {
            let mut most = 0;
            for v in 0u32..(1 << n) {
                let mut bits = [false; 18];
                for (i, b) in bits.iter_mut().enumerate().take(n) {
                    *b = v >> i & 1 == 1;
                }
                most = most.max(stuff_count(&bits[..n]));
            }
            assert_eq!(most, max_stuff_bits(n as u32), "n = {n}");
        }
        // Real classic frames, built field by field with their CRC-15 (every
        // 11-bit id, data bytes fixed patterns and from an LCG),
        // never exceed the bound (an upper bound: the CRC and the fixed
        // RTR/IDE/r0 bits keep real frames below it; the most stuffed of
        // these has 17 of the 24).
        let bound = max_stuff_bits(34 + 64);
        let mut most = 0;
        let mut seed = 0x1234_5678u32;
        for id in 0..=0x7FFu16 {
            for variant in 0..4 {
                let mut data = [0u8; 8];
                for (k, d) in data.iter_mut().enumerate() {
                    *d = match variant {
                        0 => 0x00,
                        1 => 0xFF,
                        2 => 0x78 ^ (id as u8) ^ (k as u8),
                        _ => {
                            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                            (seed >> 24) as u8
                        }
                    };
                }
                let (bits, n) = classic_stuffable_bits(id, &data);
                assert_eq!(n, 34 + 64);
                let s = stuff_count(&bits[..n]);
                assert!(s <= bound, "id {id:#x} data {data:?}: {s} > {bound}");
                most = most.max(s);
            }
        }
        assert!(
            most >= bound - 8,
            "most stuffed real frame: {most} of {bound}"
        );
    }

    /// CRC-15 (polynomial 0x4599) over `bits`, as ISO 11898-1 computes it.
    fn crc15(bits: &[bool]) -> u16 {
        let mut crc = 0u16;
        for &b in bits {
            let next = b ^ (crc >> 14 & 1 == 1);
            crc = (crc << 1) & 0x7FFF;
            if next {
                crc ^= 0x4599;
            }
        }
        crc
    }

    /// The stuffable bits (SOF .. CRC) of a classic data frame, 11-bit id,
    /// 8 data bytes: (bits, count).
    fn classic_stuffable_bits(id: u16, data: &[u8; 8]) -> ([bool; 128], usize) {
        let mut bits = [false; 128];
        let mut n = 0;
        let mut push = |v: u32, width: u32, bits: &mut [bool; 128]| {
            for i in (0..width).rev() {
                bits[n] = v >> i & 1 == 1;
                n += 1;
            }
        };
        push(0, 1, &mut bits); // SOF
        push(id as u32, 11, &mut bits);
        push(0, 3, &mut bits); // RTR, IDE, r0
        push(8, 4, &mut bits); // DLC
        for &d in data {
            push(d as u32, 8, &mut bits);
        }
        let crc = crc15(&bits[..83]);
        push(crc as u32, 15, &mut bits);
        (bits, n)
    }

    #[test]
    fn loads_of_the_presets_at_10_khz() {
        let r = Bitrates::default();
        let st = StatusIntervals::DEFAULT;
        // Classic: 6 frames x 135 bits = 810 us per 100 us period, plus one
        // 8-byte status frame (135 bits) per direction every 100 periods:
        // 812.7 us, 812.7 %.
        let c = bus_load(&CanLayout::CLASSIC, r, 10_000.0, st);
        assert_eq!(c.frames_per_period(), 6);
        assert_eq!(c.bits_per_period().worst(), 810);
        assert_eq!(c.bits_per_period().unstuffed(), 666);
        assert_eq!(c.sensor.status_frame_bits.worst(), 135);
        assert!((c.load() - 8.127).abs() < 1e-9, "{}", c.load());
        assert!((c.load_unstuffed() - 6.6822).abs() < 1e-9);
        assert!((c.max_rate_hz(0.8) - 0.8 / 812.7e-6).abs() < 1e-6);
        assert!((c.sensor.load - 2.7135).abs() < 1e-9 && (c.command.load - 5.4135).abs() < 1e-9);
        // FD 1/8 Mbit/s: 58.125 + 68.75 = 126.875 us of messages per
        // period, plus the 8-byte status frames (34 nominal bits, 96 + 17
        // data-phase bits worst: 34 + 14.125 = 48.125 us) every 100
        // periods: 127.8375 us.
        let f = bus_load(&CanLayout::FD, r, 10_000.0, st);
        assert_eq!(f.frames_per_period(), 2);
        let s_us = f.sensor.status_frame_bits.wire_time_s(r) * 1e6;
        assert!((s_us - 48.125).abs() < 1e-9, "{s_us}");
        assert!((f.wire_time_s() - (126.875e-6 + 2.0 * 48.125e-6 / 100.0)).abs() < 1e-12);
        assert!((f.load() - 1.278375).abs() < 1e-9, "{}", f.load());
        // At 5 kHz it is 63.9 %, inside an 80 % budget.
        let f5 = bus_load(&CanLayout::FD, r, 5_000.0, st);
        assert!((f5.load() - 0.6391875).abs() < 1e-9, "{}", f5.load());
        // A status frame every period costs a whole frame per period.
        let every = StatusIntervals {
            sensor_periods: 1,
            command_periods: 1,
        };
        let c1 = bus_load(&CanLayout::CLASSIC, r, 10_000.0, every);
        assert!((c1.load() - 10.80).abs() < 1e-9, "{}", c1.load());
        // Extended ids cost bits.
        let mut ext = CanLayout::CLASSIC;
        ext.sensor_base_id = CanId::Extended(0x100);
        ext.command_base_id = CanId::Extended(0x200);
        assert!(bus_load(&ext, r, 10_000.0, st).load() > c.load());
    }
}
