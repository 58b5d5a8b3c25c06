//! Write, then read back with this crate's reader: every data type, edge
//! values, 100k records of 50 channels, side groups, texts; and the
//! writer's refusals (bad values, bad specifications).
mod common;

use amb_mdf::{read, ChannelSpec, DataType, GroupSpec, Header, MdfError, Writer};
use common::{assert_bits, edges, scratch, Rng};

const RECORDS: usize = 100_000;
const CHANNELS: usize = 50;

fn header() -> Header {
    Header {
        program: "amb-hil".into(),
        comment: "run 7 <x1 & y1> \"quoted\" 'single' é ü 磁\r\nsecond line\ttab".into(),
        start_time_ns: 1_767_225_600_123_456_789,
    }
}

/// Channel `i` of the big group: the time master, then every data type in
/// turn.
fn main_group() -> GroupSpec {
    let mut channels = vec![ChannelSpec::time_s("time_s").with_comment("plant tick time")];
    for i in 1..CHANNELS {
        let t = DataType::ALL[(i - 1) % DataType::ALL.len()];
        let mut c = ChannelSpec::new(
            &format!("ch{i:02}_{t}"),
            ["m", "A", "", "N", "rad/s"][i % 5],
            t,
        );
        if i % 3 == 0 {
            c = c.with_comment(&format!("channel {i} <{t}> & more"));
        }
        if i == 3 {
            // u8 with value texts given out of order
            c = c.with_value_texts(&[(2, "two"), (0, "zero"), (255, "max"), (1, "")]);
        }
        channels.push(c);
    }
    GroupSpec::new("plant", channels).with_comment("the plant trace at 10 kHz")
}

fn events_group() -> GroupSpec {
    GroupSpec::new(
        "events",
        vec![
            ChannelSpec::time_s("time_s"),
            ChannelSpec::new("tick", "", DataType::U64),
            ChannelSpec::new("kind", "", DataType::U8).with_value_texts(&[
                (0, "fault"),
                (1, "touchdown"),
                (7, "param_change"),
            ]),
            ChannelSpec::new("old", "", DataType::F64),
            ChannelSpec::new("new", "", DataType::F64),
        ],
    )
}

