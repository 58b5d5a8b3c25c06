//! CAN frame layouts (classic and FD) with E2E protection. See
//! `configs/can/amb.dbc` (the same layout as a DBC file, checked against this
//! codec by `amb_board::dbc::check_codec_dbc` in amb-board's tests) and
//! `configs/can/README.md`.
//!
//! `no_std`, no allocation: encoding yields a fixed array of frames, decoding
//! is a state machine fed one frame at a time.
//!
//! # Layout
//!
//! Every frame is protected on its own ([`crate::e2e`]): byte 0 is the CRC,
//! the low nibble of byte 1 the alive counter, and the E2E data id of a frame
//! is (by default) its CAN id. All frames of one message carry the same
//! counter. The high nibble of byte 1 of every classic frame after the first
//! carries the low 4 bits of the message's tick (the *tick nibble*). The high
//! nibble of byte 1 of the first (or only) frame carries the message flags,
//! bit 4 + n = flag bit n:
//!
//! | message | byte 1 bit 4 | bit 5 | bit 6 | bit 7 |
//! |---|---|---|---|---|
//! | [`SensorSample`] | `END` | `FAULT` | `AMP_OFF` | reserved 0 |
//! | [`CurrentCommand`] | `READY` | `ENABLE` | `FAULT` | reserved 0 |
//!
//! Then the message *body*, little-endian: the low 16 bits of the tick
//! (`tick` / `answers_tick`), then the five axis counts (i16, order
//! [`crate::AXIS_NAMES`]) or the ten coil counts (u16, coil order of
//! [`CurrentCommand`]). Classic CAN carries the body 6 bytes per 8-byte frame
//! (bytes 2..8), FD in one frame:
//!
//! ```text
//! classic (DLC 8 each)             CAN FD
//! sensor  id+0: tick16 x1 y1       sensor  16 B: tick16 x1 y1 x2 y2 z rsv16
//!         id+1: x2 y2 z            command 24 B: tick16 c0 .. c9
//! command id+0: tick16 c0 c1
//!         id+1: c2 c3 c4
//!         id+2: c5 c6 c7
//!         id+3: c8 c9 rsv16
//! ```
//!
//! Default ids ([`CanLayout::CLASSIC`], [`CanLayout::FD`]): classic sensor
//! frames 0x100-0x101, command frames 0x200-0x203; FD sensor 0x110, command
//! 0x210 (11-bit standard ids). Reserved bits are sent as 0 and ignored on
//! receipt. Flag bits of the `u16` flags beyond bit 3 do not travel.
//!
//! # Tick reconstruction
//!
//! Only the low 16 bits of the tick travel. The receiver takes the `u32`
//! nearest (in wrapping arithmetic) to the tick of the last message it
//! accepted, starting from `u32::MAX` (= tick -1: "before the first sample"),
//! so the handshake ([`CurrentCommand::ready`], `answers_tick = u32::MAX`)
//! and a run starting at tick 0 decode exactly. A receiver joining a run
//! later than tick 32767, or after more than 32767 lost messages, must be
//! given the reference with [`Decoder::set_tick_reference`].
//!
//! # Reception
//!
//! [`Decoder::feed`] takes one frame. A frame with an id outside the
//! direction's ids is *foreign* (ignored, counted apart). A frame with a
//! wrong length or of the wrong kind (classic on an FD layout and vice
//! versa, remote frames) is rejected for *length*; then E2E may reject it for
//! CRC, repeated counter or counter sequence. A message is returned only once
//! every frame of its group was accepted with the same counter and the same
//! tick nibble (frame 0's from its tick field); a group that
//! cannot complete (one of its frames rejected, or a frame of a newer group
//! arrives first) is discarded whole and counted
//! ([`DecoderStats::groups_discarded`]), never half-applied.
//!
//! No splice: frames of two different messages are never joined into one
//! unless both their counters (modulo 15 messages) and their tick nibbles
//! (modulo 16 ticks) agree. The sample is sent once per tick, so a splice
//! needs a multiple of 240 messages lost in a row (24 ms at 10 kHz, 240 ms
//! at 1 kHz, far past either side's watchdog window) and then the first
//! surviving frame to be a later frame of a group. Without the tick nibble
//! (counter alone) 15 lost messages were enough. A command answers one
//! sample, so its ticks skip where samples were lost: then a splice needs
//! both the counter (a multiple of 15 commands lost) and the nibble (ticks
//! a multiple of 16 apart) to agree, for example 15 commands lost across 16
//! ticks. CAN FD is not affected (one frame per message).
//!
//! With the default max delta counter 1, one lost or corrupted frame costs
//! two messages: its own group, and the next one, whose frame in the same
//! slot then shows a counter step of 2 (E2E `WrongSequence`, the receiver
//! resynchronises on it). A max delta of 2 or more accepts that next group.
use core::fmt;
use core::marker::PhantomData;

use crate::e2e::{self, E2eRx, E2eStatus};
use crate::{command_flags, sample_flags, CurrentCommand, SensorSample, AXES, COILS};

/// Data bytes of a classic CAN frame (all classic frames use DLC 8).
pub const CLASSIC_LEN: usize = 8;
/// Largest CAN FD payload.
pub const FD_MAX_LEN: usize = 64;
/// Most frames one message takes (the classic command).
pub const MAX_FRAMES: usize = 4;
/// Body bytes carried per classic frame (bytes 2..8).
pub const CLASSIC_BODY_PER_FRAME: usize = CLASSIC_LEN - 2;
/// Largest standard (11-bit) id.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) id.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;
/// Sample flags that travel on CAN (`END`, `FAULT`, `AMP_OFF`).
pub const SAMPLE_FLAGS_ON_WIRE: u16 =
    sample_flags::END | sample_flags::FAULT | sample_flags::AMP_OFF;
/// Command flags that travel on CAN (`READY`, `ENABLE`, `FAULT`).
pub const COMMAND_FLAGS_ON_WIRE: u16 =
    command_flags::READY | command_flags::ENABLE | command_flags::FAULT;

const MAX_BODY: usize = MAX_FRAMES * CLASSIC_BODY_PER_FRAME;

/// A CAN identifier: 11-bit standard or 29-bit extended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CanId {
    /// 11-bit id, `0..=0x7FF`.
    Standard(u16),
    /// 29-bit id, `0..=0x1FFF_FFFF`.
    Extended(u32),
}

impl CanId {
    /// The id number without its kind.
    pub const fn raw(self) -> u32 {
        match self {
            CanId::Standard(id) => id as u32,
            CanId::Extended(id) => id,
        }
    }
    /// True for a 29-bit id.
    pub const fn is_extended(self) -> bool {
        matches!(self, CanId::Extended(_))
    }
    /// Largest id number of this kind.
    pub const fn max_raw(self) -> u32 {
        if self.is_extended() {
            MAX_EXTENDED_ID
        } else {
            MAX_STANDARD_ID
        }
    }
    /// The id `k` above this one, of the same kind (unchecked: wraps into
    /// garbage if out of range; [`CanLayout::validate`] rules that out).
    const fn offset(self, k: usize) -> CanId {
        match self {
            CanId::Standard(id) => CanId::Standard(id.wrapping_add(k as u16)),
            CanId::Extended(id) => CanId::Extended(id.wrapping_add(k as u32)),
        }
    }
}

impl fmt::Display for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CanId::Standard(id) => write!(f, "0x{id:03X}"),
            CanId::Extended(id) => write!(f, "0x{id:08X}x"),
        }
    }
}

/// Which message a frame belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// [`SensorSample`], plant -> controller.
    Sensor,
    /// [`CurrentCommand`], controller -> plant.
    Command,
}

