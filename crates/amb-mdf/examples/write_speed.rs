//! Information only, no assertion on time: how long writing 10 s at 10 kHz
//! of 60 f64 channels (a time master and 59 signals) takes, measured 3
//! times; prints each run and the median.
//!
//! `cargo run --release -p amb-mdf --example write_speed [DIR]` (DIR: where
//! to write the scratch file, default the system's temporary directory).
use std::path::PathBuf;
use std::time::Instant;

use amb_mdf::{read, ChannelSpec, DataType, GroupSpec, Header, Writer};

const RATE_HZ: usize = 10_000;
const SECONDS: usize = 10;
const CHANNELS: usize = 60;

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let path = dir.join(format!("amb-mdf-write-speed-{}.mf4", std::process::id()));
    let mut channels = vec![ChannelSpec::time_s("time_s")];
    channels
        .extend((1..CHANNELS).map(|i| ChannelSpec::new(&format!("s{i:02}_m"), "m", DataType::F64)));
    let group = GroupSpec::new("plant", channels);
    let header = Header {
        program: "amb-hil".into(),
        comment: "write speed".into(),
        start_time_ns: 0,
    };
    let records = RATE_HZ * SECONDS;
    let mut times = Vec::new();
    for run in 0..3 {
        let mut rec = vec![0.0f64; CHANNELS];
        let t0 = Instant::now();
        let mut w = Writer::create(&path, &header, group.clone(), vec![]).expect("create");
        for r in 0..records {
            rec[0] = r as f64 / RATE_HZ as f64;
            for (c, v) in rec.iter_mut().enumerate().skip(1) {
                *v = (r * c) as f64 * 1e-6;
            }
            w.push(&rec).expect("push");
            if r % RATE_HZ == RATE_HZ - 1 {
                w.flush().expect("flush"); // once a second, as the recorder does
            }
        }
        w.finish().expect("finish");
        let dt = t0.elapsed().as_secs_f64();
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        println!(
            "run {run}: {records} records x {CHANNELS} f64 ({:.1} MB) in {:.1} ms ({:.1} x real time)",
            bytes as f64 / 1e6,
            dt * 1e3,
            SECONDS as f64 / dt
        );
        times.push(dt);
    }
    let got = read(&path).expect("read back");
    assert_eq!(got.groups[0].records(), records, "records read back");
    let _ = std::fs::remove_file(&path);
    times.sort_by(f64::total_cmp);
    println!(
        "median: {:.1} ms for {SECONDS} s of recording",
        times[1] * 1e3
    );
}
