//! ASAM MDF 4.1 recordings (`.mf4`, the format of asammdf, CANape and
//! friends), written by hand: a streaming [`Writer`] for the rig's plant
//! trace (one "main" channel group at full rate plus a few small "side"
//! groups such as events) and a [`read`]er of what it writes, including
//! the unfinished file of a writer that died.
//!
//! # Blocks written
//!
//! Only MDF 4.1 blocks, all little-endian, every block starting at an
//! 8-byte aligned file offset (gaps are zero bytes):
//!
//! - **ID** (64 bytes at offset 0, not a regular block): `id_file`
//!   `"UnFinMF "` and `id_unfin_flags` = 0x05 (update cycle counters, update
//!   the length of the last DT block) while writing; `"MDF     "` and 0 after
//!   [`Writer::finish`]. `id_vers` `"4.10    "`, `id_ver` 410, `id_prog`
//!   [`Header::program`].
//! - **HD** at offset 64: start time ([`Header::start_time_ns`], UTC,
//!   `hd_time_flags` 0), first DG, the FH, and an **MD** comment
//!   `<HDcomment><TX>…</TX></HDcomment>` ([`Header::comment`], omitted when
//!   empty).
//! - **FH** (file history, mandatory) with an **MD** comment
//!   `<FHcomment>` carrying `tool_id` (the program), `tool_vendor` and
//!   `tool_version` (this crate's).
//! - Per channel group: **DG** (`dg_rec_id_size` 0: sorted, one CG per DG)
//!   → **CG** (`cg_tx_acq_name` TX = group name, `cg_md_comment` TX,
//!   `cg_cycle_count`, `cg_data_bytes` = record size, no invalidation bytes)
//!   → **CN** chain, one per channel, packed in order without gaps in the
//!   record (`cn_byte_offset` = sum of the sizes before it, `cn_bit_offset`
//!   0). Channel 0 is the master: `cn_type` 2, `cn_sync_type` 1 (time),
//!   f64 seconds; the others `cn_type` 0 (fixed length) with `cn_data_type`
//!   0 (unsigned LE), 2 (signed LE) or 4 (IEEE 754 LE). Each CN links a
//!   **TX** name, a **TX** unit (`cn_md_unit`, omitted when empty), a **TX**
//!   comment (`cn_md_comment`, omitted when empty) and, when
//!   [`ChannelSpec::value_texts`] is not empty, a **CC** of type 7 (value to
//!   text: `cc_val` the raw values ascending, `cc_ref` one TX per value and a
//!   NIL default: asammdf converts a value without an entry to the empty
//!   text).
//! - One **DT** block per DG holding all its records back to back.
//!
//! # Layout and the streaming / patch scheme
//!
//! ```text
//! 0      ID  "UnFinMF ", id_unfin_flags 0x05
//! 64     HD  -> MD (HD comment), FH -> MD, DG(main)
//!        DG(main) -> CG -> CN... (+ TX, CC)        written by Writer::create
//!        DT(main)  header length 24, records appended by Writer::push
//!        ---------------------------------- Writer::finish appends:
//!        DG(side 0) -> CG -> CN... -> DT, DG(side 1) ...
//! ```
//!
//! [`Writer::create`] writes the ID, HD, FH, the main group's metadata and
//! the main DT block's header, and flushes them, so a fresh file is already
//! readable. [`Writer::push`] encodes a record into a reused buffer and
//! appends it to the DT block through a 1 MiB `BufWriter` (no allocation per
//! record). [`Writer::finish`] then (1) flushes, (2) patches the main DT
//! length and `cg_cycle_count` in place and turns the ID into a finished one
//! (`"MDF     "`, flags 0), (3) appends the side groups (buffered in memory by
//! [`Writer::push_side`]) with their own DT blocks and (4) links them behind
//! the main DG (`dg_dg_next`), then syncs. A crash at any point leaves a
//! readable file: before (2) an unfinished file whose main DT block is the
//! last block, so its length follows from the file size (what asammdf's
//! finalisation does too; a partial last record is dropped), after (2) a
//! finished file whose side groups appear once (4) is done.
//!
//! [`read`] reads such files (sorted DGs with one CG, one DT each, fixed
//! length channels of the types of [`DataType`], no conversion, a 1:1 one
//! or value to text), finished or not; anything else is an [`MdfError`],
//! never a panic.
#![warn(missing_docs)]

mod blocks;
mod reader;
mod writer;

use std::fmt;
use std::path::PathBuf;

pub use reader::read;
pub use writer::Writer;

