//! AUTOSAR E2E Profile 1 style protection: CRC-8 SAE J1850 and a 4-bit alive
//! counter. `no_std`, no allocation, no panics on received data.
//!
//! # Protected frame layout
//!
//! ```text
//! byte 0        CRC-8 SAE J1850 over: data id low byte, data id high byte,
//!               then bytes 1.. of the frame (everything after the CRC byte)
//! byte 1 [3:0]  alive counter 0..=14, +1 per message, wrapping 14 -> 0
//! byte 1 [7:4]  free for the user (the CAN layouts put flags there)
//! bytes 2..     payload
//! ```
//!
//! The data id is never sent: it is a secret shared by sender and receiver
//! (derived from the CAN id by default), so a frame that lands on the wrong id
//! or comes from a sender configured for another message fails its CRC
//! ("masquerading"). This is Profile 1's "both bytes" data-id mode with the
//! CRC in byte 0 and the counter in the low nibble of byte 1.
//!
//! # CRC parameters
//!
//! As AUTOSAR's `E2E_P01Protect` computes it: `Crc_CalculateCRC8` (CRC-8
//! SAE J1850: polynomial 0x1D, init 0xFF, final XOR 0xFF, not reflected,
//! check value 0x4B) chained over the data id low byte, the data id high
//! byte and frame bytes 1.., each call with the previous result as start
//! value and `IsFirstCall = FALSE`, the first with start value 0xFF, and the
//! result inverted (`CRC ^ 0xFF`). Because a non-first call undoes the
//! previous final XOR, the chain amounts to one CRC run with initial value
//! 0x00 and no final XOR, which [`frame_crc`] computes directly; a test
//! checks it against the chained form. A Profile 1 checker (CANoe, vsomeip)
//! configured with data id mode "both", CRC at byte 0 and counter in the
//! low nibble of byte 1 accepts these frames.
//!
//! # Receiver statuses
//!
//! [`E2eRx::check`] returns an [`E2eStatus`]; accepted are `Initial` (first
//! frame after start or [`E2eRx::reset`]), `Ok` (counter +1) and `OkSomeLost`
//! (counter advanced by 2..=max delta, only possible with a max delta above
//! 1). Rejected are `WrongCrc`, `Repeated` (same counter as the last accepted
//! frame: a stale or duplicated frame) and `WrongSequence` (counter jumped by
//! more than the max delta, or the reserved value 15). After a
//! `WrongSequence` the receiver resynchronises on the received counter, so
//! the next consecutive frame is accepted again.

/// Polynomial of CRC-8 SAE J1850 (x^8 + x^4 + x^3 + x^2 + 1).
pub const CRC8_SAE_J1850_POLY: u8 = 0x1D;
/// Initial value of CRC-8 SAE J1850.
pub const CRC8_SAE_J1850_INIT: u8 = 0xFF;
/// Final XOR value of CRC-8 SAE J1850.
pub const CRC8_SAE_J1850_XOR_OUT: u8 = 0xFF;
/// CRC of the ASCII string "123456789" (the catalogue check value).
pub const CRC8_SAE_J1850_CHECK: u8 = 0x4B;

/// Largest alive counter value; the counter wraps from this to 0.
pub const MAX_COUNTER: u8 = 14;
/// Number of distinct counter values (0..=14).
const COUNTER_MODULUS: u8 = MAX_COUNTER + 1;
/// Smallest protected frame: CRC byte and counter byte.
pub const MIN_FRAME_LEN: usize = 2;

const fn make_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ CRC8_SAE_J1850_POLY
            } else {
                c << 1
            };
            bit += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

static CRC8_TABLE: [u8; 256] = make_table();

/// Raw CRC register update (no initial value, no final XOR): feeds `data`
/// into the register `crc`. Chain calls, then XOR with
/// [`CRC8_SAE_J1850_XOR_OUT`] once at the end.
#[inline]
pub fn crc8_sae_j1850_update(mut crc: u8, data: &[u8]) -> u8 {
    for &b in data {
        crc = CRC8_TABLE[(crc ^ b) as usize];
    }
    crc
}

/// CRC-8 SAE J1850 of `data` (init 0xFF, final XOR 0xFF).
#[inline]
pub fn crc8_sae_j1850(data: &[u8]) -> u8 {
    crc8_sae_j1850_update(CRC8_SAE_J1850_INIT, data) ^ CRC8_SAE_J1850_XOR_OUT
}

