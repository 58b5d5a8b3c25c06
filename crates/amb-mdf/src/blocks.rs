//! Block layout constants of MDF 4.1 and a builder of block sequences in
//! memory, shared by the writer and the reader.

use crate::DataType;

/// Size of the ID block at offset 0.
pub(crate) const ID_SIZE: usize = 64;
/// `id_file` of a finished file.
pub(crate) const ID_FILE_FINISHED: &[u8; 8] = b"MDF     ";
/// `id_file` of an unfinished file.
pub(crate) const ID_FILE_UNFINISHED: &[u8; 8] = b"UnFinMF ";
/// Offset of `id_unfin_flags` (u16) in the ID block; `id_custom_unfin_flags`
/// follows.
pub(crate) const ID_UNFIN_FLAGS_AT: usize = 60;
/// `id_unfin_flags` bit: cycle counters of CG blocks need an update.
pub(crate) const UNFIN_CG_COUNTER: u16 = 0x01;
/// `id_unfin_flags` bit: the length of the last DT block needs an update.
pub(crate) const UNFIN_LAST_DT_LENGTH: u16 = 0x04;
/// Size of the common block header (id, reserved, length, link count).
pub(crate) const HEADER_SIZE: u64 = 24;
/// Offset of the HD block.
pub(crate) const HD_AT: u64 = 64;

/// HD links: first DG, first FH, channel hierarchy, attachments, events,
/// comment.
pub(crate) const HD_LINKS: usize = 6;
pub(crate) const HD_DG_FIRST: usize = 0;
pub(crate) const HD_FH_FIRST: usize = 1;
pub(crate) const HD_MD_COMMENT: usize = 5;
/// HD data: start time ns, tz, dst, time flags, time class, flags,
/// reserved, start angle, start distance.
pub(crate) const HD_DATA: usize = 32;

/// FH links: next FH, comment (MD).
pub(crate) const FH_LINKS: usize = 2;
pub(crate) const FH_MD_COMMENT: usize = 1;
/// FH data: time ns, tz, dst, time flags, 3 reserved.
pub(crate) const FH_DATA: usize = 16;

/// DG links: next DG, first CG, data, comment.
pub(crate) const DG_LINKS: usize = 4;
pub(crate) const DG_DG_NEXT: usize = 0;
pub(crate) const DG_CG_FIRST: usize = 1;
pub(crate) const DG_DATA: usize = 2;
/// DG data: record id size, 7 reserved.
pub(crate) const DG_DATA_SIZE: usize = 8;

/// CG links: next CG, first CN, acquisition name, acquisition source,
/// first SR, comment.
pub(crate) const CG_LINKS: usize = 6;
pub(crate) const CG_CG_NEXT: usize = 0;
pub(crate) const CG_CN_FIRST: usize = 1;
pub(crate) const CG_TX_ACQ_NAME: usize = 2;
pub(crate) const CG_MD_COMMENT: usize = 5;
/// CG data: record id, cycle count, flags, path separator, reserved,
/// data bytes, invalidation bytes.
pub(crate) const CG_DATA: usize = 32;
/// Offset of `cg_cycle_count` from the CG block's start.
pub(crate) const CG_CYCLE_COUNT_AT: u64 = HEADER_SIZE + 8 * CG_LINKS as u64 + 8;
/// `cg_flags` bit: VLSD channel group.
pub(crate) const CG_FLAG_VLSD: u16 = 0x01;
/// `cg_flags` bit: remote master.
pub(crate) const CG_FLAG_REMOTE_MASTER: u16 = 0x08;

/// CN links: next CN, composition, name, source, conversion, data, unit,
/// comment (then attachments and default X, not written).
pub(crate) const CN_LINKS: usize = 8;
pub(crate) const CN_CN_NEXT: usize = 0;
pub(crate) const CN_COMPOSITION: usize = 1;
pub(crate) const CN_TX_NAME: usize = 2;
pub(crate) const CN_CC_CONVERSION: usize = 4;
pub(crate) const CN_DATA: usize = 5;
pub(crate) const CN_MD_UNIT: usize = 6;
pub(crate) const CN_MD_COMMENT: usize = 7;
/// CN data: type, sync type, data type, bit offset, byte offset, bit count,
/// flags, invalidation bit position, precision, reserved, attachment count,
/// six f64 ranges and limits.
pub(crate) const CN_DATA_SIZE: usize = 72;
/// `cn_type` of a fixed-length data channel.
pub(crate) const CN_TYPE_FIXED: u8 = 0;
/// `cn_type` of a master channel.
pub(crate) const CN_TYPE_MASTER: u8 = 2;
/// `cn_sync_type` none / time.
pub(crate) const CN_SYNC_NONE: u8 = 0;
pub(crate) const CN_SYNC_TIME: u8 = 1;
/// `cn_data_type` values.
pub(crate) const CN_DT_UINT_LE: u8 = 0;
pub(crate) const CN_DT_INT_LE: u8 = 2;
pub(crate) const CN_DT_FLOAT_LE: u8 = 4;

