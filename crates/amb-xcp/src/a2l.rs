//! The A2L (ASAM MCD-2 MC 1.71) the slave's [`Description`] stands for:
//! what a measurement and calibration tool (CANape, INCA, pyxcp, ...)
//! loads to know the slave's variables, parameters, DAQ events,
//! calibration segment and transport.
//!
//! The layout follows the one Vector's XCPlite writes (`src/a2l_writer.c`):
//! `MOD_COMMON` (Intel byte order, byte alignment), `MOD_PAR` with the `EPK`
//! and the calibration `MEMORY_SEGMENT` (two pages: 0 the working page in
//! RAM, 1 the read-only reference page), one module-level `IF_DATA XCP`
//! (`PROTOCOL_LAYER`, `DAQ` with its `EVENT`s, `PAG`, then `XCP_ON_UDP_IP` or
//! `XCP_ON_CAN`), and per `MEASUREMENT` an `IF_DATA XCP DAQ_EVENT
//! FIXED_EVENT_LIST`. The standard XCP 1.4 A2ML is embedded, so a parser
//! can check every `IF_DATA` against it.
use std::collections::HashSet;
use std::fmt::Write as _;

use crate::desc::{Description, Event, Transport, XcpType};

/// The XCP protocol layer and transport layer version the A2L declares
/// (1.4).
pub const XCP_VERSION: u16 = 0x0104;

/// `MAX_DAQ` of the dynamic DAQ configuration: the number of DAQ lists a
/// master may allocate. The DTO's identification field
/// (`IDENTIFICATION_FIELD_TYPE_RELATIVE_BYTE`: ODT number byte, DAQ list
/// number byte) cannot address more than 256.
pub const MAX_DAQ: u16 = 256;

/// Protocol timeouts T1..T7, ms, as XCPlite declares them: T1 (command
/// response) 1 s, T2 2 s, the others unused.
pub const TIMEOUTS_MS: [u16; 7] = [1000, 2000, 0, 0, 0, 0, 0];

/// The optional commands (`OPTIONAL_CMD`) the slave implements, by their
/// A2ML names ([`crate::proto::OPTIONAL_CMDS`], where their codes are).
pub const OPTIONAL_CMDS: &[(&str, u8)] = crate::proto::OPTIONAL_CMDS;

/// The name of the calibration segment's `MEMORY_SEGMENT`.
pub const CAL_SEGMENT_NAME: &str = "calseg";

/// The largest ODT entry, bytes (the A2L's `MAX_ODT_ENTRY_SIZE_DAQ`): what
/// one DTO holds after its 2-byte identification field (ODT and DAQ list
/// number), at most 255.
pub fn max_odt_entry_size(d: &Description) -> u8 {
    d.max_dto.saturating_sub(2).min(255) as u8
}

/// An event's cycle as the A2L's `EVENT` codes it: `(time cycle, time
/// unit)`, the unit being the A2ML's code (3 = 1 µs, 4 = 10 µs, 5 = 100 µs,
/// 6 = 1 ms, 7 = 10 ms, 8 = 100 ms, 9 = 1 s). `cycle_ns` is the cycle, ns;
/// 0 (sporadic) gives `(0, 3)`. The coarsest unit that states the cycle
/// exactly within a byte is chosen (100 µs is `(1, 5)`, 250 µs `(25, 4)`);
/// a cycle no unit states exactly is rounded in the finest unit whose count
/// fits (1.2345 ms is `(123, 4)`); above 255 s it is `(255, 9)`.
pub fn time_cycle(cycle_ns: u64) -> (u8, u8) {
    const UNITS: std::ops::RangeInclusive<u8> = 3..=9;
    if cycle_ns == 0 {
        return (0, 3);
    }
    let unit_ns = |u: u8| 10u64.pow(u32::from(u));
    for u in UNITS.rev() {
        let n = unit_ns(u);
        if cycle_ns.is_multiple_of(n) && cycle_ns / n <= 255 {
            return ((cycle_ns / n) as u8, u);
        }
    }
    for u in UNITS {
        let n = unit_ns(u);
        let c = (cycle_ns + n / 2) / n;
        if c <= 255 {
            return (c.max(1) as u8, u);
        }
    }
    (255, 9)
}