#[test]
fn round_trip_every_type_bit_identical() {
    let dir = scratch("roundtrip");
    let path = dir.join("trace.mf4");
    let spec = main_group();
    let empty = GroupSpec::new("never", vec![ChannelSpec::time_s("t")]);
    let mut w =
        Writer::create(&path, &header(), spec.clone(), vec![events_group(), empty]).unwrap();

    let mut rng = Rng(0x5eed_1234);
    let types: Vec<DataType> = spec.channels.iter().map(|c| c.data_type).collect();
    let edge: Vec<Vec<f64>> = types.iter().map(|&t| edges(t)).collect();
    let mut want: Vec<Vec<f64>> = (0..CHANNELS).map(|_| Vec::with_capacity(RECORDS)).collect();
    let mut rec = vec![0.0; CHANNELS];
    for r in 0..RECORDS {
        rec[0] = r as f64 * 1e-4;
        for c in 1..CHANNELS {
            rec[c] = edge[c]
                .get(r)
                .copied()
                .unwrap_or_else(|| rng.value(types[c]));
        }
        // the value-texts channel mostly in its table
        if r % 2 == 0 {
            rec[3] = [0.0, 1.0, 2.0, 255.0][r / 2 % 4];
        }
        w.push(&rec).unwrap();
        for c in 0..CHANNELS {
            want[c].push(rec[c]);
        }
        if r % 20_000 == 0 {
            w.push_side(0, &[rec[0], r as f64, 1.0, r as f64 / 3.0, -(r as f64)])
                .unwrap();
        }
    }
    let big_tick = 9_007_199_254_740_992.0; // 2^53: u64 beyond f64's contiguous integers
    w.push_side(0, &[10.0, big_tick, 7.0, f64::NAN, -0.0])
        .unwrap();
    assert_eq!(w.records(), RECORDS as u64);
    assert_eq!(w.side_records(0), 6);
    assert_eq!(w.finish().unwrap(), RECORDS as u64);

    let raw = std::fs::read(&path).unwrap();
    assert_eq!(&raw[0..8], b"MDF     ", "finished file identifier");
    assert_eq!(&raw[8..16], b"4.10    ");
    assert_eq!(&raw[60..64], &[0, 0, 0, 0], "id_unfin_flags cleared");

    let got = read(&path).unwrap();
    assert!(got.finished);
    assert_eq!(got.program, "amb-hil");
    assert_eq!(got.header_comment, header().comment);
    assert_eq!(got.start_time_ns, header().start_time_ns);
    assert_eq!(
        got.groups
            .iter()
            .map(|g| g.name.as_str())
            .collect::<Vec<_>>(),
        ["plant", "events", "never"]
    );

    let g = &got.groups[0];
    assert_eq!(g.comment, "the plant trace at 10 kHz");
    assert_eq!(g.channels.len(), CHANNELS);
    assert_eq!(g.records(), RECORDS);
    for (c, (ch, sp)) in g.channels.iter().zip(&spec.channels).enumerate() {
        assert_eq!(ch.name, sp.name);
        assert_eq!(ch.unit, sp.unit, "{}", sp.name);
        assert_eq!(ch.comment, sp.comment, "{}", sp.name);
        assert_eq!(ch.data_type, sp.data_type, "{}", sp.name);
        assert_eq!(ch.master, c == 0, "{}", sp.name);
        assert_bits(&sp.name, &ch.values, &want[c]);
    }
    // value texts come back sorted by raw value
    assert_eq!(
        g.channels[3].value_texts,
        [(0, "zero"), (1, ""), (2, "two"), (255, "max")].map(|(v, t)| (v, t.to_owned()))
    );
    assert_eq!(g.channels[3].text_of(255.0), Some("max"));
    assert_eq!(g.channels[3].text_of(3.0), None);
    assert!(g.channels.iter().skip(4).all(|c| c.value_texts.is_empty()));

    let ev = got.group("events").unwrap();
    assert_eq!(ev.records(), 6);
    let tick = ev.channel("tick").unwrap();
    assert_eq!(tick.data_type, DataType::U64);
    assert_bits(
        "tick",
        &tick.values,
        &[0.0, 20_000.0, 40_000.0, 60_000.0, 80_000.0, big_tick],
    );
    let kind = ev.channel("kind").unwrap();
    assert_eq!(kind.values, [1.0, 1.0, 1.0, 1.0, 1.0, 7.0]);
    assert_eq!(kind.text_of(7.0), Some("param_change"));
    let old = &ev.channel("old").unwrap().values;
    assert!(old[5].is_nan());
    assert_bits("new", &ev.channel("new").unwrap().values[5..], &[-0.0]);
    let never = got.group("never").unwrap();
    assert_eq!(never.records(), 0);
    assert_eq!(never.channels.len(), 1);

    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn empty_recording_and_no_side_groups() {
    let dir = scratch("empty");
    let path = dir.join("empty.mf4");
    let h = Header {
        program: String::new(),
        comment: String::new(),
        start_time_ns: 0,
    };
    let w = Writer::create(
        &path,
        &h,
        GroupSpec::new("", vec![ChannelSpec::time_s("t")]),
        vec![],
    )
    .unwrap();
    assert_eq!(w.finish().unwrap(), 0);
    let got = read(&path).unwrap();
    assert!(got.finished);
    assert_eq!(got.program, "");
    assert_eq!(got.header_comment, "");
    assert_eq!(got.groups.len(), 1);
    assert_eq!(got.groups[0].name, "");
    assert_eq!(got.groups[0].records(), 0);
    std::fs::remove_dir_all(dir).unwrap();
}

fn small(path: &std::path::Path) -> Writer {
    let g = GroupSpec::new(
        "g",
        DataType::ALL
            .iter()
            .map(|&t| ChannelSpec::new(t.name(), "", t))
            .enumerate()
            .map(|(i, c)| if i == 0 { ChannelSpec::time_s("t") } else { c })
            .collect(),
    );
    Writer::create(path, &header(), g, vec![events_group()]).unwrap()
}

/// `(channel index, value, what the message says)` the writer must
/// refuse.
const BAD: &[(usize, f64, &str)] = &[
    (1, 1e39, "range of f32"),
    (1, -1e39, "range of f32"),
    (2, 256.0, "out of the channel type's range"),
    (2, -1.0, "out of the channel type's range"),
    (2, 0.5, "not an integer"),
    (2, f64::NAN, "not finite"),
    (3, 65536.0, "range"),
    (4, 4294967296.0, "range"),
    (4, f64::INFINITY, "not finite"),
    (5, 18446744073709551616.0, "range"), // 2^64
    (5, -1.0, "range"),
    (5, 1e300, "range"),
    (6, 128.0, "range"),
    (6, -129.0, "range"),
    (7, 32768.0, "range"),
    (7, -32769.0, "range"),
    (8, 2147483648.0, "range"),
    (9, 9223372036854775808.0, "range"),  // 2^63
    (9, -9223372036854777856.0, "range"), // the f64 below -2^63
    (9, f64::NEG_INFINITY, "not finite"),
    (9, 1.5, "not an integer"),
];

#[test]
fn bad_values_are_errors_and_write_nothing() {
    let dir = scratch("badvalues");
    let path = dir.join("bad.mf4");
    let mut w = small(&path);
    let good = [
        0.0,
        1.5,
        255.0,
        65535.0,
        4294967295.0,
        18446744073709549568.0,
        -128.0,
        -32768.0,
        -2147483648.0,
        -9223372036854775808.0,
    ];
    w.push(&good).unwrap();
    for &(i, v, what) in BAD {
        let mut rec = good;
        rec[i] = v;
        let err = w.push(&rec).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(&err, MdfError::Value { channel, .. } if channel == DataType::ALL[i].name()),
            "{msg}"
        );
        assert!(
            msg.contains(what) && msg.contains("bad.mf4") && msg.contains("'g'"),
            "{msg}"
        );
        w.push_side(0, &[0.0, 1.0, 2.0, 3.0, 4.0]).unwrap();
    }
    // -0.0 is a fine integer; the wrong number of values is not
    let mut neg_zero = good;
    neg_zero[2] = -0.0;
    w.push(&neg_zero).unwrap();
    let msg = w.push(&good[..9]).unwrap_err().to_string();
    assert!(msg.contains("10 values") && msg.contains("got 9"), "{msg}");
    let msg = w.push_side(0, &[0.0]).unwrap_err().to_string();
    assert!(msg.contains("'events'"), "{msg}");
    let msg = w.push_side(1, &[0.0]).unwrap_err().to_string();
    assert!(msg.contains("no side group 1"), "{msg}");
    let msg = w
        .push_side(0, &[0.0, -1.0, 0.0, 0.0, 0.0])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("'tick'") && msg.contains("range"), "{msg}");
    assert_eq!(w.records(), 2);
    assert_eq!(w.finish().unwrap(), 2);

    let got = read(&path).unwrap();
    let g = &got.groups[0];
    assert_eq!(g.records(), 2, "refused records must not reach the file");
    for (c, ch) in g.channels.iter().enumerate() {
        let want = if c == 2 { [good[c], 0.0] } else { [good[c]; 2] };
        assert_bits(&ch.name, &ch.values, &want);
    }
    assert_eq!(got.groups[1].records(), BAD.len());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_specifications_are_refused_before_the_file_exists() {
    let dir = scratch("badspec");
    let path = dir.join("spec.mf4");
    let t = || ChannelSpec::time_s("t");
    let x = || ChannelSpec::new("x", "m", DataType::F64);
    let ok = GroupSpec::new("g", vec![t(), x()]);
    let cases: Vec<(Header, GroupSpec, &str)> = vec![
        (
            Header {
                program: "too-long-name".into(),
                ..header()
            },
            ok.clone(),
            "at most 8",
        ),
        (
            Header {
                program: "é".into(),
                ..header()
            },
            ok.clone(),
            "ASCII",
        ),
        (
            Header {
                comment: "bell\u{7}".into(),
                ..header()
            },
            ok.clone(),
            "control character",
        ),
        (header(), GroupSpec::new("g", vec![]), "no channels"),
        (header(), GroupSpec::new("g", vec![x()]), "master"),
        (
            header(),
            GroupSpec::new("g", vec![ChannelSpec::new("t", "s", DataType::F32)]),
            "master",
        ),
        (
            header(),
            GroupSpec::new("g", vec![ChannelSpec::new("t", "ms", DataType::F64)]),
            "master",
        ),
        (
            header(),
            GroupSpec::new("g", vec![t(), x(), x()]),
            "used twice",
        ),
        (
            header(),
            GroupSpec::new("g", vec![t(), ChannelSpec::new("", "", DataType::U8)]),
            "empty name",
        ),
        (
            header(),
            GroupSpec::new("g", vec![t(), ChannelSpec::new("a\0b", "", DataType::U8)]),
            "NUL",
        ),
        (
            header(),
            GroupSpec::new(
                "g",
                vec![
                    t(),
                    ChannelSpec::new("k", "", DataType::U64).with_value_texts(&[(1 << 53, "big")]),
                ],
            ),
            "below 2^53",
        ),
        (
            header(),
            GroupSpec::new(
                "g",
                vec![
                    t(),
                    ChannelSpec::new("k", "", DataType::U8).with_value_texts(&[(1, "a"), (1, "b")]),
                ],
            ),
            "twice",
        ),
    ];
    for (h, g, what) in cases {
        let err = Writer::create(&path, &h, g.clone(), vec![]).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, MdfError::Spec { .. }) && msg.contains(what),
            "{what}: {msg}"
        );
        assert!(!path.exists(), "{what}: refused spec created the file");
        // the same spec as a side group is refused too
        if h == header() {
            let err = Writer::create(&path, &header(), ok.clone(), vec![g]).unwrap_err();
            assert!(err.to_string().contains("side group 0"), "{err}");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn io_errors_name_the_file_and_the_operation() {
    let g = || GroupSpec::new("g", vec![ChannelSpec::time_s("t")]);
    let missing = std::path::Path::new("/nonexistent-dir-amb-mdf/x.mf4");
    let msg = Writer::create(missing, &header(), g(), vec![])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("/nonexistent-dir-amb-mdf/x.mf4") && msg.contains("creating the file"),
        "{msg}"
    );
    let full = std::path::Path::new("/dev/full");
    if full.exists() {
        let err = Writer::create(full, &header(), g(), vec![]).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, MdfError::Io { .. }), "{msg}");
        assert!(
            msg.contains("/dev/full") && msg.contains("writing the metadata"),
            "{msg}"
        );
    }
}
