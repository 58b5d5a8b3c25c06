//! The A2L that `write_a2l` writes, read back by an independent parser
//! (the `a2lfile` crate) in strict mode: no parse error, no warning, no
//! consistency-check finding, every `IF_DATA` decoded by the embedded XCP
//! A2ML, and every value of the description found where it belongs.
use std::net::Ipv4Addr;

use a2lfile::{
    A2lFile, A2lObjectName, CharacteristicType, ConversionType, DataType, GenericIfData, IfData,
    MemoryType, Module, PrgType,
};
use amb_xcp::a2l::{a2l_ident, max_odt_entry_size, time_cycle, write_a2l, OPTIONAL_CMDS};
use amb_xcp::{Characteristic, Description, Event, Measurement, Segment, Transport, XcpType};

fn meas(
    name: &str,
    unit: &str,
    ty: XcpType,
    address: u32,
    min: f64,
    max: f64,
    event: u16,
) -> Measurement {
    Measurement {
        name: name.into(),
        comment: format!("the {name}"),
        unit: unit.into(),
        ty,
        address,
        min,
        max,
        event,
    }
}

fn param(name: &str, unit: &str, ty: XcpType, address: u32, min: f64, max: f64) -> Characteristic {
    Characteristic {
        name: name.into(),
        comment: format!("parameter {name}"),
        unit: unit.into(),
        ty,
        address,
        min,
        max,
    }
}

/// A description with every type, awkward names, a quoted comment and two
/// events (100 µs and 1 ms).
fn description(transport: Transport, unit_um: &str) -> Description {
    let mut measurements = vec![
        meas("disp.x1_m", "m", XcpType::F64, 0x1000, -5e-4, 5e-4, 0),
        meas("coil[0].i_a", "A", XcpType::F32, 0x1008, -20.0, 20.0, 0),
        meas("tick", "", XcpType::U32, 0x100C, 0.0, 4294967295.0, 0),
        meas("state", "", XcpType::U8, 0x1010, 0.0, 7.0, 1),
        meas("fault_code", "", XcpType::I8, 0x1011, -128.0, 127.0, 1),
        meas("adc.raw", "", XcpType::U16, 0x1012, 0.0, 4095.0, 0),
        meas("gap_um", unit_um, XcpType::I16, 0x1014, -500.0, 500.0, 0),
        meas("energy_mj", "mJ", XcpType::I32, 0x1018, -1e6, 1e6, 1),
        meas("t_ns", "ns", XcpType::U64, 0x1020, 0.0, 1e18, 1),
        meas("pos_counts", "", XcpType::I64, 0x1028, -1e15, 1e15, 0),
        // Not a valid identifier as it stands: starts with a digit, has '-' and ' '.
        meas("1st-order out", "m", XcpType::F64, 0x1030, -1.0, 1.0, 0),
        // Bound to a channel no event has: no DAQ_EVENT.
        meas("orphan", "m", XcpType::F64, 0x1038, -1.0, 1.0, 7),
    ];
    measurements[0].comment = "displacement \"x1\" (C:\\path)".into();
    let characteristics = vec![
        param("axis.x1.kp_a_per_m", "A/m", XcpType::F64, 0x8000, 0.0, 1e5),
        param(
            "radial.filter[0].freq_hz",
            "Hz",
            XcpType::F32,
            0x8008,
            1.0,
            5000.0,
        ),
        param("radial.filter[1].enable", "", XcpType::U8, 0x800C, 0.0, 1.0),
        // Limits past the type's range are clamped to it.
        param("offset.gap_um", unit_um, XcpType::I16, 0x800E, -1e9, 1e9),
        param(
            "axis.x1.ki_a_per_ms",
            "A/(m s)",
            XcpType::F64,
            0x8010,
            -1e3,
            1e3,
        ),
    ];
    Description {
        module: "amb_ctrl".into(),
        comment: "AMB controller".into(),
        ident: "amb_ctrl_v1_2".into(),
        measurements,
        characteristics,
        events: vec![
            Event {
                name: "loop_tick".into(),
                short_name: "loop".into(),
                channel: 0,
                cycle_ns: 100_000,
            },
            Event {
                name: "slow_1ms".into(),
                short_name: "slow".into(),
                channel: 1,
                cycle_ns: 1_000_000,
            },
        ],
        cal_segment: Segment {
            address: 0x8000,
            size: 0x400,
        },
        transport,
        max_cto: 250,
        max_dto: 1400,
    }
}