impl MessageKind {
    /// Frames per message on classic CAN: 2 (sensor) or 4 (command).
    pub const fn classic_frames(self) -> usize {
        match self {
            MessageKind::Sensor => 2,
            MessageKind::Command => 4,
        }
    }
    /// CAN FD frame length: 16 (sensor) or 24 (command) bytes.
    pub const fn fd_len(self) -> usize {
        match self {
            MessageKind::Sensor => 16,
            MessageKind::Command => 24,
        }
    }
    /// Body bytes (tick16 + counts): 12 (sensor) or 22 (command).
    pub const fn body_len(self) -> usize {
        match self {
            MessageKind::Sensor => 2 + 2 * AXES,
            MessageKind::Command => 2 + 2 * COILS,
        }
    }
    /// Lower-case name for messages: `sensor` or `command`.
    pub const fn name(self) -> &'static str {
        match self {
            MessageKind::Sensor => "sensor",
            MessageKind::Command => "command",
        }
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for crate::SensorSample {}
    impl Sealed for crate::CurrentCommand {}
}

/// A message with a CAN layout: [`SensorSample`] or [`CurrentCommand`].
pub trait CanMessage: Copy + sealed::Sealed {
    /// Which message this is.
    const KIND: MessageKind;
    /// The tick carried (`tick` or `answers_tick`).
    fn tick(&self) -> u32;
    /// The flags that travel, as the nibble of byte 1 (bit n = flag bit n).
    fn flags_nibble(&self) -> u8;
    /// Writes the counts little-endian into `out` (`body_len - 2` bytes).
    fn write_counts(&self, out: &mut [u8]);
    /// Builds the message from its decoded parts.
    fn from_wire(tick: u32, flags_nibble: u8, counts: &[u8]) -> Self;
}

/// The [`CanMessage`] impl of a message type: its kind, the field that
/// carries the tick, the flags that travel and the counts array (element
/// type and length).
macro_rules! impl_can_message {
    ($msg:ident, $kind:ident, $tick:ident, $on_wire:ident, $counts:ident: [$c:ty; $n:expr]) => {
        impl CanMessage for $msg {
            const KIND: MessageKind = MessageKind::$kind;
            fn tick(&self) -> u32 {
                self.$tick
            }
            fn flags_nibble(&self) -> u8 {
                (self.flags & $on_wire) as u8
            }
            fn write_counts(&self, out: &mut [u8]) {
                for (c, o) in self.$counts.iter().zip(out.chunks_exact_mut(2)) {
                    o.copy_from_slice(&c.to_le_bytes());
                }
            }
            fn from_wire(tick: u32, flags_nibble: u8, counts: &[u8]) -> Self {
                let mut $counts: [$c; $n] = [0; $n];
                for (c, b) in $counts.iter_mut().zip(counts.chunks_exact(2)) {
                    *c = <$c>::from_le_bytes([b[0], b[1]]);
                }
                $msg {
                    $tick: tick,
                    flags: flags_nibble as u16 & $on_wire,
                    $counts,
                }
            }
        }
    };
}
impl_can_message!(SensorSample, Sensor, tick, SAMPLE_FLAGS_ON_WIRE, adc_counts: [i16; AXES]);
impl_can_message!(
    CurrentCommand,
    Command,
    answers_tick,
    COMMAND_FLAGS_ON_WIRE,
    coil_counts: [u16; COILS]
);

/// Where the E2E data ids come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DataIds {
    /// Each frame's data id is the low 16 bits of its CAN id (default).
    FromFrameIds,
    /// Frame `k` of a message uses `base + k`.
    Explicit {
        /// Data id of the first sensor frame.
        sensor_base: u16,
        /// Data id of the first command frame.
        command_base: u16,
    },
}

/// A CAN layout: ids, classic or FD, E2E parameters. Plain data; check it
/// with [`validate`](Self::validate) (the encoder and decoder do).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CanLayout {
    /// `true`: CAN FD, one frame per message (16 / 24 bytes); `false`:
    /// classic CAN, 8-byte frames (2 per sample, 4 per command).
    pub fd: bool,
    /// Id of the first sensor frame; a classic sample uses this id and the
    /// next one. Default 0x100 (classic), 0x110 (FD).
    pub sensor_base_id: CanId,
    /// Id of the first command frame; a classic command uses this id and the
    /// next three. Default 0x200 (classic), 0x210 (FD).
    pub command_base_id: CanId,
    /// E2E data ids; default [`DataIds::FromFrameIds`].
    pub data_ids: DataIds,
    /// Largest alive-counter step the receiver accepts, 1..=14; default 1
    /// (no frame may be lost).
    pub max_delta_counter: u8,
    /// FD only: send with bit rate switch (data phase at the data bit rate).
    /// Default `true`. Receivers accept frames with or without it.
    pub fd_brs: bool,
    /// Byte order of every 16-bit field (tick16, counts, and the status
    /// frame's `rejected` and `tick16`): `false` little-endian (Intel, DBC
    /// `@1`, the default), `true` big-endian (Motorola, DBC `@0`). Bytes 0
    /// (CRC) and 1 (counter and flags) are the same either way.
    pub big_endian: bool,
}

impl CanLayout {
    /// Classic CAN: sensor frames 0x100-0x101, command frames 0x200-0x203.
    pub const CLASSIC: CanLayout = CanLayout {
        fd: false,
        sensor_base_id: CanId::Standard(0x100),
        command_base_id: CanId::Standard(0x200),
        data_ids: DataIds::FromFrameIds,
        max_delta_counter: 1,
        fd_brs: true,
        big_endian: false,
    };
    /// CAN FD: sensor frame 0x110 (16 bytes), command frame 0x210 (24 bytes).
    pub const FD: CanLayout = CanLayout {
        fd: true,
        sensor_base_id: CanId::Standard(0x110),
        command_base_id: CanId::Standard(0x210),
        data_ids: DataIds::FromFrameIds,
        max_delta_counter: 1,
        fd_brs: true,
        big_endian: false,
    };

    /// The default layout for classic (`fd = false`) or FD (`fd = true`).
    pub const fn preset(fd: bool) -> CanLayout {
        if fd {
            Self::FD
        } else {
            Self::CLASSIC
        }
    }

    /// Frames per message of `kind`.
    pub const fn frames(&self, kind: MessageKind) -> usize {
        if self.fd {
            1
        } else {
            kind.classic_frames()
        }
    }

    /// Length in bytes of every frame of `kind`: 8 classic, 16/24 FD.
    pub const fn frame_len(&self, kind: MessageKind) -> usize {
        if self.fd {
            kind.fd_len()
        } else {
            CLASSIC_LEN
        }
    }

    /// Id of the first frame of `kind`.
    pub const fn base_id(&self, kind: MessageKind) -> CanId {
        match kind {
            MessageKind::Sensor => self.sensor_base_id,
            MessageKind::Command => self.command_base_id,
        }
    }

    /// Id of frame `index` of `kind` (`index < frames(kind)`).
    pub const fn frame_id(&self, kind: MessageKind, index: usize) -> CanId {
        self.base_id(kind).offset(index)
    }

    /// E2E data id of frame `index` of `kind`.
    pub const fn data_id(&self, kind: MessageKind, index: usize) -> u16 {
        match self.data_ids {
            DataIds::FromFrameIds => self.frame_id(kind, index).raw() as u16,
            DataIds::Explicit {
                sensor_base,
                command_base,
            } => {
                let base = match kind {
                    MessageKind::Sensor => sensor_base,
                    MessageKind::Command => command_base,
                };
                base.wrapping_add(index as u16)
            }
        }
    }

    /// Id of the status frame sent by the sender of `kind`: the id after
    /// its message frames (classic: board status 0x102, controller
    /// heartbeat 0x204; FD: 0x111, 0x211).
    pub const fn status_id(&self, kind: MessageKind) -> CanId {
        self.base_id(kind).offset(self.frames(kind))
    }

    /// E2E data id of the status frame of `kind`'s sender.
    pub const fn status_data_id(&self, kind: MessageKind) -> u16 {
        self.data_id(kind, self.frames(kind))
    }

