//! The reader of what [`crate::Writer`] writes (finished or not).

use std::collections::HashSet;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::blocks::*;
use crate::{ChannelData, DataType, GroupData, MdfError, Recording};

/// Bytes of records read at a time.
const CHUNK_BYTES: usize = 1 << 20;

/// Reads an MDF 4 file written by [`crate::Writer`]: sorted data groups
/// with one channel group and one DT block each, fixed-length little-endian
/// channels of the [`DataType`]s, value-to-text conversions.
///
/// Also reads the UNFINISHED file of a writer that died (`id_file`
/// `"UnFinMF "` with `id_unfin_flags` 0x01 and/or 0x04): the length of the
/// last DT block then comes from the file size and the record count from
/// that length, a partial last record is dropped, and
/// [`Recording::finished`] is false.
///
/// Anything else is an error naming the file and what is wrong
/// ([`MdfError::Format`] for a file that is not MDF 4 or is damaged,
/// [`MdfError::Unsupported`] for MDF content this reader does not handle:
/// other versions, compressed or listed data, unsorted groups, bit fields,
/// other conversions), never a panic.
pub fn read(path: &Path) -> Result<Recording, MdfError> {
    let file = File::open(path).map_err(|source| MdfError::Io {
        path: path.to_owned(),
        op: "opening the file",
        source,
    })?;
    let len = file
        .metadata()
        .map_err(|source| MdfError::Io {
            path: path.to_owned(),
            op: "reading the file's size",
            source,
        })?
        .len();
    Src { path, file, len }.recording()
}

/// A block's links and data.
struct Block {
    at: u64,
    links: Vec<u64>,
    data: Vec<u8>,
}

impl Block {
    fn link(&self, i: usize) -> u64 {
        self.links.get(i).copied().unwrap_or(0)
    }
    fn u8(&self, o: usize) -> u8 {
        self.data.get(o).copied().unwrap_or(0)
    }
    fn u16(&self, o: usize) -> u16 {
        le(&self.data, o).map_or(0, u16::from_le_bytes)
    }
    fn u32(&self, o: usize) -> u32 {
        le(&self.data, o).map_or(0, u32::from_le_bytes)
    }
    fn u64(&self, o: usize) -> u64 {
        le(&self.data, o).map_or(0, u64::from_le_bytes)
    }
    fn f64(&self, o: usize) -> f64 {
        le(&self.data, o).map_or(0.0, f64::from_le_bytes)
    }
}

/// `N` bytes of `d` at `o`, if there.
fn le<const N: usize>(d: &[u8], o: usize) -> Option<[u8; N]> {
    d.get(o..o.checked_add(N)?)?.try_into().ok()
}

/// One channel's metadata.
struct Chan {
    data: ChannelData,
    offset: usize,
}

/// One group's metadata before its data is read.
struct Meta {
    name: String,
    comment: String,
    chans: Vec<Chan>,
    record_bytes: u64,
    cycle_count: u64,
    cg_at: u64,
    dt: u64,
}

struct Src<'a> {
    path: &'a Path,
    file: File,
    len: u64,
}

