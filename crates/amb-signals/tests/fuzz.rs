//! Fuzz and property tests of the wire decoders: the CAN decoder
//! (`can::Decoder<SensorSample>` and `<CurrentCommand>`, every kind of
//! layout) and E2E (`e2e::E2eRx::check`, `frame_crc`, `frame_counter`).
//!
//! Inputs per target: `AMB_FUZZ_CASES` (default small, for `cargo test`;
//! `hil/fuzz` runs a million per target). An input is one frame fed to a
//! decoder (CAN) or one frame checked (E2E). Each test prints one summary
//! line with its counts (`cargo test -- --nocapture` shows it).
//!
//! Properties of the CAN decoder beyond "no panic":
//! (a) every frame fed is counted in exactly one [`DecoderStats`] category
//!     (accepted, rejected for CRC / repeated / sequence / length, foreign),
//!     the one its [`Decoded`] result names, and foreign / length / CRC
//!     verdicts are exactly those of the layout's rules (checked against an
//!     independent bit-by-bit CRC);
//! (b) a valid frame with one bit flipped is never accepted (`Crc`); nor is
//!     one whose id has one bit flipped (`Crc` or `Foreign`);
//! (c) every message returned is byte-identical to one that was encoded;
//! (d) after any disturbance, the second clean message in a row decodes
//!     exactly (the first may be lost to the sequence check).
//!
//! (c) holds for what E2E can tell apart. The generator keeps to that:
//! garbage frames never carry a valid CRC for the slot they land on (a
//! random frame passes CRC-8 with probability 1/256: the residual error rate
//! of E2E, not a decoder property); replayed frames are at most
//! `13 - max_delta_counter` (and 5) messages old (older ones carry a counter
//! that is indistinguishable from a newer one: the 4-bit counter wraps every
//! 15 messages); and at most [`MAX_MUTATED_RUN`] disturbed messages come in
//! a row, so two frames 15 messages apart, which carry the same counter,
//! never meet in one half-assembled classic group.
#[path = "fuzzkit/mod.rs"]
mod fuzzkit;

use std::collections::{HashSet, VecDeque};
use std::fmt::Debug;
use std::hash::Hash;

use amb_signals::can::{
    CanId, CanLayout, CanMessage, DataIds, Decoded, Decoder, DecoderStats, Encoder, MessageKind,
    Rejection, WireFrame, COMMAND_FLAGS_ON_WIRE, FD_MAX_LEN, SAMPLE_FLAGS_ON_WIRE,
};
use amb_signals::e2e::{self, E2eRx, E2eStatus, E2eTx};
use amb_signals::{CurrentCommand, SensorSample, AXES, COILS};
use fuzzkit::{cases, run_cases, seed, Rng, Tally};

// ------------------------------------------------------------ references

/// AUTOSAR `Crc_CalculateCRC8` (SAE J1850, bit by bit): start value and
/// first-call flag as in the AUTOSAR API.
fn autosar_crc8(data: &[u8], start: u8, first_call: bool) -> u8 {
    let mut c: u8 = if first_call { 0xFF } else { start ^ 0xFF };
    for &b in data {
        c ^= b;
        for _ in 0..8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ 0x1D
            } else {
                c << 1
            };
        }
    }
    c ^ 0xFF
}

/// The E2E Profile 1 CRC as `E2E_P01Protect` chains it (see the e2e module
/// docs): data id low byte, high byte, frame bytes 1.., result inverted.
fn ref_frame_crc(data_id: u16, frame: &[u8]) -> u8 {
    let [lo, hi] = data_id.to_le_bytes();
    let c = autosar_crc8(&[lo], 0xFF, false);
    let c = autosar_crc8(&[hi], c, false);
    let c = autosar_crc8(frame.get(1..).unwrap_or(&[]), c, false);
    c ^ 0xFF
}

/// The receiver as the e2e module docs describe it.
#[derive(Clone, Debug)]
struct RefRx {
    data_id: u16,
    max_delta: u8,
    last: Option<u8>,
}

impl RefRx {
    fn check(&mut self, f: &[u8]) -> E2eStatus {
        if f.len() < 2 || ref_frame_crc(self.data_id, f) != f[0] {
            return E2eStatus::WrongCrc;
        }
        let c = f[1] & 0x0F;
        if c == 15 {
            return E2eStatus::WrongSequence;
        }
        let Some(last) = self.last else {
            self.last = Some(c);
            return E2eStatus::Initial;
        };
        let delta = (c + 15 - last) % 15;
        if delta == 0 {
            return E2eStatus::Repeated;
        }
        self.last = Some(c);
        if delta > self.max_delta {
            E2eStatus::WrongSequence
        } else if delta == 1 {
            E2eStatus::Ok
        } else {
            E2eStatus::OkSomeLost
        }
    }
}

/// A message type under test, with what the test needs beyond the codec.
trait Msg: CanMessage + PartialEq + Eq + Hash + Debug {
    fn random(rng: &mut Rng, tick: u32) -> Self;
    /// The message one FD frame carries, read from its bytes as the layout
    /// docs say (16-bit fields little-endian, or big-endian with `be`);
    /// the tick's upper 16 bits from `tick`.
    fn from_fd_payload(p: &[u8], tick: u32, be: bool) -> Self;
}

/// The 16-bit field at bytes `i`, `i + 1`: Intel (`@1`) or Motorola (`@0`).
fn u16_at(p: &[u8], i: usize, be: bool) -> u16 {
    if be {
        u16::from_be_bytes([p[i], p[i + 1]])
    } else {
        u16::from_le_bytes([p[i], p[i + 1]])
    }
}

fn tick_with_low(tick: u32, p: &[u8], be: bool) -> u32 {
    (tick & 0xFFFF_0000) | u16_at(p, 2, be) as u32
}