/// The number type of a channel's raw value in the record (little-endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// IEEE 754 binary64.
    F64,
    /// IEEE 754 binary32 (a pushed f64 is rounded to nearest; a finite value
    /// beyond the f32 range is an error).
    F32,
    /// Unsigned 8 bits.
    U8,
    /// Unsigned 16 bits.
    U16,
    /// Unsigned 32 bits.
    U32,
    /// Unsigned 64 bits (values at or above 2^53 only where f64 holds them
    /// exactly, which every integral f64 is).
    U64,
    /// Signed 8 bits.
    I8,
    /// Signed 16 bits.
    I16,
    /// Signed 32 bits.
    I32,
    /// Signed 64 bits (see [`DataType::U64`]).
    I64,
}

impl DataType {
    /// Every data type, for tests and tables.
    pub const ALL: [DataType; 10] = [
        DataType::F64,
        DataType::F32,
        DataType::U8,
        DataType::U16,
        DataType::U32,
        DataType::U64,
        DataType::I8,
        DataType::I16,
        DataType::I32,
        DataType::I64,
    ];

    /// Size of the raw value in the record, in bytes.
    pub fn size_bytes(self) -> usize {
        match self {
            DataType::U8 | DataType::I8 => 1,
            DataType::U16 | DataType::I16 => 2,
            DataType::F32 | DataType::U32 | DataType::I32 => 4,
            DataType::F64 | DataType::U64 | DataType::I64 => 8,
        }
    }

    /// Whether this is an integer type (pushed values must be integral and
    /// in range).
    pub fn is_integer(self) -> bool {
        !matches!(self, DataType::F64 | DataType::F32)
    }

    /// The lowest-case Rust name of the type (`"u16"`).
    pub fn name(self) -> &'static str {
        match self {
            DataType::F64 => "f64",
            DataType::F32 => "f32",
            DataType::U8 => "u8",
            DataType::U16 => "u16",
            DataType::U32 => "u32",
            DataType::U64 => "u64",
            DataType::I8 => "i8",
            DataType::I16 => "i16",
            DataType::I32 => "i32",
            DataType::I64 => "i64",
        }
    }
}

impl fmt::Display for DataType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One channel of a group: its name, unit, comment, raw type and an
/// optional value-to-text table.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    /// Channel name (unique within the group, not empty).
    pub name: String,
    /// Physical unit (`"m"`, `"A"`, `"s"`); empty: none.
    pub unit: String,
    /// Free-text comment; empty: none.
    pub comment: String,
    /// Raw type in the record.
    pub data_type: DataType,
    /// value-to-text conversion (MDF CC type 7, "value to text"): raw value
    /// -> text; empty: none. Raw values must be distinct and below 2^53
    /// (they are stored as f64). The CC's default text is NIL: a raw value
    /// without an entry converts to the empty text (asammdf); [`read`]
    /// returns raw values and this table, so nothing is lost.
    pub value_texts: Vec<(u64, String)>,
}

impl ChannelSpec {
    /// A channel without comment and value texts.
    pub fn new(name: &str, unit: &str, data_type: DataType) -> ChannelSpec {
        ChannelSpec {
            name: name.to_owned(),
            unit: unit.to_owned(),
            comment: String::new(),
            data_type,
            value_texts: Vec::new(),
        }
    }

    /// The master channel every group starts with: time in seconds, f64.
    pub fn time_s(name: &str) -> ChannelSpec {
        ChannelSpec::new(name, "s", DataType::F64)
    }

    /// This channel with `comment`.
    pub fn with_comment(mut self, comment: &str) -> ChannelSpec {
        self.comment = comment.to_owned();
        self
    }

    /// This channel with a value-to-text table.
    pub fn with_value_texts(mut self, texts: &[(u64, &str)]) -> ChannelSpec {
        self.value_texts = texts.iter().map(|&(v, t)| (v, t.to_owned())).collect();
        self
    }
}

/// A channel group: one record layout, one DG/CG in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupSpec {
    /// Group name (the CG's acquisition name).
    pub name: String,
    /// Free-text comment; empty: none.
    pub comment: String,
    /// The channels in record order. Channel 0 of every group is its master
    /// channel: time in s, F64 (cn_type 2 master, cn_sync_type 1 time,
    /// unit `"s"`, no value texts); the writer checks this.
    pub channels: Vec<ChannelSpec>,
}

impl GroupSpec {
    /// A group without comment.
    pub fn new(name: &str, channels: Vec<ChannelSpec>) -> GroupSpec {
        GroupSpec {
            name: name.to_owned(),
            comment: String::new(),
            channels,
        }
    }

    /// This group with `comment`.
    pub fn with_comment(mut self, comment: &str) -> GroupSpec {
        self.comment = comment.to_owned();
        self
    }
}