    /// Which frame of `kind` has `id`, if any.
    pub fn slot_of(&self, kind: MessageKind, id: CanId) -> Option<usize> {
        let base = self.base_id(kind);
        if base.is_extended() != id.is_extended() {
            return None;
        }
        let k = id.raw().checked_sub(base.raw())? as usize;
        (k < self.frames(kind)).then_some(k)
    }

    /// Checks ranges and overlaps; the error names the field and the rule.
    pub fn validate(&self) -> Result<(), LayoutError> {
        if !(1..=e2e::MAX_COUNTER).contains(&self.max_delta_counter) {
            return Err(LayoutError::MaxDeltaCounter(self.max_delta_counter));
        }
        // Each direction's ids: its message frames and its status frame.
        for kind in [MessageKind::Sensor, MessageKind::Command] {
            let base = self.base_id(kind);
            let last = base.raw() as u64 + self.frames(kind) as u64;
            if last > base.max_raw() as u64 {
                return Err(LayoutError::IdOutOfRange {
                    kind,
                    base,
                    frames: self.frames(kind),
                });
            }
        }
        let (s, c) = (self.sensor_base_id, self.command_base_id);
        if s.is_extended() == c.is_extended() {
            let s_end = s.raw() + self.frames(MessageKind::Sensor) as u32 + 1;
            let c_end = c.raw() + self.frames(MessageKind::Command) as u32 + 1;
            if s.raw() < c_end && c.raw() < s_end {
                return Err(LayoutError::IdsOverlap {
                    sensor: s,
                    sensor_frames: self.frames(MessageKind::Sensor),
                    command: c,
                    command_frames: self.frames(MessageKind::Command),
                });
            }
        }
        if let DataIds::Explicit {
            sensor_base,
            command_base,
        } = self.data_ids
        {
            for (kind, base) in [
                (MessageKind::Sensor, sensor_base),
                (MessageKind::Command, command_base),
            ] {
                if base as usize + self.frames(kind) > u16::MAX as usize {
                    return Err(LayoutError::DataIdOutOfRange { kind, base });
                }
            }
        }
        // All data ids of both directions distinct (status frames too).
        let mut ids = [0u16; 2 * MAX_FRAMES + 2];
        let mut n = 0;
        for kind in [MessageKind::Sensor, MessageKind::Command] {
            for k in 0..=self.frames(kind) {
                let d = self.data_id(kind, k);
                if ids[..n].contains(&d) {
                    return Err(LayoutError::DataIdClash { data_id: d });
                }
                ids[n] = d;
                n += 1;
            }
        }
        Ok(())
    }
}

impl Default for CanLayout {
    /// [`CanLayout::CLASSIC`].
    fn default() -> Self {
        Self::CLASSIC
    }
}

/// Why a [`CanLayout`] is invalid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LayoutError {
    /// The frames of `kind` run past the id range of their kind.
    IdOutOfRange {
        /// Which message.
        kind: MessageKind,
        /// Its base id.
        base: CanId,
        /// Frames it needs.
        frames: usize,
    },
    /// Sensor and command id ranges overlap.
    IdsOverlap {
        /// Sensor base id.
        sensor: CanId,
        /// Sensor frames.
        sensor_frames: usize,
        /// Command base id.
        command: CanId,
        /// Command frames.
        command_frames: usize,
    },
    /// Explicit data ids run past 0xFFFF.
    DataIdOutOfRange {
        /// Which message.
        kind: MessageKind,
        /// Its data id base.
        base: u16,
    },
    /// Two frames would share an E2E data id.
    DataIdClash {
        /// The shared data id.
        data_id: u16,
    },
    /// `max_delta_counter` outside 1..=14.
    MaxDeltaCounter(u8),
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LayoutError::IdOutOfRange { kind, base, frames } => {
                write!(
                f,
                "CAN layout: {} base id {base} needs {} ids ({frames} message frames and a status frame), past the largest {} id 0x{:X}; \
                 choose a lower {}_base_id",
                kind.name(),
                frames + 1,
                if base.is_extended() { "29-bit extended" } else { "11-bit standard" },
                base.max_raw(),
                kind.name(),
            )
            }
            LayoutError::IdsOverlap {
                sensor,
                sensor_frames,
                command,
                command_frames,
            } => write!(
                f,
                "CAN layout: sensor ids {sensor}+{sensor_frames} and command ids \
                 {command}+{command_frames} (each with a status frame after them) overlap; move \
                 sensor_base_id or command_base_id apart",
            ),
            LayoutError::DataIdOutOfRange { kind, base } => write!(
                f,
                "CAN layout: {} E2E data id base 0x{base:04X} runs past 0xFFFF; choose a lower one",
                kind.name()
            ),
            LayoutError::DataIdClash { data_id } => write!(
                f,
                "CAN layout: two frames would share E2E data id 0x{data_id:04X}; every frame needs \
                 its own (with extended ids the default takes the low 16 bits of the id: set \
                 explicit data ids)"
            ),
            LayoutError::MaxDeltaCounter(v) => write!(
                f,
                "CAN layout: max_delta_counter {v} is outside 1..=14 (1 = no frame may be lost)"
            ),
        }
    }
}

/// Swaps the bytes of every 16-bit field of `b` (little- <-> big-endian).
#[inline]
fn swap_pairs(b: &mut [u8]) {
    for p in b.chunks_exact_mut(2) {
        p.swap(0, 1);
    }
}

/// One encoded frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WireFrame {
    /// CAN id.
    pub id: CanId,
    /// `true` for a CAN FD frame.
    pub fd: bool,
    /// FD only: bit rate switch.
    pub brs: bool,
    /// Data length in bytes (8, 16 or 24).
    pub len: u8,
    /// Data; bytes past `len` are zero.
    pub data: [u8; FD_MAX_LEN],
}

impl WireFrame {
    const EMPTY: WireFrame = WireFrame {
        id: CanId::Standard(0),
        fd: false,
        brs: false,
        len: 0,
        data: [0; FD_MAX_LEN],
    };
    /// The `len` data bytes.
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }
}

/// The frames of one message, in sending order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameGroup {
    frames: [WireFrame; MAX_FRAMES],
    count: u8,
}

impl FrameGroup {
    /// The frames, in sending order (frame 0 first).
    pub fn as_slice(&self) -> &[WireFrame] {
        &self.frames[..self.count as usize]
    }
    /// Mutable access, e.g. for tests that corrupt a frame.
    pub fn as_mut_slice(&mut self) -> &mut [WireFrame] {
        &mut self.frames[..self.count as usize]
    }
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.count as usize
    }
    /// Always false for an encoded message.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

/// Sender side: encodes messages of type `M` into E2E-protected frames.
#[derive(Clone, Debug)]
pub struct Encoder<M: CanMessage> {
    layout: CanLayout,
    counter: u8,
    _m: PhantomData<fn(M)>,
}

