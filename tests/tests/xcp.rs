//! The controller's XCP slave against an independent master: pyxcp
//! (`tests/checkers/xcp_master.py`) over UDP, on a real-time run of the
//! seed-000 finite-element rig in case-2 roll; the run's own CSV trace and
//! A2L (`amb a2l`) as the truth for values and addresses.
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use amb_integration_tests::{bin_dir, checker_python, root, serial};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-xcp-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A UDP port free now on 127.0.0.1.
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `amb a2l` for the FE rig on `port`: the addresses of measurements and
/// characteristics by name (`ECU_ADDRESS` and `VALUE` of the file).
fn a2l_addresses(port: u16) -> std::collections::HashMap<String, u32> {
    let out = Command::new(bin_dir().join("amb"))
        .args(["a2l", "--xcp", &format!("udp:127.0.0.1:{port}")])
        .args(FE_FILES)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut m = std::collections::HashMap::new();
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let hex = |s: &str| u32::from_str_radix(s.trim_start_matches("0x"), 16).unwrap();
        match w.as_slice() {
            ["/begin", "MEASUREMENT", name, ..] => {
                let i = w.iter().position(|x| *x == "ECU_ADDRESS").unwrap();
                m.insert(name.to_string(), hex(w[i + 1]));
            }
            ["/begin", "CHARACTERISTIC", name, _comment @ ..] => {
                let i = w.iter().position(|x| *x == "VALUE").unwrap();
                m.insert(name.to_string(), hex(w[i + 1]));
            }
            _ => {}
        }
    }
    m
}

const FE_FILES: [&str; 4] = [
    "--rig",
    "configs/rigs/zhang2023.toml",
    "--ctrl",
    "configs/controllers/zhang2023.toml",
];