fn udp() -> Transport {
    Transport::Udp {
        host: Ipv4Addr::new(127, 0, 0, 1),
        port: 5555,
    }
}

/// Parses strictly; fails on any error or warning, and on any finding of
/// the consistency check.
fn parse_str(text: &str) -> A2lFile {
    let (a2l, log) = match a2lfile::load_from_string(text, None, true) {
        Ok(x) => x,
        Err(e) => panic!("a2lfile rejects the A2L: {e}\n{text}"),
    };
    assert!(log.is_empty(), "warnings: {log:?}");
    let found = a2l.check();
    assert!(found.is_empty(), "check: {found:?}");
    a2l
}

/// Parses a file the way a tool does (BOM and all).
fn parse_file(text: &str, tag: &str) -> A2lFile {
    let path = std::env::temp_dir().join(format!("amb_xcp_{tag}_{}.a2l", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let r = a2lfile::load(&path, None, true);
    let _ = std::fs::remove_file(&path);
    let (a2l, log) = match r {
        Ok(x) => x,
        Err(e) => panic!("a2lfile rejects the A2L file: {e}"),
    };
    assert!(log.is_empty(), "warnings: {log:?}");
    let found = a2l.check();
    assert!(found.is_empty(), "check: {found:?}");
    a2l
}

// ---- reading a decoded IF_DATA ----

/// The items of a tagged item's data.
fn items(d: &GenericIfData) -> &[GenericIfData] {
    match d {
        GenericIfData::Block { items, .. } => items,
        other => std::slice::from_ref(other),
    }
}

/// Every item tagged `tag` anywhere under `g` (depth first), as its items.
fn find<'a>(g: &'a GenericIfData, tag: &str, out: &mut Vec<&'a [GenericIfData]>) {
    match g {
        GenericIfData::Block { items, .. }
        | GenericIfData::Sequence(items)
        | GenericIfData::Array(items)
        | GenericIfData::Struct(_, _, items) => {
            for i in items {
                find(i, tag, out);
            }
        }
        GenericIfData::TaggedStruct(map) | GenericIfData::TaggedUnion(map) => {
            for (k, list) in map {
                for item in list {
                    if k == tag {
                        out.push(items(&item.data));
                    }
                    find(&item.data, tag, out);
                }
            }
        }
        _ => {}
    }
}

fn find_in<'a>(ifd: &'a IfData, tag: &str) -> Vec<&'a [GenericIfData]> {
    assert!(ifd.ifdata_valid, "IF_DATA not valid by the A2ML: {ifd:?}");
    let mut out = Vec::new();
    find(
        ifd.ifdata_items.as_ref().expect("IF_DATA empty"),
        tag,
        &mut out,
    );
    out
}

/// The scalars in `items` (numbers, strings, enum names), in order, nested
/// `struct`s flattened, tagged members left out.
fn scalars(items: &[GenericIfData]) -> Vec<String> {
    items
        .iter()
        .flat_map(|i| match i {
            GenericIfData::Struct(_, _, inner) | GenericIfData::Sequence(inner) => scalars(inner),
            other => scalar(other).into_iter().collect(),
        })
        .collect()
}

