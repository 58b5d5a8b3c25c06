//! The streaming writer (see the crate docs for the layout and the patch
//! scheme).

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::blocks::*;
use crate::{DataType, GroupSpec, Header, MdfError};

/// Capacity of the file buffer.
const BUF_BYTES: usize = 1 << 20;

/// One channel's place in the record.
#[derive(Debug, Clone)]
struct Slot {
    name: String,
    data_type: DataType,
    offset: usize,
}

/// A group's record layout.
#[derive(Debug, Clone)]
struct Layout {
    name: String,
    slots: Vec<Slot>,
    record_bytes: usize,
}

impl Layout {
    fn of(spec: &GroupSpec) -> Layout {
        let mut offset = 0;
        let slots = spec
            .channels
            .iter()
            .map(|c| {
                let s = Slot {
                    name: c.name.clone(),
                    data_type: c.data_type,
                    offset,
                };
                offset += c.data_type.size_bytes();
                s
            })
            .collect();
        Layout {
            name: spec.name.clone(),
            slots,
            record_bytes: offset,
        }
    }

    /// Encodes one record into `rec` (`record_bytes` long); on error returns
    /// the offending channel index and what is wrong.
    fn encode(&self, values: &[f64], rec: &mut [u8]) -> Result<(), (usize, &'static str)> {
        for (i, (slot, &v)) in self.slots.iter().zip(values).enumerate() {
            let o = slot.offset;
            match slot.data_type {
                DataType::F64 => rec[o..o + 8].copy_from_slice(&v.to_le_bytes()),
                DataType::F32 => {
                    let f = v as f32;
                    if f.is_infinite() && v.is_finite() {
                        return Err((i, "is out of the range of f32"));
                    }
                    rec[o..o + 4].copy_from_slice(&f.to_le_bytes());
                }
                DataType::U8 => {
                    let x = int(v, 0.0, 256.0).map_err(|e| (i, e))? as u8;
                    rec[o] = x;
                }
                DataType::U16 => {
                    let x = int(v, 0.0, 65536.0).map_err(|e| (i, e))? as u16;
                    rec[o..o + 2].copy_from_slice(&x.to_le_bytes());
                }
                DataType::U32 => {
                    let x = int(v, 0.0, 4294967296.0).map_err(|e| (i, e))? as u32;
                    rec[o..o + 4].copy_from_slice(&x.to_le_bytes());
                }
                DataType::U64 => {
                    let x = int(v, 0.0, 18446744073709551616.0).map_err(|e| (i, e))? as u64;
                    rec[o..o + 8].copy_from_slice(&x.to_le_bytes());
                }
                DataType::I8 => {
                    let x = int(v, -128.0, 128.0).map_err(|e| (i, e))? as i8;
                    rec[o..o + 1].copy_from_slice(&x.to_le_bytes());
                }
                DataType::I16 => {
                    let x = int(v, -32768.0, 32768.0).map_err(|e| (i, e))? as i16;
                    rec[o..o + 2].copy_from_slice(&x.to_le_bytes());
                }
                DataType::I32 => {
                    let x = int(v, -2147483648.0, 2147483648.0).map_err(|e| (i, e))? as i32;
                    rec[o..o + 4].copy_from_slice(&x.to_le_bytes());
                }
                DataType::I64 => {
                    let x = int(v, -9223372036854775808.0, 9223372036854775808.0)
                        .map_err(|e| (i, e))? as i64;
                    rec[o..o + 8].copy_from_slice(&x.to_le_bytes());
                }
            }
        }
        Ok(())
    }
}

/// `v` if it is an integer in `lo..hi` (exact bounds, both powers of two).
#[inline]
fn int(v: f64, lo: f64, hi: f64) -> Result<f64, &'static str> {
    if !v.is_finite() {
        Err("is not finite (an integer channel)")
    } else if v.fract() != 0.0 {
        Err("is not an integer (an integer channel)")
    } else if v < lo || v >= hi {
        Err("is out of the channel type's range")
    } else {
        Ok(v)
    }
}