/// `s` as an A2L identifier: each character other than an ASCII letter,
/// digit, `_`, `.`, `[` or `]` becomes `_`, and one that would start with a
/// digit, `.`, `[` or `]` (or be empty) gets a leading `_`. So
/// `axis.x1.kp_a_per_m` and `radial.filter[0].freq_hz` stay as they are,
/// `1st-order` becomes `_1st_order`.
pub fn a2l_ident(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '[' | ']') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if !out.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        out.insert(0, '_');
    }
    out
}

/// `s` as an A2L string literal, quotes included: `"` and `\` escaped, line
/// breaks and tabs as `\n`, `\r`, `\t`, other control characters as spaces.
fn quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// At most `max` bytes of `s`, cut at a character boundary.
fn truncate(s: &str, max: usize) -> &str {
    if s.len() <= max {
        return s;
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// A number as the A2L writes it: integers plainly, other values in the
/// shortest form that reads back to the same f64.
fn num(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-4..1e16).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The physical range a type holds (the identity conversion's range).
fn type_range(ty: XcpType) -> (f64, f64) {
    match ty {
        XcpType::U8 => (0.0, u8::MAX as f64),
        XcpType::I8 => (i8::MIN as f64, i8::MAX as f64),
        XcpType::U16 => (0.0, u16::MAX as f64),
        XcpType::I16 => (i16::MIN as f64, i16::MAX as f64),
        XcpType::U32 => (0.0, u32::MAX as f64),
        XcpType::I32 => (i32::MIN as f64, i32::MAX as f64),
        XcpType::U64 => (0.0, u64::MAX as f64),
        XcpType::I64 => (i64::MIN as f64, i64::MAX as f64),
        XcpType::F32 => (f32::MIN as f64, f32::MAX as f64),
        XcpType::F64 => (f64::MIN, f64::MAX),
    }
}

/// `min..=max` clamped to what `ty` holds (a NaN limit becomes the type's
/// own), so that the A2L's limits never exceed the datatype's range.
fn limits(ty: XcpType, min: f64, max: f64) -> (f64, f64) {
    let (lo, hi) = type_range(ty);
    let lo_v = if min.is_nan() { lo } else { min.clamp(lo, hi) };
    let hi_v = if max.is_nan() { hi } else { max.clamp(lo, hi) };
    (lo_v, hi_v.max(lo_v))
}

fn is_float(ty: XcpType) -> bool {
    matches!(ty, XcpType::F32 | XcpType::F64)
}

/// Identifiers handed out so far in one A2L namespace; a name already
/// taken gets `_2`, `_3`, ... appended.
#[derive(Default)]
struct Names(HashSet<String>);

impl Names {
    fn take(&mut self, wanted: &str) -> String {
        let base = a2l_ident(wanted);
        let mut name = base.clone();
        let mut n = 2;
        while !self.0.insert(name.clone()) {
            name = format!("{base}_{n}");
            n += 1;
        }
        name
    }
}

/// The conversion method of a (unit, float) pair: its name, e.g.
/// `CM.f.um` for a float in `µm`, `CM.i.none` for an integer count.
fn compu_name(unit: &str, float: bool) -> String {
    let spelled = unit
        .replace(['µ', 'μ'], "u")
        .replace('°', "deg")
        .replace('%', "pct")
        .replace('Ω', "Ohm");
    let u = if unit.is_empty() {
        "none".to_string()
    } else {
        a2l_ident(&spelled).trim_start_matches('_').to_string()
    };
    let u = if u.is_empty() { "x".to_string() } else { u };
    format!("CM.{}.{}", if float { "f" } else { "i" }, u)
}

/// The `RECORD_LAYOUT` of a scalar characteristic of type `ty`.
fn record_layout_name(ty: XcpType) -> String {
    format!("RL.VALUE.{}", ty.a2l_name())
}

/// The complete A2L (ASAM MCD-2 MC 1.71) of `d`, as text.
///
/// - `PROJECT` and `MODULE` are named after `d.module`, `HEADER` carries
///   `d.ident` as `VERSION` and `d.module` as `PROJECT_NO`, `MOD_PAR` has
///   `EPK "<d.ident>"` (no `ADDR_EPK`: the EPK is not in the slave's memory);
/// - the calibration segment is `MEMORY_SEGMENT calseg` (`DATA FLASH
///   INTERN`, `d.cal_segment`'s address and size, bytes) with XCP segment
///   0, page 0 the writable working page and page 1 the read-only
///   reference page;
/// - one `COMPU_METHOD` (`RAT_FUNC`, the identity, with the unit) per
///   distinct unit and kind (integer `%.0`, float `%.6`), one
///   `RECORD_LAYOUT` (`FNC_VALUES 1 <type> ROW_DIR DIRECT`) per type the
///   characteristics use;
/// - each measurement a `MEASUREMENT` (address extension 0) bound by
///   `DAQ_EVENT FIXED_EVENT_LIST` to its event, if `d.events` has that
///   channel; each characteristic a `CHARACTERISTIC ... VALUE`; limits are
///   clamped to the type's range; both listed in a `GROUP`;
/// - names are made valid identifiers by [`a2l_ident`] and made unique
///   (measurements and characteristics share one namespace) by `_2`,
///   `_3`, ...; event names are cut to 100 bytes, short names to 8;
/// - the events' cycles are coded by [`time_cycle`]; DAQ timestamps are
///   4 bytes of 1 µs.
///
/// The text is UTF-8; when it holds anything but ASCII (a unit `µm`,
/// `°C`) it starts with a byte order mark (U+FEFF), as ASAM MCD-2 MC 1.7
/// allows and Windows tools need to read it as UTF-8 rather than Latin-1.
pub fn write_a2l(d: &Description) -> String {
    let mut o = String::with_capacity(64 * 1024);
    let module = a2l_ident(&d.module);

    // `write!` to a String cannot fail.
    let _ = writeln!(o, "ASAP2_VERSION 1 71");
    let _ = writeln!(o, "/begin PROJECT {module} {}", quote(&d.comment));
    let _ = writeln!(
        o,
        "  /begin HEADER {} VERSION {} PROJECT_NO {module} /end HEADER",
        quote(&d.comment),
        quote(&d.ident)
    );
    let _ = writeln!(o, "\n/begin MODULE {module} {}\n", quote(&d.comment));
    o.push_str(XCP_AML);
    o.push('\n');
    write_mod_common(&mut o);
    write_mod_par(&mut o, d);
    write_if_data(&mut o, d);

    // Conversions: one per distinct (unit, float) pair, in first-use order.
    let mut compu_seen = HashSet::new();
    let units = d
        .measurements
        .iter()
        .map(|m| (m.unit.as_str(), is_float(m.ty)))
        .chain(
            d.characteristics
                .iter()
                .map(|c| (c.unit.as_str(), is_float(c.ty))),
        );
    let mut compu_names = Names::default();
    let mut compu = Vec::new();
    for (unit, float) in units {
        if compu_seen.insert((unit, float)) {
            let name = compu_names.take(&compu_name(unit, float));
            compu.push(((unit, float), name));
        }
    }
    let compu_of = |unit: &str, float: bool| -> &str {
        compu
            .iter()
            .find(|(k, _)| *k == (unit, float))
            .map(|(_, n)| n.as_str())
            .unwrap_or("NO_COMPU_METHOD")
    };
    o.push('\n');
    for ((unit, float), name) in &compu {
        let _ = writeln!(
            o,
            "/begin COMPU_METHOD {name} {} RAT_FUNC {} {} COEFFS 0 1 0 0 0 1 /end COMPU_METHOD",
            quote(&format!(
                "identity, {}",
                if unit.is_empty() { "no unit" } else { unit }
            )),
            quote(if *float { "%.6" } else { "%.0" }),
            quote(unit)
        );
    }

    // Record layouts: one per type the characteristics use.
    let mut layouts = Vec::new();
    for c in &d.characteristics {
        if !layouts.contains(&c.ty) {
            layouts.push(c.ty);
        }
    }
    o.push('\n');
    for ty in &layouts {
        let _ = writeln!(
            o,
            "/begin RECORD_LAYOUT {} FNC_VALUES 1 {} ROW_DIR DIRECT /end RECORD_LAYOUT",
            record_layout_name(*ty),
            ty.a2l_name()
        );
    }

    // Measurements and characteristics share one namespace.
    let mut names = Names::default();
    let mut meas_names = Vec::new();
    o.push('\n');
    for m in &d.measurements {
        let name = names.take(&m.name);
        let (lo, hi) = limits(m.ty, m.min, m.max);
        let _ = write!(
            o,
            "/begin MEASUREMENT {name} {} {} {} 0 0 {} {} ECU_ADDRESS 0x{:X}",
            quote(&m.comment),
            m.ty.a2l_name(),
            compu_of(&m.unit, is_float(m.ty)),
            num(lo),
            num(hi),
            m.address
        );
        if d.events.iter().any(|e| e.channel == m.event) {
            let _ = write!(
                o,
                " /begin IF_DATA XCP /begin DAQ_EVENT FIXED_EVENT_LIST EVENT 0x{:X} /end DAQ_EVENT /end IF_DATA",
                m.event
            );
        }
        let _ = writeln!(o, " /end MEASUREMENT");
        meas_names.push(name);
    }
    let mut char_names = Vec::new();
    o.push('\n');
    for c in &d.characteristics {
        let name = names.take(&c.name);
        let (lo, hi) = limits(c.ty, c.min, c.max);
        let _ = writeln!(
            o,
            "/begin CHARACTERISTIC {name} {} VALUE 0x{:X} {} 0 {} {} {} /end CHARACTERISTIC",
            quote(&c.comment),
            c.address,
            record_layout_name(c.ty),
            compu_of(&c.unit, is_float(c.ty)),
            num(lo),
            num(hi)
        );
        char_names.push(name);
    }

    o.push('\n');
    if !meas_names.is_empty() {
        let _ = writeln!(
            o,
            "/begin GROUP Measurements \"measured variables\" ROOT /begin REF_MEASUREMENT {} /end REF_MEASUREMENT /end GROUP",
            meas_names.join(" ")
        );
    }
    if !char_names.is_empty() {
        let _ = writeln!(
            o,
            "/begin GROUP Characteristics \"calibration parameters\" ROOT /begin REF_CHARACTERISTIC {} /end REF_CHARACTERISTIC /end GROUP",
            char_names.join(" ")
        );
    }

    let _ = writeln!(o, "\n/end MODULE\n/end PROJECT");
    if o.is_ascii() {
        o
    } else {
        let mut bom = String::with_capacity(o.len() + 3);
        bom.push('\u{FEFF}');
        bom.push_str(&o);
        bom
    }
}

fn write_mod_common(o: &mut String) {
    o.push_str(
        "/begin MOD_COMMON \"\"\n  BYTE_ORDER MSB_LAST\n  ALIGNMENT_BYTE 1\n  ALIGNMENT_WORD 1\n  \
         ALIGNMENT_LONG 1\n  ALIGNMENT_FLOAT16_IEEE 1\n  ALIGNMENT_FLOAT32_IEEE 1\n  \
         ALIGNMENT_FLOAT64_IEEE 1\n  ALIGNMENT_INT64 1\n/end MOD_COMMON\n\n",
    );
}

fn write_mod_par(o: &mut String, d: &Description) {
    let _ = writeln!(o, "/begin MOD_PAR {}", quote(&d.comment));
    let _ = writeln!(o, "  EPK {}", quote(&d.ident));
    let _ = writeln!(
        o,
        "  /begin MEMORY_SEGMENT {CAL_SEGMENT_NAME} \"calibration parameters\" DATA FLASH INTERN 0x{:X} 0x{:X} -1 -1 -1 -1 -1",
        d.cal_segment.address, d.cal_segment.size
    );
    o.push_str(
        "    /begin IF_DATA XCP\n      /begin SEGMENT 0 2 0 0 0\n        \
         /begin PAGE 0 ECU_ACCESS_DONT_CARE XCP_READ_ACCESS_DONT_CARE XCP_WRITE_ACCESS_DONT_CARE /end PAGE\n        \
         /begin PAGE 1 ECU_ACCESS_DONT_CARE XCP_READ_ACCESS_DONT_CARE XCP_WRITE_ACCESS_NOT_ALLOWED /end PAGE\n      \
         /end SEGMENT\n    /end IF_DATA\n  /end MEMORY_SEGMENT\n/end MOD_PAR\n\n",
    );
}

fn write_event(o: &mut String, e: &Event) {
    let (cycle, unit) = time_cycle(e.cycle_ns);
    let _ = writeln!(
        o,
        "    /begin EVENT {} {} 0x{:X} DAQ 0xFF {cycle} {unit} 0 /end EVENT",
        quote(truncate(&e.name, 100)),
        quote(truncate(&e.short_name, 8)),
        e.channel
    );
}

fn write_if_data(o: &mut String, d: &Description) {
    let t = TIMEOUTS_MS.map(|t| t.to_string()).join(" ");
    let _ = writeln!(o, "/begin IF_DATA XCP");
    let _ = writeln!(o, "  /begin PROTOCOL_LAYER");
    let _ = writeln!(
        o,
        "    0x{XCP_VERSION:04X} {t} {} {} BYTE_ORDER_MSB_LAST ADDRESS_GRANULARITY_BYTE",
        d.max_cto, d.max_dto
    );
    for (c, _) in OPTIONAL_CMDS {
        let _ = writeln!(o, "    OPTIONAL_CMD {c}");
    }
    let _ = writeln!(o, "  /end PROTOCOL_LAYER");
    let _ = writeln!(o, "  /begin DAQ");
    let _ = writeln!(
        o,
        "    DYNAMIC {MAX_DAQ} {} 0 OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_FREE IDENTIFICATION_FIELD_TYPE_RELATIVE_BYTE GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE 0x{:X} NO_OVERLOAD_INDICATION",
        d.events.len().min(u16::MAX as usize),
        max_odt_entry_size(d)
    );
    let _ = writeln!(
        o,
        "    /begin TIMESTAMP_SUPPORTED 0x1 SIZE_DWORD UNIT_1US TIMESTAMP_FIXED /end TIMESTAMP_SUPPORTED"
    );
    for e in &d.events {
        write_event(o, e);
    }
    let _ = writeln!(o, "  /end DAQ");
    let _ = writeln!(o, "  /begin PAG 1 /end PAG");
    match &d.transport {
        Transport::Udp { host, port } => {
            let _ = writeln!(
                o,
                "  /begin XCP_ON_UDP_IP\n    0x{XCP_VERSION:04X} {port} ADDRESS \"{host}\"\n  /end XCP_ON_UDP_IP"
            );
        }
        Transport::Can {
            cmd_id,
            resp_id,
            baudrate,
            fd_data_baudrate,
            ..
        } => {
            let _ = writeln!(o, "  /begin XCP_ON_CAN");
            let _ = writeln!(o, "    0x{XCP_VERSION:04X}");
            let _ = writeln!(o, "    CAN_ID_MASTER 0x{cmd_id:X}");
            let _ = writeln!(o, "    CAN_ID_SLAVE 0x{resp_id:X}");
            let _ = writeln!(o, "    BAUDRATE {baudrate}");
            if let Some(data) = fd_data_baudrate {
                let _ = writeln!(
                    o,
                    "    /begin CAN_FD MAX_DLC 64 CAN_FD_DATA_TRANSFER_BAUDRATE {data} /end CAN_FD"
                );
            }
            let _ = writeln!(o, "  /end XCP_ON_CAN");
        }
    }
    let _ = writeln!(o, "/end IF_DATA\n");
}

/// The ASAM XCP 1.4 A2ML (`XCP_104.aml` as Vector's XCPlite ships it, MIT
/// licensed, Copyright (c) 2022 Vector Informatik GmbH; comments removed):
/// the grammar of every `IF_DATA XCP` above.
const XCP_AML: &str = include_str!("xcp_104.aml");