/// CC fixed links: name, unit, comment, inverse (then `cc_ref`).
pub(crate) const CC_FIXED_LINKS: usize = 4;
/// CC data before `cc_val`: type, precision, flags, ref count, val count,
/// physical range min and max.
pub(crate) const CC_DATA_FIXED: usize = 24;
/// `cc_type` 1:1 (identity).
pub(crate) const CC_TYPE_IDENTITY: u8 = 0;
/// `cc_type` value to text.
pub(crate) const CC_TYPE_VALUE_TO_TEXT: u8 = 7;

/// 2^53: the integers below it are exact in f64 (value-to-text keys are
/// stored as f64).
pub(crate) const TWO_POW_53: u64 = 1 << 53;

/// `cn_data_type` and bit count of a data type.
pub(crate) fn mdf_type(t: DataType) -> (u8, u32) {
    let code = match t {
        DataType::F64 | DataType::F32 => CN_DT_FLOAT_LE,
        DataType::U8 | DataType::U16 | DataType::U32 | DataType::U64 => CN_DT_UINT_LE,
        DataType::I8 | DataType::I16 | DataType::I32 | DataType::I64 => CN_DT_INT_LE,
    };
    (code, 8 * t.size_bytes() as u32)
}

/// The data type of a `cn_data_type` and bit count, if this crate reads it.
pub(crate) fn data_type_of(code: u8, bits: u32) -> Option<DataType> {
    Some(match (code, bits) {
        (CN_DT_FLOAT_LE, 64) => DataType::F64,
        (CN_DT_FLOAT_LE, 32) => DataType::F32,
        (CN_DT_UINT_LE, 8) => DataType::U8,
        (CN_DT_UINT_LE, 16) => DataType::U16,
        (CN_DT_UINT_LE, 32) => DataType::U32,
        (CN_DT_UINT_LE, 64) => DataType::U64,
        (CN_DT_INT_LE, 8) => DataType::I8,
        (CN_DT_INT_LE, 16) => DataType::I16,
        (CN_DT_INT_LE, 32) => DataType::I32,
        (CN_DT_INT_LE, 64) => DataType::I64,
        _ => return None,
    })
}

/// Little-endian field appends for block data.
pub(crate) trait PutLe {
    fn u8(&mut self, v: u8) -> &mut Self;
    fn u16(&mut self, v: u16) -> &mut Self;
    fn u32(&mut self, v: u32) -> &mut Self;
    fn u64(&mut self, v: u64) -> &mut Self;
    fn f64(&mut self, v: f64) -> &mut Self;
    fn zeros(&mut self, n: usize) -> &mut Self;
}

impl PutLe for Vec<u8> {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn zeros(&mut self, n: usize) -> &mut Self {
        self.resize(self.len() + n, 0);
        self
    }
}

/// A sequence of blocks built in memory, to be written at file offset
/// `base` (8-aligned); every block starts 8-aligned.
pub(crate) struct Blocks {
    base: u64,
    buf: Vec<u8>,
}

impl Blocks {
    /// An empty sequence to go at `base`.
    pub(crate) fn new(base: u64) -> Blocks {
        debug_assert_eq!(base % 8, 0);
        Blocks {
            base,
            buf: Vec::with_capacity(4096),
        }
    }

    /// File offset of the next byte.
    pub(crate) fn pos(&self) -> u64 {
        self.base + self.buf.len() as u64
    }

    /// The bytes so far.
    pub(crate) fn bytes(&self) -> &[u8] {
        &self.buf
    }