fn scalar(i: &GenericIfData) -> Option<String> {
    match i {
        GenericIfData::Char(_, (v, _)) => Some(v.to_string()),
        GenericIfData::Int(_, (v, _)) => Some(v.to_string()),
        GenericIfData::Long(_, (v, _)) => Some(v.to_string()),
        GenericIfData::Int64(_, (v, _)) => Some(v.to_string()),
        GenericIfData::UChar(_, (v, _)) => Some(v.to_string()),
        GenericIfData::UInt(_, (v, _)) => Some(v.to_string()),
        GenericIfData::ULong(_, (v, _)) => Some(v.to_string()),
        GenericIfData::UInt64(_, (v, _)) => Some(v.to_string()),
        GenericIfData::Float(_, v) => Some(v.to_string()),
        GenericIfData::Double(_, v) => Some(v.to_string()),
        GenericIfData::String(_, s) | GenericIfData::EnumItem(_, s) => Some(s.clone()),
        _ => None,
    }
}

/// The scalars of each item tagged `tag` in the module's `IF_DATA XCP`.
fn module_tag(m: &Module, tag: &str) -> Vec<Vec<String>> {
    assert_eq!(m.if_data.len(), 1, "one module-level IF_DATA");
    find_in(&m.if_data[0], tag)
        .into_iter()
        .map(scalars)
        .collect()
}

fn datatype(ty: XcpType) -> DataType {
    match ty {
        XcpType::U8 => DataType::Ubyte,
        XcpType::I8 => DataType::Sbyte,
        XcpType::U16 => DataType::Uword,
        XcpType::I16 => DataType::Sword,
        XcpType::U32 => DataType::Ulong,
        XcpType::I32 => DataType::Slong,
        XcpType::U64 => DataType::AUint64,
        XcpType::I64 => DataType::AInt64,
        XcpType::F32 => DataType::Float32Ieee,
        XcpType::F64 => DataType::Float64Ieee,
    }
}