/// The E2E CRC of a protected frame: over the data id (low byte, then high
/// byte) and `frame[1..]`. `frame` must hold at least the CRC byte.
#[inline]
pub fn frame_crc(data_id: u16, frame: &[u8]) -> u8 {
    let id = data_id.to_le_bytes();
    let crc = crc8_sae_j1850_update(E2E_P01_CRC_INIT, &id);
    let body = frame.get(1..).unwrap_or(&[]);
    crc8_sae_j1850_update(crc, body)
}

/// Net initial register of the Profile 1 CRC chain (see the module docs);
/// its net final XOR is 0.
pub const E2E_P01_CRC_INIT: u8 = 0x00;

/// The alive counter of a protected frame (low nibble of byte 1); `None` for
/// a frame shorter than [`MIN_FRAME_LEN`].
#[inline]
pub fn frame_counter(frame: &[u8]) -> Option<u8> {
    frame.get(1).map(|b| b & 0x0F)
}

/// The next alive counter value after `counter` (14 wraps to 0).
#[inline]
pub const fn next_counter(counter: u8) -> u8 {
    if counter >= MAX_COUNTER {
        0
    } else {
        counter + 1
    }
}

/// Protects `frame` in place with `counter`: writes the counter into the low
/// nibble of byte 1 (keeping its high nibble), then the CRC into byte 0.
///
/// # Panics
/// If `frame` is shorter than [`MIN_FRAME_LEN`] or `counter` exceeds
/// [`MAX_COUNTER`]: both are programming errors of the sender.
#[inline]
pub fn protect_with_counter(data_id: u16, counter: u8, frame: &mut [u8]) {
    assert!(
        frame.len() >= MIN_FRAME_LEN,
        "an E2E frame needs at least 2 bytes"
    );
    assert!(counter <= MAX_COUNTER, "E2E alive counter is 0..=14");
    frame[1] = (frame[1] & 0xF0) | counter;
    frame[0] = frame_crc(data_id, frame);
}

/// Sender side: a data id and the alive counter of the next frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eTx {
    data_id: u16,
    counter: u8,
}

impl E2eTx {
    /// A sender for `data_id` whose first frame carries counter 0.
    pub const fn new(data_id: u16) -> Self {
        Self {
            data_id,
            counter: 0,
        }
    }
    /// The data id this sender protects with.
    pub const fn data_id(&self) -> u16 {
        self.data_id
    }
    /// Counter the next protected frame will carry.
    pub const fn counter(&self) -> u8 {
        self.counter
    }
    /// Sets the counter of the next frame (taken modulo 15).
    pub fn set_counter(&mut self, counter: u8) {
        self.counter = counter % COUNTER_MODULUS;
    }
    /// Protects `frame` in place (counter, then CRC) and advances the
    /// counter. Returns the counter written. Panics like
    /// [`protect_with_counter`] for a frame shorter than 2 bytes.
    pub fn protect(&mut self, frame: &mut [u8]) -> u8 {
        let c = self.counter;
        protect_with_counter(self.data_id, c, frame);
        self.counter = next_counter(c);
        c
    }
}

/// Result of checking one received frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum E2eStatus {
    /// Accepted: the first frame since start or reset (no sequence check).
    Initial,
    /// Accepted: the counter advanced by exactly 1.
    Ok,
    /// Accepted: the counter advanced by 2..=max delta (frames were lost).
    OkSomeLost,
    /// Rejected: the CRC does not match (corrupted, wrong data id or too
    /// short to hold a CRC and counter).
    WrongCrc,
    /// Rejected: the counter equals the last accepted one (stale/repeated).
    Repeated,
    /// Rejected: the counter jumped by more than the max delta, or holds the
    /// reserved value 15. The receiver resynchronises on a valid counter.
    WrongSequence,
}

impl E2eStatus {
    /// True for the statuses whose data may be used.
    pub const fn is_accepted(self) -> bool {
        matches!(
            self,
            E2eStatus::Initial | E2eStatus::Ok | E2eStatus::OkSomeLost
        )
    }
}

/// Receiver side: checks CRC and alive counter of each frame of one data id.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eRx {
    data_id: u16,
    max_delta: u8,
    last: Option<u8>,
}