/// `Msg` for a message type with a tick field, `flags` and one array of
/// 16-bit counts: random counts and flags (in that order), or the FD
/// payload's counts from byte 4 on and its flags from the high nibble of
/// byte 1.
macro_rules! impl_msg {
    ($ty:ident { $tick:ident, $counts:ident: [$el:ty; $n:expr] }, $on_wire:expr) => {
        impl Msg for $ty {
            fn random(rng: &mut Rng, tick: u32) -> Self {
                let mut $counts = [0; $n];
                for c in $counts.iter_mut() {
                    *c = rng.u16() as $el;
                }
                $ty {
                    $tick: tick,
                    flags: rng.u16() & $on_wire,
                    $counts,
                }
            }
            fn from_fd_payload(p: &[u8], tick: u32, be: bool) -> Self {
                let mut $counts = [0; $n];
                for (i, c) in $counts.iter_mut().enumerate() {
                    *c = u16_at(p, 4 + 2 * i, be) as $el;
                }
                $ty {
                    $tick: tick_with_low(tick, p, be),
                    flags: (p[1] >> 4) as u16 & $on_wire,
                    $counts,
                }
            }
        }
    };
}

impl_msg!(
    SensorSample {
        tick,
        adc_counts: [i16; AXES]
    },
    SAMPLE_FLAGS_ON_WIRE
);
impl_msg!(
    CurrentCommand {
        answers_tick,
        coil_counts: [u16; COILS]
    },
    COMMAND_FLAGS_ON_WIRE
);

/// Every kind of layout: both presets, max delta counters above 1,
/// extended ids (explicit and derived data ids), ids at the top of the
/// 11-bit range and at 0, FD without bit rate switch, big-endian fields.
fn layouts() -> Vec<(&'static str, CanLayout)> {
    let c = CanLayout::preset(false);
    let f = CanLayout::preset(true);
    let all = vec![
        ("classic", c),
        ("fd", f),
        (
            "classic-delta2",
            CanLayout {
                max_delta_counter: 2,
                ..c
            },
        ),
        (
            "fd-delta5",
            CanLayout {
                max_delta_counter: 5,
                ..f
            },
        ),
        (
            "classic-delta14",
            CanLayout {
                max_delta_counter: 14,
                ..c
            },
        ),
        (
            "classic-ext",
            CanLayout {
                sensor_base_id: CanId::Extended(0x18FF_0000),
                command_base_id: CanId::Extended(0x18FF_0100),
                data_ids: DataIds::Explicit {
                    sensor_base: 0x5000,
                    command_base: 0x6000,
                },
                max_delta_counter: 3,
                ..c
            },
        ),
        (
            "fd-ext",
            CanLayout {
                // Each direction: its frame and its status frame.
                sensor_base_id: CanId::Extended(0x1FFF_FFFC),
                command_base_id: CanId::Extended(0x1FFF_FFFE),
                max_delta_counter: 14,
                ..f
            },
        ),
        (
            "classic-top",
            CanLayout {
                sensor_base_id: CanId::Standard(0x7F6),
                command_base_id: CanId::Standard(0x7FB),
                ..c
            },
        ),
        (
            "fd-zero-nobrs",
            CanLayout {
                sensor_base_id: CanId::Standard(0),
                command_base_id: CanId::Standard(2),
                fd_brs: false,
                ..f
            },
        ),
        (
            "classic-be",
            CanLayout {
                big_endian: true,
                ..c
            },
        ),
        (
            // The shape of configs/boards/amb-ref-fd.toml: big-endian,
            // 29-bit ids, explicit data ids, max delta 2.
            "fd-ext-be",
            CanLayout {
                sensor_base_id: CanId::Extended(0x0CF1_0100),
                command_base_id: CanId::Extended(0x0CF1_0200),
                data_ids: DataIds::Explicit {
                    sensor_base: 0x5100,
                    command_base: 0x5200,
                },
                max_delta_counter: 2,
                big_endian: true,
                ..f
            },
        ),
    ];
    for (name, l) in &all {
        assert_eq!(l.validate(), Ok(()), "layout {name}");
    }
    all
}

/// Which frame of `kind` `id` is, by the layout's rules (base id, frame
/// count, id kind).
fn slot_of(l: &CanLayout, kind: MessageKind, id: CanId) -> Option<usize> {
    let base = l.base_id(kind);
    let n = l.frames(kind) as u64;
    let (b, r) = (base.raw() as u64, id.raw() as u64);
    (base.is_extended() == id.is_extended() && r >= b && r < b + n).then(|| (r - b) as usize)
}

fn outcome<M>(r: &Decoded<M>) -> &'static str {
    match r {
        Decoded::Message(_) => "message",
        Decoded::Pending => "pending",
        Decoded::Dropped => "dropped",
        Decoded::Rejected(Rejection::Crc) => "rejected_crc",
        Decoded::Rejected(Rejection::Repeated) => "rejected_repeated",
        Decoded::Rejected(Rejection::Sequence) => "rejected_sequence",
        Decoded::Rejected(Rejection::Length) => "rejected_length",
        Decoded::Foreign => "foreign",
    }
}

fn categories(s: &DecoderStats) -> [u64; 6] {
    [
        s.frames_accepted,
        s.rejected_crc,
        s.rejected_repeated,
        s.rejected_sequence,
        s.rejected_length,
        s.foreign_ignored,
    ]
}

