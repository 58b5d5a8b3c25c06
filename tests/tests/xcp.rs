//! The controller's XCP slave against an independent master: pyxcp
//! (`tests/checkers/xcp_master.py`) over UDP, on a real-time run of the
//! seed-000 finite-element rig in case-2 roll; the run's own CSV trace and
//! A2L (`amb a2l`) as the truth for values and addresses.
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use amb_integration_tests::{bin_dir, checker_python, guest, root, run_json, serial};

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

/// `amb a2l` for the rig and controller `files` served on `xcp`: the addresses of measurements and
/// characteristics by name (`ECU_ADDRESS` and `VALUE` of the file).
fn a2l_addresses(xcp: &str, files: &[&str]) -> std::collections::HashMap<String, u32> {
    let out = Command::new(bin_dir().join("amb"))
        .args(["a2l", "--xcp", xcp])
        .args(files)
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

/// pyxcp against the slave on `port` of the run `hil`: its JSON (retried
/// while the run starts and the slave does not answer CONNECT yet; a run
/// that has ended, or one still silent after 60 s, fails the test with
/// the run's own output).
fn master(port: u16, args: &[String], hil: &mut Child) -> Value {
    let until = Instant::now() + Duration::from_secs(60);
    let run_output = |hil: &mut Child| {
        let _ = hil.kill();
        let mut s = String::new();
        if let Some(mut e) = hil.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut s);
        }
        s
    };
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
        if let Ok(Some(st)) = hil.try_wait() {
            panic!(
                "amb hil ended ({st}) before pyxcp was served: {}\nxcp_master.py: {err}",
                run_output(hil)
            );
        }
        if Instant::now() >= until {
            panic!(
                "xcp_master.py never connected: {err}\namb hil's stderr: {}",
                run_output(hil)
            );
        }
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

/// What one XCP session against a run gave: the masters' JSON and the
/// run's exit code, summary, stderr and trace.
struct Outcome {
    /// SHORT_UPLOAD of kp, two refused DOWNLOADs, DAQ at `loop_tick`.
    first: Value,
    /// kp DOWNLOADed, DAQ at `loop_tick_10`.
    second: Value,
    /// A master that vanishes mid-DAQ.
    gone: Value,
    /// The next master: `tick` and `state` uploaded.
    after: Value,
    code: i32,
    sum: Value,
    err: String,
    trace: PathBuf,
}

/// The DAQ list of every transport that carries f64 values: counters,
/// counts, and the terms of the P path.
const DAQ_FULL: [(&str, &str); 9] = [
    ("tick", "u32"),
    ("samples", "u64"),
    ("missed_samples", "u64"),
    ("sensor_x1_counts", "i16"),
    ("sensor_y1_counts", "i16"),
    ("sensor_x1_m", "f64"),
    ("setpoint_x1_m", "f64"),
    ("filtered_x1_m", "f64"),
    ("p_x1_a", "f64"),
];

/// Classic CAN: a DTO holds 7 bytes after its PID (ODT 0 only 3 beside the
/// timestamp), so no 8-byte value: the tick and the counts.
const DAQ_CLASSIC: [(&str, &str); 3] = [
    ("tick", "u32"),
    ("sensor_x1_counts", "i16"),
    ("sensor_y1_counts", "i16"),
];

/// The `--daq` arguments of `list` at the A2L's addresses.
fn daq_args(list: &[(&str, &str)], addr: &std::collections::HashMap<String, u32>) -> Vec<String> {
    list.iter()
        .flat_map(|(n, t)| ["--daq".to_string(), format!("{n}={:#x}:{t}", addr[*n])])
        .collect()
}