/// A side group buffered in memory until [`Writer::finish`].
struct Side {
    spec: GroupSpec,
    layout: Layout,
    data: Vec<u8>,
    records: u64,
}

/// Streams one main channel group record by record into one DT block,
/// buffers a few small side groups (events) and writes them at
/// [`Writer::finish`].
///
/// Dropping a writer without `finish` flushes its buffer and leaves an
/// unfinished file, which [`crate::read`] (and asammdf) still read.
/// After an I/O error the writer writes nothing more (every later `push`,
/// `flush` and `finish` fails): the file stays unfinished, readable up to
/// what reached it.
pub struct Writer {
    path: PathBuf,
    out: BufWriter<File>,
    /// File length once `out` is flushed.
    pos: u64,
    main: Layout,
    /// Reused record buffer.
    record: Vec<u8>,
    records: u64,
    main_dg_at: u64,
    main_cg_at: u64,
    main_dt_at: u64,
    side: Vec<Side>,
    /// An earlier write failed: the file's end is unknown, so nothing more
    /// is written (the file stays unfinished and readable).
    broken: bool,
}

impl std::fmt::Debug for Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Writer")
            .field("path", &self.path)
            .field("group", &self.main.name)
            .field("records", &self.records)
            .finish_non_exhaustive()
    }
}

impl Writer {
    /// Creates (truncates) `path` and writes the file's metadata: ID (marked
    /// unfinished), HD, FH, the `main` group's DG/CG/CN blocks and the header
    /// of its DT block, then flushes them.
    ///
    /// Streams the `main` group record by record into one DT block; `side`
    /// groups (few records, e.g. events) are buffered in memory and written
    /// at `finish`.
    ///
    /// Errors: [`MdfError::Spec`] if the header or a group is invalid
    /// (program longer than 8 ASCII characters, channel 0 not an f64 `"s"`
    /// master, empty or duplicate channel names, NUL characters, value-text
    /// keys not distinct or not below 2^53), before the file is touched;
    /// [`MdfError::Io`] if the file cannot be written.
    pub fn create(
        path: &Path,
        header: &Header,
        main: GroupSpec,
        side: Vec<GroupSpec>,
    ) -> Result<Writer, MdfError> {
        check_header(path, header)?;
        check_group(path, &main, "main group")?;
        for (i, g) in side.iter().enumerate() {
            check_group(path, g, &format!("side group {i}"))?;
        }
        let io = |op| {
            move |source| MdfError::Io {
                path: path.to_owned(),
                op,
                source,
            }
        };

        let mut b = Blocks::new(0);
        b.raw(&id_block(&header.program, false));
        let mut hd_data = Vec::with_capacity(HD_DATA);
        hd_data
            .u64(header.start_time_ns)
            .u16(0) // hd_tz_offset_min
            .u16(0) // hd_dst_offset_min
            .u8(0) // hd_time_flags: UTC, no offsets
            .u8(0) // hd_time_class: local PC time
            .u8(0) // hd_flags: angle and distance invalid
            .u8(0)
            .f64(0.0)
            .f64(0.0);
        let hd = b.block(b"##HD", HD_LINKS, &hd_data);
        debug_assert_eq!(hd, HD_AT);
        if !header.comment.is_empty() {
            let xml = format!(
                "<HDcomment xmlns=\"http://www.asam.net/mdf/v4\"><TX>{}</TX></HDcomment>",
                xml_escape(&header.comment)
            );
            let md = b.text(b"##MD", &xml);
            b.link(hd, HD_MD_COMMENT, md);
        }
        let now_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let mut fh_data = Vec::with_capacity(FH_DATA);
        fh_data.u64(now_ns).u16(0).u16(0).u8(0).zeros(3);
        let fh = b.block(b"##FH", FH_LINKS, &fh_data);
        let fh_xml = format!(
            "<FHcomment xmlns=\"http://www.asam.net/mdf/v4\"><TX>created by the amb-mdf \
             streaming writer</TX><tool_id>{}</tool_id><tool_vendor>amb-hil</tool_vendor>\
             <tool_version>{}</tool_version></FHcomment>",
            xml_escape(&header.program),
            env!("CARGO_PKG_VERSION")
        );
        let fh_md = b.text(b"##MD", &fh_xml);
        b.link(fh, FH_MD_COMMENT, fh_md);
        b.link(hd, HD_FH_FIRST, fh);

        let at = group_blocks(&mut b, &main);
        b.link(hd, HD_DG_FIRST, at.dg);
        let dt = b.block(b"##DT", 0, &[]);
        b.link(at.dg, DG_DATA, dt);

        let file = File::create(path).map_err(io("creating the file"))?;
        let mut out = BufWriter::with_capacity(BUF_BYTES, file);
        out.write_all(b.bytes())
            .map_err(io("writing the metadata"))?;
        out.flush().map_err(io("writing the metadata"))?;
        let layout = Layout::of(&main);
        Ok(Writer {
            path: path.to_owned(),
            out,
            pos: b.pos(),
            record: vec![0; layout.record_bytes],
            main: layout,
            records: 0,
            main_dg_at: at.dg,
            main_cg_at: at.cg,
            main_dt_at: dt,
            broken: false,
            side: side
                .into_iter()
                .map(|spec| Side {
                    layout: Layout::of(&spec),
                    spec,
                    data: Vec::new(),
                    records: 0,
                })
                .collect(),
        })
    }