/// Feeds `f` and checks properties (a): one category, the right one.
fn feed_checked<M: Msg>(
    dec: &mut Decoder<M>,
    f: &WireFrame,
    ctx: &dyn Fn() -> String,
) -> Decoded<M> {
    let l = *dec.layout();
    let before = dec.stats();
    let r = dec.feed(f.id, f.payload(), f.fd);
    let after = dec.stats();
    let (b, a) = (categories(&before), categories(&after));
    let delta: Vec<u64> = a.iter().zip(&b).map(|(a, b)| a - b).collect();
    let want = match r {
        Decoded::Message(_) | Decoded::Pending | Decoded::Dropped => 0,
        Decoded::Rejected(Rejection::Crc) => 1,
        Decoded::Rejected(Rejection::Repeated) => 2,
        Decoded::Rejected(Rejection::Sequence) => 3,
        Decoded::Rejected(Rejection::Length) => 4,
        Decoded::Foreign => 5,
    };
    assert!(
        delta.iter().sum::<u64>() == 1 && delta[want] == 1,
        "(a) a frame must be counted once, as {}: {r:?}, stats {before:?} -> {after:?}; {}",
        outcome(&r),
        ctx()
    );
    assert_eq!(
        after.messages - before.messages,
        matches!(r, Decoded::Message(_)) as u64,
        "(a) messages counter; {}",
        ctx()
    );
    assert!(
        after.groups_discarded - before.groups_discarded <= 1,
        "one frame discarded two groups; {}",
        ctx()
    );
    let kind = M::KIND;
    match slot_of(&l, kind, f.id) {
        None => assert!(
            matches!(r, Decoded::Foreign),
            "not this direction's id, but {r:?}; {}",
            ctx()
        ),
        Some(k) => {
            let p = f.payload();
            let want = if f.fd != l.fd || p.len() != l.frame_len(kind) {
                Some(Rejection::Length)
            } else if ref_frame_crc(l.data_id(kind, k), p) != p[0] {
                Some(Rejection::Crc)
            } else if p[1] & 0x0F == 15 {
                Some(Rejection::Sequence)
            } else {
                None
            };
            match want {
                Some(w) => assert_eq!(r, Decoded::Rejected(w), "{}", ctx()),
                None => assert!(
                    !matches!(
                        r,
                        Decoded::Foreign | Decoded::Rejected(Rejection::Length | Rejection::Crc)
                    ),
                    "a valid frame of slot {k} gave {r:?}; {}",
                    ctx()
                ),
            }
        }
    }
    r
}

/// (a) over a whole stream: the categories add up to the frames fed.
fn assert_totals(s: &DecoderStats, fed: u64, ctx: &str) {
    assert_eq!(
        categories(s).iter().sum::<u64>(),
        fed,
        "(a) stats {s:?} do not add up to the {fed} frames fed; {ctx}"
    );
}

// --------------------------------------------------------- random frames

fn random_id(rng: &mut Rng, l: &CanLayout) -> CanId {
    let kind = *rng.pick(&[MessageKind::Sensor, MessageKind::Command]);
    let own = l.frame_id(kind, rng.below(l.frames(kind)));
    match rng.below(8) {
        0..=3 => own,
        4 => {
            // Just outside the owned range, same kind.
            let base = l.base_id(kind).raw();
            let raw = if rng.chance(1, 2) {
                base.wrapping_add((l.frames(kind) + rng.below(3)) as u32)
            } else {
                base.wrapping_sub(1 + rng.below(3) as u32)
            } & own.max_raw();
            match own {
                CanId::Standard(_) => CanId::Standard(raw as u16),
                CanId::Extended(_) => CanId::Extended(raw),
            }
        }
        5 => match own {
            // The same number as the other kind of id.
            CanId::Standard(x) => CanId::Extended(x as u32),
            CanId::Extended(x) => CanId::Standard((x & 0x7FF) as u16),
        },
        6 => CanId::Standard(rng.u16() & 0x7FF),
        _ => CanId::Extended(rng.u32() & 0x1FFF_FFFF),
    }
}

/// A random frame: ids in and around the layout's, lengths 0..=64 (mostly
/// the right one), either frame kind; for an owned id and a long enough
/// frame, often a valid CRC with a counter that is the next one, a random
/// one or the reserved 15, so the sequence and group logic is reached.
fn random_frame(rng: &mut Rng, l: &CanLayout, next: &mut [[u8; 4]; 2]) -> WireFrame {
    let id = random_id(rng, l);
    let fd = if rng.chance(4, 5) { l.fd } else { !l.fd };
    let owner = [MessageKind::Sensor, MessageKind::Command]
        .into_iter()
        .enumerate()
        .find_map(|(i, k)| slot_of(l, k, id).map(|s| (i, k, s)));
    let nominal = owner.map_or(if l.fd { 16 } else { 8 }, |(_, k, _)| l.frame_len(k));
    let len = match rng.below(10) {
        0..=4 => nominal,
        5 | 6 => (nominal + rng.below(5)).saturating_sub(2).min(FD_MAX_LEN),
        7 => 0,
        _ => rng.range(0, FD_MAX_LEN),
    };
    let mut data = [0u8; FD_MAX_LEN];
    rng.fill(&mut data[..len]);
    if let Some((i, k, s)) = owner {
        if len >= 2 && rng.chance(3, 5) {
            let c = match rng.below(8) {
                0..=3 => {
                    let c = next[i][s];
                    next[i][s] = e2e::next_counter(c);
                    c
                }
                4 => 15,
                5 => next[i][s].wrapping_sub(1) % 15,
                _ => rng.below(15) as u8,
            };
            data[1] = (data[1] & 0xF0) | c;
            data[0] = ref_frame_crc(l.data_id(k, s), &data[..len]);
        }
    }
    WireFrame {
        id,
        fd,
        brs: fd && rng.chance(1, 2),
        len: len as u8,
        data,
    }
}

/// Checks an FD message against the bytes of the frame that completed it.
fn check_fd_message<M: Msg>(r: &Decoded<M>, f: &WireFrame, be: bool, ctx: &dyn Fn() -> String) {
    if let Decoded::Message(m) = r {
        assert_eq!(
            *m,
            M::from_fd_payload(f.payload(), m.tick(), be),
            "FD message differs from its frame's bytes; {}",
            ctx()
        );
    }
}