/// The four sessions' arguments: (first, second, gone, after); the master
/// that vanishes does so from a DAQ list on event `gone_event`.
fn sessions(
    list: &[(&str, &str)],
    addr: &std::collections::HashMap<String, u32>,
    gone_event: &str,
) -> [Vec<String>; 4] {
    let a = |name: &str| format!("{:#x}", addr[name]);
    let kp = "axis.x1.kp_a_per_m";
    let daq = daq_args(list, addr);
    let mut first = vec![
        "--upload".to_string(),
        format!("kp={}:f64", a(kp)),
        "--download".into(),
        format!("kp_bad={}:f64=1e9", a(kp)),
        "--download".into(),
        format!("tick={}:u32=5", a("tick")),
    ];
    first.extend(daq.iter().cloned());
    first.extend(["--daq-event", "0", "--daq-s", "1.0"].map(String::from));
    let mut second = vec!["--download".to_string(), format!("kp={}:f64=32000", a(kp))];
    second.extend(daq.iter().cloned());
    second.extend(["--daq-event", "1", "--daq-s", "0.5"].map(String::from));
    let mut gone = daq;
    gone.extend(
        [
            "--daq-event",
            gone_event,
            "--daq-s",
            "5",
            "--vanish-after-s",
            "0.3",
        ]
        .map(String::from),
    );
    let after = vec![
        "--upload".into(),
        format!("tick={}:u32", a("tick")),
        "--upload".into(),
        format!("state={}:u32", a("state")),
    ];
    [first, second, gone, after]
}