impl<M: CanMessage> Encoder<M> {
    /// An encoder for `layout` whose first message carries counter 0.
    pub fn new(layout: &CanLayout) -> Result<Self, LayoutError> {
        layout.validate()?;
        Ok(Self {
            layout: *layout,
            counter: 0,
            _m: PhantomData,
        })
    }
    /// The layout in use.
    pub fn layout(&self) -> &CanLayout {
        &self.layout
    }
    /// Counter the next message will carry.
    pub fn counter(&self) -> u8 {
        self.counter
    }
    /// Sets the counter of the next message (modulo 15). A sender that
    /// could not put a single frame of a message on the bus rewinds with this,
    /// so that the receiver sees no gap.
    pub fn set_counter(&mut self, counter: u8) {
        self.counter = counter % (e2e::MAX_COUNTER + 1);
    }
    /// Encodes `msg` with the current counter and advances it.
    pub fn encode(&mut self, msg: &M) -> FrameGroup {
        let g = self.encode_with_counter(msg, self.counter);
        self.counter = e2e::next_counter(self.counter);
        g
    }
    /// Encodes `msg` with `counter` (0..=14, taken modulo 15); no state
    /// change.
    pub fn encode_with_counter(&self, msg: &M, counter: u8) -> FrameGroup {
        let counter = counter % (e2e::MAX_COUNTER + 1);
        let kind = M::KIND;
        let mut body = [0u8; MAX_BODY];
        body[..2].copy_from_slice(&(msg.tick() as u16).to_le_bytes());
        msg.write_counts(&mut body[2..kind.body_len()]);
        if self.layout.big_endian {
            swap_pairs(&mut body[..kind.body_len()]);
        }
        let flags = msg.flags_nibble() & 0x0F;

        let mut g = FrameGroup {
            frames: [WireFrame::EMPTY; MAX_FRAMES],
            count: 0,
        };
        let n = self.layout.frames(kind);
        let len = self.layout.frame_len(kind);
        for (k, f) in g.frames[..n].iter_mut().enumerate() {
            f.id = self.layout.frame_id(kind, k);
            f.fd = self.layout.fd;
            f.brs = self.layout.fd && self.layout.fd_brs;
            f.len = len as u8;
            f.data[1] = if k == 0 {
                flags << 4
            } else {
                tick_nibble(msg.tick() as u16) << 4
            };
            if self.layout.fd {
                f.data[2..2 + kind.body_len()].copy_from_slice(&body[..kind.body_len()]);
            } else {
                let at = k * CLASSIC_BODY_PER_FRAME;
                f.data[2..CLASSIC_LEN].copy_from_slice(&body[at..at + CLASSIC_BODY_PER_FRAME]);
            }
            e2e::protect_with_counter(self.layout.data_id(kind, k), counter, &mut f.data[..len]);
        }
        g.count = n as u8;
        g
    }
}

/// Why a frame of this direction's ids was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// E2E CRC mismatch.
    Crc,
    /// E2E counter equal to the last accepted one.
    Repeated,
    /// E2E counter skipped more than the max delta (or is 15).
    Sequence,
    /// Wrong length / DLC, or wrong frame kind (classic vs FD).
    Length,
}

/// What one fed frame did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decoded<M> {
    /// It completed a message: all frames accepted with the same counter.
    Message(M),
    /// Accepted; its group is not complete yet.
    Pending,
    /// Accepted by E2E, but its group was already discarded: dropped.
    Dropped,
    /// Rejected and counted.
    Rejected(Rejection),
    /// Not one of this direction's ids: ignored and counted.
    Foreign,
}

impl<M> Decoded<M> {
    /// The completed message, if any.
    pub fn message(self) -> Option<M> {
        match self {
            Decoded::Message(m) => Some(m),
            _ => None,
        }
    }
}

/// Counters of a [`Decoder`], all since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Complete messages returned.
    pub messages: u64,
    /// Frames accepted by E2E.
    pub frames_accepted: u64,
    /// Frames rejected for a wrong CRC.
    pub rejected_crc: u64,
    /// Frames rejected for a repeated counter.
    pub rejected_repeated: u64,
    /// Frames rejected for a counter jump (or the reserved counter 15).
    pub rejected_sequence: u64,
    /// Frames rejected for a wrong length or frame kind.
    pub rejected_length: u64,
    /// Frames with ids this direction does not own.
    pub foreign_ignored: u64,
    /// Incomplete groups thrown away (each at most once).
    pub groups_discarded: u64,
}

impl DecoderStats {
    /// Frames rejected, whatever the reason (CRC, counter, length).
    pub fn rejected(&self) -> u64 {
        self.rejected_crc + self.rejected_repeated + self.rejected_sequence + self.rejected_length
    }
}

/// The low 4 bits of a 16-bit tick: carried in the high nibble of byte 1 of
/// every classic frame after the first, so that a group is assembled only
/// from frames of one message (see the module docs, "Reception").
const fn tick_nibble(tick16: u16) -> u8 {
    (tick16 & 0x0F) as u8
}

/// What every frame of one message shares: the alive counter and the tick's
/// low nibble (in frame 0 read from the tick field, in the others from the
/// high nibble of byte 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct GroupKey {
    counter: u8,
    tick_nibble: u8,
}

/// Receiver side for messages of type `M`: fed frame by frame.
#[derive(Clone, Debug)]
pub struct Decoder<M: CanMessage> {
    layout: CanLayout,
    rx: [E2eRx; MAX_FRAMES],
    body: [u8; MAX_BODY],
    flags: u8,
    /// Identity of the group being assembled, if any.
    group: Option<GroupKey>,
    /// Bit k set: frame k of the group is in.
    have: u8,
    /// Identity of a group discarded while incomplete; its stragglers are
    /// dropped without being counted again.
    dead: Option<GroupKey>,
    last_tick: u32,
    stats: DecoderStats,
    _m: PhantomData<fn() -> M>,
}

impl<M: CanMessage> Decoder<M> {
    /// A decoder for `layout`, waiting for its first frame.
    pub fn new(layout: &CanLayout) -> Result<Self, LayoutError> {
        layout.validate()?;
        let mut rx = [E2eRx::new(0); MAX_FRAMES];
        for (k, r) in rx.iter_mut().enumerate().take(layout.frames(M::KIND)) {
            *r = E2eRx::new(layout.data_id(M::KIND, k)).with_max_delta(layout.max_delta_counter);
        }
        Ok(Self {
            layout: *layout,
            rx,
            body: [0; MAX_BODY],
            flags: 0,
            group: None,
            have: 0,
            dead: None,
            last_tick: u32::MAX,
            stats: DecoderStats::default(),
            _m: PhantomData,
        })
    }