impl Src<'_> {
    fn format(&self, offset: u64, what: impl Into<String>) -> MdfError {
        MdfError::Format {
            path: self.path.to_owned(),
            offset,
            what: what.into(),
        }
    }

    fn unsupported(&self, offset: u64, what: impl Into<String>) -> MdfError {
        MdfError::Unsupported {
            path: self.path.to_owned(),
            offset,
            what: what.into(),
        }
    }

    /// `n` bytes at `at`; a range past the end of the file is a format
    /// error about `what`.
    fn bytes(&mut self, at: u64, n: u64, what: &str) -> Result<Vec<u8>, MdfError> {
        if at.checked_add(n).is_none_or(|end| end > self.len) {
            return Err(self.format(
                at,
                format!(
                    "{what}: {n} bytes at byte {at} reach past the end of the file ({} bytes; truncated?)",
                    self.len
                ),
            ));
        }
        let mut buf = vec![0u8; n as usize];
        self.read_into(at, &mut buf)?;
        Ok(buf)
    }

    fn read_into(&mut self, at: u64, buf: &mut [u8]) -> Result<(), MdfError> {
        self.file
            .seek(SeekFrom::Start(at))
            .and_then(|_| self.file.read_exact(buf))
            .map_err(|source| MdfError::Io {
                path: self.path.to_owned(),
                op: "reading",
                source,
            })
    }

    /// The common header at `at`: id, length and link count, checked to
    /// lie in the file (the length only if `check_len`).
    fn header(&mut self, at: u64, what: &str) -> Result<([u8; 4], u64, u64), MdfError> {
        if at < HD_AT {
            return Err(self.format(
                at,
                format!("{what}: link to byte {at}, inside the ID block"),
            ));
        }
        let h = self.bytes(at, HEADER_SIZE, what)?;
        let id: [u8; 4] = le(&h, 0).unwrap_or_default();
        let len = le(&h, 8).map_or(0, u64::from_le_bytes);
        let links = le(&h, 16).map_or(0, u64::from_le_bytes);
        if &id[..2] != b"##" {
            return Err(self.format(
                at,
                format!(
                    "{what}: no block here (found {:?})",
                    String::from_utf8_lossy(&id)
                ),
            ));
        }
        Ok((id, len, links))
    }

    /// The block at `at`, which must have id `want` (one of them),
    /// at least `min_links` links and `min_data` data bytes.
    fn block(
        &mut self,
        at: u64,
        want: &[&[u8; 4]],
        min_links: usize,
        min_data: usize,
        what: &str,
    ) -> Result<([u8; 4], Block), MdfError> {
        let (id, len, links) = self.header(at, what)?;
        if !want.contains(&&id) {
            let names: Vec<_> = want
                .iter()
                .map(|w| String::from_utf8_lossy(&w[2..]))
                .collect();
            let found = String::from_utf8_lossy(&id).into_owned();
            let what = format!(
                "{what}: expected a {} block, found {found:?}",
                names.join(" or ")
            );
            return Err(if matches!(&id, b"##DZ" | b"##DL" | b"##HL" | b"##LD") {
                self.unsupported(at, what)
            } else {
                self.format(at, what)
            });
        }
        let body = len.checked_sub(HEADER_SIZE).unwrap_or(u64::MAX);
        let link_bytes = links.saturating_mul(8);
        if body > self.len || link_bytes > body {
            return Err(self.format(
                at,
                format!("{what}: block length {len} with {links} links is impossible"),
            ));
        }
        if (links as usize) < min_links || ((body - link_bytes) as usize) < min_data {
            return Err(self.format(
                at,
                format!(
                    "{what}: block too short ({links} links, {} data bytes; needs {min_links} and {min_data})",
                    body - link_bytes
                ),
            ));
        }
        let raw = self.bytes(at + HEADER_SIZE, body, what)?;
        let (l, d) = raw.split_at(link_bytes as usize);
        let links = l
            .chunks_exact(8)
            .map(|c| le(c, 0).map_or(0, u64::from_le_bytes))
            .collect();
        Ok((
            id,
            Block {
                at,
                links,
                data: d.to_vec(),
            },
        ))
    }

    /// The text of a TX block, or the `<TX>` of an MD block; NIL is empty.
    fn text(&mut self, at: u64, what: &str) -> Result<String, MdfError> {
        if at == 0 {
            return Ok(String::new());
        }
        let (id, b) = self.block(at, &[b"##TX", b"##MD"], 0, 0, what)?;
        let end = b.data.iter().position(|&c| c == 0).unwrap_or(b.data.len());
        let s = String::from_utf8_lossy(&b.data[..end]).into_owned();
        if &id == b"##MD" {
            Ok(md_tx(&s).unwrap_or_default())
        } else {
            Ok(s)
        }
    }

    fn recording(&mut self) -> Result<Recording, MdfError> {
        // ---- ID
        if self.len == 0 {
            return Err(self.format(0, "the file is empty"));
        }
        let head = ID_SIZE.min(self.len as usize);
        let id = self.bytes(0, head as u64, "ID block")?;
        let file_id = id.get(..8).unwrap_or(&id);
        let unfinished = file_id == ID_FILE_UNFINISHED;
        let prefix = |magic: &[u8; 8]| file_id.len() < 8 && magic.starts_with(file_id);
        if file_id.len() < 8 && (prefix(ID_FILE_FINISHED) || prefix(ID_FILE_UNFINISHED)) {
            return Err(self.format(
                0,
                format!(
                    "the file is {} bytes, shorter than the 64-byte ID block (truncated)",
                    self.len
                ),
            ));
        }
        if file_id != ID_FILE_FINISHED && !unfinished {
            return Err(self.format(
                0,
                format!(
                    "no MDF file identifier (the file starts with {:?}, not \"MDF     \")",
                    String::from_utf8_lossy(file_id)
                ),
            ));
        }
        if id.len() < ID_SIZE {
            return Err(self.format(
                0,
                format!(
                    "the file is {} bytes, shorter than the 64-byte ID block (truncated)",
                    self.len
                ),
            ));
        }
        let vers = String::from_utf8_lossy(&id[8..16])
            .trim_end_matches([' ', '\0'])
            .to_owned();
        let ver = u16::from_le_bytes([id[28], id[29]]);
        if !vers.starts_with("4.") || !(400..500).contains(&ver) {
            return Err(self.unsupported(
                8,
                format!("MDF version {vers:?} (id_ver {ver}); only MDF 4.x is read"),
            ));
        }
        let program = String::from_utf8_lossy(&id[16..24])
            .trim_end_matches([' ', '\0'])
            .to_owned();
        let flags = u16::from_le_bytes([id[ID_UNFIN_FLAGS_AT], id[ID_UNFIN_FLAGS_AT + 1]]);
        let custom = u16::from_le_bytes([id[ID_UNFIN_FLAGS_AT + 2], id[ID_UNFIN_FLAGS_AT + 3]]);
        let known = UNFIN_CG_COUNTER | UNFIN_LAST_DT_LENGTH;
        if flags & !known != 0 || (unfinished && custom != 0) {
            return Err(self.unsupported(
                ID_UNFIN_FLAGS_AT as u64,
                format!(
                    "unfinished file needing updates this reader cannot make \
                     (id_unfin_flags {flags:#06x}, custom {custom:#06x})"
                ),
            ));
        }
        let finished = !unfinished && flags == 0;

        // ---- HD
        let (_, hd) = self.block(HD_AT, &[b"##HD"], HD_LINKS, 8, "HD block")?;
        let start_time_ns = hd.u64(0);
        let header_comment = self.text(hd.link(HD_MD_COMMENT), "HD comment")?;

        // ---- DG chain: metadata
        let mut metas = Vec::new();
        let mut seen = HashSet::new();
        let mut dg_at = hd.link(HD_DG_FIRST);
        while dg_at != 0 {
            if !seen.insert(dg_at) {
                return Err(self.format(dg_at, "DG chain loops back on itself"));
            }
            let (_, dg) = self.block(dg_at, &[b"##DG"], DG_LINKS, 1, "DG block")?;
            if dg.u8(0) != 0 {
                return Err(self.unsupported(
                    dg_at,
                    format!("unsorted data group (dg_rec_id_size {})", dg.u8(0)),
                ));
            }
            if dg.link(DG_CG_FIRST) != 0 {
                metas.push(self.group(&dg)?);
            }
            dg_at = dg.link(DG_DG_NEXT);
        }

        // ---- data
        let last_dt = metas.iter().map(|m| m.dt).max().unwrap_or(0);
        let mut groups = Vec::with_capacity(metas.len());
        for m in metas {
            groups.push(self.data(m, flags, last_dt)?);
        }
        Ok(Recording {
            program,
            header_comment,
            start_time_ns,
            finished,
            groups,
        })
    }

    /// A DG's channel group and channels.
    fn group(&mut self, dg: &Block) -> Result<Meta, MdfError> {
        let cg_at = dg.link(DG_CG_FIRST);
        let (_, cg) = self.block(cg_at, &[b"##CG"], CG_LINKS, CG_DATA, "CG block")?;
        if cg.link(CG_CG_NEXT) != 0 {
            return Err(self.unsupported(
                dg.at,
                "unsorted data group: several channel groups in one DG",
            ));
        }
        let cg_flags = cg.u16(16);
        if cg_flags & (CG_FLAG_VLSD | CG_FLAG_REMOTE_MASTER) != 0 {
            return Err(self.unsupported(
                cg_at,
                format!("channel group flags {cg_flags:#06x} (VLSD or remote master)"),
            ));
        }
        let name = self.text(cg.link(CG_TX_ACQ_NAME), "CG acquisition name")?;
        let comment = self.text(cg.link(CG_MD_COMMENT), "CG comment")?;
        let data_bytes = u64::from(cg.u32(24));
        let record_bytes = data_bytes + u64::from(cg.u32(28));

        let mut chans = Vec::new();
        let mut seen = HashSet::new();
        let mut cn_at = cg.link(CG_CN_FIRST);
        while cn_at != 0 {
            if !seen.insert(cn_at) {
                return Err(self.format(
                    cn_at,
                    format!("group '{name}': CN chain loops back on itself"),
                ));
            }
            let (_, cn) = self.block(cn_at, &[b"##CN"], CN_LINKS, CN_DATA_SIZE, "CN block")?;
            chans.push(self.channel(&cn, &name, data_bytes)?);
            if chans.len() as u64 > record_bytes {
                return Err(self.unsupported(
                    cn_at,
                    format!("group '{name}': more channels than record bytes ({record_bytes})"),
                ));
            }
            cn_at = cn.link(CN_CN_NEXT);
        }
        Ok(Meta {
            name,
            comment,
            chans,
            record_bytes,
            cycle_count: cg.u64(8),
            cg_at,
            dt: dg.link(DG_DATA),
        })
    }

    /// A CN block's channel.
    fn channel(&mut self, cn: &Block, group: &str, data_bytes: u64) -> Result<Chan, MdfError> {
        let at = cn.at;
        let name = self.text(cn.link(CN_TX_NAME), "CN name")?;
        let ctx = format!("group '{group}', channel '{name}'");
        let cn_type = cn.u8(0);
        if cn_type != CN_TYPE_FIXED && cn_type != CN_TYPE_MASTER {
            return Err(self.unsupported(
                at,
                format!("{ctx}: cn_type {cn_type} (only 0, fixed length, and 2, master, are read)"),
            ));
        }
        if cn.link(CN_COMPOSITION) != 0 || cn.link(CN_DATA) != 0 {
            return Err(self.unsupported(at, format!("{ctx}: composed channel or signal data")));
        }
        let (code, bit_offset, byte_offset, bits) = (cn.u8(2), cn.u8(3), cn.u32(4), cn.u32(8));
        let Some(data_type) = data_type_of(code, bits).filter(|_| bit_offset == 0) else {
            return Err(self.unsupported(
                at,
                format!(
                    "{ctx}: cn_data_type {code} with {bits} bits at bit offset {bit_offset} \
                     (only whole little-endian integers of 8..64 bits and f32/f64)"
                ),
            ));
        };
        if u64::from(byte_offset) + data_type.size_bytes() as u64 > data_bytes {
            return Err(self.format(
                at,
                format!(
                    "{ctx}: {data_type} at byte {byte_offset} lies outside the {data_bytes}-byte record"
                ),
            ));
        }
        let unit = self.text(cn.link(CN_MD_UNIT), "CN unit")?;
        let comment = self.text(cn.link(CN_MD_COMMENT), "CN comment")?;
        let value_texts = match cn.link(CN_CC_CONVERSION) {
            0 => Vec::new(),
            cc => self.conversion(cc, &ctx)?,
        };
        Ok(Chan {
            data: ChannelData {
                name,
                unit,
                comment,
                data_type,
                master: cn_type == CN_TYPE_MASTER,
                values: Vec::new(),
                value_texts,
            },
            offset: byte_offset as usize,
        })
    }

    /// A CC block: identity (no texts) or value to text.
    fn conversion(&mut self, at: u64, ctx: &str) -> Result<Vec<(u64, String)>, MdfError> {
        let (_, cc) = self.block(at, &[b"##CC"], CC_FIXED_LINKS, CC_DATA_FIXED, "CC block")?;
        let cc_type = cc.u8(0);
        match cc_type {
            CC_TYPE_IDENTITY => return Ok(Vec::new()),
            CC_TYPE_VALUE_TO_TEXT => {}
            t => {
                return Err(self.unsupported(
                    at,
                    format!(
                        "{ctx}: conversion type {t} (only 0, 1:1, and 7, value to text, are read)"
                    ),
                ))
            }
        }
        let refs = usize::from(cc.u16(4));
        let n = usize::from(cc.u16(6));
        if refs != n + 1
            || cc.links.len() < CC_FIXED_LINKS + refs
            || cc.data.len() < CC_DATA_FIXED + 8 * n
        {
            return Err(self.format(
                at,
                format!(
                    "{ctx}: value-to-text CC with {n} values, {refs} references and {} links",
                    cc.links.len()
                ),
            ));
        }
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let key = cc.f64(CC_DATA_FIXED + 8 * i);
            if !((0.0..18446744073709551616.0).contains(&key) && key.fract() == 0.0) {
                return Err(self.unsupported(
                    at,
                    format!("{ctx}: value-to-text key {key:?} is not a non-negative integer"),
                ));
            }
            let r = cc.link(CC_FIXED_LINKS + i);
            let text = if r == 0 {
                String::new()
            } else {
                let (id, _, _) = self.header(r, "value text")?;
                if &id == b"##CC" {
                    return Err(self.unsupported(
                        r,
                        format!("{ctx}: value-to-text entry is a conversion, not a text"),
                    ));
                }
                self.text(r, "value text")?
            };
            out.push((key as u64, text));
        }
        Ok(out)
    }

    /// Reads a group's records.
    fn data(&mut self, m: Meta, flags: u16, last_dt: u64) -> Result<GroupData, MdfError> {
        let rs = m.record_bytes;
        let mut chans = m.chans;
        let derive_len = flags & UNFIN_LAST_DT_LENGTH != 0 && m.dt == last_dt;
        let derive_count = flags & UNFIN_CG_COUNTER != 0;
        let (data_at, data_len) = if m.dt == 0 {
            (0, 0)
        } else {
            let (id, len, _) = self.header(m.dt, "data block")?;
            match &id {
                b"##DT" => {}
                b"##DZ" | b"##DL" | b"##HL" | b"##LD" | b"##DV" => {
                    return Err(self.unsupported(
                        m.dt,
                        format!(
                            "group '{}': data in a {} block (only one DT block per group is read)",
                            m.name,
                            String::from_utf8_lossy(&id[2..])
                        ),
                    ))
                }
                _ => {
                    return Err(self.format(
                        m.dt,
                        format!(
                            "group '{}': data link to a {:?} block",
                            m.name,
                            String::from_utf8_lossy(&id)
                        ),
                    ))
                }
            }
            let data_at = m.dt + HEADER_SIZE;
            let data_len = if derive_len {
                self.len - data_at
            } else {
                let body = len
                    .checked_sub(HEADER_SIZE)
                    .ok_or_else(|| self.format(m.dt, format!("DT block length {len}")))?;
                if data_at.checked_add(body).is_none_or(|e| e > self.len) {
                    return Err(self.format(
                        m.dt,
                        format!(
                            "group '{}': DT block of {len} bytes reaches past the end of the file \
                             ({} bytes; truncated?)",
                            m.name, self.len
                        ),
                    ));
                }
                body
            };
            (data_at, data_len)
        };
        let count = if derive_count && rs > 0 {
            data_len / rs
        } else {
            let need = m.cycle_count.checked_mul(rs);
            if need.is_none_or(|n| n > data_len) {
                return Err(self.format(
                    m.cg_at,
                    format!(
                        "group '{}': cg_cycle_count {} records of {rs} bytes, but the data holds {data_len} bytes",
                        m.name, m.cycle_count
                    ),
                ));
            }
            m.cycle_count
        };
        if count > 0 && rs > 0 && !chans.is_empty() {
            let rs = rs as usize;
            for c in &mut chans {
                c.data.values.reserve_exact(count as usize);
            }
            let per_chunk = (CHUNK_BYTES / rs).max(1);
            let mut buf = vec![0u8; per_chunk * rs];
            let mut done = 0u64;
            while done < count {
                let n = (count - done).min(per_chunk as u64) as usize;
                let chunk = &mut buf[..n * rs];
                self.read_into(data_at + done * rs as u64, chunk)?;
                for rec in chunk.chunks_exact(rs) {
                    for c in &mut chans {
                        c.data.values.push(decode(c.data.data_type, rec, c.offset));
                    }
                }
                done += n as u64;
            }
        }
        Ok(GroupData {
            name: m.name,
            comment: m.comment,
            channels: chans.into_iter().map(|c| c.data).collect(),
        })
    }
}