    /// Appends raw bytes (the ID block).
    pub(crate) fn raw(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Pads with zeros to the next 8-byte boundary.
    pub(crate) fn align(&mut self) {
        let n = (8 - self.buf.len() % 8) % 8;
        self.buf.zeros(n);
    }

    /// Appends a block `id` (`b"##HD"`) with `links` NIL links (set later
    /// with [`Blocks::link`]) and `data`; returns its file offset.
    pub(crate) fn block(&mut self, id: &[u8; 4], links: usize, data: &[u8]) -> u64 {
        self.align();
        let at = self.pos();
        let len = HEADER_SIZE + 8 * links as u64 + data.len() as u64;
        self.buf.extend_from_slice(id);
        self.buf
            .zeros(4)
            .u64(len)
            .u64(links as u64)
            .zeros(8 * links);
        self.buf.extend_from_slice(data);
        at
    }

    /// Sets link `index` of the block at `block_at` to `target`.
    pub(crate) fn link(&mut self, block_at: u64, index: usize, target: u64) {
        self.set_u64(block_at + HEADER_SIZE + 8 * index as u64, target);
    }

    /// Overwrites the u64 at file offset `at` (inside this sequence).
    pub(crate) fn set_u64(&mut self, at: u64, v: u64) {
        let i = (at - self.base) as usize;
        self.buf[i..i + 8].copy_from_slice(&v.to_le_bytes());
    }

    /// Appends a TX (`b"##TX"`) or MD (`b"##MD"`) block: UTF-8, zero
    /// terminated, zero padded to 8 bytes (the padding counted in the block
    /// length, as asammdf does); returns its offset.
    pub(crate) fn text(&mut self, id: &[u8; 4], text: &str) -> u64 {
        let mut data = Vec::with_capacity(text.len() + 8);
        data.extend_from_slice(text.as_bytes());
        data.push(0);
        let pad = (8 - data.len() % 8) % 8;
        data.zeros(pad);
        self.block(id, 0, &data)
    }

    /// A TX block for `text`, or NIL (0) if it is empty.
    pub(crate) fn opt_tx(&mut self, text: &str) -> u64 {
        if text.is_empty() {
            0
        } else {
            self.text(b"##TX", text)
        }
    }
}

/// Escapes text for XML element content (`\r` as a character reference,
/// since XML parsers turn a raw CR into LF).
pub(crate) fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 16);
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\r' => out.push_str("&#13;"),
            c => out.push(c),
        }
    }
    out
}

/// Undoes XML escaping (the five entities and numeric references);
/// anything it does not understand is kept as is.
pub(crate) fn xml_unescape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        rest = &rest[i..];
        let Some(end) = rest.find(';') else { break };
        let entity = &rest[1..end];
        let c = match entity {
            "amp" => Some('&'),
            "lt" => Some('<'),
            "gt" => Some('>'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            _ => entity
                .strip_prefix("#x")
                .or_else(|| entity.strip_prefix("#X"))
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| entity.strip_prefix('#').and_then(|d| d.parse().ok()))
                .and_then(char::from_u32),
        };
        match c {
            Some(c) => {
                out.push(c);
                rest = &rest[end + 1..];
            }
            None => {
                out.push('&');
                rest = &rest[1..];
            }
        }
    }
    out.push_str(rest);
    out
}

/// The text of the first `<TX>` element of an MD block's XML (unescaped),
/// or `None` if there is none. CDATA sections are taken verbatim.
pub(crate) fn md_tx(xml: &str) -> Option<String> {
    let mut from = 0;
    let start = loop {
        let i = from + xml.get(from..)?.find("<TX")?;
        let after = xml.get(i + 3..)?;
        if after.starts_with('>') {
            break i + 4;
        }
        if after.starts_with("/>") {
            return Some(String::new());
        }
        if after.starts_with(char::is_whitespace) {
            let close = after.find('>')?;
            if after[..close].ends_with('/') {
                return Some(String::new());
            }
            break i + 3 + close + 1;
        }
        from = i + 3;
    };
    let body = xml.get(start..)?;
    let end = body.find("</TX>")?;
    let body = &body[..end];
    let mut out = String::new();
    let mut rest = body;
    while let Some(i) = rest.find("<![CDATA[") {
        out.push_str(&xml_unescape(&rest[..i]));
        let after = &rest[i + 9..];
        let Some(e) = after.find("]]>") else {
            out.push_str(after);
            return Some(out);
        };
        out.push_str(&after[..e]);
        rest = &after[e + 3..];
    }
    out.push_str(&xml_unescape(rest));
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_round_trip() {
        let s = "a<b & c>\"d' \r\n\té &#;&foo; &";
        assert_eq!(xml_unescape(&xml_escape(s)), s);
        let xml = format!(
            "<HDcomment xmlns=\"x\"><TX>{}</TX><x/></HDcomment>",
            xml_escape(s)
        );
        assert_eq!(md_tx(&xml).as_deref(), Some(s));
        assert_eq!(md_tx("<FHcomment><TXT>no</TXT></FHcomment>"), None);
        assert_eq!(md_tx("<a><TX/></a>").as_deref(), Some(""));
        assert_eq!(md_tx("<a><TX a=\"1\">x</TX></a>").as_deref(), Some("x"));
        assert_eq!(
            md_tx("<a><TX><![CDATA[<&>]]>&amp;</TX></a>").as_deref(),
            Some("<&>&")
        );
        assert_eq!(md_tx("<a><TX>unterminated"), None);
    }

    #[test]
    fn type_codes_round_trip() {
        for t in DataType::ALL {
            let (code, bits) = mdf_type(t);
            assert_eq!(data_type_of(code, bits), Some(t));
        }
        assert_eq!(data_type_of(CN_DT_FLOAT_LE, 16), None);
        assert_eq!(data_type_of(1, 16), None);
    }
}