    /// The layout in use.
    pub fn layout(&self) -> &CanLayout {
        &self.layout
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Tick of the last message returned (`u32::MAX` before the first).
    pub fn tick_reference(&self) -> u32 {
        self.last_tick
    }

    /// Sets the tick the next message's tick is reconstructed around (the
    /// next tick must lie within -32768..=32767 of it).
    pub fn set_tick_reference(&mut self, tick: u32) {
        self.last_tick = tick;
    }

    /// Back to the initial state (E2E sequences, group, tick reference);
    /// counters are kept.
    pub fn reset(&mut self) {
        for r in self.rx.iter_mut() {
            r.reset();
        }
        self.group = None;
        self.have = 0;
        self.dead = None;
        self.last_tick = u32::MAX;
    }

    /// True if `id` is one of this direction's frame ids.
    pub fn owns(&self, id: CanId) -> bool {
        self.layout.slot_of(M::KIND, id).is_some()
    }

    /// Feeds one received frame: `data` is its payload (`len` bytes), `fd`
    /// whether it was a CAN FD frame. A remote frame is fed with empty data.
    pub fn feed(&mut self, id: CanId, data: &[u8], fd: bool) -> Decoded<M> {
        let kind = M::KIND;
        let Some(slot) = self.layout.slot_of(kind, id) else {
            self.stats.foreign_ignored += 1;
            return Decoded::Foreign;
        };
        if fd != self.layout.fd || data.len() != self.layout.frame_len(kind) {
            self.stats.rejected_length += 1;
            self.lose_slot(slot);
            return Decoded::Rejected(Rejection::Length);
        }
        let rejection = match self.rx[slot].check(data) {
            E2eStatus::Initial | E2eStatus::Ok | E2eStatus::OkSomeLost => None,
            E2eStatus::WrongCrc => {
                self.stats.rejected_crc += 1;
                Some(Rejection::Crc)
            }
            E2eStatus::Repeated => {
                self.stats.rejected_repeated += 1;
                Some(Rejection::Repeated)
            }
            E2eStatus::WrongSequence => {
                self.stats.rejected_sequence += 1;
                Some(Rejection::Sequence)
            }
        };
        if let Some(r) = rejection {
            self.lose_slot(slot);
            return Decoded::Rejected(r);
        }
        self.stats.frames_accepted += 1;

        let key = GroupKey {
            counter: data[1] & 0x0F,
            tick_nibble: if slot == 0 {
                let t = [data[2], data[3]];
                tick_nibble(if self.layout.big_endian {
                    u16::from_be_bytes(t)
                } else {
                    u16::from_le_bytes(t)
                })
            } else {
                data[1] >> 4
            },
        };
        if self.dead == Some(key) {
            return Decoded::Dropped;
        }
        self.dead = None;
        match self.group {
            Some(g) if g == key && self.have & (1 << slot) == 0 => {}
            Some(_) => {
                // A newer group started before this one completed.
                self.stats.groups_discarded += 1;
                self.group = Some(key);
                self.have = 0;
            }
            None => {
                self.group = Some(key);
                self.have = 0;
            }
        }
        if slot == 0 {
            self.flags = data[1] >> 4;
        }
        let body_len = kind.body_len();
        if self.layout.fd {
            self.body[..body_len].copy_from_slice(&data[2..2 + body_len]);
        } else {
            let at = slot * CLASSIC_BODY_PER_FRAME;
            self.body[at..at + CLASSIC_BODY_PER_FRAME].copy_from_slice(&data[2..CLASSIC_LEN]);
        }
        self.have |= 1 << slot;
        let all = (1u8 << self.layout.frames(kind)) - 1;
        if self.have != all {
            return Decoded::Pending;
        }
        self.group = None;
        self.have = 0;
        if self.layout.big_endian {
            swap_pairs(&mut self.body[..body_len]);
        }
        let low = u16::from_le_bytes([self.body[0], self.body[1]]);
        let step = low.wrapping_sub(self.last_tick as u16) as i16;
        let tick = self.last_tick.wrapping_add(step as i32 as u32);
        self.last_tick = tick;
        self.stats.messages += 1;
        Decoded::Message(M::from_wire(tick, self.flags, &self.body[2..body_len]))
    }

    /// Convenience: feeds an encoded frame.
    pub fn feed_frame(&mut self, f: &WireFrame) -> Decoded<M> {
        self.feed(f.id, f.payload(), f.fd)
    }

    /// A frame of `slot` was rejected: if the group being assembled still
    /// waits for that slot, it cannot complete.
    fn lose_slot(&mut self, slot: usize) {
        if let Some(g) = self.group {
            if self.have & (1 << slot) == 0 {
                self.stats.groups_discarded += 1;
                self.dead = Some(g);
                self.group = None;
                self.have = 0;
            }
        }
    }
}

/// Length of a status frame, bytes (classic or FD alike).
pub const STATUS_LEN: usize = 8;

/// A status frame: the board's status (sent by the plant / board every
/// few periods) or the controller's heartbeat. One 8-byte frame on the id
/// after the sender's message frames ([`CanLayout::status_id`]),
/// E2E-protected like every frame:
///
/// | byte | content |
/// |---|---|
/// | 0 | CRC-8 |
/// | 1 | bits 0-3 alive counter, bits 4-7 [`Status::flags`] |
/// | 2 | [`Status::state`] |
/// | 3-4 | [`Status::rejected`], u16 little-endian |
/// | 5-6 | [`Status::tick16`], u16 little-endian |
/// | 7 | reserved 0 |
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    /// Sender's state. Board: 0 amplifiers under command, 1 amplifiers off
    /// (command watchdog). Controller: 0 idle, 1 levitate, 2 run, 3 land,
    /// 4 fault, 5 safe state (the plant silent).
    pub state: u8,
    /// Four flag bits: the sample flags (board) or command flags
    /// (controller) of the moment.
    pub flags: u8,
    /// Frames the sender rejected so far (saturating).
    pub rejected: u16,
    /// Low 16 bits of the sender's tick (board) or of the last tick it
    /// answered (controller).
    pub tick16: u16,
}

/// Encodes a status frame of the sender of `kind` with `tx`'s counter.
pub fn encode_status(
    layout: &CanLayout,
    kind: MessageKind,
    tx: &mut e2e::E2eTx,
    st: &Status,
) -> WireFrame {
    let mut f = WireFrame::EMPTY;
    f.id = layout.status_id(kind);
    f.fd = layout.fd;
    f.brs = layout.fd && layout.fd_brs;
    f.len = STATUS_LEN as u8;
    f.data[1] = (st.flags & 0x0F) << 4;
    f.data[2] = st.state;
    f.data[3..5].copy_from_slice(&st.rejected.to_le_bytes());
    f.data[5..7].copy_from_slice(&st.tick16.to_le_bytes());
    if layout.big_endian {
        swap_pairs(&mut f.data[3..7]);
    }
    tx.protect(&mut f.data[..STATUS_LEN]);
    f
}

/// Receiver of the peer's status frames.
#[derive(Clone, Copy, Debug)]
pub struct StatusRx {
    id: CanId,
    big_endian: bool,
    rx: E2eRx,
    /// The last status accepted.
    pub last: Option<Status>,
    /// Status frames accepted.
    pub received: u64,
    /// Status frames rejected (length, CRC, counter).
    pub rejected: u64,
}

impl StatusRx {
    /// A receiver for the status frames of `kind`'s sender.
    pub fn new(layout: &CanLayout, kind: MessageKind) -> Self {
        Self {
            id: layout.status_id(kind),
            big_endian: layout.big_endian,
            rx: E2eRx::new(layout.status_data_id(kind)).with_max_delta(e2e::MAX_COUNTER),
            last: None,
            received: 0,
            rejected: 0,
        }
    }

    /// True if `id` is the status id this receiver listens to.
    pub fn owns(&self, id: CanId) -> bool {
        id == self.id
    }

    /// Takes one frame of the status id; returns the status if accepted.
    pub fn feed(&mut self, data: &[u8]) -> Option<Status> {
        if data.len() != STATUS_LEN || !self.rx.check(data).is_accepted() {
            self.rejected += 1;
            return None;
        }
        let u16_at = |i: usize| {
            if self.big_endian {
                u16::from_be_bytes([data[i], data[i + 1]])
            } else {
                u16::from_le_bytes([data[i], data[i + 1]])
            }
        };
        let st = Status {
            state: data[2],
            flags: data[1] >> 4,
            rejected: u16_at(3),
            tick16: u16_at(5),
        };
        self.received += 1;
        self.last = Some(st);
        Some(st)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;

    fn xorshift(state: &mut u32) -> u32 {
        let mut x = *state;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *state = x;
        x
    }

    fn random_sample(s: &mut u32, tick: u32) -> SensorSample {
        let mut adc_counts = [0i16; AXES];
        for c in adc_counts.iter_mut() {
            *c = xorshift(s) as i16;
        }
        SensorSample {
            tick,
            flags: xorshift(s) as u16 & SAMPLE_FLAGS_ON_WIRE,
            adc_counts,
        }
    }

    fn random_command(s: &mut u32, tick: u32) -> CurrentCommand {
        let mut coil_counts = [0u16; COILS];
        for c in coil_counts.iter_mut() {
            *c = xorshift(s) as u16;
        }
        CurrentCommand {
            answers_tick: tick,
            flags: xorshift(s) as u16 & COMMAND_FLAGS_ON_WIRE,
            coil_counts,
        }
    }

    fn sample(tick: u32) -> SensorSample {
        SensorSample {
            tick,
            flags: 0,
            adc_counts: [1, -2, 3, -4, 5],
        }
    }

    fn command(tick: u32) -> CurrentCommand {
        CurrentCommand {
            answers_tick: tick,
            flags: command_flags::ENABLE,
            coil_counts: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19],
        }
    }

    /// Feeds a whole group; returns the message if the last frame completed one.
    fn feed_all<M: CanMessage>(d: &mut Decoder<M>, g: &FrameGroup) -> Option<M> {
        let mut out = None;
        for (k, f) in g.as_slice().iter().enumerate() {
            let r = d.feed_frame(f);
            if k + 1 < g.len() {
                assert!(r.message().is_none(), "completed early at frame {k}");
            } else {
                out = r.message();
            }
        }
        out
    }

