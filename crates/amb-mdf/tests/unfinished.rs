//! The file of a writer that died: readable, marked unfinished, record
//! count from the file size, a partial last record dropped.
mod common;

use std::io::Write;
use std::path::Path;

use amb_mdf::{read, ChannelSpec, DataType, GroupSpec, Header, Writer};
use common::{assert_bits, scratch, Rng};

fn writer(path: &Path) -> (Writer, Vec<DataType>) {
    let types = [
        DataType::F64,
        DataType::I16,
        DataType::U8,
        DataType::F32,
        DataType::U64,
    ];
    let mut ch = vec![ChannelSpec::time_s("time_s")];
    ch.extend(
        types
            .iter()
            .enumerate()
            .map(|(i, &t)| ChannelSpec::new(&format!("c{i}"), "m", t)),
    );
    let events = GroupSpec::new("events", vec![ChannelSpec::time_s("time_s")]);
    let h = Header {
        program: "amb-hil".into(),
        comment: "crash test".into(),
        start_time_ns: 42,
    };
    let w = Writer::create(path, &h, GroupSpec::new("plant", ch), vec![events]).unwrap();
    let mut all = vec![DataType::F64];
    all.extend(types);
    (w, all)
}

/// Pushes `n` records from `rng`, returns them per channel.
fn push(w: &mut Writer, types: &[DataType], rng: &mut Rng, n: usize, want: &mut [Vec<f64>]) {
    for _ in 0..n {
        let t = w.records() as f64 * 1e-4;
        let rec: Vec<f64> = types
            .iter()
            .enumerate()
            .map(|(i, &ty)| if i == 0 { t } else { rng.value(ty) })
            .collect();
        w.push(&rec).unwrap();
        w.push_side(0, &[t]).unwrap();
        for (c, v) in want.iter_mut().zip(&rec) {
            c.push(*v);
        }
    }
}

fn check(path: &Path, want: &[Vec<f64>], n: usize) {
    let got = read(path).unwrap();
    assert!(!got.finished, "the file must say it is unfinished");
    assert_eq!(got.header_comment, "crash test");
    assert_eq!(got.start_time_ns, 42);
    assert_eq!(
        got.groups.len(),
        1,
        "side groups are only written by finish"
    );
    let g = &got.groups[0];
    assert_eq!(g.name, "plant");
    assert_eq!(g.records(), n);
    for (ch, w) in g.channels.iter().zip(want) {
        assert_bits(&ch.name, &ch.values, &w[..n]);
    }
}

#[test]
fn crash_after_flush_keeps_the_flushed_records() {
    let dir = scratch("crash");
    let path = dir.join("crash.mf4");
    let (mut w, types) = writer(&path);
    let mut want = vec![Vec::new(); types.len()];
    let mut rng = Rng(7);

    // a file just created is readable and empty
    check(&path, &want, 0);

    push(&mut w, &types, &mut rng, 1000, &mut want);
    w.flush().unwrap();
    // still in the writer's buffer when it "dies"
    push(&mut w, &types, &mut rng, 10, &mut want);
    let raw = std::fs::read(&path).unwrap();
    assert_eq!(
        &raw[0..8],
        b"UnFinMF ",
        "unfinished file identifier while writing"
    );
    assert_eq!(
        u16::from_le_bytes([raw[60], raw[61]]),
        0x05,
        "id_unfin_flags: cycle counters and last DT length need an update"
    );
    // a crash: no destructor runs, the buffered records are lost
    std::mem::forget(w);
    check(&path, &want, 1000);

    // the crash came in the middle of a record: it is dropped
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .unwrap();
    f.write_all(&[0xAB; 7]).unwrap();
    drop(f);
    check(&path, &want, 1000);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn dropped_writer_flushes_and_leaves_an_unfinished_file() {
    let dir = scratch("dropped");
    let path = dir.join("dropped.mf4");
    let (mut w, types) = writer(&path);
    let mut want = vec![Vec::new(); types.len()];
    let mut rng = Rng(8);
    push(&mut w, &types, &mut rng, 1000, &mut want);
    w.flush().unwrap();
    push(&mut w, &types, &mut rng, 10, &mut want);
    drop(w);
    check(&path, &want, 1010);

    // and a finished file of the same records is marked finished
    let path2 = dir.join("finished.mf4");
    let (mut w, _) = writer(&path2);
    let mut want2 = vec![Vec::new(); types.len()];
    push(&mut w, &types, &mut Rng(8), 1010, &mut want2);
    assert_eq!(w.finish().unwrap(), 1010);
    let got = read(&path2).unwrap();
    assert!(got.finished);
    assert_eq!(got.groups.len(), 2);
    assert_eq!(got.groups[0].records(), 1010);
    assert_eq!(got.groups[1].records(), 1010);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn truncated_unfinished_metadata_is_an_error() {
    let dir = scratch("unfin-trunc");
    let path = dir.join("u.mf4");
    let (w, _) = writer(&path);
    drop(w);
    let raw = std::fs::read(&path).unwrap();
    let dt = raw.windows(4).position(|b| b == b"##DT").unwrap();
    for cut in (0..dt + 24).step_by(3) {
        std::fs::write(&path, &raw[..cut]).unwrap();
        let err = read(&path).expect_err("a cut unfinished file");
        assert!(err.to_string().contains("u.mf4"), "{err}");
    }
    std::fs::write(&path, &raw).unwrap();
    assert_eq!(read(&path).unwrap().groups[0].records(), 0);
    std::fs::remove_dir_all(dir).unwrap();
}