#[test]
fn can_random_frames() {
    let target = "can_random_frames";
    let seed = seed(target);
    let layouts = layouts();
    let n = cases();
    run_cases(target, |mut rng, stream, tally| {
        let (lname, l) = *rng.pick(&layouts);
        let mut ds = Decoder::<SensorSample>::new(&l).unwrap();
        let mut dc = Decoder::<CurrentCommand>::new(&l).unwrap();
        let mut next = [[0u8; 4]; 2];
        let len = (rng.range(1, 3000) as u64).min(n - tally.inputs());
        for i in 0..len {
            let f = random_frame(&mut rng, &l, &mut next);
            let ctx = || {
                format!(
                    "{target} stream {stream} (seed {seed:#x}), layout {lname}, frame {i}: {f:?}"
                )
            };
            let rs = feed_checked(&mut ds, &f, &ctx);
            let rc = feed_checked(&mut dc, &f, &ctx);
            assert!(
                matches!(rs, Decoded::Foreign) || matches!(rc, Decoded::Foreign),
                "a frame owned by both directions; {}",
                ctx()
            );
            if l.fd {
                check_fd_message(&rs, &f, l.big_endian, &ctx);
                check_fd_message(&rc, &f, l.big_endian, &ctx);
            }
            tally.input();
            tally.add(match (&rs, &rc) {
                (Decoded::Foreign, r) => outcome(r),
                (r, _) => outcome(r),
            });
            if rng.chance(1, 500) {
                ds.reset();
                dc.reset();
                tally.add("decoder_reset");
            }
        }
        let ctx = format!("{target} stream {stream}, layout {lname}");
        assert_totals(&ds.stats(), len, &ctx);
        assert_totals(&dc.stats(), len, &ctx);
    })
    .report();
}

// ------------------------------------------------------ mutated streams

/// Most disturbed messages in a row before a clean one (see the module
/// docs: must stay below 14 - the replay window).
const MAX_MUTATED_RUN: usize = 8;

/// How old (in messages) a replayed frame may be for (c) to be decidable.
fn replay_window(l: &CanLayout) -> usize {
    13usize.saturating_sub(l.max_delta_counter as usize).min(5)
}

const STREAM_MUTATIONS: &[&str] = &[
    "lost_frame",
    "lost_messages",
    "bit_flip",
    "corrupt",
    "bad_length",
    "wrong_kind",
    "remote_frame",
    "replay",
    "duplicate",
    "reorder",
    "interleave",
    "garbage_burst",
    "foreign_frames",
    "decoder_reset",
];
const STREAM_WEIGHTS: &[usize] = &[8, 5, 10, 6, 5, 3, 3, 8, 5, 5, 5, 8, 4, 1];

/// One stream under test: the decoder, what was encoded, the counts.
struct Stream<'t, M: Msg> {
    dec: Decoder<M>,
    encoded: HashSet<M>,
    fed: u64,
    tally: &'t mut Tally,
    ctx: String,
    group: usize,
}

impl<M: Msg> Stream<'_, M> {
    fn feed(&mut self, f: &WireFrame) -> Decoded<M> {
        let (ctx, g) = (&self.ctx, self.group);
        let where_ = || format!("{ctx}, message {g}: {f:?}");
        let r = feed_checked(&mut self.dec, f, &where_);
        if let Decoded::Message(m) = &r {
            assert!(
                self.encoded.contains(m),
                "(c) decoded a message that was never encoded: {m:?}; {}",
                where_()
            );
        }
        self.fed += 1;
        self.tally.input();
        self.tally.add(outcome(&r));
        r
    }
    fn feed_all(&mut self, frames: &[WireFrame]) -> Vec<Decoded<M>> {
        frames.iter().map(|f| self.feed(f)).collect()
    }
}

fn shuffle<T>(rng: &mut Rng, v: &mut [T]) {
    for i in (1..v.len()).rev() {
        v.swap(i, rng.below(i + 1));
    }
}

/// Makes `f` invalid for decoder kind `kind` if it is a valid frame of one
/// of its slots (one flipped bit: always caught, property (b)).
fn spoil(rng: &mut Rng, l: &CanLayout, kind: MessageKind, f: &mut WireFrame) {
    if let Some(k) = slot_of(l, kind, f.id) {
        let p = f.payload();
        if f.fd == l.fd
            && p.len() == l.frame_len(kind)
            && ref_frame_crc(l.data_id(kind, k), p) == p[0]
        {
            let bit = rng.below(p.len() * 8);
            f.data[bit / 8] ^= 1 << (bit % 8);
        }
    }
}

