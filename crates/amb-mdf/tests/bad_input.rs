//! What is not a file this reader reads gives an `MdfError` naming the
//! file and the problem, never a panic: other files, truncated and
//! corrupted ones, other MDF versions and features.
mod common;

use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use amb_mdf::{read, ChannelSpec, DataType, GroupSpec, Header, MdfError, Writer};
use common::scratch;

/// A small finished file with a main group of a few records and an events
/// group; returns its bytes.
fn sample(path: &Path) -> Vec<u8> {
    let h = Header {
        program: "amb-hil".into(),
        comment: "bad input".into(),
        start_time_ns: 1,
    };
    let main = GroupSpec::new(
        "plant",
        vec![
            ChannelSpec::time_s("time_s"),
            ChannelSpec::new("x1_m", "m", DataType::F64),
            ChannelSpec::new("adc", "counts", DataType::I16).with_value_texts(&[(0, "zero")]),
        ],
    );
    let ev = GroupSpec::new(
        "events",
        vec![
            ChannelSpec::time_s("time_s"),
            ChannelSpec::new("kind", "", DataType::U8),
        ],
    );
    let mut w = Writer::create(path, &h, main, vec![ev]).unwrap();
    for i in 0..5 {
        w.push(&[f64::from(i), 1.5, -3.0]).unwrap();
    }
    w.push_side(0, &[0.1, 2.0]).unwrap();
    w.finish().unwrap();
    std::fs::read(path).unwrap()
}

fn expect_err(path: &Path, bytes: &[u8], what: &str) -> MdfError {
    std::fs::write(path, bytes).unwrap();
    let err = read(path).expect_err(what);
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "{what}: message must name the file: {msg}"
    );
    err
}

fn at(raw: &[u8], id: &[u8; 4]) -> usize {
    raw.windows(4).position(|b| b == id).unwrap()
}

#[test]
fn other_files_are_clear_errors() {
    let dir = scratch("badinput");
    let p = dir.join("x.mf4");
    let raw = sample(&p);
    assert!(read(&p).is_ok());

    let e = expect_err(&p, b"time_s,x1_m\n0,1\n", "a CSV file");
    assert!(
        matches!(e, MdfError::Format { .. }) && e.to_string().contains("no MDF file identifier"),
        "{e}"
    );
    let e = expect_err(&p, b"", "an empty file");
    assert!(e.to_string().contains("empty"), "{e}");
    let e = expect_err(&p, b"MDF", "3 bytes of an ID");
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = expect_err(&p, &raw[..40], "a truncated ID block");
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = expect_err(&p, &raw[..100], "a truncated HD block");
    assert!(
        e.to_string().contains("HD block") && e.to_string().contains("past the end"),
        "{e}"
    );

    let mut v3 = raw.clone();
    v3[8..16].copy_from_slice(b"3.30    ");
    v3[28..30].copy_from_slice(&330u16.to_le_bytes());
    let e = expect_err(&p, &v3, "MDF 3");
    assert!(
        matches!(e, MdfError::Unsupported { .. }) && e.to_string().contains("3.30"),
        "{e}"
    );

    let e = read(&dir.join("missing.mf4")).unwrap_err();
    assert!(
        matches!(e, MdfError::Io { .. }) && e.to_string().contains("missing.mf4"),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn unsupported_mdf_content_is_named() {
    let dir = scratch("unsupported");
    let p = dir.join("u.mf4");
    let raw = sample(&p);
    let patch = |at: usize, bytes: &[u8]| {
        let mut v = raw.clone();
        v[at..at + bytes.len()].copy_from_slice(bytes);
        v
    };
    let dt = at(&raw, b"##DT");
    let dg = at(&raw, b"##DG");
    let cg = at(&raw, b"##CG");
    let cn = at(&raw, b"##CN");
    let cc = at(&raw, b"##CC");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (patch(dt, b"##DZ"), "DZ block"),
        (patch(dt, b"##XX"), "data link to a"),
        (patch(dg + 24 + 32, &[1]), "unsorted"),
        (
            patch(cg + 24, &(cg as u64).to_le_bytes()),
            "several channel groups",
        ), // cg_cg_next
        (patch(cg + 24 + 48 + 16, &1u16.to_le_bytes()), "VLSD"),
        (patch(cn + 24 + 64, &[1]), "cn_type 1"),
        (patch(cn + 24 + 64 + 2, &[1]), "cn_data_type 1"), // big-endian
        (patch(cn + 24 + 64 + 3, &[3]), "bit offset 3"),
        (patch(cn + 24 + 64 + 8, &12u32.to_le_bytes()), "12 bits"),
        (
            patch(cn + 24 + 64 + 4, &1000u32.to_le_bytes()),
            "outside the",
        ),
        (patch(cc + 24 + 48, &[1]), "conversion type 1"),
        (patch(60, &[0x10]), "id_unfin_flags"),
        (patch(dg + 24, &(dg as u64).to_le_bytes()), "DG chain loops"),
        (patch(cn + 24, &(cn as u64).to_le_bytes()), "CN chain loops"),
        (
            patch(dg + 24 + 16, &3u64.to_le_bytes()),
            "inside the ID block",
        ),
        (
            patch(dg + 24 + 16, &(raw.len() as u64 + 8).to_le_bytes()),
            "past the end",
        ),
        (patch(cg + 24 + 56, &6u64.to_le_bytes()), "cg_cycle_count 6"),
        (
            patch(dt + 8, &1_000_000u64.to_le_bytes()),
            "DT block of 1000000 bytes",
        ),
        (patch(cn + 8, &16u64.to_le_bytes()), "block length 16"),
    ];
    for (bytes, what) in cases {
        let e = expect_err(&p, &bytes, what);
        assert!(e.to_string().contains(what), "expected {what:?} in: {e}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Every truncation of a finished file is an error; every single-byte
/// corruption of its metadata is an error or a recording, never a panic or
/// a hang.
#[test]
fn truncations_and_corruptions_never_panic() {
    let dir = scratch("fuzz");
    let p: PathBuf = dir.join("f.mf4");
    let raw = sample(&p);
    // in place, so that the file is never rewritten from scratch (fast)
    let f = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
    let mut ok = 0;
    for i in 0..raw.len() {
        for v in [0x00, 0xFF, raw[i] ^ 0x01, raw[i] ^ 0x80] {
            f.write_all_at(&[v], i as u64).unwrap();
            ok += usize::from(read(&p).is_ok());
        }
        f.write_all_at(&raw[i..=i], i as u64).unwrap();
    }
    assert!(read(&p).is_ok());
    for cut in (0..raw.len()).rev() {
        f.set_len(cut as u64).unwrap();
        assert!(
            read(&p).is_err(),
            "a finished file cut to {cut} of {} bytes read fine",
            raw.len()
        );
    }
    // data bytes, comments and other unchecked fields may change freely
    assert!(ok > 0);
    std::fs::remove_dir_all(dir).unwrap();
}