/// The identity conversion `name` refers to: its unit and format.
fn compu_unit<'a>(m: &'a Module, name: &str) -> (&'a str, &'a str) {
    let cm = m
        .compu_method
        .get(name)
        .unwrap_or_else(|| panic!("no COMPU_METHOD {name}"));
    assert_eq!(cm.conversion_type, ConversionType::RatFunc, "{name}");
    let c = cm.coeffs.as_ref().expect("RAT_FUNC without COEFFS");
    // f(x) = (a x^2 + b x + c) / (d x^2 + e x + f): 0 1 0 0 0 1 is the identity.
    assert_eq!(
        (c.a, c.b, c.c, c.d, c.e, c.f),
        (0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        "{name} is not the identity"
    );
    (cm.unit.as_str(), cm.format.as_str())
}

/// Checks everything but the transport.
fn check_common(a2l: &A2lFile, d: &Description) {
    assert_eq!(
        a2l.asap2_version
            .as_ref()
            .map(|v| (v.version_no, v.upgrade_no)),
        Some((1, 71))
    );
    assert_eq!(a2l.project.name, "amb_ctrl");
    let header = a2l.project.header.as_ref().expect("HEADER");
    assert_eq!(
        header.project_no.as_ref().unwrap().project_number,
        "amb_ctrl"
    );
    assert_eq!(header.version.as_ref().unwrap().version_identifier, d.ident);
    assert_eq!(a2l.project.module.len(), 1);
    let m = &a2l.project.module[0];
    assert_eq!(m.get_name(), "amb_ctrl");
    assert_eq!(m.long_identifier, "AMB controller");
    let a2ml = m.a2ml.as_ref().expect("A2ML block");
    assert!(a2ml.a2ml_text.contains("struct Protocol_Layer"));

    // MOD_COMMON
    let mc = m.mod_common.as_ref().expect("MOD_COMMON");
    assert_eq!(
        format!("{:?}", mc.byte_order.as_ref().unwrap().byte_order),
        "MsbLast"
    );
    assert_eq!(mc.alignment_byte.as_ref().unwrap().alignment_border, 1);
    assert_eq!(
        mc.alignment_float64_ieee.as_ref().unwrap().alignment_border,
        1
    );
    assert_eq!(mc.alignment_int64.as_ref().unwrap().alignment_border, 1);

    // MOD_PAR: EPK and the calibration segment with its two pages.
    let mp = m.mod_par.as_ref().expect("MOD_PAR");
    assert_eq!(mp.epk.as_ref().unwrap().identifier, d.ident);
    assert_eq!(mp.memory_segment.len(), 1);
    let seg = mp
        .memory_segment
        .get("calseg")
        .expect("MEMORY_SEGMENT calseg");
    assert_eq!(seg.address, d.cal_segment.address);
    assert_eq!(seg.size, d.cal_segment.size);
    assert_eq!(seg.prg_type, PrgType::Data);
    assert_eq!(seg.memory_type, MemoryType::Flash);
    assert_eq!(seg.if_data.len(), 1);
    let segs: Vec<_> = find_in(&seg.if_data[0], "SEGMENT")
        .into_iter()
        .map(scalars)
        .collect();
    // segment 0, 2 pages, address extension 0, no compression, no encryption
    assert_eq!(segs, vec![vec!["0", "2", "0", "0", "0"]]);
    let pages: Vec<_> = find_in(&seg.if_data[0], "PAGE")
        .into_iter()
        .map(scalars)
        .collect();
    assert_eq!(
        pages,
        vec![
            vec![
                "0",
                "ECU_ACCESS_DONT_CARE",
                "XCP_READ_ACCESS_DONT_CARE",
                "XCP_WRITE_ACCESS_DONT_CARE"
            ],
            vec![
                "1",
                "ECU_ACCESS_DONT_CARE",
                "XCP_READ_ACCESS_DONT_CARE",
                "XCP_WRITE_ACCESS_NOT_ALLOWED"
            ],
        ]
    );

    // PROTOCOL_LAYER: version, T1..T7, MAX_CTO, MAX_DTO, byte order, granularity.
    let pl = module_tag(m, "PROTOCOL_LAYER");
    assert_eq!(pl.len(), 1);
    let mut want: Vec<String> = ["260", "1000", "2000", "0", "0", "0", "0", "0"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    want.push(d.max_cto.to_string());
    want.push(d.max_dto.to_string());
    want.push("BYTE_ORDER_MSB_LAST".into());
    want.push("ADDRESS_GRANULARITY_BYTE".into());
    assert_eq!(pl[0], want);
    let cmds: Vec<String> = module_tag(m, "OPTIONAL_CMD")
        .into_iter()
        .flatten()
        .collect();
    assert_eq!(
        cmds,
        OPTIONAL_CMDS
            .iter()
            .map(|(s, _)| s.to_string())
            .collect::<Vec<_>>()
    );
    for c in [
        "GET_ID",
        "SET_MTA",
        "SHORT_UPLOAD",
        "DOWNLOAD",
        "ALLOC_ODT_ENTRY",
        "START_STOP_SYNCH",
        "GET_DAQ_CLOCK",
        "COPY_CAL_PAGE",
        "GET_PAGE_INFO",
    ] {
        assert!(cmds.iter().any(|x| x == c), "OPTIONAL_CMD {c} missing");
    }

    // DAQ
    let daq = module_tag(m, "DAQ");
    assert_eq!(daq.len(), 1);
    assert_eq!(
        daq[0],
        vec![
            "DYNAMIC".to_string(),
            "256".into(),
            d.events.len().to_string(),
            "0".into(),
            "OPTIMISATION_TYPE_DEFAULT".into(),
            "ADDRESS_EXTENSION_FREE".into(),
            "IDENTIFICATION_FIELD_TYPE_RELATIVE_BYTE".into(),
            "GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE".into(),
            max_odt_entry_size(d).to_string(),
            "NO_OVERLOAD_INDICATION".into(),
        ]
    );
    assert_eq!(
        module_tag(m, "TIMESTAMP_SUPPORTED"),
        vec![vec!["1", "SIZE_DWORD", "UNIT_1US"]]
    );
    assert_eq!(module_tag(m, "TIMESTAMP_FIXED").len(), 1);
    // EVENT: name, short name, channel, DAQ, MAX_DAQ_LIST, cycle, unit, priority.
    // 100 µs = 1 x UNIT_100US (5); 1 ms = 1 x UNIT_1MS (6).
    assert_eq!(
        module_tag(m, "EVENT"),
        vec![
            vec!["loop_tick", "loop", "0", "DAQ", "255", "1", "5", "0"],
            vec!["slow_1ms", "slow", "1", "DAQ", "255", "1", "6", "0"],
        ]
    );
    assert_eq!(module_tag(m, "PAG"), vec![vec!["1"]]);

    // Measurements: address, datatype, limits, unit through the conversion, event.
    assert_eq!(m.measurement.len(), d.measurements.len());
    for dm in &d.measurements {
        let name = if dm.name == "1st-order out" {
            "_1st_order_out"
        } else {
            dm.name.as_str()
        };
        let am = m
            .measurement
            .get(name)
            .unwrap_or_else(|| panic!("no MEASUREMENT {name}"));
        assert_eq!(
            am.ecu_address.as_ref().map(|a| a.address),
            Some(dm.address),
            "{name}"
        );
        assert!(am.ecu_address_extension.is_none(), "{name}");
        assert_eq!(am.datatype, datatype(dm.ty), "{name}");
        assert_eq!((am.lower_limit, am.upper_limit), (dm.min, dm.max), "{name}");
        assert_eq!(am.long_identifier, dm.comment, "{name}");
        let (unit, format) = compu_unit(m, &am.conversion);
        assert_eq!(unit, dm.unit, "{name}");
        let float = matches!(dm.ty, XcpType::F32 | XcpType::F64);
        assert_eq!(format, if float { "%.6" } else { "%.0" }, "{name}");
        if d.events.iter().any(|e| e.channel == dm.event) {
            assert_eq!(am.if_data.len(), 1, "{name}");
            let ev: Vec<Vec<String>> = find_in(&am.if_data[0], "EVENT")
                .into_iter()
                .map(scalars)
                .collect();
            assert_eq!(ev, vec![vec![dm.event.to_string()]], "{name}");
            assert_eq!(
                find_in(&am.if_data[0], "FIXED_EVENT_LIST").len(),
                1,
                "{name}"
            );
        } else {
            assert!(am.if_data.is_empty(), "{name} bound to an unknown event");
        }
    }
    assert_eq!(
        m.measurement.get("disp.x1_m").unwrap().long_identifier,
        "displacement \"x1\" (C:\\path)"
    );

    // Characteristics: address, type VALUE, limits, record layout's datatype, unit.
    assert_eq!(m.characteristic.len(), d.characteristics.len());
    for dc in &d.characteristics {
        let name = dc.name.as_str();
        let ac = m
            .characteristic
            .get(name)
            .unwrap_or_else(|| panic!("no CHARACTERISTIC {name}"));
        assert_eq!(ac.characteristic_type, CharacteristicType::Value, "{name}");
        assert_eq!(ac.address, dc.address, "{name}");
        assert!(d.cal_segment.holds(ac.address, dc.ty.size()), "{name}");
        let (lo, hi) = if dc.ty == XcpType::I16 {
            (-32768.0, 32767.0)
        } else {
            (dc.min, dc.max)
        };
        assert_eq!((ac.lower_limit, ac.upper_limit), (lo, hi), "{name}");
        assert_eq!(ac.long_identifier, dc.comment, "{name}");
        let rl = m
            .record_layout
            .get(&ac.deposit)
            .unwrap_or_else(|| panic!("no RECORD_LAYOUT {}", ac.deposit));
        let fv = rl.fnc_values.as_ref().expect("FNC_VALUES");
        assert_eq!(fv.datatype, datatype(dc.ty), "{name}");
        assert_eq!(fv.position, 1, "{name}");
        assert_eq!(compu_unit(m, &ac.conversion).0, dc.unit, "{name}");
    }
    // One record layout per characteristic type (F64, F32, U8, I16).
    assert_eq!(m.record_layout.len(), 4);
    // One conversion per distinct (unit, integer/float).
    let mut kinds: Vec<(String, bool)> = d
        .measurements
        .iter()
        .map(|x| (x.unit.clone(), matches!(x.ty, XcpType::F32 | XcpType::F64)))
        .chain(
            d.characteristics
                .iter()
                .map(|x| (x.unit.clone(), matches!(x.ty, XcpType::F32 | XcpType::F64))),
        )
        .collect();
    kinds.sort();
    kinds.dedup();
    assert_eq!(m.compu_method.len(), kinds.len());

    // Groups list everything.
    let gm = m.group.get("Measurements").expect("GROUP Measurements");
    assert_eq!(
        gm.ref_measurement.as_ref().unwrap().identifier_list.len(),
        d.measurements.len()
    );
    assert!(gm.root.is_some());
    let gc = m
        .group
        .get("Characteristics")
        .expect("GROUP Characteristics");
    let refs = &gc.ref_characteristic.as_ref().unwrap().identifier_list;
    assert_eq!(refs.len(), d.characteristics.len());
    assert!(refs.iter().any(|r| r == "radial.filter[0].freq_hz"));
}

#[test]
fn udp_a2l_parses_and_holds_the_description() {
    let d = description(udp(), "um");
    let text = write_a2l(&d);
    assert!(
        text.is_ascii(),
        "an ASCII description gives ASCII text (no BOM)"
    );
    let a2l = parse_str(&text);
    check_common(&a2l, &d);
    let m = &a2l.project.module[0];
    // XCP_ON_UDP_IP: version, port, ADDRESS.
    assert_eq!(module_tag(m, "XCP_ON_UDP_IP"), vec![vec!["260", "5555"]]);
    assert_eq!(module_tag(m, "ADDRESS"), vec![vec!["127.0.0.1"]]);
    assert!(module_tag(m, "XCP_ON_CAN").is_empty());
    assert_eq!(max_odt_entry_size(&d), 255);
}

#[test]
fn can_fd_a2l_parses_and_holds_the_description() {
    let can = |fd: bool| Transport::Can {
        interface: "vcan0".into(),
        cmd_id: 0x7E1,
        resp_id: 0x8001_2345, // 29 bit: bit 31 set
        baudrate: 500_000,
        fd_data_baudrate: fd.then_some(4_000_000),
    };
    let mut d = description(can(true), "µm");
    d.max_cto = 64;
    d.max_dto = 64;
    let text = write_a2l(&d);
    assert!(
        text.starts_with('\u{FEFF}'),
        "non-ASCII text starts with a BOM"
    );
    let a2l = parse_file(&text, "canfd");
    check_common(&a2l, &d);
    let m = &a2l.project.module[0];
    assert_eq!(module_tag(m, "XCP_ON_CAN"), vec![vec!["260"]]);
    assert_eq!(module_tag(m, "CAN_ID_MASTER"), vec![vec!["2017"]]);
    assert_eq!(
        module_tag(m, "CAN_ID_SLAVE"),
        vec![vec![0x8001_2345u32.to_string()]]
    );
    assert_eq!(module_tag(m, "BAUDRATE"), vec![vec!["500000"]]);
    assert_eq!(module_tag(m, "CAN_FD").len(), 1);
    assert_eq!(module_tag(m, "MAX_DLC"), vec![vec!["64"]]);
    assert_eq!(
        module_tag(m, "CAN_FD_DATA_TRANSFER_BAUDRATE"),
        vec![vec!["4000000"]]
    );
    assert!(module_tag(m, "XCP_ON_UDP_IP").is_empty());
    assert_eq!(max_odt_entry_size(&d), 62);
    let gap = m.measurement.get("gap_um").unwrap();
    assert_eq!(gap.conversion, "CM.i.um");
    assert_eq!(compu_unit(m, &gap.conversion).0, "µm");

    // Classic CAN: no CAN_FD block.
    let mut d = description(can(false), "um");
    d.max_cto = 8;
    d.max_dto = 8;
    let a2l = parse_str(&write_a2l(&d));
    let m = &a2l.project.module[0];
    assert_eq!(module_tag(m, "CAN_ID_MASTER"), vec![vec!["2017"]]);
    assert!(module_tag(m, "CAN_FD").is_empty());
    assert_eq!(module_tag(m, "DAQ")[0][8], "6");
}

/// The checks above rely on `ifdata_valid`: an IF_DATA the A2ML does not
/// describe must come out invalid, or they would prove nothing.
#[test]
fn an_ifdata_off_the_a2ml_is_caught() {
    let text = write_a2l(&description(udp(), "um"));
    for (good, bad) in [
        ("OPTIONAL_CMD GET_ID\n", "OPTIONAL_CMD SYNCH\n"),
        (
            "DAQ 0xFF 1 5 0 /end EVENT",
            "DAQ 0xFF 1 UNIT_100US 0 /end EVENT",
        ),
        ("/begin PAGE 1 ", "/begin PAGE 1 XCP "),
    ] {
        assert!(text.contains(good), "{good}");
        let broken = text.replacen(good, bad, 1);
        let (a2l, _) = a2lfile::load_from_string(&broken, None, true).unwrap();
        let m = &a2l.project.module[0];
        let seg = m
            .mod_par
            .as_ref()
            .unwrap()
            .memory_segment
            .get("calseg")
            .unwrap();
        assert!(
            !m.if_data[0].ifdata_valid || !seg.if_data[0].ifdata_valid,
            "{bad} went unnoticed"
        );
    }
}

#[test]
fn names_and_cycles() {
    assert_eq!(a2l_ident("axis.x1.kp_a_per_m"), "axis.x1.kp_a_per_m");
    assert_eq!(
        a2l_ident("radial.filter[0].freq_hz"),
        "radial.filter[0].freq_hz"
    );
    assert_eq!(a2l_ident("1st-order out"), "_1st_order_out");
    assert_eq!(a2l_ident("µm"), "_m");
    assert_eq!(a2l_ident(""), "_");
    assert_eq!(a2l_ident(".x"), "_.x");

    assert_eq!(time_cycle(0), (0, 3));
    assert_eq!(time_cycle(100_000), (1, 5));
    assert_eq!(time_cycle(1_000_000), (1, 6));
    assert_eq!(time_cycle(250_000), (25, 4));
    assert_eq!(time_cycle(50_000), (5, 4));
    assert_eq!(time_cycle(1_000), (1, 3));
    assert_eq!(time_cycle(400), (1, 3)); // below 1 µs: at least 1 µs
    assert_eq!(time_cycle(1_234_500), (123, 4));
    assert_eq!(time_cycle(2_000_000_000), (2, 9));
    assert_eq!(time_cycle(1_000_000_000_000), (255, 9));
}

/// Names that collide once made valid are told apart, and the result still
/// parses cleanly.
#[test]
fn colliding_names_get_suffixes() {
    let mut d = description(udp(), "um");
    d.measurements.truncate(2);
    d.measurements[1].name = "disp-x1_m".into(); // -> disp_x1_m
    d.measurements[0].name = "disp_x1_m".into();
    d.characteristics.truncate(1);
    d.characteristics[0].name = "disp x1_m".into(); // -> disp_x1_m too
    let a2l = parse_str(&write_a2l(&d));
    let m = &a2l.project.module[0];
    let names: Vec<&str> = m
        .measurement
        .iter()
        .map(|x| x.get_name())
        .chain(m.characteristic.iter().map(|x| x.get_name()))
        .collect();
    assert_eq!(names, vec!["disp_x1_m", "disp_x1_m_2", "disp_x1_m_3"]);
    assert_eq!(
        m.measurement
            .get("disp_x1_m_2")
            .unwrap()
            .ecu_address
            .as_ref()
            .unwrap()
            .address,
        0x1008
    );
    assert_eq!(m.characteristic.get("disp_x1_m_3").unwrap().address, 0x8000);
}