/// File-level information: the ID block's program, the HD comment and
/// start time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// Program identifier for the ID block (`id_prog`), at most 8 ASCII
    /// characters, e.g. `"amb-hil"`; also the FH `tool_id`.
    pub program: String,
    /// File comment (HD comment, as the `TX` of an `HDcomment` MD block).
    pub comment: String,
    /// Start of the recording, ns since the Unix epoch, UTC
    /// (`hd_start_time_ns`).
    pub start_time_ns: u64,
}

/// Everything [`read`] found in a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The ID block's program identifier, trailing blanks removed.
    pub program: String,
    /// The HD comment's text (empty if none).
    pub header_comment: String,
    /// `hd_start_time_ns`: ns since the Unix epoch.
    pub start_time_ns: u64,
    /// False for the unfinished file of a writer that never reached
    /// [`Writer::finish`] (`id_file` `"UnFinMF "`): its record counts come
    /// from the file size, a partial last record is dropped, and side groups
    /// are missing.
    pub finished: bool,
    /// The channel groups in file order (the writer's main group first,
    /// then its side groups in order).
    pub groups: Vec<GroupData>,
}

impl Recording {
    /// The first group named `name`.
    pub fn group(&self, name: &str) -> Option<&GroupData> {
        self.groups.iter().find(|g| g.name == name)
    }
}

/// One channel group as read.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupData {
    /// The CG's acquisition name.
    pub name: String,
    /// The CG's comment (empty if none).
    pub comment: String,
    /// The channels in CN order (the master first, as this crate writes).
    pub channels: Vec<ChannelData>,
}

impl GroupData {
    /// The first channel named `name`.
    pub fn channel(&self, name: &str) -> Option<&ChannelData> {
        self.channels.iter().find(|c| c.name == name)
    }

    /// Number of records (the length of every channel's values).
    pub fn records(&self) -> usize {
        self.channels.first().map_or(0, |c| c.values.len())
    }
}

/// One channel as read: its description and every raw value as f64.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelData {
    /// Channel name.
    pub name: String,
    /// Unit (empty if none).
    pub unit: String,
    /// Comment (empty if none).
    pub comment: String,
    /// Raw type in the record.
    pub data_type: DataType,
    /// Whether this is the group's master channel (`cn_type` 2).
    pub master: bool,
    /// The raw values, one per record, as f64 (exact for every type except
    /// u64/i64 values beyond 2^53 that another writer put there; this
    /// crate's writer only writes values that f64 holds exactly).
    pub values: Vec<f64>,
    /// The value-to-text table (CC type 7), raw value -> text, in file
    /// order; empty if none.
    pub value_texts: Vec<(u64, String)>,
}

impl ChannelData {
    /// The text for a raw value from [`ChannelData::value_texts`].
    pub fn text_of(&self, raw: f64) -> Option<&str> {
        self.value_texts
            .iter()
            .find(|(v, _)| (*v as f64).to_bits() == raw.to_bits())
            .map(|(_, t)| t.as_str())
    }
}

/// What went wrong, naming the file and the group/channel concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MdfError {
    /// An I/O operation on the file failed.
    #[error("{}: {op}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`"writing records"`).
        op: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not MDF 4 or is damaged / truncated.
    #[error("{}: not a readable MDF 4 file: {what} (at byte {offset})", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// File offset of the offending block or field.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// Valid MDF that uses something this reader does not read (another
    /// version, compressed or listed data blocks, unsorted groups, bit
    /// fields, other conversions...).
    #[error("{}: unsupported MDF content: {what} (at byte {offset})", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// File offset of the offending block or field.
        offset: u64,
        /// What is not supported.
        what: String,
    },
    /// A pushed value does not fit its channel's type (nothing was written
    /// for that record).
    #[error(
        "{}: group '{group}', channel '{channel}' ({data_type}): value {value:?} {what}",
        path.display()
    )]
    Value {
        /// The file being written.
        path: PathBuf,
        /// Group name.
        group: String,
        /// Channel name.
        channel: String,
        /// The channel's type.
        data_type: DataType,
        /// The offending value.
        value: f64,
        /// What is wrong with it (`"is not an integer"`).
        what: &'static str,
    },
    /// A pushed record has the wrong number of values, or names no side
    /// group (nothing was written for that record).
    #[error("{}: {what}", path.display())]
    Record {
        /// The file being written.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The header or a group specification given to [`Writer::create`] is
    /// invalid (no file was created).
    #[error("{}: invalid recording specification: {what}", path.display())]
    Spec {
        /// The file that was to be written.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}