fn mutated_streams<M: Msg, O: Msg>(target: &str) {
    let seed = seed(target);
    let layouts = layouts();
    run_cases(target, |mut rng, stream_no, tally| {
        let (lname, l) = *rng.pick(&layouts);
        let w = replay_window(&l);
        let mut enc = Encoder::<M>::new(&l).unwrap();
        enc.set_counter(rng.below(15) as u8);
        let mut other = Encoder::<O>::new(&l).unwrap();
        let mut tick: u32 = match rng.below(4) {
            0 => 0,
            1 => 65_500 + rng.below(30) as u32,
            2 => u32::MAX - rng.below(40) as u32,
            _ => rng.u32(),
        };
        let mut dec = Decoder::<M>::new(&l).unwrap();
        dec.set_tick_reference(tick.wrapping_sub(1));
        let mut s = Stream {
            dec,
            encoded: HashSet::new(),
            fed: 0,
            tally: &mut *tally,
            ctx: format!("{target} stream {stream_no} (seed {seed:#x}), layout {lname}"),
            group: 0,
        };
        let groups = rng.range(20, 600);
        let mut history: VecDeque<Vec<WireFrame>> = VecDeque::new();
        let (mut mutated_run, mut clean_run) = (0usize, 0usize);
        let mut encode = |rng: &mut Rng, s: &mut Stream<M>, history: &mut VecDeque<_>| {
            tick = tick.wrapping_add(rng.range(1, 3) as u32);
            let m = M::random(rng, tick);
            let frames = enc.encode(&m).as_slice().to_vec();
            s.encoded.insert(m);
            s.group += 1;
            history.push_back(frames.clone());
            if history.len() > w + 1 {
                history.pop_front();
            }
            (m, frames)
        };
        let spoil_kind = M::KIND;
        while s.group < groups {
            let (msg, frames) = encode(&mut rng, &mut s, &mut history);
            if mutated_run >= MAX_MUTATED_RUN || rng.chance(1, 2) {
                mutated_run = 0;
                clean_run += 1;
                let r = s.feed_all(&frames);
                if clean_run >= 2 {
                    assert_eq!(
                        r.last(),
                        Some(&Decoded::Message(msg)),
                        "(d) the second clean message in a row must decode exactly; {}, message {}",
                        s.ctx,
                        s.group
                    );
                }
                continue;
            }
            clean_run = 0;
            mutated_run += 1;
            let k = rng.below(frames.len());
            let mut name = STREAM_MUTATIONS[rng.weighted(STREAM_WEIGHTS)];
            if name == "replay" && (w == 0 || history.len() < 2) {
                name = "duplicate";
            }
            s.tally.add(&format!("mut_{name}"));
            let ctx = format!("{}, message {}, {name}", s.ctx, s.group);
            match name {
                "lost_frame" => {
                    let mut f = frames.clone();
                    f.remove(k);
                    s.feed_all(&f);
                }
                "lost_messages" => {
                    for _ in 0..rng.below(3) {
                        if mutated_run < MAX_MUTATED_RUN && s.group < groups {
                            encode(&mut rng, &mut s, &mut history);
                            mutated_run += 1;
                        }
                    }
                }
                "bit_flip" | "corrupt" | "bad_length" | "wrong_kind" => {
                    let mut f = frames[k];
                    let len = f.len as usize;
                    let want = match name {
                        "bit_flip" => {
                            let bit = rng.below(len * 8);
                            f.data[bit / 8] ^= 1 << (bit % 8);
                            Some(Rejection::Crc)
                        }
                        "corrupt" => {
                            for _ in 0..rng.range(2, 8) {
                                f.data[rng.below(len)] = rng.u8();
                            }
                            if f.payload() == frames[k].payload() {
                                None
                            } else {
                                spoil(&mut rng, &l, spoil_kind, &mut f);
                                Some(Rejection::Crc)
                            }
                        }
                        "bad_length" => {
                            let mut nl = rng.range(0, FD_MAX_LEN);
                            if nl == len {
                                nl = if len == FD_MAX_LEN { 0 } else { len + 1 };
                            }
                            if nl > len {
                                rng.fill(&mut f.data[len..nl]);
                            }
                            f.len = nl as u8;
                            Some(Rejection::Length)
                        }
                        _ => {
                            f.fd = !f.fd;
                            f.brs = f.fd;
                            Some(Rejection::Length)
                        }
                    };
                    for (j, g) in frames.iter().enumerate() {
                        if j == k {
                            let r = s.feed(&f);
                            if let Some(w) = want {
                                assert_eq!(r, Decoded::Rejected(w), "(b) {ctx}: {f:?}");
                            }
                        } else {
                            s.feed(g);
                        }
                    }
                }
                "remote_frame" => {
                    let mut f = frames[k];
                    f.len = 0;
                    let at = rng.below(frames.len() + 1);
                    s.feed_all(&frames[..at]);
                    assert_eq!(s.feed(&f), Decoded::Rejected(Rejection::Length), "{ctx}");
                    s.feed_all(&frames[at..]);
                }
                "replay" => {
                    // history holds this message last; d messages back.
                    let d = rng.range(1, (history.len() - 1).min(w));
                    let old = &history[history.len() - 1 - d];
                    let f = *rng.pick(old);
                    let at = rng.below(frames.len() + 1);
                    s.feed_all(&frames[..at]);
                    s.feed(&f);
                    s.feed_all(&frames[at..]);
                }
                "duplicate" => {
                    s.feed_all(&frames[..=k]);
                    assert_eq!(
                        s.feed(&frames[k]),
                        Decoded::Rejected(Rejection::Repeated),
                        "{ctx}"
                    );
                    s.feed_all(&frames[k + 1..]);
                }
                "reorder" => {
                    let mut f = frames.clone();
                    shuffle(&mut rng, &mut f);
                    s.feed_all(&f);
                }
                "interleave" => {
                    let mut f = frames.clone();
                    if s.group < groups {
                        let (_, next) = encode(&mut rng, &mut s, &mut history);
                        mutated_run += 1;
                        f.extend(next);
                    }
                    shuffle(&mut rng, &mut f);
                    s.feed_all(&f);
                }
                "garbage_burst" => {
                    let mut next = [[rng.u8() % 15; 4]; 2];
                    let burst: Vec<WireFrame> = (0..rng.range(1, 20))
                        .map(|_| {
                            let mut g = random_frame(&mut rng, &l, &mut next);
                            spoil(&mut rng, &l, spoil_kind, &mut g);
                            g
                        })
                        .collect();
                    let at = rng.below(frames.len() + 1);
                    s.feed_all(&frames[..at]);
                    s.feed_all(&burst);
                    s.feed_all(&frames[at..]);
                }
                "foreign_frames" => {
                    // The other direction's frames, interleaved.
                    let o = other.encode(&O::random(&mut rng, msg.tick()));
                    let mut f: Vec<(bool, WireFrame)> =
                        frames.iter().map(|g| (false, *g)).collect();
                    for g in o.as_slice() {
                        let at = rng.below(f.len() + 1);
                        f.insert(at, (true, *g));
                    }
                    for (foreign, g) in &f {
                        let r = s.feed(g);
                        if *foreign {
                            assert_eq!(r, Decoded::Foreign, "{ctx}: {g:?}");
                        }
                    }
                }
                "decoder_reset" => {
                    s.dec.reset();
                    s.dec.set_tick_reference(msg.tick().wrapping_sub(1));
                    s.feed_all(&frames);
                }
                _ => unreachable!("{name}"),
            }
        }
        assert_totals(&s.dec.stats(), s.fed, &s.ctx);
    })
    .report();
}

