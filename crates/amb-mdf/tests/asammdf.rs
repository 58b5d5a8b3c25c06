//! The independent reader: asammdf (pinned in `hil/install-deps`, in the
//! venv `hil/.cache/py`) reads what the writer wrote, through
//! `tests/checkers/mdf_dump.py`. Names, units, comments, raw types, every
//! value's bits, the timestamps' bits and the value-to-text texts must be
//! what was written; a missing venv fails the test (run hil/install-deps).
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use amb_mdf::{ChannelSpec, DataType, GroupSpec, Header, Writer};
use common::{edges, scratch, Rng};
use serde_json::Value;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs the checker on `file` and parses its JSON.
fn asammdf_dump(file: &Path) -> Value {
    let python = workspace().join("hil/.cache/py/bin/python");
    assert!(
        python.exists(),
        "{} missing: run hil/install-deps (it makes the venv with asammdf, the independent MDF reader)",
        python.display()
    );
    let checker = workspace().join("tests/checkers/mdf_dump.py");
    let out = Command::new(&python)
        .arg(&checker)
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", python.display()));
    assert!(
        out.status.success(),
        "{} {} failed ({}): {}\n(asammdf missing? run hil/install-deps)",
        python.display(),
        checker.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "checker output is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

const KINDS: [(u64, &str); 4] = [
    (0, "fault"),
    (1, "touchdown"),
    (2, "levitated"),
    (5, "param_change"),
];

fn main_group() -> GroupSpec {
    GroupSpec::new(
        "plant",
        vec![
            ChannelSpec::time_s("time_s").with_comment("plant tick time"),
            ChannelSpec::new("x1_m", "m", DataType::F64)
                .with_comment("rotor displacement at bearing 1, x"),
            ChannelSpec::new("adc_x1", "counts", DataType::I16).with_comment("sensor ADC"),
            ChannelSpec::new("coil_x1", "counts", DataType::U16),
            ChannelSpec::new("amp_on", "", DataType::U8).with_comment("amplifier enabled flag"),
        ],
    )
    .with_comment("the plant trace")
}

fn events_group() -> GroupSpec {
    GroupSpec::new(
        "events",
        vec![
            ChannelSpec::time_s("time_s"),
            ChannelSpec::new("tick", "", DataType::U64),
            ChannelSpec::new("kind", "", DataType::U8).with_value_texts(&KINDS),
            ChannelSpec::new("old", "", DataType::F64),
            ChannelSpec::new("new", "", DataType::F64),
        ],
    )
    .with_comment("what happened and when")
}

fn header() -> Header {
    Header {
        program: "amb-hil".into(),
        comment: "asammdf check <x1> & \"y1\" é".into(),
        start_time_ns: 1_767_225_600_123_456_789,
    }
}

/// `n` main records: edge values first, then random ones.
fn main_records(n: usize) -> Vec<[f64; 5]> {
    let mut rng = Rng(0xa5a5);
    let x_edges = edges(DataType::F64);
    let i16_edges = edges(DataType::I16);
    let u16_edges = edges(DataType::U16);
    (0..n)
        .map(|r| {
            [
                r as f64 * 1e-4,
                x_edges
                    .get(r)
                    .copied()
                    .unwrap_or_else(|| rng.value(DataType::F64)),
                i16_edges
                    .get(r)
                    .copied()
                    .unwrap_or_else(|| rng.value(DataType::I16)),
                u16_edges
                    .get(r)
                    .copied()
                    .unwrap_or_else(|| rng.value(DataType::U16)),
                (rng.next_u64() % 2) as f64,
            ]
        })
        .collect()
}

fn event_records() -> Vec<[f64; 5]> {
    vec![
        [0.0, 0.0, 2.0, 0.0, 0.0],
        [0.1234, 1234.0, 5.0, 1.0 / 3.0, 1e300],
        [0.5, 5000.0, 1.0, -0.0, f64::from_bits(1)],
        [1.0, 9_007_199_254_740_993.0, 0.0, f64::NAN, f64::INFINITY], // tick rounds to 2^53
        [2.0, 18_446_744_073_709_549_568.0, 5.0, -1e-300, f64::MAX],  // 2^64 - 2048
    ]
}

fn bits_of(v: &Value, what: &str) -> Vec<u64> {
    v.as_array()
        .unwrap_or_else(|| panic!("{what}: not an array: {v}"))
        .iter()
        .map(|b| {
            b.as_u64()
                .unwrap_or_else(|| panic!("{what}: not a u64: {b}"))
        })
        .collect()
}

/// Asserts that asammdf's `group` is `spec` with `records`.
fn check_group(group: &Value, spec: &GroupSpec, records: &[[f64; 5]]) {
    let g = &spec.name;
    assert_eq!(group["name"], spec.name.as_str());
    assert_eq!(group["comment"], spec.comment.as_str(), "{g}");
    assert_eq!(group["cycles"], records.len(), "{g}: cg_cycle_count");
    assert_eq!(
        group["master_index"], 0,
        "{g}: asammdf must see channel 0 as the master"
    );
    let chans = group["channels"].as_array().unwrap();
    assert_eq!(chans.len(), spec.channels.len(), "{g}: channels");
    let time: Vec<u64> = records.iter().map(|r| r[0].to_bits()).collect();
    for (i, (c, s)) in chans.iter().zip(&spec.channels).enumerate() {
        let what = format!("{g}.{}", s.name);
        assert_eq!(c["name"], s.name.as_str());
        assert_eq!(c["unit"], s.unit.as_str(), "{what}: unit");
        assert_eq!(c["comment"], s.comment.as_str(), "{what}: comment");
        let dtype = match s.data_type {
            DataType::F64 => "<f8",
            DataType::I16 => "<i2",
            DataType::U16 => "<u2",
            DataType::U8 => "|u1",
            DataType::U64 => "<u8",
            t => panic!("{t} not in this test"),
        };
        assert_eq!(c["dtype"], dtype, "{what}: raw type");
        let want: Vec<u64> = records.iter().map(|r| r[i].to_bits()).collect();
        let got = bits_of(&c["bits"], &what);
        if let Some(k) = (0..want.len()).find(|&k| got.get(k) != Some(&want[k])) {
            panic!(
                "{what}: record {k}: asammdf read {:?}, written {:?} ({} values read, {} written)",
                got.get(k).map(|&b| f64::from_bits(b)),
                f64::from_bits(want[k]),
                got.len(),
                want.len()
            );
        }
        assert_eq!(got.len(), want.len(), "{what}: number of values");
        assert_eq!(bits_of(&c["time_bits"], &what), time, "{what}: timestamps");
        if s.value_texts.is_empty() {
            assert!(
                c["texts"].is_null(),
                "{what}: asammdf found a conversion: {}",
                c["texts"]
            );
        } else {
            let want: Vec<&str> = records
                .iter()
                .map(|r| {
                    let raw = r[i] as u64;
                    s.value_texts
                        .iter()
                        .find(|(v, _)| *v == raw)
                        .unwrap()
                        .1
                        .as_str()
                })
                .collect();
            let got: Vec<&str> = c["texts"]
                .as_array()
                .unwrap_or_else(|| panic!("{what}: no texts from asammdf: {}", c["texts"]))
                .iter()
                .map(|t| t.as_str().unwrap())
                .collect();
            assert_eq!(got, want, "{what}: value-to-text conversion");
        }
    }
}

fn check_header(d: &Value) {
    let h = header();
    assert_eq!(d["version"], "4.10");
    assert_eq!(d["program"], h.program.as_str());
    assert_eq!(d["comment"], h.comment.as_str());
    assert_eq!(d["start_time_ns"], h.start_time_ns);
}

#[test]
fn asammdf_reads_what_the_writer_wrote() {
    let dir = scratch("asammdf");
    let path = dir.join("trace.mf4");
    let main = main_group();
    let events = events_group();
    let mut w = Writer::create(&path, &header(), main.clone(), vec![events.clone()]).unwrap();
    let recs = main_records(3000);
    let evs = event_records();
    for (i, r) in recs.iter().enumerate() {
        w.push(r).unwrap();
        if i % 500 == 0 {
            if let Some(e) = evs.get(i / 500) {
                w.push_side(0, e).unwrap();
            }
        }
    }
    assert_eq!(w.finish().unwrap(), 3000);

    let d = asammdf_dump(&path);
    check_header(&d);
    let groups = d["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2, "main and events groups");
    check_group(&groups[0], &main, &recs);
    check_group(&groups[1], &events, &evs);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn asammdf_reads_an_unfinished_file() {
    let dir = scratch("asammdf-unfinished");
    let path = dir.join("crash.mf4");
    let main = main_group();
    let mut w = Writer::create(&path, &header(), main.clone(), vec![events_group()]).unwrap();
    let recs = main_records(1010);
    for r in &recs {
        w.push(r).unwrap();
        if w.records() == 1000 {
            w.flush().unwrap();
        }
    }
    w.push_side(0, &event_records()[0]).unwrap();
    // a crash: the 10 buffered records and the events never reach the file
    std::mem::forget(w);

    let d = asammdf_dump(&path);
    check_header(&d);
    let groups = d["groups"].as_array().unwrap();
    assert_eq!(
        groups.len(),
        1,
        "only the main group is in an unfinished file"
    );
    check_group(&groups[0], &main, &recs[..1000]);
    std::fs::remove_dir_all(dir).unwrap();
}