/// Judges a session against the controller file (kp 16000 on x1) and the
/// run's trace: the DAQ list `list` at `loop_tick` gave at least
/// `min_rows` samples, none lost; GET_ID gave `ident`.
fn judge(o: &Outcome, list: &[(&str, &str)], min_rows: usize, ident: &str) {
    let first = &o.first;
    assert_eq!(first["synch"], "ERR_CMD_SYNCH");
    assert_eq!(first["id"], ident, "GET_ID: the A2L's name");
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
    let ci = |n: &str| list.iter().position(|(m, _)| *m == n);
    let col = |r: &Value, i: usize| r[i + 1].as_f64().unwrap();
    let rows = first["daq"]["rows"].as_array().unwrap().clone();
    assert_eq!(
        first["daq"]["incomplete"].as_u64(),
        Some(0),
        "{}",
        first["daq"]
    );
    assert!(
        rows.len() >= min_rows,
        "DAQ at the loop tick: {} samples",
        rows.len()
    );
    let tick = ci("tick").unwrap();
    // Every sample the loop answered, none lost: `samples` counts up by 1,
    // and the ticks skipped are the loop's missed samples (without those
    // counters, in lockstep: every tick).
    for w in rows.windows(2) {
        let gap = col(&w[1], tick) - col(&w[0], tick) - 1.0;
        match (ci("samples"), ci("missed_samples")) {
            (Some(s), Some(m)) => {
                assert_eq!(col(&w[1], s), col(&w[0], s) + 1.0, "a DAQ sample lost");
                assert_eq!(
                    gap,
                    col(&w[1], m) - col(&w[0], m),
                    "ticks skipped are the loop's missed samples"
                );
            }
            _ => assert_eq!(gap, 0.0, "a DAQ sample lost"),
        }
    }
    // The P term the loop used is the gain in force times the error.
    let p_terms = (ci("setpoint_x1_m"), ci("filtered_x1_m"), ci("p_x1_a"));
    let kp_in_use = |rows: &[Value], kp: f64| -> usize {
        let (Some(sp), Some(f), Some(p)) = p_terms else {
            return 0;
        };
        let mut n = 0;
        for r in rows {
            let e = col(r, sp) - col(r, f);
            if e.abs() > 1e-7 {
                let k = col(r, p) / e;
                assert!((k - kp).abs() < 1e-6 * kp, "kp in use {k}, not {kp}");
                n += 1;
            }
        }
        n
    };
    kp_in_use(&rows, 16_000.0);
    // The new gain: DOWNLOAD, then the P term follows it.
    let second = &o.second;
    assert_eq!(
        second["downloads"][0]["ok"], true,
        "{}",
        second["downloads"]
    );
    assert_eq!(second["downloads"][0]["read_back"].as_f64(), Some(32_000.0));
    let rows2 = second["daq"]["rows"].as_array().unwrap().clone();
    assert!(
        rows2.len() >= min_rows / 20,
        "0.5 s of the decimated event: {}",
        rows2.len()
    );
    for r in &rows2 {
        assert_eq!(
            col(r, tick) as u64 % 10,
            0,
            "the decimated event: every 10th tick"
        );
    }
    if p_terms.2.is_some() {
        let checked = kp_in_use(&rows2, 32_000.0);
        assert!(
            checked > rows2.len() / 4,
            "{checked} samples with an error to judge"
        );
    }
    // A master that vanishes mid-DAQ: the loop runs on and the next master
    // is served.
    assert_eq!(o.gone["vanished"], true, "{}", o.gone);
    let (code, sum) = (o.code, &o.sum);
    // A loaded machine may trip the plant's command watchdog and drop
    // the rotor for a moment (exit 1): that is the machine, not XCP; the
    // controller must be levitating (Run) after the master vanished.
    assert!(
        code == 0 || (code == 1 && sum["watchdog_trips"].as_u64().unwrap_or(0) > 0),
        "amb hil exited {code}: {} {sum}",
        o.err
    );
    assert_eq!(
        o.after["uploads"]["state"].as_f64(),
        Some(2.0),
        "the supervisor in Run after the master vanished"
    );
    let x = &sum["ctrl"]["live"]["xcp"];
    // On UDP the slave sees the master's port close; a CAN bus has no
    // connection (the vanished master's DAQ list runs on until the next
    // master's FREE_DAQ).
    if x["endpoint"].as_str().unwrap_or("").starts_with("udp:") {
        assert!(x["masters_lost"].as_u64().unwrap() >= 1, "{x}");
    }
    assert_eq!(x["records_dropped"].as_u64(), Some(0), "{x}");
    // Two refused DOWNLOADs; one new set applied (on classic CAN an f64
    // is two DOWNLOADs, so `writes` counts pieces: the loop's retunes count
    // the sets).
    assert_eq!(x["writes_refused"].as_u64(), Some(2), "{x}");
    assert_eq!(
        sum["ctrl"]["live"]["retunes"].as_u64(),
        Some(1),
        "{}",
        sum["ctrl"]["live"]
    );
    assert!(o.after["uploads"]["tick"].as_f64().unwrap() > col(rows.last().unwrap(), tick));
    // The displacements sampled equal the trace's, tick by tick.
    let (head, trows) = csv(&o.trace);
    let hi = |n: &str| head.iter().position(|h| h == n).unwrap();
    let (it, ix, iy) = (hi("tick"), hi("sensor_x1_counts"), hi("sensor_y1_counts"));
    let by_tick: std::collections::HashMap<u64, (f64, f64)> = trows
        .iter()
        .map(|r| (r[it] as u64, (r[ix], r[iy])))
        .collect();
    let (cx, cy) = (
        ci("sensor_x1_counts").unwrap(),
        ci("sensor_y1_counts").unwrap(),
    );
    let mut moving = std::collections::HashSet::new();
    for r in rows.iter().chain(&rows2) {
        // The controller answers sample `tick`; the trace's row of that
        // tick holds the counts the plant sent in it.
        let (x, y) = by_tick[&(col(r, tick) as u64)];
        assert_eq!((col(r, cx), col(r, cy)), (x, y), "tick {}", col(r, tick));
        moving.insert(col(r, cx) as i64);
    }
    // Real time covers a fifth of the roll's period in 1 s; lockstep in the
    // guest some hundredths of a second, where noise and the start of the
    // roll move x1 by a few counts.
    let min_distinct = if min_rows >= 9_000 { 6 } else { 2 };
    assert!(
        moving.len() >= min_distinct,
        "x1 moves: {} distinct counts",
        moving.len()
    );
    if code == 0 {
        assert_eq!(sum["levitated"], true, "levitated throughout: {sum}");
    }
}

/// pyxcp over UDP, then over CAN and CAN FD in the guest, in one test (the
/// real-time UDP half first, the long guest half after it).
#[test]
fn pyxcp_drives_the_running_controller_over_udp_then_over_can_in_the_guest() {
    let _g = serial();
    over_udp();
    over_can_in_the_guest();
}