#[test]
fn can_sensor_streams() {
    mutated_streams::<SensorSample, CurrentCommand>("can_sensor_streams");
}

#[test]
fn can_command_streams() {
    mutated_streams::<CurrentCommand, SensorSample>("can_command_streams");
}

// ------------------------------------------------ exhaustive bit flips

/// (b) exhaustively: every single-bit flip of every frame of a message
/// (payload and id bits), fed to the decoder in the state it had before
/// the frame, is rejected, never accepted.
fn bit_flips<M: Msg>(rng: &mut Rng, l: &CanLayout, lname: &str, tally: &mut Tally) {
    let mut enc = Encoder::<M>::new(l).unwrap();
    enc.set_counter(rng.below(15) as u8);
    let mut dec = Decoder::<M>::new(l).unwrap();
    let mut tick = rng.u32();
    dec.set_tick_reference(tick.wrapping_sub(1));
    for _ in 0..rng.below(3) {
        tick = tick.wrapping_add(1);
        for f in enc.encode(&M::random(rng, tick)).as_slice() {
            dec.feed_frame(f);
        }
    }
    tick = tick.wrapping_add(1);
    let g = enc.encode(&M::random(rng, tick));
    for (k, f) in g.as_slice().iter().enumerate() {
        let ctx = || format!("{lname} frame {k}: {f:?}");
        for bit in 0..f.len as usize * 8 {
            let mut b = *f;
            b.data[bit / 8] ^= 1 << (bit % 8);
            let r = feed_checked(&mut dec.clone(), &b, &ctx);
            assert_eq!(
                r,
                Decoded::Rejected(Rejection::Crc),
                "(b) payload bit {bit} flipped; {}",
                ctx()
            );
            tally.input();
            tally.add("payload_bit_rejected");
        }
        let id_bits = if f.id.is_extended() { 29 } else { 11 };
        for bit in 0..id_bits {
            let mut b = *f;
            b.id = match f.id {
                CanId::Standard(x) => CanId::Standard(x ^ (1 << bit)),
                CanId::Extended(x) => CanId::Extended(x ^ (1 << bit)),
            };
            let r = feed_checked(&mut dec.clone(), &b, &ctx);
            assert!(
                matches!(r, Decoded::Foreign | Decoded::Rejected(Rejection::Crc)),
                "(b) id bit {bit} flipped: {r:?}; {}",
                ctx()
            );
            tally.input();
            tally.add(if r == Decoded::Foreign {
                "id_bit_foreign"
            } else {
                "id_bit_rejected"
            });
        }
        dec.feed_frame(f);
    }
}

#[test]
fn can_bit_flips() {
    let target = "can_bit_flips";
    let layouts = layouts();
    run_cases(target, |mut rng, _, tally| {
        let (lname, l) = *rng.pick(&layouts);
        if rng.chance(1, 2) {
            bit_flips::<SensorSample>(&mut rng, &l, lname, tally);
        } else {
            bit_flips::<CurrentCommand>(&mut rng, &l, lname, tally);
        }
    })
    .report();
}

// ------------------------------------------------------------------- E2E

fn status_name(s: E2eStatus) -> &'static str {
    match s {
        E2eStatus::Initial => "initial",
        E2eStatus::Ok => "ok",
        E2eStatus::OkSomeLost => "ok_some_lost",
        E2eStatus::WrongCrc => "wrong_crc",
        E2eStatus::Repeated => "repeated",
        E2eStatus::WrongSequence => "wrong_sequence",
    }
}

/// `E2eRx::check` against the reference receiver, on random frames:
/// random bytes of any length 0..=64, frames protected by an `E2eTx` whose
/// frames are lost, repeated or reordered, frames protected with a random
/// counter (15 included) and frames protected for another data id. Also
/// `frame_crc`, `frame_counter`, `crc_ok` and `E2eTx::protect` against the
/// docs on every frame.
#[test]
fn e2e_random_frames() {
    let target = "e2e_random_frames";
    let seed = seed(target);
    assert_eq!(
        e2e::crc8_sae_j1850(b"123456789"),
        e2e::CRC8_SAE_J1850_CHECK,
        "catalogue check value"
    );
    run_cases(target, |mut rng, stream, tally| {
        let data_id = match rng.below(4) {
            0 => 0,
            1 => 0xFFFF,
            _ => rng.u16(),
        };
        let raw_delta = rng.range(0, 20) as u8;
        let mut rx = E2eRx::new(data_id).with_max_delta(raw_delta);
        let mut model = RefRx {
            data_id,
            max_delta: raw_delta.clamp(1, e2e::MAX_COUNTER),
            last: None,
        };
        assert_eq!((rx.data_id(), rx.max_delta()), (data_id, model.max_delta));
        let mut tx = E2eTx::new(data_id);
        tx.set_counter(rng.u8());
        assert!(tx.counter() <= e2e::MAX_COUNTER);
        let len_main = rng.range(2, FD_MAX_LEN);
        let mut recent: Vec<Vec<u8>> = Vec::new();
        for i in 0..rng.range(1, 2000) {
            let mut f = vec![0u8; len_main];
            rng.fill(&mut f);
            match rng.below(10) {
                0..=2 => {
                    let len = rng.range(0, FD_MAX_LEN);
                    f.resize(len, 0);
                    rng.fill(&mut f);
                }
                3..=6 => {
                    let hi = f[1] & 0xF0;
                    let want = tx.counter();
                    let c = tx.protect(&mut f);
                    assert_eq!(c, want);
                    assert_eq!(f[1], hi | c, "protect keeps the high nibble");
                    assert_eq!(f[0], ref_frame_crc(data_id, &f), "protect writes the CRC");
                    match rng.below(6) {
                        0 => tx.set_counter(tx.counter().wrapping_add(rng.range(1, 3) as u8)),
                        1 if !recent.is_empty() => f = rng.pick(&recent).clone(),
                        _ => {}
                    }
                }
                7 | 8 => {
                    let c = rng.below(16) as u8;
                    f[1] = (f[1] & 0xF0) | c;
                    f[0] = ref_frame_crc(data_id, &f);
                }
                _ => {
                    let other = data_id ^ (1 + rng.below(0xFFFF) as u16);
                    e2e::protect_with_counter(other, rng.below(15) as u8, &mut f);
                }
            }
            let want_crc = f.len() >= 2 && ref_frame_crc(data_id, &f) == f[0];
            assert_eq!(rx.crc_ok(&f), want_crc, "crc_ok of {f:02x?}");
            assert_eq!(e2e::frame_crc(data_id, &f), ref_frame_crc(data_id, &f));
            assert_eq!(e2e::frame_counter(&f), f.get(1).map(|b| b & 0x0F));
            let got = rx.check(&f);
            let want = model.check(&f);
            assert_eq!(
                (got, rx.last_counter()),
                (want, model.last),
                "{target} stream {stream} (seed {seed:#x}) frame {i}: {f:02x?}"
            );
            assert_eq!(
                got.is_accepted(),
                matches!(
                    want,
                    E2eStatus::Initial | E2eStatus::Ok | E2eStatus::OkSomeLost
                )
            );
            tally.input();
            tally.add(status_name(got));
            if recent.len() < 8 {
                recent.push(f);
            } else {
                let j = rng.below(8);
                recent[j] = f;
            }
            if rng.chance(1, 300) {
                rx.reset();
                model.last = None;
            }
        }
    })
    .report();
}