impl E2eRx {
    /// A checker for `data_id` with max delta counter 1 (no frame may be
    /// skipped), waiting for its first frame.
    pub const fn new(data_id: u16) -> Self {
        Self {
            data_id,
            max_delta: 1,
            last: None,
        }
    }
    /// The same checker with another max delta counter: the largest counter
    /// step still accepted (1 = strictly consecutive). Clamped to 1..=14.
    pub const fn with_max_delta(mut self, max_delta: u8) -> Self {
        self.max_delta = if max_delta < 1 {
            1
        } else if max_delta > MAX_COUNTER {
            MAX_COUNTER
        } else {
            max_delta
        };
        self
    }
    /// The data id this checker expects.
    pub const fn data_id(&self) -> u16 {
        self.data_id
    }
    /// The max delta counter in use.
    pub const fn max_delta(&self) -> u8 {
        self.max_delta
    }
    /// The counter of the last accepted frame (or the resync point), if any.
    pub const fn last_counter(&self) -> Option<u8> {
        self.last
    }
    /// Forgets the sequence: the next frame with a good CRC is `Initial`.
    pub fn reset(&mut self) {
        self.last = None;
    }
    /// True if the CRC of `frame` matches (without touching the sequence).
    pub fn crc_ok(&self, frame: &[u8]) -> bool {
        frame.len() >= MIN_FRAME_LEN && frame[0] == frame_crc(self.data_id, frame)
    }
    /// Checks one received frame and updates the sequence state.
    pub fn check(&mut self, frame: &[u8]) -> E2eStatus {
        if !self.crc_ok(frame) {
            return E2eStatus::WrongCrc;
        }
        let counter = frame[1] & 0x0F;
        if counter > MAX_COUNTER {
            // Reserved value: no resync on it.
            return E2eStatus::WrongSequence;
        }
        let Some(last) = self.last else {
            self.last = Some(counter);
            return E2eStatus::Initial;
        };
        let delta = (counter + COUNTER_MODULUS - last) % COUNTER_MODULUS;
        if delta == 0 {
            E2eStatus::Repeated
        } else if delta > self.max_delta {
            self.last = Some(counter);
            E2eStatus::WrongSequence
        } else {
            self.last = Some(counter);
            if delta == 1 {
                E2eStatus::Ok
            } else {
                E2eStatus::OkSomeLost
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-by-bit CRC-8 SAE J1850, written independently of the table.
    fn crc_bitwise(data: &[u8]) -> u8 {
        crc_bitwise_with(0xFF, data) ^ 0xFF
    }

    /// Bit-by-bit CRC register from `init`, no final XOR.
    fn crc_bitwise_with(init: u8, data: &[u8]) -> u8 {
        let mut crc: u8 = init;
        for &byte in data {
            for i in (0..8).rev() {
                let in_bit = (byte >> i) & 1;
                let top = crc >> 7;
                crc <<= 1;
                if top ^ in_bit != 0 {
                    crc ^= 0x1D;
                }
            }
        }
        crc
    }

    /// A tiny deterministic PRNG (xorshift32).
    fn xorshift(state: &mut u32) -> u32 {
        let mut x = *state;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *state = x;
        x
    }

    #[test]
    fn catalogue_check_value() {
        assert_eq!(crc8_sae_j1850(b"123456789"), CRC8_SAE_J1850_CHECK);
        assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
    }

    #[test]
    fn autosar_crc_spec_sae_j1850_vectors() {
        let vectors: [(&[u8], u8); 7] = [
            (&[0x00, 0x00, 0x00, 0x00], 0x59),
            (&[0xF2, 0x01, 0x83], 0x37),
            (&[0x0F, 0xAA, 0x00, 0x55], 0x79),
            (&[0x00, 0xFF, 0x55, 0x11], 0xB8),
            (
                &[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF],
                0xCB,
            ),
            (&[0x92, 0x6B, 0x55], 0x8C),
            (&[0xFF, 0xFF, 0xFF, 0xFF], 0x74),
        ];
        for (data, want) in vectors {
            assert_eq!(crc8_sae_j1850(data), want, "table CRC of {data:02X?}");
            assert_eq!(crc_bitwise(data), want, "bitwise CRC of {data:02X?}");
        }
    }

    #[test]
    fn table_matches_bitwise_on_random_data() {
        let mut s = 0x1234_5678;
        let mut buf = [0u8; 64];
        for _ in 0..2000 {
            let n = (xorshift(&mut s) % 65) as usize;
            for b in buf[..n].iter_mut() {
                *b = xorshift(&mut s) as u8;
            }
            assert_eq!(crc8_sae_j1850(&buf[..n]), crc_bitwise(&buf[..n]));
        }
        assert_eq!(crc8_sae_j1850(&[]), crc_bitwise(&[]));
    }

    #[test]
    fn frame_crc_covers_data_id_low_then_high_and_bytes_after_crc() {
        let frame = [0xAAu8, 0x35, 1, 2, 3, 4, 5, 6];
        let mut seq = [0u8; 9];
        seq[0] = 0x34; // data id 0x1234, low byte first
        seq[1] = 0x12;
        seq[2..].copy_from_slice(&frame[1..]);
        // Profile 1's chain: net initial value 0x00, no final XOR.
        assert_eq!(frame_crc(0x1234, &frame), crc_bitwise_with(0x00, &seq));
        // The CRC byte itself is not covered.
        let mut other = frame;
        other[0] = 0x55;
        assert_eq!(frame_crc(0x1234, &other), frame_crc(0x1234, &frame));
        // The data id is.
        assert_ne!(frame_crc(0x1235, &frame), frame_crc(0x1234, &frame));
        assert_ne!(frame_crc(0x3412, &frame), frame_crc(0x1234, &frame));
    }

    #[test]
    fn counter_wraps_14_to_0_and_keeps_high_nibble() {
        let mut tx = E2eTx::new(0x100);
        let mut f = [0u8, 0xA0, 0, 0];
        let mut seen = [0u8; 32];
        for s in seen.iter_mut() {
            *s = tx.protect(&mut f);
            assert_eq!(f[1] >> 4, 0xA, "high nibble is the user's");
            assert_eq!(f[1] & 0x0F, *s);
        }
        for (i, c) in seen.iter().enumerate() {
            assert_eq!(*c as usize, i % 15);
        }
        assert_eq!(next_counter(14), 0);
        assert_eq!(next_counter(13), 14);
    }

    fn frame_with(data_id: u16, counter: u8, payload: u8) -> [u8; 4] {
        let mut f = [0, 0, payload, 0x5A];
        protect_with_counter(data_id, counter, &mut f);
        f
    }

    #[test]
    fn first_frame_is_accepted_then_consecutive_ones() {
        let mut rx = E2eRx::new(7);
        assert_eq!(rx.check(&frame_with(7, 9, 0)), E2eStatus::Initial);
        for k in 1..40u8 {
            let c = (9 + k) % 15;
            assert_eq!(rx.check(&frame_with(7, c, k)), E2eStatus::Ok, "k={k}");
        }
    }

    #[test]
    fn wrong_crc_and_wrong_data_id_are_rejected_without_touching_the_sequence() {
        let mut rx = E2eRx::new(7);
        assert_eq!(rx.check(&frame_with(7, 0, 0)), E2eStatus::Initial);
        let mut bad = frame_with(7, 1, 0);
        bad[3] ^= 0x01;
        assert_eq!(rx.check(&bad), E2eStatus::WrongCrc);
        assert_eq!(rx.check(&frame_with(8, 1, 0)), E2eStatus::WrongCrc);
        assert_eq!(rx.check(&[0x12]), E2eStatus::WrongCrc);
        assert_eq!(rx.check(&[]), E2eStatus::WrongCrc);
        assert_eq!(rx.check(&frame_with(7, 1, 0)), E2eStatus::Ok);
        // Bad CRCs never start a sequence either.
        let mut fresh = E2eRx::new(7);
        assert_eq!(fresh.check(&bad), E2eStatus::WrongCrc);
        assert_eq!(fresh.last_counter(), None);
    }

    #[test]
    fn repeated_counter_is_rejected() {
        let mut rx = E2eRx::new(7);
        assert_eq!(rx.check(&frame_with(7, 3, 0)), E2eStatus::Initial);
        assert_eq!(rx.check(&frame_with(7, 3, 1)), E2eStatus::Repeated);
        assert_eq!(rx.check(&frame_with(7, 4, 1)), E2eStatus::Ok);
        assert_eq!(rx.check(&frame_with(7, 4, 1)), E2eStatus::Repeated);
    }

    #[test]
    fn skipped_counter_is_rejected_and_resynchronises() {
        let mut rx = E2eRx::new(7);
        assert_eq!(rx.check(&frame_with(7, 13, 0)), E2eStatus::Initial);
        // 13 -> 1 skips 14 and 0 (delta 3).
        assert_eq!(rx.check(&frame_with(7, 1, 0)), E2eStatus::WrongSequence);
        assert_eq!(rx.check(&frame_with(7, 2, 0)), E2eStatus::Ok);
        // Backwards by one is a jump of 14.
        assert_eq!(rx.check(&frame_with(7, 1, 0)), E2eStatus::WrongSequence);
        assert_eq!(rx.check(&frame_with(7, 2, 0)), E2eStatus::Ok);
    }

    #[test]
    fn max_delta_allows_some_lost() {
        let mut rx = E2eRx::new(7).with_max_delta(3);
        assert_eq!(rx.max_delta(), 3);
        assert_eq!(rx.check(&frame_with(7, 14, 0)), E2eStatus::Initial);
        assert_eq!(rx.check(&frame_with(7, 2, 0)), E2eStatus::OkSomeLost); // delta 3
        assert_eq!(rx.check(&frame_with(7, 6, 0)), E2eStatus::WrongSequence); // delta 4
        assert_eq!(rx.check(&frame_with(7, 7, 0)), E2eStatus::Ok);
        assert_eq!(E2eRx::new(1).with_max_delta(0).max_delta(), 1);
        assert_eq!(E2eRx::new(1).with_max_delta(200).max_delta(), 14);
    }

    #[test]
    fn reserved_counter_15_is_rejected_without_resync() {
        let mut rx = E2eRx::new(7);
        let mut f = [0u8, 0x0F, 1, 2];
        f[0] = frame_crc(7, &f);
        assert_eq!(rx.check(&f), E2eStatus::WrongSequence);
        assert_eq!(rx.last_counter(), None);
        assert_eq!(rx.check(&frame_with(7, 5, 0)), E2eStatus::Initial);
        assert_eq!(rx.check(&f), E2eStatus::WrongSequence);
        assert_eq!(rx.check(&frame_with(7, 6, 0)), E2eStatus::Ok);
    }

    #[test]
    fn reset_returns_to_initial() {
        let mut rx = E2eRx::new(7);
        assert_eq!(rx.check(&frame_with(7, 3, 0)), E2eStatus::Initial);
        rx.reset();
        assert_eq!(rx.check(&frame_with(7, 3, 0)), E2eStatus::Initial);
    }

    #[test]
    fn every_single_bit_flip_is_detected() {
        let mut f = [0u8; 8];
        f[2..].copy_from_slice(&[1, 2, 3, 4, 5, 6]);
        protect_with_counter(0x201, 4, &mut f);
        for byte in 0..8 {
            for bit in 0..8 {
                let mut g = f;
                g[byte] ^= 1 << bit;
                assert!(!E2eRx::new(0x201).crc_ok(&g), "flip {byte}.{bit}");
            }
        }
        assert!(E2eRx::new(0x201).crc_ok(&f));
        assert!(E2eStatus::Ok.is_accepted() && !E2eStatus::Repeated.is_accepted());
    }
}

#[cfg(test)]
mod p01_chain {
    use super::*;

    /// AUTOSAR `Crc_CalculateCRC8(data, len, start, is_first_call)`.
    fn crc_calculate_crc8(data: &[u8], start: u8, is_first_call: bool) -> u8 {
        let reg = if is_first_call {
            CRC8_SAE_J1850_INIT
        } else {
            start ^ CRC8_SAE_J1850_XOR_OUT
        };
        crc8_sae_j1850_update(reg, data) ^ CRC8_SAE_J1850_XOR_OUT
    }

    /// `E2E_P01Protect`'s CRC, data id mode "both", CRC at byte 0.
    fn e2e_p01_crc(data_id: u16, frame: &[u8]) -> u8 {
        let mut crc = crc_calculate_crc8(&[data_id as u8], 0xFF, false);
        crc = crc_calculate_crc8(&[(data_id >> 8) as u8], crc, false);
        crc = crc_calculate_crc8(&frame[1..], crc, false);
        crc ^ 0xFF
    }

    #[test]
    fn frame_crc_equals_the_autosar_profile_1_chain() {
        let mut x = 0x1234_5678u32;
        for len in 2..=64usize {
            let mut f = [0u8; 64];
            for b in f.iter_mut().take(len) {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *b = x as u8;
            }
            let id = (x >> 8) as u16;
            assert_eq!(
                frame_crc(id, &f[..len]),
                e2e_p01_crc(id, &f[..len]),
                "len {len}"
            );
        }
    }
}