/// The value of type `t` at `o` in `rec` (bounds checked at CN parsing;
/// 0 if not there).
#[inline]
fn decode(t: DataType, rec: &[u8], o: usize) -> f64 {
    match t {
        DataType::F64 => le(rec, o).map_or(0.0, f64::from_le_bytes),
        DataType::F32 => le(rec, o).map_or(0.0, |b| f64::from(f32::from_le_bytes(b))),
        DataType::U8 => rec.get(o).map_or(0.0, |&b| f64::from(b)),
        DataType::U16 => le(rec, o).map_or(0.0, |b| f64::from(u16::from_le_bytes(b))),
        DataType::U32 => le(rec, o).map_or(0.0, |b| f64::from(u32::from_le_bytes(b))),
        DataType::U64 => le(rec, o).map_or(0.0, |b| u64::from_le_bytes(b) as f64),
        DataType::I8 => rec.get(o).map_or(0.0, |&b| f64::from(b as i8)),
        DataType::I16 => le(rec, o).map_or(0.0, |b| f64::from(i16::from_le_bytes(b))),
        DataType::I32 => le(rec, o).map_or(0.0, |b| f64::from(i32::from_le_bytes(b))),
        DataType::I64 => le(rec, o).map_or(0.0, |b| i64::from_le_bytes(b) as f64),
    }
}