/// pyxcp over UDP against a real-time run.
fn over_udp() {
    let port = free_port();
    let addr = a2l_addresses(&format!("udp:127.0.0.1:{port}"), &FE_FILES);
    let trace = tmp("xcp.csv");
    let inst = format!("xcp-udp-{}", std::process::id());
    let mut hil = run(&inst, port, "30", &trace);
    let [first, second, gone, after] = sessions(&DAQ_FULL, &addr, "0").map(|a| {
        let v = master(port, &a, &mut hil);
        if v["vanished"] == true {
            // The slave lets the vanished master go at its next DTO.
            std::thread::sleep(Duration::from_millis(500));
        }
        v
    });
    let (code, sum, err) = finish(hil);
    let o = Outcome {
        first,
        second,
        gone,
        after,
        code,
        sum,
        err,
        trace,
    };
    // 1 s at 10 kHz in real time.
    judge(&o, &DAQ_FULL, 9_000, "zhang2023_ctrl");
}

/// The guest's script for one XCP-on-CAN run (`fd`: CAN FD): `amb hil`
/// of the seed-000 FE rig in case-2 roll, in lockstep on vcan0 with XCP on
/// the same bus; one master process for
/// the first two sessions (Python and pyxcp take tens of seconds to start
/// in the emulated guest), one that vanishes, one after it; then SIGTERM
/// to the run (it prints its summary). The vanishing master's list is on
/// the decimated event: on CAN nothing tells the slave that a master is
/// gone, so its DTOs go on until the next FREE_DAQ, and Python in the
/// guest reads 1 kHz of them too slowly to get its answers in time. The slave's
/// frames on 0x7F1 are logged with candump. Results in
/// `$AMB_GUEST_OUT/<tag>.*`.
fn guest_script(fd: bool, sessions: &[Vec<String>; 4]) -> String {
    let tag = if fd { "fd" } else { "classic" };
    let amb = bin_dir().join("amb").display().to_string();
    let py = checker_python().display().to_string();
    let checker = root()
        .join("tests/checkers/xcp_master.py")
        .display()
        .to_string();
    let fd_arg = if fd { "--can-fd" } else { "" };
    let files = FE_FILES.join(" ");
    let bus = format!(
        "--can vcan0 --cmd-id 0x7F0 --resp-id 0x7F1 {} --timeout-s 5 --connect-retry-s 90",
        if fd { "--fd" } else { "" }
    );
    let two = sessions[..2]
        .iter()
        .map(|a| format!("{bus} {}", a.join(" ")))
        .collect::<Vec<_>>()
        .join(" --next ");
    format!(
        "O=$AMB_GUEST_OUT/{tag}; \
         candump -L vcan0,7F1:7FF > $O.dump & D=$!; \
         {amb} hil --link can {fd_arg} --iface vcan0 --mode lockstep --duration 600 {files} \
           --motion configs/motion/zhang2023-case2-15deg-5s.toml \
           --xcp can:vcan0 --trace $O.csv --json > $O.hil 2> $O.err & H=$!; \
         i=0; until grep -q 'XCP on can:vcan0' $O.err || [ $i -ge 600 ]; do sleep 0.1; i=$((i+1)); done; \
         {py} {checker} {two} > $O.m1 2> $O.m1.log; \
         {py} {checker} {bus} {} > $O.m2 2> $O.m2.log; \
         sleep 0.5; \
         {py} {checker} {bus} {} > $O.m3 2> $O.m3.log; \
         kill -TERM $H; wait $H; echo $? > $O.rc; sleep 0.2; kill $D; wait $D; true",
        sessions[2].join(" "),
        sessions[3].join(" ")
    )
}

/// The outcome of the guest's run `tag` from `dir`.
fn guest_outcome(dir: &Path, tag: &str) -> Outcome {
    let read =
        |ext: &str| std::fs::read_to_string(dir.join(format!("{tag}.{ext}"))).unwrap_or_default();
    let lines = |m: &str, n: usize| -> Vec<Value> {
        let v: Vec<Value> = read(m)
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        assert_eq!(v.len(), n, "{tag} {m}: {}", read(&format!("{m}.log")));
        v
    };
    let mut m1 = lines("m1", 2).into_iter();
    let hil = read("hil");
    let line = hil
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("null");
    Outcome {
        first: m1.next().unwrap(),
        second: m1.next().unwrap(),
        gone: lines("m2", 1).remove(0),
        after: lines("m3", 1).remove(0),
        code: read("rc").trim().parse().unwrap_or(-1),
        sum: serde_json::from_str(line).unwrap_or(Value::Null),
        err: read("err"),
        trace: dir.join(format!("{tag}.csv")),
    }
}