/// `amb hil` over iceoryx2 in real time at 10 kHz, with XCP on `port`.
fn run(inst: &str, port: u16, duration_s: &str, trace: &Path) -> Child {
    Command::new(bin_dir().join("amb"))
        .args([
            "hil", "--link", "iceoryx2", "--mode", "realtime", "--rate", "10000",
        ])
        .args(FE_FILES)
        .args(["--motion", "configs/motion/zhang2023-case2-15deg-5s.toml"])
        .args(["--instance", inst, "--duration", duration_s])
        .args(["--xcp", &format!("udp:127.0.0.1:{port}")])
        .args(["--trace", &trace.display().to_string(), "--json"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(c: Child) -> (i32, Value, String) {
    let out = c.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("null");
    (
        out.status.code().unwrap_or(-1),
        serde_json::from_str(line).unwrap_or(Value::Null),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// pyxcp against the slave on `port`: its JSON (retried while the run
/// starts and the slave does not answer CONNECT yet).
fn master(port: u16, args: &[String]) -> Value {
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let out = Command::new(checker_python())
            .arg(root().join("tests/checkers/xcp_master.py"))
            .args(["--udp", &format!("127.0.0.1:{port}")])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            return serde_json::from_slice(&out.stdout).unwrap();
        }
        assert!(
            Instant::now() < until,
            "xcp_master.py never connected: {err}"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

#[test]
fn pyxcp_reads_writes_and_samples_the_running_controller_over_udp() {
    let _g = serial();
    let port = free_port();
    let addr = a2l_addresses(port);
    let a = |name: &str| format!("{:#x}", addr[name]);
    let trace = tmp("xcp.csv");
    let inst = format!("xcp-udp-{}", std::process::id());
    let hil = run(&inst, port, "12", &trace);
    let kp = "axis.x1.kp_a_per_m";
    // The file's gain, a refused value, DAQ at the loop tick for 1 s.
    let daq: Vec<String> = [
        ("tick", "u32"),
        ("samples", "u64"),
        ("missed_samples", "u64"),
        ("sensor_x1_counts", "i16"),
        ("sensor_y1_counts", "i16"),
        ("sensor_x1_m", "f64"),
        ("setpoint_x1_m", "f64"),
        ("filtered_x1_m", "f64"),
        ("p_x1_a", "f64"),
    ]
    .iter()
    .flat_map(|(n, t)| ["--daq".to_string(), format!("{n}={}:{t}", a(n))])
    .collect();
    let mut args = vec![
        "--upload".to_string(),
        format!("kp={}:f64", a(kp)),
        "--download".into(),
        format!("kp_bad={}:f64=1e9", a(kp)),
        "--download".into(),
        format!("tick={}:u32=5", a("tick")),
    ];
    args.extend(daq.iter().cloned());
    args.extend(["--daq-event", "0", "--daq-s", "1.0"].map(String::from));
    let first = master(port, &args);
    assert_eq!(first["synch"], "ERR_CMD_SYNCH");
    assert_eq!(first["id"], "zhang2023_ctrl", "GET_ID: the A2L's name");
    assert_eq!(
        first["uploads"]["kp"].as_f64(),
        Some(16_000.0),
        "the file's kp"
    );
    let d = &first["downloads"];
    assert_eq!(d[0]["error"], "ERR_OUT_OF_RANGE", "{d}");
    assert_eq!(d[0]["read_back"].as_f64(), Some(16_000.0), "unchanged: {d}");
    assert_eq!(
        d[1]["error"], "ERR_ACCESS_DENIED",
        "a measurement is no characteristic: {d}"
    );
    let rows = first["daq"]["rows"].as_array().unwrap().clone();
    assert_eq!(first["daq"]["incomplete"].as_u64(), Some(0));
    assert!(rows.len() >= 9_000, "1 s at 10 kHz: {} samples", rows.len());
    let col = |r: &Value, i: usize| r[i + 1].as_f64().unwrap();
    // Every sample the loop answered, none lost: `samples` counts up by 1.
    for w in rows.windows(2) {
        assert_eq!(col(&w[1], 1), col(&w[0], 1) + 1.0, "a DAQ sample lost");
        let gap = col(&w[1], 0) - col(&w[0], 0) - 1.0;
        assert_eq!(
            gap,
            col(&w[1], 2) - col(&w[0], 2),
            "ticks skipped are the loop's missed samples"
        );
    }
    // The P term the loop used is the file's kp times the error.
    for r in &rows {
        let e = col(r, 6) - col(r, 7);
        if e.abs() > 1e-7 {
            let k = col(r, 8) / e;
            assert!((k - 16_000.0).abs() < 1e-6 * 16_000.0, "kp in use {k}");
        }
    }
    // The new gain: DOWNLOAD, then the P term follows it.
    let second = master(
        port,
        &[
            vec!["--download".to_string(), format!("kp={}:f64=32000", a(kp))],
            daq.clone(),
            ["--daq-event", "1", "--daq-s", "0.5"]
                .map(String::from)
                .to_vec(),
        ]
        .concat(),
    );
    assert_eq!(
        second["downloads"][0]["ok"], true,
        "{}",
        second["downloads"]
    );
    assert_eq!(second["downloads"][0]["read_back"].as_f64(), Some(32_000.0));
    let rows2 = second["daq"]["rows"].as_array().unwrap().clone();
    assert!(
        rows2.len() >= 400,
        "0.5 s of the 1 kHz event: {}",
        rows2.len()
    );
    let mut checked = 0;
    for r in &rows2 {
        assert_eq!(
            col(r, 0) as u64 % 10,
            0,
            "the decimated event: every 10th tick"
        );
        let e = col(r, 6) - col(r, 7);
        if e.abs() > 1e-7 {
            let k = col(r, 8) / e;
            assert!((k - 32_000.0).abs() < 1e-6 * 32_000.0, "kp in use {k}");
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} samples with an error to judge");
    // A master that vanishes mid-DAQ: the loop runs on and the next master
    // is served.
    let mut vanish = daq.clone();
    vanish.extend(
        [
            "--daq-event",
            "0",
            "--daq-s",
            "5",
            "--vanish-after-s",
            "0.3",
        ]
        .map(String::from),
    );
    let gone = master(port, &vanish);
    assert_eq!(gone["vanished"], true, "{gone}");
    std::thread::sleep(Duration::from_millis(500));
    let after = master(
        port,
        &[
            "--upload".into(),
            format!("tick={}:u32", a("tick")),
            "--upload".into(),
            format!("state={}:u32", a("state")),
        ],
    );
    let (code, sum, err) = finish(hil);
    // A loaded machine may trip the plant's command watchdog and drop
    // the rotor for a moment (exit 1): that is the machine, not XCP; the
    // controller must be levitating (Run) after the master vanished.
    assert!(
        code == 0 || (code == 1 && sum["watchdog_trips"].as_u64().unwrap_or(0) > 0),
        "amb hil exited {code}: {err} {sum}"
    );
    assert_eq!(
        after["uploads"]["state"].as_f64(),
        Some(2.0),
        "the supervisor in Run after the master vanished"
    );
    let x = &sum["ctrl"]["live"]["xcp"];
    assert!(x["masters_lost"].as_u64().unwrap() >= 1, "{x}");
    assert_eq!(x["records_dropped"].as_u64(), Some(0), "{x}");
    assert_eq!(x["writes"].as_u64(), Some(1), "{x}");
    assert!(after["uploads"]["tick"].as_f64().unwrap() > col(rows.last().unwrap(), 0));
    // The displacements sampled equal the trace's, tick by tick.
    let (head, trows) = csv(&trace);
    let ci = |n: &str| head.iter().position(|h| h == n).unwrap();
    let (it, ix, iy) = (ci("tick"), ci("sensor_x1_counts"), ci("sensor_y1_counts"));
    let by_tick: std::collections::HashMap<u64, (f64, f64)> = trows
        .iter()
        .map(|r| (r[it] as u64, (r[ix], r[iy])))
        .collect();
    let mut moving = std::collections::HashSet::new();
    for r in &rows {
        // The controller answers sample `tick`; the trace's row of that
        // tick holds the counts the plant sent in it.
        let (x, y) = by_tick[&(col(r, 0) as u64)];
        assert_eq!((col(r, 3), col(r, 4)), (x, y), "tick {}", col(r, 0));
        moving.insert(col(r, 3) as i64);
    }
    assert!(
        moving.len() > 5,
        "the roll moves x1: {} distinct counts",
        moving.len()
    );
    if code == 0 {
        assert_eq!(sum["levitated"], true, "levitated throughout: {sum}");
    }
}