/// Every single-bit error of a protected frame (each bit of every byte, and
/// each bit of the data id: a frame protected for a data id one bit away)
/// and random burst errors of up to 8 bits (the CRC's guaranteed burst
/// detection) are `WrongCrc`, and leave the receiver's state alone.
#[test]
fn e2e_bit_errors() {
    let target = "e2e_bit_errors";
    let seed = seed(target);
    let mut tally = run_cases(target, |mut rng, case, tally| {
        let data_id = rng.u16();
        let len = rng.range(2, FD_MAX_LEN);
        let mut f = vec![0u8; len];
        rng.fill(&mut f);
        e2e::protect_with_counter(data_id, rng.below(15) as u8, &mut f);
        let mut rx = E2eRx::new(data_id).with_max_delta(rng.range(1, 14) as u8);
        if rng.chance(1, 2) {
            let mut g = f.clone();
            e2e::protect_with_counter(data_id, rng.below(15) as u8, &mut g);
            rx.check(&g);
        }
        let state = rx;
        let ctx = format!("{target} case {case} (seed {seed:#x}): {f:02x?}");
        let expect_wrong = |g: &[u8], what: &str, tally: &mut Tally| {
            let mut r = state;
            assert_eq!(r.check(g), E2eStatus::WrongCrc, "{what}; {ctx}");
            assert_eq!(r, state, "a rejected frame changed the state; {ctx}");
            tally.input();
        };
        for bit in 0..len * 8 {
            let mut g = f.clone();
            g[bit / 8] ^= 1 << (bit % 8);
            expect_wrong(&g, &format!("bit {bit} flipped"), tally);
        }
        for bit in 0..16 {
            let mut other = E2eRx::new(data_id ^ (1 << bit));
            assert!(!other.crc_ok(&f), "data id bit {bit}; {ctx}");
            assert_eq!(
                other.check(&f),
                E2eStatus::WrongCrc,
                "data id bit {bit}; {ctx}"
            );
            tally.input();
        }
        // Bursts over the codeword: bytes 1.. then the CRC byte, MSB first.
        let bits = len * 8;
        let pos = |j: usize| -> (usize, u8) {
            let byte = if j < bits - 8 { 1 + j / 8 } else { 0 };
            (byte, 7 - (j % 8) as u8)
        };
        for _ in 0..16 {
            let blen = rng.range(2, 8.min(bits));
            let start = rng.below(bits - blen + 1);
            let mut g = f.clone();
            for j in 0..blen {
                if j == 0 || j == blen - 1 || rng.chance(1, 2) {
                    let (byte, b) = pos(start + j);
                    g[byte] ^= 1 << b;
                }
            }
            expect_wrong(&g, &format!("burst of {blen} at bit {start}"), tally);
        }
    });
    tally.add("all_rejected");
    tally.report();
}

// ------------------------------------------------------------- splices

/// Message `tick` of a direction, with counts drawn from the tick, so that
/// a splice of two messages shows.
fn tick_msg<M: Msg>(tick: u32) -> M {
    M::random(&mut Rng::for_case(0x5EED, tick as u64), tick)
}

/// A classic group partly received (frames `..k` in, `k` > 0), then `lost`
/// whole messages and frames `..k` of the next lost, then frames `k..` of
/// that next one arrive: the decoder must not join the two. Returns the message the
/// late frame completed, if any (`None` = no splice).
fn splice_after<M: Msg>(lost: u32, k: usize, tick_step: u32) -> Option<M> {
    let l = CanLayout::preset(false);
    let mut enc = Encoder::<M>::new(&l).unwrap();
    let mut dec = Decoder::<M>::new(&l).unwrap();
    let mut tick = 0u32;
    for _ in 0..3 {
        for f in enc.encode(&tick_msg::<M>(tick)).as_slice() {
            dec.feed_frame(f);
        }
        tick += 1;
    }
    let first = tick;
    let half = enc.encode(&tick_msg::<M>(first));
    for f in &half.as_slice()[..k] {
        assert_eq!(dec.feed_frame(f), Decoded::Pending);
    }
    let mut late = None;
    for _ in 0..=lost {
        tick += tick_step;
        late = Some(enc.encode(&tick_msg::<M>(tick)));
    }
    let late = late.unwrap();
    let mut out = None;
    for f in &late.as_slice()[k..] {
        if let Decoded::Message(m) = dec.feed_frame(f) {
            out = Some(m);
        }
    }
    out.filter(|m| *m != tick_msg::<M>(first) && *m != tick_msg::<M>(tick))
}