    fn round_trip<M: CanMessage + PartialEq + core::fmt::Debug>(
        layout: &CanLayout,
        gen: fn(&mut u32, u32) -> M,
    ) {
        let mut enc = Encoder::<M>::new(layout).unwrap();
        let mut dec = Decoder::<M>::new(layout).unwrap();
        let mut s = 0xC0FF_EE11;
        let mut tick = xorshift(&mut s);
        dec.set_tick_reference(tick.wrapping_sub(1));
        for i in 0..3000u32 {
            // Random walk, both directions, across the 16-bit and 32-bit wraps.
            let step = (xorshift(&mut s) % 65535) as i32 - 32767;
            if i > 0 {
                tick = tick.wrapping_add(step as u32);
            }
            let m = gen(&mut s, tick);
            let g = enc.encode(&m);
            assert_eq!(g.len(), layout.frames(M::KIND));
            for f in g.as_slice() {
                assert_eq!(f.fd, layout.fd);
                assert_eq!(f.len as usize, layout.frame_len(M::KIND));
                assert!(f.data[f.len as usize..].iter().all(|&b| b == 0));
            }
            assert_eq!(feed_all(&mut dec, &g), Some(m), "message {i}");
        }
        let st = dec.stats();
        assert_eq!(st.messages, 3000);
        assert_eq!(
            st.rejected_crc + st.rejected_repeated + st.rejected_sequence,
            0
        );
        assert_eq!(
            st.rejected_length + st.foreign_ignored + st.groups_discarded,
            0
        );
    }