    /// Appends one main record: one value per channel (the master's time
    /// in s first), each converted to its channel's type. Integer channels
    /// take integral values in range (exact; out of range, non-integral or
    /// non-finite is [`MdfError::Value`], never a silent wrap); an f32
    /// channel rounds to nearest (a finite value beyond f32 is an error).
    /// On error nothing of the record is written.
    pub fn push(&mut self, values: &[f64]) -> Result<(), MdfError> {
        self.check_broken()?;
        if values.len() != self.main.slots.len() {
            return Err(self.arity(&self.main, values.len()));
        }
        if let Err((i, what)) = self.main.encode(values, &mut self.record) {
            return Err(self.value_error(&self.main, i, values[i], what));
        }
        if let Err(e) = self.out.write_all(&self.record) {
            self.broken = true;
            return Err(self.io("writing records", e));
        }
        self.pos += self.record.len() as u64;
        self.records += 1;
        Ok(())
    }

    /// Appends one record to side group `group` (index into the `side`
    /// groups given to [`Writer::create`]), kept in memory until
    /// [`Writer::finish`]. Values as for [`Writer::push`].
    pub fn push_side(&mut self, group: usize, values: &[f64]) -> Result<(), MdfError> {
        let Some(side) = self.side.get(group) else {
            return Err(MdfError::Record {
                path: self.path.clone(),
                what: format!("no side group {group} (the writer has {})", self.side.len()),
            });
        };
        if values.len() != side.layout.slots.len() {
            return Err(self.arity(&side.layout, values.len()));
        }
        let mut rec = [0u8; 256];
        let mut heap;
        let buf: &mut [u8] = if side.layout.record_bytes <= rec.len() {
            &mut rec[..side.layout.record_bytes]
        } else {
            heap = vec![0u8; side.layout.record_bytes];
            &mut heap
        };
        if let Err((i, what)) = side.layout.encode(values, buf) {
            return Err(self.value_error(&side.layout, i, values[i], what));
        }
        let side = &mut self.side[group];
        side.data.extend_from_slice(buf);
        side.records += 1;
        Ok(())
    }