/// pyxcp over XCP on CAN, classic and FD, in the vcan guest.
fn over_can_in_the_guest() {
    let Some(g) = guest() else { return };
    let classic = a2l_addresses("can:vcan0", &FE_FILES);
    let fd = a2l_addresses("can:vcan0", &[&FE_FILES[..], &["--can-fd"]].concat());
    let out = tmp("guest");
    let script = format!(
        "{}; {}",
        guest_script(false, &sessions(&DAQ_CLASSIC, &classic, "1")),
        guest_script(true, &sessions(&DAQ_FULL, &fd, "1"))
    );
    let r = Command::new(g)
        .args(["sh", "-c", &script])
        .env("AMB_GUEST_OUT_DIR", &out)
        // Two runs with three Python masters each: about 4 min on a quiet
        // machine, more on a loaded one.
        .env("AMB_GUEST_TIMEOUT_S", "1500")
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    for (tag, list, fd) in [
        ("classic", &DAQ_CLASSIC[..], false),
        ("fd", &DAQ_FULL[..], true),
    ] {
        let o = guest_outcome(&out, tag);
        // Lockstep in the emulated guest: the loop runs at what it can,
        // some hundreds of samples a second.
        judge(&o, list, 200, "zhang2023_ctrl");
        assert_eq!(
            o.sum["ctrl"]["live"]["xcp"]["endpoint"], "can:vcan0",
            "{}",
            o.sum
        );
        // What `amb can-load` counts for the list is what went on the bus:
        // the DTO frames of one sample, their lengths.
        let names: Vec<&str> = list.iter().map(|(n, _)| *n).collect();
        let mut args = vec!["can-load", "--json", "--xcp-daq"];
        let joined = names.join(",");
        args.push(&joined);
        if fd {
            args.push("--can-fd");
        }
        let load = run_json(Command::new(bin_dir().join("amb")).args(&args));
        let lens: Vec<u64> = load["xcp"]["dto_len_bytes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        let dump = std::fs::read_to_string(out.join(format!("{tag}.dump"))).unwrap();
        let dtos = dto_frames(&dump, lens.len());
        assert!(
            dtos.len() > 100,
            "{tag}: {} DAQ samples on the bus",
            dtos.len()
        );
        for sample in &dtos {
            assert_eq!(sample, &lens, "{tag}: one sample's DTO lengths on the bus");
        }
    }
}

/// The DAQ samples in a candump log of the slave's id: for each run of
/// `odts` DTOs with PIDs 0, 1, ... the data lengths (FD frames `##`).
fn dto_frames(dump: &str, odts: usize) -> Vec<Vec<u64>> {
    let mut out = Vec::new();
    let mut cur: Vec<u64> = Vec::new();
    for line in dump.lines() {
        // "(1.000) vcan0 7F1#0011..." or "7F1##1001122..." (FD, flags nibble).
        let Some(frame) = line.split_whitespace().nth(2) else {
            continue;
        };
        let Some((_, data)) = frame.split_once('#') else {
            continue;
        };
        let data = data.strip_prefix('#').map(|d| &d[1..]).unwrap_or(data);
        let bytes = data.len() as u64 / 2;
        let pid = u8::from_str_radix(data.get(..2).unwrap_or("FF"), 16).unwrap_or(0xFF);
        if pid as usize == cur.len() && (pid as usize) < odts {
            cur.push(bytes);
            if cur.len() == odts {
                out.push(std::mem::take(&mut cur));
            }
        } else {
            cur.clear();
            if pid == 0 {
                cur.push(bytes);
            }
        }
    }
    out
}