    #[test]
    fn random_round_trip_classic_and_fd() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            round_trip::<SensorSample>(&layout, random_sample);
            round_trip::<CurrentCommand>(&layout, random_command);
        }
        let ext = CanLayout {
            sensor_base_id: CanId::Extended(0x18FF_0000),
            command_base_id: CanId::Extended(0x18FF_0100),
            data_ids: DataIds::Explicit {
                sensor_base: 0x5000,
                command_base: 0x6000,
            },
            ..CanLayout::CLASSIC
        };
        round_trip::<SensorSample>(&ext, random_sample);
        round_trip::<CurrentCommand>(&ext, random_command);
        for base in [CanLayout::CLASSIC, CanLayout::FD, ext] {
            let be = CanLayout {
                big_endian: true,
                ..base
            };
            round_trip::<SensorSample>(&be, random_sample);
            round_trip::<CurrentCommand>(&be, random_command);
        }
    }

    #[test]
    fn big_endian_swaps_every_16_bit_field_and_nothing_else() {
        let s = SensorSample {
            tick: 0x0001_ABCD,
            flags: sample_flags::FAULT,
            adc_counts: [0x0102, -2, 0x0304, 0x0506, 0x0708],
        };
        let be = CanLayout {
            big_endian: true,
            ..CanLayout::FD
        };
        let g = Encoder::<SensorSample>::new(&be)
            .unwrap()
            .encode_with_counter(&s, 3);
        let p = g.as_slice()[0].payload();
        assert_eq!(
            &p[1..],
            &[0x23, 0xAB, 0xCD, 0x01, 0x02, 0xFF, 0xFE, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0, 0]
        );
        // A little-endian receiver takes the same frame: the CRC passes
        // (the data id is the same), the values are byte-swapped garbage.
        let mut le = Decoder::<SensorSample>::new(&CanLayout::FD).unwrap();
        let m = le.feed_frame(&g.as_slice()[0]).message().unwrap();
        assert_eq!(m.adc_counts[0], 0x0201);
        // Status frames too.
        let st = Status {
            state: 1,
            flags: 2,
            rejected: 0x1234,
            tick16: 0xBEEF,
        };
        let mut tx = e2e::E2eTx::new(be.status_data_id(MessageKind::Sensor));
        let f = encode_status(&be, MessageKind::Sensor, &mut tx, &st);
        assert_eq!(&f.payload()[3..7], &[0x12, 0x34, 0xBE, 0xEF]);
        let mut rx = StatusRx::new(&be, MessageKind::Sensor);
        assert_eq!(rx.feed(f.payload()), Some(st));
    }

    #[test]
    fn frame_counts_and_lengths() {
        let c = CanLayout::CLASSIC;
        assert_eq!(
            Encoder::<SensorSample>::new(&c)
                .unwrap()
                .encode(&sample(0))
                .len(),
            2
        );
        assert_eq!(
            Encoder::<CurrentCommand>::new(&c)
                .unwrap()
                .encode(&command(0))
                .len(),
            4
        );
        let f = CanLayout::FD;
        let g = Encoder::<SensorSample>::new(&f).unwrap().encode(&sample(0));
        assert_eq!((g.len(), g.as_slice()[0].len), (1, 16));
        let g = Encoder::<CurrentCommand>::new(&f)
            .unwrap()
            .encode(&command(0));
        assert_eq!((g.len(), g.as_slice()[0].len), (1, 24));
        assert!(g.as_slice()[0].brs);
    }

    #[test]
    fn layout_bytes_are_as_documented() {
        let s = SensorSample {
            tick: 0x0001_ABCD,
            flags: sample_flags::FAULT,
            adc_counts: [0x0102, -2, 0x0304, 0x0506, 0x0708],
        };
        let g = Encoder::<SensorSample>::new(&CanLayout::CLASSIC)
            .unwrap()
            .encode_with_counter(&s, 9);
        let f = g.as_slice();
        assert_eq!(f[0].id, CanId::Standard(0x100));
        assert_eq!(f[1].id, CanId::Standard(0x101));
        assert_eq!(
            &f[0].payload()[1..],
            &[0x29, 0xCD, 0xAB, 0x02, 0x01, 0xFE, 0xFF]
        );
        assert_eq!(
            &f[1].payload()[1..],
            // High nibble of byte 1: the tick's low nibble (0xD of 0xABCD).
            &[0xD9, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07]
        );
        assert_eq!(f[0].data[0], e2e::frame_crc(0x100, f[0].payload()));
        assert_eq!(f[1].data[0], e2e::frame_crc(0x101, f[1].payload()));

        let g = Encoder::<SensorSample>::new(&CanLayout::FD)
            .unwrap()
            .encode_with_counter(&s, 3);
        let p = g.as_slice()[0].payload();
        assert_eq!(g.as_slice()[0].id, CanId::Standard(0x110));
        assert_eq!(
            &p[1..],
            &[0x23, 0xCD, 0xAB, 0x02, 0x01, 0xFE, 0xFF, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07, 0, 0]
        );

        let c = CurrentCommand {
            answers_tick: 7,
            flags: command_flags::READY | command_flags::FAULT,
            coil_counts: [1, 2, 3, 4, 5, 6, 7, 8, 9, 0xFFFF],
        };
        let g = Encoder::<CurrentCommand>::new(&CanLayout::CLASSIC)
            .unwrap()
            .encode_with_counter(&c, 14);
        let f = g.as_slice();
        assert_eq!(&f[0].payload()[1..], &[0x5E, 7, 0, 1, 0, 2, 0]);
        assert_eq!(&f[1].payload()[1..], &[0x7E, 3, 0, 4, 0, 5, 0]);
        assert_eq!(&f[2].payload()[1..], &[0x7E, 6, 0, 7, 0, 8, 0]);
        assert_eq!(&f[3].payload()[1..], &[0x7E, 9, 0, 0xFF, 0xFF, 0, 0]);
        assert_eq!(f[3].id, CanId::Standard(0x203));
    }

    #[test]
    fn handshake_and_run_start_decode_exactly() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
            let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
            let ready = CurrentCommand::ready();
            assert_eq!(feed_all(&mut dec, &enc.encode(&ready)), Some(ready));
            for t in 0..5 {
                assert_eq!(
                    feed_all(&mut dec, &enc.encode(&command(t))),
                    Some(command(t))
                );
            }
        }
    }

    #[test]
    fn tick_wraps_at_65536() {
        let mut enc = Encoder::<SensorSample>::new(&CanLayout::CLASSIC).unwrap();
        let mut dec = Decoder::<SensorSample>::new(&CanLayout::CLASSIC).unwrap();
        dec.set_tick_reference(65_500);
        for t in 65_501..65_600u32 {
            assert_eq!(feed_all(&mut dec, &enc.encode(&sample(t))).unwrap().tick, t);
        }
        // Around the u32 wrap too.
        dec.set_tick_reference(u32::MAX - 3);
        for t in (u32::MAX - 2..=u32::MAX).chain(0..3) {
            assert_eq!(feed_all(&mut dec, &enc.encode(&sample(t))).unwrap().tick, t);
        }
        // Nearest, also backwards; a jump of 40000 is taken as -25536.
        dec.set_tick_reference(100_000);
        assert_eq!(
            feed_all(&mut dec, &enc.encode(&sample(99_000)))
                .unwrap()
                .tick,
            99_000
        );
        assert_eq!(
            feed_all(&mut dec, &enc.encode(&sample(139_000)))
                .unwrap()
                .tick,
            139_000 - 65_536
        );
    }

    #[test]
    fn wrong_crc_is_rejected() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            let mut enc = Encoder::<SensorSample>::new(&layout).unwrap();
            let mut dec = Decoder::<SensorSample>::new(&layout).unwrap();
            assert!(feed_all(&mut dec, &enc.encode(&sample(0))).is_some());
            let mut g = enc.encode(&sample(1));
            let last = g.len() - 1;
            g.as_mut_slice()[last].data[5] ^= 0x10;
            assert_eq!(feed_all(&mut dec, &g), None);
            assert_eq!(dec.stats().rejected_crc, 1);
            // A frame with the data id of another frame fails too (masquerade).
            let mut g = enc.encode(&sample(2));
            let f = &mut g.as_mut_slice()[0];
            f.id = CanId::Standard(f.id.raw() as u16 + 0x20);
            let mut other = Decoder::<SensorSample>::new(&CanLayout {
                sensor_base_id: f.id,
                ..layout
            })
            .unwrap();
            assert_eq!(other.feed_frame(f), Decoded::Rejected(Rejection::Crc));
        }
    }

    #[test]
    fn repeated_counter_is_rejected() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
            let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
            let g = enc.encode(&command(0));
            assert_eq!(feed_all(&mut dec, &g), Some(command(0)));
            // The same frames again: stale.
            for f in g.as_slice() {
                assert_eq!(dec.feed_frame(f), Decoded::Rejected(Rejection::Repeated));
            }
            assert_eq!(dec.stats().rejected_repeated, g.len() as u64);
            assert_eq!(dec.stats().groups_discarded, 0);
            // Traffic goes on.
            assert_eq!(
                feed_all(&mut dec, &enc.encode(&command(1))),
                Some(command(1))
            );
        }
    }

    #[test]
    fn skipped_counter_is_rejected_and_resynchronises() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            let mut enc = Encoder::<SensorSample>::new(&layout).unwrap();
            let mut dec = Decoder::<SensorSample>::new(&layout).unwrap();
            assert!(feed_all(&mut dec, &enc.encode(&sample(0))).is_some());
            let _lost = enc.encode(&sample(1));
            let g = enc.encode(&sample(2));
            for f in g.as_slice() {
                assert_eq!(dec.feed_frame(f), Decoded::Rejected(Rejection::Sequence));
            }
            assert_eq!(dec.stats().rejected_sequence, g.len() as u64);
            assert_eq!(feed_all(&mut dec, &enc.encode(&sample(3))), Some(sample(3)));
            assert_eq!(dec.stats().messages, 2);
        }
    }

    #[test]
    fn max_delta_two_accepts_a_gap_of_one() {
        let layout = CanLayout {
            max_delta_counter: 2,
            ..CanLayout::CLASSIC
        };
        let mut enc = Encoder::<SensorSample>::new(&layout).unwrap();
        let mut dec = Decoder::<SensorSample>::new(&layout).unwrap();
        assert!(feed_all(&mut dec, &enc.encode(&sample(0))).is_some());
        let _lost = enc.encode(&sample(1));
        assert_eq!(feed_all(&mut dec, &enc.encode(&sample(2))), Some(sample(2)));
    }

    #[test]
    fn wrong_length_and_wrong_kind_are_rejected() {
        // Classic layout: a 7-byte frame, an FD frame of 8, a remote frame.
        let layout = CanLayout::CLASSIC;
        let mut enc = Encoder::<SensorSample>::new(&layout).unwrap();
        let mut dec = Decoder::<SensorSample>::new(&layout).unwrap();
        let g = enc.encode(&sample(0));
        let f0 = g.as_slice()[0];
        assert_eq!(
            dec.feed(f0.id, &f0.payload()[..7], false),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(
            dec.feed(f0.id, f0.payload(), true),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(
            dec.feed(f0.id, &[], false),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(dec.stats().rejected_length, 3);
        assert_eq!(feed_all(&mut dec, &g), Some(sample(0)));

        // FD layout: 12 and 20 bytes, and a classic frame of the right id.
        let layout = CanLayout::FD;
        let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
        let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
        let g = enc.encode(&command(0));
        let f = g.as_slice()[0];
        let mut long = [0u8; 32];
        long[..24].copy_from_slice(f.payload());
        assert_eq!(
            dec.feed(f.id, &long, true),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(
            dec.feed(f.id, &f.payload()[..20], true),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(
            dec.feed(f.id, &f.payload()[..8], false),
            Decoded::Rejected(Rejection::Length)
        );
        assert_eq!(dec.stats().rejected_length, 3);
        assert_eq!(dec.feed_frame(&f), Decoded::Message(command(0)));
    }

    #[test]
    fn foreign_ids_are_ignored_and_counted_apart() {
        let layout = CanLayout::CLASSIC;
        let mut enc = Encoder::<SensorSample>::new(&layout).unwrap();
        let mut dec = Decoder::<SensorSample>::new(&layout).unwrap();
        let g = enc.encode(&sample(0));
        let f = g.as_slice();
        assert_eq!(dec.feed_frame(&f[0]), Decoded::Pending);
        // Foreign ids in the middle of a group do not disturb it: another
        // id, the command ids, the same number as an extended id.
        assert_eq!(
            dec.feed(CanId::Standard(0x7FF), &[1, 2, 3], false),
            Decoded::Foreign
        );
        assert_eq!(
            dec.feed(CanId::Standard(0x200), f[1].payload(), false),
            Decoded::Foreign
        );
        assert_eq!(
            dec.feed(CanId::Extended(0x101), f[1].payload(), false),
            Decoded::Foreign
        );
        assert_eq!(
            dec.feed(CanId::Standard(0x102), f[1].payload(), false),
            Decoded::Foreign
        );
        assert_eq!(dec.feed_frame(&f[1]), Decoded::Message(sample(0)));
        let st = dec.stats();
        assert_eq!(st.foreign_ignored, 4);
        assert_eq!(
            st.rejected_crc + st.rejected_length + st.groups_discarded,
            0
        );
    }

    #[test]
    fn corrupted_middle_frame_discards_the_classic_group() {
        let layout = CanLayout::CLASSIC;
        let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
        let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
        assert!(feed_all(&mut dec, &enc.encode(&command(0))).is_some());
        let mut g = enc.encode(&command(1));
        g.as_mut_slice()[1].data[4] ^= 0x80;
        let f = g.as_slice();
        assert_eq!(dec.feed_frame(&f[0]), Decoded::Pending);
        assert_eq!(dec.feed_frame(&f[1]), Decoded::Rejected(Rejection::Crc));
        assert_eq!(dec.feed_frame(&f[2]), Decoded::Dropped);
        assert_eq!(dec.feed_frame(&f[3]), Decoded::Dropped);
        assert_eq!(dec.stats().groups_discarded, 1);
        // Max delta 1: frame 1 of the next group shows a step of 2 in its
        // slot, so that group is lost as well (and counted once); the one
        // after is accepted.
        assert_eq!(feed_all(&mut dec, &enc.encode(&command(2))), None);
        assert_eq!(dec.stats().rejected_sequence, 1);
        assert_eq!(dec.stats().groups_discarded, 2);
        assert_eq!(
            feed_all(&mut dec, &enc.encode(&command(3))),
            Some(command(3))
        );
        let st = dec.stats();
        assert_eq!(
            (st.messages, st.rejected_crc, st.groups_discarded),
            (2, 1, 2)
        );
    }

    #[test]
    fn lost_frame_discards_its_group_when_the_next_starts() {
        let layout = CanLayout {
            max_delta_counter: 2,
            ..CanLayout::CLASSIC
        };
        let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
        let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
        let g = enc.encode(&command(0));
        for f in &g.as_slice()[..3] {
            assert_eq!(dec.feed_frame(f), Decoded::Pending);
        }
        // Frame 3 never arrives; the next group completes on its own.
        assert_eq!(
            feed_all(&mut dec, &enc.encode(&command(1))),
            Some(command(1))
        );
        assert_eq!(dec.stats().groups_discarded, 1);
        assert_eq!(dec.stats().messages, 1);
    }

    #[test]
    fn frames_of_a_group_may_arrive_in_any_order() {
        let layout = CanLayout::CLASSIC;
        let mut enc = Encoder::<CurrentCommand>::new(&layout).unwrap();
        let mut dec = Decoder::<CurrentCommand>::new(&layout).unwrap();
        let g = enc.encode(&command(0));
        let f = g.as_slice();
        for k in [2, 0, 3] {
            assert_eq!(dec.feed_frame(&f[k]), Decoded::Pending);
        }
        assert_eq!(dec.feed_frame(&f[1]), Decoded::Message(command(0)));
    }

    #[test]
    fn status_frames_round_trip_and_reject_corruption() {
        for layout in [CanLayout::CLASSIC, CanLayout::FD] {
            assert_eq!(layout.validate(), Ok(()));
            let mut tx = e2e::E2eTx::new(layout.status_data_id(MessageKind::Sensor));
            let mut rx = StatusRx::new(&layout, MessageKind::Sensor);
            let st = Status {
                state: 1,
                flags: sample_flags::AMP_OFF as u8,
                rejected: 513,
                tick16: 0xBEEF,
            };
            let f = encode_status(&layout, MessageKind::Sensor, &mut tx, &st);
            assert_eq!(f.id, layout.status_id(MessageKind::Sensor));
            assert!(rx.owns(f.id));
            // Not one of the message ids of either direction.
            let dec = Decoder::<SensorSample>::new(&layout).unwrap();
            assert!(!dec.owns(f.id));
            assert_eq!(rx.feed(f.payload()), Some(st));
            for bit in 0..64 {
                let mut g = encode_status(&layout, MessageKind::Sensor, &mut tx, &st);
                g.data[bit / 8] ^= 1 << (bit % 8);
                assert_eq!(rx.feed(g.payload()), None, "bit {bit}");
            }
            assert_eq!(rx.received, 1);
            assert_eq!(rx.rejected, 64);
            assert_eq!(rx.feed(&[0; 7]), None);
        }
        assert_eq!(
            CanLayout::CLASSIC.status_id(MessageKind::Sensor),
            CanId::Standard(0x102)
        );
        assert_eq!(
            CanLayout::CLASSIC.status_id(MessageKind::Command),
            CanId::Standard(0x204)
        );
        // Commands right behind the sensors' status frame would collide.
        let bad = CanLayout {
            command_base_id: CanId::Standard(0x102),
            ..CanLayout::CLASSIC
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn flags_beyond_the_nibble_do_not_travel() {
        let mut enc = Encoder::<SensorSample>::new(&CanLayout::FD).unwrap();
        let mut dec = Decoder::<SensorSample>::new(&CanLayout::FD).unwrap();
        let s = SensorSample {
            flags: 0xFFFF,
            ..sample(0)
        };
        let got = feed_all(&mut dec, &enc.encode(&s)).unwrap();
        assert_eq!(
            got.flags,
            sample_flags::END | sample_flags::FAULT | sample_flags::AMP_OFF
        );
    }

    #[test]
    fn layout_validation() {
        assert_eq!(CanLayout::CLASSIC.validate(), Ok(()));
        assert_eq!(CanLayout::FD.validate(), Ok(()));
        assert_eq!(CanLayout::default(), CanLayout::CLASSIC);
        assert_eq!(CanLayout::preset(true), CanLayout::FD);
        type Check = fn(&LayoutError) -> bool;
        let overlap: Check = |e| matches!(e, LayoutError::IdsOverlap { .. });
        let range: Check = |e| matches!(e, LayoutError::IdOutOfRange { .. });
        let clash_0x100: Check = |e| *e == LayoutError::DataIdClash { data_id: 0x100 };
        let (c, f) = (CanLayout::CLASSIC, CanLayout::FD);
        let cmd = |base: CanLayout, id: CanId| CanLayout {
            command_base_id: id,
            ..base
        };
        let explicit = |sensor_base, command_base| DataIds::Explicit {
            sensor_base,
            command_base,
        };
        let std_id = CanId::Standard;
        let ext_id = CanId::Extended;
        // Each layout and what `validate` must say: `None` Ok, `Some` this
        // error.
        let cases: [(CanLayout, Option<Check>); 15] = [
            (cmd(c, std_id(0x101)), Some(overlap)),
            (cmd(c, std_id(0x0FF)), Some(overlap)),
            // Touching, not overlapping, is fine (each direction's status
            // frame follows its message frames); an FD layout needs two ids
            // each.
            (cmd(c, std_id(0x103)), None),
            (cmd(c, std_id(0x102)), Some(overlap)),
            (cmd(f, std_id(0x112)), None),
            (cmd(c, std_id(0x7FC)), Some(range)),
            (cmd(c, std_id(0x7FB)), None),
            (
                CanLayout {
                    sensor_base_id: std_id(0x800),
                    ..f
                },
                Some(range),
            ),
            // Same number, different kinds: the ids do not overlap, but the
            // derived data ids clash; explicit data ids resolve it.
            (cmd(c, ext_id(0x100)), Some(clash_0x100)),
            (
                CanLayout {
                    data_ids: explicit(0x100, 0x200),
                    ..cmd(c, ext_id(0x100))
                },
                None,
            ),
            (cmd(c, ext_id(0x1_0100)), Some(clash_0x100)),
            (
                CanLayout {
                    data_ids: explicit(5, 6),
                    ..c
                },
                Some(|e| *e == LayoutError::DataIdClash { data_id: 6 }),
            ),
            (
                CanLayout {
                    data_ids: explicit(0, 0xFFFE),
                    ..c
                },
                Some(|e| matches!(e, LayoutError::DataIdOutOfRange { .. })),
            ),
            (
                CanLayout {
                    max_delta_counter: 0,
                    ..c
                },
                Some(|e| *e == LayoutError::MaxDeltaCounter(0)),
            ),
            (
                CanLayout {
                    max_delta_counter: 15,
                    ..c
                },
                Some(|e| *e == LayoutError::MaxDeltaCounter(15)),
            ),
        ];
        for (i, (l, check)) in cases.iter().enumerate() {
            match (l.validate(), check) {
                (Ok(()), None) => {}
                (Err(e), Some(expected)) => assert!(expected(&e), "case {i}: {e}"),
                (r, _) => panic!("case {i}: {r:?}"),
            }
        }
        let bad = |l: CanLayout| l.validate().unwrap_err();
        assert!(Encoder::<SensorSample>::new(&CanLayout {
            max_delta_counter: 0,
            ..CanLayout::FD
        })
        .is_err());
        let msg = std::format!(
            "{}",
            bad(CanLayout {
                command_base_id: CanId::Standard(0x101),
                ..CanLayout::CLASSIC
            })
        );
        assert!(
            msg.contains("0x100") && msg.contains("0x101") && msg.contains("apart"),
            "{msg}"
        );
    }
}