/// The finding of issue 19: a classic group half received, then 15
/// messages lost, then a later frame of the next message, which carries the
/// same alive counter, was completed from the halves of two messages. The
/// tick nibble in every later frame tells them apart: for the sample (one
/// per tick) no loss of 1..=479 messages splices but a multiple of 240, the
/// bound `amb_signals::can`'s docs state (24 ms of total loss at 10 kHz),
/// and at exactly 240 the splice does happen, so the bound is what the docs
/// say and not better. The same for the command's three later frames.
#[test]
fn can_loss_of_15_messages_does_not_splice_a_classic_group() {
    // A splice exactly when the counter and the nibble both wrap: every
    // `period` messages lost (+1 for the next message's lost first frames).
    let expect = |spliced: Option<_>, lost: u32, period: u32, what: &str| {
        assert_eq!(
            spliced.is_some(),
            (lost + 1).is_multiple_of(period),
            "{what} after {lost} lost messages"
        );
    };
    for lost in 0..480u32 {
        expect(
            splice_after::<SensorSample>(lost, 1, 1).map(|_| ()),
            lost,
            240,
            "sample frame 1",
        );
        for k in 1..4 {
            let got = splice_after::<CurrentCommand>(lost, k, 1).map(|_| ());
            expect(got, lost, 240, "command frames 1..4");
        }
        // Commands whose ticks skip (samples lost too): 2 ticks apart, the
        // nibble wraps every 8 messages, the counter every 15.
        if lost < 120 {
            let got = splice_after::<CurrentCommand>(lost, 1, 2).map(|_| ());
            expect(got, lost, 120, "command, ticks 2 apart");
        }
    }
}

/// The iceoryx2 link's integrity check (`amb_signals::shm`): random frames,
/// valid frames with bit flips (one to eight bits), truncated and extended
/// ones, replays, restarted senders. Properties: no panic; a frame whose
/// bytes differ from an encoded one is never accepted (CRC-32 detects
/// every error of up to 3 bits in frames this short, and random ones but
/// for 2^-32); an accepted message is exactly one that was encoded; a
/// replay of the same session is rejected.
#[test]
fn shm_frames() {
    use amb_signals::shm::{self, ShmRejection, ShmRx, COMMAND_FRAME_LEN, SAMPLE_FRAME_LEN};
    let target = "shm_frames";
    let seed = seed(target);
    let mut tally = Tally::new(target, seed);
    let mut rx_s = ShmRx::new();
    let mut rx_c = ShmRx::new();
    let mut seq = 0u32;
    let mut session = 1u32;
    for case in 0..cases() {
        let mut rng = Rng::for_case(seed, case);
        let sample = rng.chance(1, 2);
        let mut counts = [0u8; 20];
        rng.fill(&mut counts);
        let s = SensorSample {
            tick: rng.next_u64() as u32,
            flags: rng.next_u64() as u16,
            adc_counts: core::array::from_fn(|k| {
                i16::from_le_bytes([counts[2 * k], counts[2 * k + 1]])
            }),
        };
        let c = CurrentCommand {
            answers_tick: rng.next_u64() as u32,
            flags: rng.next_u64() as u16,
            coil_counts: core::array::from_fn(|k| {
                u16::from_le_bytes([counts[2 * k], counts[2 * k + 1]])
            }),
        };
        if rng.chance(1, 1000) {
            session = session.wrapping_add(1);
            seq = 0;
        }
        seq = seq.wrapping_add(1);
        let mut frame = [0u8; 64];
        let len = if sample {
            frame[..SAMPLE_FRAME_LEN].copy_from_slice(&shm::encode(session, seq, &s));
            SAMPLE_FRAME_LEN
        } else {
            frame[..COMMAND_FRAME_LEN].copy_from_slice(&shm::encode(session, seq, &c));
            COMMAND_FRAME_LEN
        };
        let valid = frame;
        let what = rng.below(5);
        let mut n = len;
        match what {
            0 => {}
            1 => {
                for _ in 0..rng.range(1, 9) {
                    let b = rng.below(8 * len);
                    frame[b / 8] ^= 1 << (b % 8);
                }
            }
            2 => rng.fill(&mut frame[..len]),
            3 => n = rng.below(64),
            _ => {}
        }
        let changed = frame[..n] != valid[..len];
        let r = fuzzkit::catch(|| {
            let (mut a, mut b) = (rx_s, rx_c);
            let out = if sample {
                a.check::<SensorSample>(&frame[..n]).map(|m| m == s)
            } else {
                b.check::<CurrentCommand>(&frame[..n]).map(|m| m == c)
            };
            (out, a, b)
        })
        .unwrap_or_else(|p| panic!("case {case} (seed {seed:#x}): {p}"));
        let (out, a, b) = r;
        (rx_s, rx_c) = (a, b);
        tally.input();
        match out {
            Ok(same) => {
                assert!(!changed, "case {case}: a changed frame was accepted");
                assert!(
                    same,
                    "case {case}: the message accepted is not the one encoded"
                );
                tally.add("accepted");
                if what == 4 {
                    // The same frame again: a replay.
                    let again = if sample {
                        rx_s.check::<SensorSample>(&valid[..len]).err()
                    } else {
                        rx_c.check::<CurrentCommand>(&valid[..len]).err()
                    };
                    assert_eq!(again, Some(ShmRejection::Repeated), "case {case}");
                    tally.add("replay_rejected");
                }
            }
            Err(ShmRejection::Crc) => tally.add("rejected_crc"),
            Err(ShmRejection::Length) => tally.add("rejected_length"),
            Err(ShmRejection::Repeated) => tally.add("rejected_repeated"),
        }
        if !changed {
            // An intact new frame of the current session is always accepted
            // (it was checked first in this case).
            assert!(
                out.is_ok(),
                "case {case}: an intact frame was rejected: {out:?}"
            );
        }
    }
    tally.report();
}