    /// Number of main records pushed so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Number of records pushed so far to side group `group` (0 for no such
    /// group).
    pub fn side_records(&self, group: usize) -> u64 {
        self.side.get(group).map_or(0, |s| s.records)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the buffered main records to the file and syncs its data to
    /// disk (`fdatasync`), so that a crash after this loses nothing pushed
    /// before it: [`crate::read`] of the then unfinished file returns these
    /// records (side groups are only written by `finish`). Costs a disk
    /// sync: call it every second or so, not per record.
    pub fn flush(&mut self) -> Result<(), MdfError> {
        self.check_broken()?;
        if let Err(e) = self.out.flush() {
            self.broken = true;
            return Err(self.io("flushing records", e));
        }
        self.out
            .get_ref()
            .sync_data()
            .map_err(|e| self.io("syncing the file", e))
    }

    /// Finishes the file: patches the main DT block's length and the main
    /// `cg_cycle_count`, clears the unfinished flag (`"MDF     "`,
    /// `id_unfin_flags` 0), appends the side groups with their DT blocks,
    /// links them behind the main group and syncs. Returns the number of
    /// main records.
    pub fn finish(mut self) -> Result<u64, MdfError> {
        self.check_broken()?;
        self.out
            .flush()
            .map_err(|e| self.io("flushing records", e))?;
        let dt_len = HEADER_SIZE + self.records * self.main.record_bytes as u64;
        debug_assert_eq!(self.main_dt_at + dt_len, self.pos);
        self.write_at(self.main_dt_at + 8, &dt_len.to_le_bytes())?;
        self.write_at(
            self.main_cg_at + CG_CYCLE_COUNT_AT,
            &self.records.to_le_bytes(),
        )?;
        // the counts reach the disk before the ID says they are valid
        self.out
            .get_ref()
            .sync_data()
            .map_err(|e| self.io("syncing the file", e))?;
        self.write_at(0, ID_FILE_FINISHED)?;
        self.write_at(ID_UNFIN_FLAGS_AT as u64, &[0, 0, 0, 0])?;

        if !self.side.is_empty() {
            let base = self.pos.next_multiple_of(8);
            let mut b = Blocks::new(base);
            let mut first = 0;
            let mut prev: Option<u64> = None;
            for side in &self.side {
                let at = group_blocks(&mut b, &side.spec);
                b.set_u64(at.cg + CG_CYCLE_COUNT_AT, side.records);
                if !side.data.is_empty() {
                    let dt = b.block(b"##DT", 0, &side.data);
                    b.link(at.dg, DG_DATA, dt);
                }
                match prev {
                    Some(p) => b.link(p, DG_DG_NEXT, at.dg),
                    None => first = at.dg,
                }
                prev = Some(at.dg);
            }
            let pad = [0u8; 8];
            let gap = (base - self.pos) as usize;
            self.out
                .write_all(&pad[..gap])
                .and_then(|()| self.out.write_all(b.bytes()))
                .and_then(|()| self.out.flush())
                .map_err(|e| self.io("writing the side groups", e))?;
            self.pos = b.pos();
            self.write_at(
                self.main_dg_at + HEADER_SIZE + 8 * DG_DG_NEXT as u64,
                &first.to_le_bytes(),
            )?;
        }
        self.out
            .get_ref()
            .sync_all()
            .map_err(|e| self.io("syncing the file", e))?;
        Ok(self.records)
    }

    /// Overwrites bytes at `at` (the buffer must be flushed), then returns
    /// to the end of the file.
    fn write_at(&mut self, at: u64, bytes: &[u8]) -> Result<(), MdfError> {
        let end = self.pos;
        let f = self.out.get_mut();
        f.seek(SeekFrom::Start(at))
            .and_then(|_| f.write_all(bytes))
            .and_then(|()| f.seek(SeekFrom::Start(end)))
            .map(|_| ())
            .map_err(|e| self.io("patching the file", e))
    }

    /// An error if an earlier write failed.
    fn check_broken(&self) -> Result<(), MdfError> {
        if self.broken {
            Err(self.io(
                "writing",
                std::io::Error::other(
                    "an earlier write failed; the file is left unfinished (read() reads what reached it)",
                ),
            ))
        } else {
            Ok(())
        }
    }

    fn io(&self, op: &'static str, source: std::io::Error) -> MdfError {
        MdfError::Io {
            path: self.path.clone(),
            op,
            source,
        }
    }

    fn arity(&self, layout: &Layout, got: usize) -> MdfError {
        MdfError::Record {
            path: self.path.clone(),
            what: format!(
                "group '{}': a record has {} values, one per channel, got {got}",
                layout.name,
                layout.slots.len()
            ),
        }
    }

    fn value_error(&self, layout: &Layout, i: usize, value: f64, what: &'static str) -> MdfError {
        let slot = &layout.slots[i];
        MdfError::Value {
            path: self.path.clone(),
            group: layout.name.clone(),
            channel: slot.name.clone(),
            data_type: slot.data_type,
            value,
            what,
        }
    }
}

/// The 64-byte ID block.
pub(crate) fn id_block(program: &str, finished: bool) -> [u8; ID_SIZE] {
    let mut id = [0u8; ID_SIZE];
    id[0..8].copy_from_slice(if finished {
        ID_FILE_FINISHED
    } else {
        ID_FILE_UNFINISHED
    });
    id[8..16].copy_from_slice(b"4.10    ");
    id[16..24].copy_from_slice(b"        ");
    id[16..16 + program.len()].copy_from_slice(program.as_bytes());
    id[28..30].copy_from_slice(&410u16.to_le_bytes());
    if !finished {
        let flags = UNFIN_CG_COUNTER | UNFIN_LAST_DT_LENGTH;
        id[ID_UNFIN_FLAGS_AT..ID_UNFIN_FLAGS_AT + 2].copy_from_slice(&flags.to_le_bytes());
    }
    id
}

/// Where a group's DG and CG went.
struct GroupAt {
    dg: u64,
    cg: u64,
}

/// Appends a group's DG, CG and CN blocks with their TX and CC blocks
/// (cycle count 0, no data link).
fn group_blocks(b: &mut Blocks, g: &GroupSpec) -> GroupAt {
    let mut dg_data = Vec::with_capacity(DG_DATA_SIZE);
    dg_data.u8(0).zeros(7);
    let dg = b.block(b"##DG", DG_LINKS, &dg_data);
    let layout = Layout::of(g);
    let mut cg_data = Vec::with_capacity(CG_DATA);
    cg_data
        .u64(0) // cg_record_id
        .u64(0) // cg_cycle_count
        .u16(0) // cg_flags
        .u16(0) // cg_path_separator
        .zeros(4)
        .u32(layout.record_bytes as u32)
        .u32(0); // cg_inval_bytes
    let cg = b.block(b"##CG", CG_LINKS, &cg_data);
    b.link(dg, DG_CG_FIRST, cg);
    let name = b.opt_tx(&g.name);
    b.link(cg, CG_TX_ACQ_NAME, name);
    let comment = b.opt_tx(&g.comment);
    b.link(cg, CG_MD_COMMENT, comment);

    let mut prev: Option<u64> = None;
    for (i, (c, slot)) in g.channels.iter().zip(&layout.slots).enumerate() {
        let (code, bits) = mdf_type(c.data_type);
        let (cn_type, sync) = if i == 0 {
            (CN_TYPE_MASTER, CN_SYNC_TIME)
        } else {
            (CN_TYPE_FIXED, CN_SYNC_NONE)
        };
        let mut d = Vec::with_capacity(CN_DATA_SIZE);
        d.u8(cn_type)
            .u8(sync)
            .u8(code)
            .u8(0) // cn_bit_offset
            .u32(slot.offset as u32)
            .u32(bits)
            .u32(0) // cn_flags
            .u32(0) // cn_inval_bit_pos
            .u8(0) // cn_precision
            .u8(0)
            .u16(0) // cn_attachment_count
            .zeros(6 * 8); // ranges and limits (invalid per cn_flags)
        let cn = b.block(b"##CN", CN_LINKS, &d);
        match prev {
            Some(p) => b.link(p, CN_CN_NEXT, cn),
            None => b.link(cg, CG_CN_FIRST, cn),
        }
        prev = Some(cn);
        let name = b.text(b"##TX", &c.name);
        b.link(cn, CN_TX_NAME, name);
        let unit = b.opt_tx(&c.unit);
        b.link(cn, CN_MD_UNIT, unit);
        let comment = b.opt_tx(&c.comment);
        b.link(cn, CN_MD_COMMENT, comment);
        if !c.value_texts.is_empty() {
            let cc = value_to_text(b, &c.value_texts);
            b.link(cn, CN_CC_CONVERSION, cc);
        }
    }
    GroupAt { dg, cg }
}

/// Appends a CC block of type 7 (value to text, keys ascending, NIL
/// default) and its TX blocks; returns the CC's offset.
fn value_to_text(b: &mut Blocks, texts: &[(u64, String)]) -> u64 {
    let mut sorted: Vec<&(u64, String)> = texts.iter().collect();
    sorted.sort_by_key(|(v, _)| *v);
    let n = sorted.len();
    let mut d = Vec::with_capacity(CC_DATA_FIXED + 8 * n);
    d.u8(CC_TYPE_VALUE_TO_TEXT)
        .u8(0) // cc_precision
        .u16(0) // cc_flags
        .u16(n as u16 + 1) // cc_ref_count: texts and the default
        .u16(n as u16) // cc_val_count
        .f64(0.0)
        .f64(0.0);
    for (v, _) in &sorted {
        d.f64(*v as f64);
    }
    let cc = b.block(b"##CC", CC_FIXED_LINKS + n + 1, &d);
    for (i, (_, text)) in sorted.iter().enumerate() {
        let tx = b.text(b"##TX", text);
        b.link(cc, CC_FIXED_LINKS + i, tx);
    }
    cc
}

fn spec_error(path: &Path, what: String) -> MdfError {
    MdfError::Spec {
        path: path.to_owned(),
        what,
    }
}

fn check_header(path: &Path, h: &Header) -> Result<(), MdfError> {
    if h.program.len() > 8 || !h.program.bytes().all(|c| c.is_ascii_graphic() || c == b' ') {
        return Err(spec_error(
            path,
            format!(
                "program {:?} must be at most 8 printable ASCII characters (the ID block's id_prog)",
                h.program
            ),
        ));
    }
    if let Some(c) = h
        .comment
        .chars()
        .find(|&c| c.is_control() && !matches!(c, '\t' | '\n' | '\r'))
    {
        return Err(spec_error(
            path,
            format!(
                "header comment has the control character {c:?}, which XML (the HD comment) cannot hold"
            ),
        ));
    }
    Ok(())
}

fn check_group(path: &Path, g: &GroupSpec, which: &str) -> Result<(), MdfError> {
    let err = |what: String| spec_error(path, format!("{which} '{}': {what}", g.name));
    let nul = |s: &str| s.contains('\0');
    if nul(&g.name) || nul(&g.comment) {
        return Err(err("name or comment contains a NUL character".into()));
    }
    let Some(master) = g.channels.first() else {
        return Err(err(
            "has no channels (channel 0 must be the time master)".into()
        ));
    };
    if master.data_type != DataType::F64 || master.unit != "s" || !master.value_texts.is_empty() {
        return Err(err(format!(
            "channel 0 '{}' is the master channel and must be time in s: F64, unit \"s\", \
             no value texts (it is {}, unit {:?})",
            master.name, master.data_type, master.unit
        )));
    }
    let mut names = HashSet::new();
    for c in &g.channels {
        let cerr = |what: &str| err(format!("channel '{}': {what}", c.name));
        if c.name.is_empty() {
            return Err(err("a channel has an empty name".into()));
        }
        if !names.insert(c.name.as_str()) {
            return Err(cerr("the name is used twice in the group"));
        }
        if nul(&c.name) || nul(&c.unit) || nul(&c.comment) {
            return Err(cerr("name, unit or comment contains a NUL character"));
        }
        let mut keys = HashSet::new();
        if c.value_texts.len() > usize::from(u16::MAX) - 1 {
            return Err(cerr("more value texts than a CC block holds"));
        }
        for (v, t) in &c.value_texts {
            if *v >= TWO_POW_53 {
                return Err(cerr(&format!(
                    "value-text key {v} is not below 2^53 (keys are stored as f64)"
                )));
            }
            if !keys.insert(*v) {
                return Err(cerr(&format!("value-text key {v} is given twice")));
            }
            if nul(t) {
                return Err(cerr(&format!(
                    "value text for {v} contains a NUL character"
                )));
            }
        }
    }
    let bytes: usize = g.channels.iter().map(|c| c.data_type.size_bytes()).sum();
    if u32::try_from(bytes).is_err() {
        return Err(err(format!("record of {bytes} bytes is too large")));
    }
    Ok(())
}
