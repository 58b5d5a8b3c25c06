//! The instrument panel against a real run, judged by independent readers:
//! the real page in Debian's headless Chromium (driven with selenium:
//! `tests/checkers/panel_browser.py`), `/metrics` through prometheus-client's
//! parser (`tests/checkers/prom_parse.py`), the recording and the drop log
//! through asammdf (`tests/checkers/mdf_dump.py`), the loop's own CSV
//! trace as the truth for values.
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use amb_integration_tests::{bin_dir, checker_python, root, serial};

/// A child killed with SIGTERM (then SIGKILL) when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A child started in its own process group, which is killed whole
/// when dropped (Chromium forks).
struct Group(Child);

impl Drop for Group {
    fn drop(&mut self) {
        // SAFETY: kill(2) on the process group of our own child.
        unsafe {
            libc::kill(-(self.0.id() as i32), libc::SIGKILL);
        }
        let _ = self.0.wait();
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-panel-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `amb panel ARGS --listen 127.0.0.1:0`; returns it and its address.
fn panel(args: &[&str]) -> (Proc, SocketAddr) {
    let mut c = Command::new(bin_dir().join("amb"))
        .arg("panel")
        .args(args)
        .args(["--listen", "127.0.0.1:0"])
        .current_dir(root())
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn amb panel");
    let mut err = BufReader::new(c.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or_else(|| panic!("amb panel said {line:?}"))
        .parse()
        .unwrap();
    // Keep draining its stderr so it never blocks.
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
    });
    (Proc(c), addr)
}

/// `GET path` on the panel: status and body.
fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    let (head, body) = resp.split_once("\r\n\r\n").unwrap();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, body.to_string())
}

fn state(addr: SocketAddr) -> Value {
    let (st, body) = get(addr, "/api/state");
    assert_eq!(st, 200, "{body}");
    serde_json::from_str(&body).unwrap()
}

/// Waits until the panel's plant time is at least `t_s`.
fn wait_plant_time(addr: SocketAddr, t_s: f64, timeout: Duration) -> Value {
    let until = Instant::now() + timeout;
    loop {
        let v = state(addr);
        if v["plant"]["time_s"].as_f64().unwrap_or(-1.0) >= t_s {
            return v;
        }
        assert!(
            Instant::now() < until,
            "the panel never saw plant time {t_s} s: {v}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `amb hil ... --json` started in the background.
fn hil(args: &[&str]) -> Child {
    Command::new(bin_dir().join("amb"))
        .arg("hil")
        .args(args)
        .arg("--json")
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn amb hil")
}

/// `amb hil` in real time at 10 kHz over iceoryx2 on `inst` for
/// `duration_s`, with `extra` arguments, in the background.
fn realtime(inst: &str, duration_s: &str, extra: &[&str]) -> Child {
    let mut a = vec![
        "--link",
        "iceoryx2",
        "--mode",
        "realtime",
        "--rate",
        "10000",
        "--instance",
        inst,
        "--duration",
        duration_s,
    ];
    a.extend_from_slice(extra);
    hil(&a)
}

/// Waits for `amb hil`: its exit code and summary.
fn finish(c: Child) -> (i32, Value, String) {
    let out = c.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("null");
    let v = serde_json::from_str(line).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), v, stderr)
}

/// `amb tune ARGS`: exit code, JSON, stderr.
fn tune(args: &[&str]) -> (i32, Value, String) {
    let out = Command::new(bin_dir().join("amb"))
        .arg("tune")
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v = serde_json::from_str(stdout.trim()).unwrap_or(Value::Null);
    (
        out.status.code().unwrap_or(-1),
        v,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The value of `key` in `amb tune --instance NAME`'s list.
fn live_value(list: &Value, key: &str) -> f64 {
    list["values"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["key"] == key)
        .unwrap_or_else(|| panic!("no {key} in {list}"))["value"]
        .as_f64()
        .unwrap()
}

/// The browser checker: its JSON.
fn browser(url: &str, args: &[&str]) -> Value {
    let out = Command::new(checker_python())
        .arg(root().join("tests/checkers/panel_browser.py"))
        .args(["--url", url])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "panel_browser.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The CSV trace: header and rows.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect();
    (head, rows)
}

fn col(head: &[String], name: &str) -> usize {
    head.iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// asammdf's reading of an MDF4 file.
fn mdf_dump(path: &Path) -> Value {
    let out = Command::new(checker_python())
        .arg(root().join("tests/checkers/mdf_dump.py"))
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mdf_dump.py {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The values of channel `name` of group `group` in asammdf's reading.
fn channel(dump: &Value, group: &str, name: &str) -> Vec<f64> {
    let g = dump["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == group)
        .unwrap_or_else(|| panic!("no group {group}"));
    let c = g["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no channel {name} in {group}"));
    c["bits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| f64::from_bits(b.as_u64().unwrap()))
        .collect()
}

const FE_RUN: [&str; 6] = [
    "--rig",
    "configs/rigs/zhang2023.toml",
    "--ctrl",
    "configs/controllers/zhang2023.toml",
    "--motion",
    "configs/motion/zhang2023-case2-15deg-5s.toml",
];

#[test]
fn the_page_in_chromium_shows_the_orbit_of_the_live_run_changing_and_saves_a_screenshot() {
    let _g = serial();
    let inst = format!("pnl-page-{}", std::process::id());
    let trace = tmp("page.csv");
    let (_panel, addr) = panel(&["--instance", &inst]);
    let t = trace.display().to_string();
    let mut extra = FE_RUN.to_vec();
    extra.extend(["--trace", &t]);
    let run = realtime(&inst, "20", &extra);
    wait_plant_time(addr, 1.0, Duration::from_secs(60));
    let shot = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
        .join("panel-live.png");
    // A second browser, bare headless Chromium, stays connected meanwhile.
    let profile = tmp("chromium-profile");
    let _other = Group(
        Command::new("/usr/bin/chromium")
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--window-size=1280,800",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(format!("http://{addr}/"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("spawn chromium (hil/install-deps installs it)"),
    );
    let until = Instant::now() + Duration::from_secs(60);
    while state(addr)["clients"].as_u64().unwrap_or(0) < 1 {
        assert!(Instant::now() < until, "the bare browser never connected");
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut checker = Command::new(checker_python())
        .arg(root().join("tests/checkers/panel_browser.py"))
        .args(["--url", &format!("http://{addr}/")])
        .args([
            "--watch-s",
            "6",
            "--screenshot",
            &shot.display().to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read its output while it runs (more than a pipe holds).
    let mut so = checker.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut b = Vec::new();
        so.read_to_end(&mut b).map(|_| b)
    });
    let mut se = checker.stderr.take().unwrap();
    let ereader = std::thread::spawn(move || {
        let mut b = String::new();
        se.read_to_string(&mut b).map(|_| b)
    });
    let mut most_clients = 0;
    let status = loop {
        most_clients = most_clients.max(state(addr)["clients"].as_u64().unwrap_or(0));
        if let Some(st) = checker.try_wait().unwrap() {
            break st;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let stdout = reader.join().unwrap().unwrap();
    let stderr = ereader.join().unwrap().unwrap();
    assert!(status.success(), "panel_browser.py failed: {stderr}");
    let v: Value = serde_json::from_slice(&stdout).unwrap();
    assert!(
        most_clients >= 2,
        "two browsers were served at once (saw {most_clients})"
    );
    let (code, sum, err) = finish(run);
    assert!(code == 0 || code == 1, "amb hil exited {code}: {err}");
    assert_eq!(v["source"], "live");
    assert_eq!(
        v["js_errors"].as_array().unwrap().len(),
        0,
        "{}",
        v["js_errors"]
    );
    let orbit = v["orbit"].as_array().unwrap();
    assert!(orbit.len() >= 8, "{} orbit samples", orbit.len());
    let xs: Vec<f64> = orbit.iter().map(|o| o[1].as_f64().unwrap()).collect();
    let ys: Vec<f64> = orbit.iter().map(|o| o[2].as_f64().unwrap()).collect();
    let span = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        span(&xs) > 0.05 && span(&ys) > 0.05,
        "the orbit changes over time: x {xs:?} y {ys:?}"
    );
    let samples: Vec<u64> = orbit.iter().map(|o| o[5].as_u64().unwrap()).collect();
    assert!(
        samples.last() > samples.first(),
        "the page keeps drawing new rows: {samples:?}"
    );
    // Every point the page showed is a row of the run's own trace (the
    // page rounds to 0.1 nm).
    let (head, rows) = csv(&trace);
    let (ix, iy) = (col(&head, "disp_x1_m"), col(&head, "disp_y1_m"));
    for o in orbit {
        let (x, y) = (o[1].as_f64().unwrap(), o[2].as_f64().unwrap());
        assert!(
            rows.iter()
                .any(|r| (r[ix] * 1e6 - x).abs() <= 6e-5 && (r[iy] * 1e6 - y).abs() <= 6e-5),
            "the page's point ({x}, {y}) um is in no row of the trace"
        );
        assert!(x.hypot(y) < 125.0, "inside the 125 um clearance circle");
    }
    let png = std::fs::read(&shot).unwrap();
    assert!(
        png.len() > 20_000 && png.starts_with(b"\x89PNG"),
        "a screenshot of {} bytes",
        png.len()
    );
    assert!(sum["steps"].as_u64().unwrap() > 0);
}

/// The step response of `x1` to a setpoint step at `tick`: the
/// displacement over the next `n` ticks minus the value just before, um,
/// divided by the step, so a step up and a step down compare. `None` when
/// the amplifiers were off on any tick of the window (the trace's own
/// flag): a drop, not the gain, would shape it.
fn step_response(
    head: &[String],
    rows: &[Vec<f64>],
    tick: u64,
    step_m: f64,
    n: usize,
) -> Option<Vec<f64>> {
    let (it, ix, ioff) = (
        col(head, "tick"),
        col(head, "disp_x1_m"),
        col(head, "amplifiers_off_flag"),
    );
    let i = rows
        .iter()
        .position(|r| r[it] as u64 == tick)
        .expect("the step's tick in the trace");
    if rows[i - 1..i + n].iter().any(|r| r[ioff] != 0.0) {
        return None;
    }
    let before = rows[i - 1][ix];
    Some(
        rows[i..i + n]
            .iter()
            .map(|r| (r[ix] - before) / step_m)
            .collect(),
    )
}

/// Ticks of a step-response window: 150 ms, the rise and the first
/// overshoot.
const STEP_WINDOW_TICKS: u64 = 1500;

/// Setpoint steps of `x1` between 0 and 20 um from `amb tune`, alternating,
/// until `want` of them had no plant disturbance (a watchdog trip,
/// amplifiers off, touchdown, fault) in their window by the panel's event
/// log, or `tries` steps were made (one more to end at setpoint 0).
/// Returns every step's applied tick, size (m) and whether its window
/// was clean.
fn clean_steps(addr: SocketAddr, inst: &str, want: usize, tries: usize) -> Vec<(u64, f64, bool)> {
    let mut steps = Vec::new();
    let mut up = true;
    // Down after every up; another up while too few were clean.
    while !up
        || (steps.len() < tries && steps.iter().filter(|s: &&(u64, f64, bool)| s.2).count() < want)
    {
        let (value, step_m) = if up { ("2e-5", 2e-5) } else { ("0", -2e-5) };
        let (c, s, e) = tune(&["--instance", inst, &format!("axis.x1.setpoint_m={value}")]);
        assert_eq!(c, 0, "{e}");
        let t = s["applied_tick"].as_u64().unwrap();
        // The window, then time to settle before the next step.
        let st = wait_plant_time(addr, t as f64 * 1e-4 + 0.6, Duration::from_secs(30));
        let spoiled = st["events"].as_array().unwrap().iter().any(|e| {
            let tick = e["tick"].as_u64().unwrap_or(0);
            e["source"] == "plant"
                && [
                    "watchdog_trip",
                    "amplifiers_on",
                    "touchdown",
                    "fault",
                    "lost_levitation",
                ]
                .contains(&e["kind"].as_str().unwrap_or(""))
                && tick + 1 >= t
                && tick <= t + STEP_WINDOW_TICKS + 1
        });
        steps.push((t, step_m, !spoiled));
        up = !up;
    }
    steps
}

#[test]
fn a_gain_set_from_the_page_changes_the_step_response_is_logged_and_a_bad_value_changes_nothing() {
    let _g = serial();
    let inst = format!("pnl-tune-{}", std::process::id());
    let trace = tmp("tune.csv");
    let t = trace.display().to_string();
    let (_panel, addr) = panel(&["--instance", &inst]);
    let run = realtime(&inst, "40", &["--trace", &t]);
    let key = "axis.x1.kp_a_per_m";
    wait_plant_time(addr, 1.0, Duration::from_secs(60));
    let (c, before, e) = tune(&["--instance", &inst]);
    assert_eq!(c, 0, "{e}");
    let kp0 = live_value(&before, key);
    assert_eq!(kp0, 16_000.0, "the controller file's kp");
    // Steps of +-20 um with the file's gains: two with a clean window (a
    // loaded machine trips the command watchdog now and then; a step whose
    // window holds a trip is made again).
    let file_steps = clean_steps(addr, &inst, 2, 8);
    let last_file_tick = file_steps.last().unwrap().0;
    // The gain, from the page's own form.
    let v = browser(
        &format!("http://{addr}/"),
        &[
            "--tune",
            &format!("{key}=32000"),
            "--wait-event-kind",
            "param_change",
            "--wait-event-key",
            key,
        ],
    );
    assert_eq!(v["tune"]["ok"], true, "{}", v["tune"]);
    let ev = v["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "param_change" && e["key"] == key)
        .unwrap_or_else(|| {
            panic!(
                "no param_change of {key} in the page's event log: {}",
                v["events"]
            )
        })
        .clone();
    assert_eq!(ev["old"].as_f64(), Some(16_000.0));
    assert_eq!(ev["new"].as_f64(), Some(32_000.0));
    let kp_tick = ev["tick"].as_u64().unwrap();
    assert!(kp_tick > last_file_tick, "applied after the file's steps");
    // Out of range from the CLI: exit 2, the message names key, value and
    // range, and nothing changes.
    let (c, _, e) = tune(&["--instance", &inst, &format!("{key}=1e9")]);
    assert_eq!(c, 2, "{e}");
    assert!(
        e.contains(key) && e.contains("1e9") && e.contains("1e7"),
        "{e}"
    );
    let (_, after, _) = tune(&["--instance", &inst]);
    let kp = live_value(&after, key);
    assert_eq!(kp, 32_000.0, "the refused value changed nothing");
    // Steps with the new gain: one with a clean window.
    let new_steps = clean_steps(addr, &inst, 1, 7);
    let st = state(addr);
    let events = st["events"].as_array().unwrap();
    // The panel keeps the newest 500 events: a storm of watchdog trips on
    // a loaded machine pushes the older ones out. Judge the span it holds.
    let oldest = if events.len() >= 500 {
        events
            .iter()
            .filter_map(|e| e["tick"].as_u64())
            .min()
            .unwrap_or(0)
    } else {
        0
    };
    let changes = events
        .iter()
        .filter(|e| e["kind"] == "param_change")
        .count();
    let made = file_steps
        .iter()
        .chain(&new_steps)
        .map(|s| s.0)
        .chain([kp_tick])
        .filter(|&t| t >= oldest)
        .count();
    assert_eq!(
        changes, made,
        "each setpoint step and the gain; the refused value is no event: {}",
        st["events"]
    );
    // Save the live set: it loads back (the file's own check) and has the
    // new gain.
    let saved = tmp("live.toml");
    let (c, _, e) = tune(&["--instance", &inst, "--save", &saved.display().to_string()]);
    assert_eq!(c, 0, "{e}");
    let text = std::fs::read_to_string(&saved).unwrap();
    assert!(text.contains("kp_a_per_m = 32000.0"), "{text}");
    let (code, _, err) = finish(run);
    assert!(code == 0 || code == 1, "amb hil exited {code}: {err}");
    let (head, rows) = csv(&trace);
    let n = STEP_WINDOW_TICKS as usize;
    // The trace is the truth: a window the event log called clean must
    // have the amplifiers on throughout.
    let responses = |steps: &[(u64, f64, bool)]| -> Vec<Vec<f64>> {
        steps
            .iter()
            .filter(|s| s.2)
            .map(|&(t, step_m, _)| {
                step_response(&head, &rows, t + 1, step_m, n).unwrap_or_else(|| {
                    panic!("the step at tick {t}: the event log saw no trip, the trace has the amplifiers off")
                })
            })
            .collect()
    };
    let file_r = responses(&file_steps);
    let new_r = responses(&new_steps);
    assert!(
        file_r.len() >= 2 && !new_r.is_empty(),
        "too few step windows without a watchdog trip ({} of {} with the file's gain, {} of {} with the new): the machine's load, not the gain; rerun",
        file_r.len(),
        file_steps.len(),
        new_r.len(),
        new_steps.len()
    );
    let dist = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let peak = |r: &[f64]| r.iter().cloned().fold(f64::MIN, f64::max);
    // The largest difference between two steps with the same gain, the
    // smallest between one with the file's gain and one with the new.
    let mut same_gain = 0.0f64;
    for (i, a) in file_r.iter().enumerate() {
        for b in &file_r[i + 1..] {
            same_gain = same_gain.max(dist(a, b));
        }
    }
    let mut new_gain = f64::MAX;
    for a in &file_r {
        for b in &new_r {
            new_gain = new_gain.min(dist(a, b));
        }
    }
    eprintln!(
        "step responses: same gain differ by {same_gain:.3}, new gain by {new_gain:.3} (of the step); peaks {:?} with the file's gain, {:?} with the new",
        file_r.iter().map(|r| (peak(r) * 1e3).round() / 1e3).collect::<Vec<_>>(),
        new_r.iter().map(|r| (peak(r) * 1e3).round() / 1e3).collect::<Vec<_>>()
    );
    assert!(
        new_gain > 0.1 && new_gain > 3.0 * same_gain,
        "the gain set on the page changed the step response: steps with the file's gain differ by up to {same_gain:.3} of the step, with the new gain by at least {new_gain:.3}"
    );
    // The applied command follows the change from the tick it was applied.
    let reload = Command::new(bin_dir().join("amb"))
        .args([
            "hil",
            "--link",
            "inproc",
            "--duration",
            "0.1",
            "--ctrl",
            &saved.display().to_string(),
            "--json",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        reload.status.success(),
        "the saved file loads and runs: {}",
        String::from_utf8_lossy(&reload.stderr)
    );
}

#[test]
fn killing_the_controller_leaves_a_drop_log_with_half_a_second_either_side_of_the_touchdown() {
    let _g = serial();
    let inst = format!("pnl-drop-{}", std::process::id());
    let dir = tmp("drops");
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.display().to_string();
    let run = realtime(&inst, "5", &["--fault", "kill-ctrl@2.5", "--drop-log", &d]);
    let (code, sum, err) = finish(run);
    assert!(code == 0 || code == 1, "amb hil exited {code}: {err}");
    let logs = sum["plant"]["live"]["drop_logs"]
        .as_array()
        .unwrap()
        .clone();
    assert!(!logs.is_empty(), "{}", sum["plant"]["live"]);
    let kill_tick = 25_000u64;
    // The first touchdown after the kill, and the files that hold it.
    let mut seen = Vec::new();
    let mut best: Option<(f64, f64)> = None;
    for f in &logs {
        let dump = mdf_dump(Path::new(f.as_str().unwrap()));
        let tick = channel(&dump, "trace", "tick");
        let time = channel(&dump, "trace", "time_s");
        assert!(
            tick.windows(2).all(|w| w[1] == w[0] + 1.0),
            "{f}: full rate, every tick, none missing"
        );
        let force: Vec<f64> = channel(&dump, "trace", "tdb1_normal_force_n")
            .iter()
            .zip(channel(&dump, "trace", "tdb2_normal_force_n"))
            .map(|(a, b)| a.max(b))
            .collect();
        let first_after_kill =
            (0..tick.len()).find(|&i| tick[i] as u64 > kill_tick && force[i] > 0.0);
        if let Some(i) = first_after_kill {
            // Only if the file starts before the kill: else this is a later contact.
            if (tick[0] as u64) < kill_tick {
                let (before, after) = (time[i] - time[0], time[time.len() - 1] - time[i]);
                seen.push((f.clone(), tick[i], before, after));
                if before >= 0.5 && after >= 0.5 {
                    best = Some((before, after));
                }
            }
        }
    }
    eprintln!(
        "drop logs holding the touchdown after the kill (file, tick, s before, s after): {seen:?}"
    );
    let (before_s, after_s) = best.unwrap_or_else(|| {
        panic!("no drop log holds the touchdown after the kill with 0.5 s either side: {seen:?} of {logs:?}")
    });
    assert!(before_s >= 0.5 && after_s >= 0.5);
}

#[test]
fn a_recording_reads_back_with_asammdf_to_the_values_of_the_csv_trace() {
    let _g = serial();
    let (trace, rec) = (tmp("rec.csv"), tmp("rec.mf4"));
    let (t, r) = (trace.display().to_string(), rec.display().to_string());
    let run = hil(&[
        "--link",
        "iceoryx2",
        "--mode",
        "lockstep",
        "--duration",
        "1",
        "--trace",
        &t,
        "--record",
        &r,
        "--fault",
        "nan@0.9",
    ]);
    let (code, sum, err) = finish(run);
    assert_eq!(
        code, 3,
        "a NaN stops the run as a blow-up, the records flushed: {err}"
    );
    let dump = mdf_dump(&rec);
    let (head, rows) = csv(&trace);
    assert!(rows.len() > 8000, "{} rows", rows.len());
    let g = dump["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == "trace")
        .unwrap();
    assert_eq!(g["cycles"].as_u64(), Some(rows.len() as u64));
    for (k, name) in head.iter().enumerate() {
        let c = g["channels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| &c["name"] == name)
            .unwrap_or_else(|| panic!("no channel {name}"));
        let unit = c["unit"].as_str().unwrap();
        let want = if name.ends_with("_m") {
            "m"
        } else if name.ends_with("_a") {
            "A"
        } else if name.ends_with("_n") {
            "N"
        } else if name.ends_with("_counts") {
            "counts"
        } else if name.ends_with("_ns") {
            "ns"
        } else if name.ends_with("_s") {
            "s"
        } else {
            ""
        };
        assert_eq!(unit, want, "unit of {name}");
        let vals = channel(&dump, "trace", name);
        assert_eq!(vals.len(), rows.len(), "{name}");
        for (i, (a, row)) in vals.iter().zip(&rows).enumerate() {
            assert_eq!(
                a.to_bits(),
                row[k].to_bits(),
                "{name} row {i}: asammdf {a}, CSV {}",
                row[k]
            );
        }
    }
    let kinds = &dump["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == "events")
        .unwrap()["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "kind")
        .unwrap()["texts"];
    let kinds: Vec<&str> = kinds
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap())
        .collect();
    for k in ["run_start", "fault", "blow_up", "run_end"] {
        assert!(kinds.contains(&k), "{k} in the events: {kinds:?}");
    }
    assert_eq!(
        sum["plant"]["live"]["recording"]["rows"].as_u64(),
        Some(rows.len() as u64)
    );
}

#[test]
fn metrics_parse_with_prometheus_client_and_equal_the_run_summary_at_the_end() {
    let _g = serial();
    let inst = format!("pnl-metrics-{}", std::process::id());
    let (_panel, addr) = panel(&["--instance", &inst]);
    let run = realtime(&inst, "3", &["--fault", "drop-frames=0.01"]);
    let (code, sum, err) = finish(run);
    assert!(code == 0 || code == 1, "amb hil exited {code}: {err}");
    let until = Instant::now() + Duration::from_secs(10);
    while state(addr)["run_ended"] != true {
        assert!(Instant::now() < until, "the panel never saw the run's end");
        std::thread::sleep(Duration::from_millis(50));
    }
    let (st, text) = get(addr, "/metrics");
    assert_eq!(st, 200);
    let mut p = Command::new(checker_python())
        .arg(root().join("tests/checkers/prom_parse.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    p.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    let out = p.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "prometheus-client refused /metrics: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: Value = serde_json::from_slice(&out.stdout).unwrap();
    let value = |fam: &str, sample: &str| -> f64 {
        m[fam]["samples"]
            .as_array()
            .unwrap_or_else(|| panic!("no family {fam}"))
            .iter()
            .find(|s| s["name"] == sample)
            .unwrap_or_else(|| panic!("no sample {sample}"))["value"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(m["amb_plant_steps"]["type"], "counter");
    let p = &sum["plant"];
    for (name, want) in [
        ("steps", &p["steps"]),
        ("late_commands", &p["late_commands"]),
        ("stale_commands", &p["stale_commands"]),
        ("rejected_range", &p["rejected_range"]),
        ("rejected_frames", &p["link"]["rejected"]),
        ("overruns", &p["overruns"]),
        ("records_dropped", &p["records_dropped"]),
        ("watchdog_trips", &p["watchdog"]["trips"]),
        ("amplifiers_off_ticks", &p["watchdog"]["off_ticks"]),
    ] {
        let fam = format!("amb_plant_{name}");
        assert_eq!(
            value(&fam, &format!("{fam}_total")),
            want.as_f64().unwrap(),
            "{name}"
        );
    }
    let c = &sum["ctrl"];
    for (name, want) in [
        ("samples", &c["samples"]),
        ("missed_samples", &c["missed_samples"]),
        ("rejected_range", &c["rejected_range"]),
        ("resent_commands", &c["resent_commands"]),
    ] {
        let fam = format!("amb_ctrl_{name}");
        assert_eq!(
            value(&fam, &format!("{fam}_total")),
            want.as_f64().unwrap(),
            "{name}"
        );
    }
    // The histogram: buckets rise, +Inf is the count, and the count is the
    // wake-ups of the run (every tick but the first).
    let h = &m["amb_plant_wakeup_latency_seconds"];
    assert_eq!(h["type"], "histogram");
    let buckets: Vec<f64> = h["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["name"] == "amb_plant_wakeup_latency_seconds_bucket")
        .map(|s| s["value"].as_f64().unwrap())
        .collect();
    assert!(buckets.windows(2).all(|w| w[1] >= w[0]), "{buckets:?}");
    let count = value(
        "amb_plant_wakeup_latency_seconds",
        "amb_plant_wakeup_latency_seconds_count",
    );
    assert_eq!(*buckets.last().unwrap(), count);
    assert_eq!(
        count,
        p["wakeup_latency_us"]["count"].as_f64().unwrap(),
        "the histogram counts what the summary's does"
    );
}

#[test]
fn a_recording_plays_on_the_page_and_its_slider_seeks_to_the_recorded_values() {
    let _g = serial();
    let (trace, rec) = (tmp("play.csv"), tmp("play.mf4"));
    let (t, r) = (trace.display().to_string(), rec.display().to_string());
    let mut args = vec![
        "--link",
        "inproc",
        "--mode",
        "lockstep",
        "--duration",
        "3",
        "--trace",
        &t,
        "--record",
        &r,
    ];
    args.extend(FE_RUN);
    let (code, _, err) = finish(hil(&args));
    assert_eq!(code, 0, "{err}");
    let (_panel, addr) = panel(&["--file", &r]);
    let v = browser(
        &format!("http://{addr}/"),
        &[
            "--seek",
            "2.0",
            "--watch-s",
            "1",
            "--tune",
            "axis.x1.kp_a_per_m=1",
        ],
    );
    assert_eq!(v["source"], "file");
    assert_eq!(
        v["js_errors"].as_array().unwrap().len(),
        0,
        "{}",
        v["js_errors"]
    );
    assert_eq!(
        v["tune"]["disabled"], true,
        "a recording cannot be tuned: {}",
        v["tune"]
    );
    let seek = &v["seek"];
    let pos = seek["position_s"].as_f64().unwrap();
    assert!(
        (1.75..=4.0).contains(&pos),
        "the slider moved to about 2 s: {seek}"
    );
    let o = &seek["orbit_after"];
    let (x, y) = (o[0].as_f64().unwrap(), o[1].as_f64().unwrap());
    let (head, rows) = csv(&trace);
    let (it, ix, iy) = (
        col(&head, "time_s"),
        col(&head, "disp_x1_m"),
        col(&head, "disp_y1_m"),
    );
    let near: Vec<&Vec<f64>> = rows
        .iter()
        .filter(|row| (row[it] - pos).abs() <= 0.3)
        .collect();
    assert!(
        near.iter().any(|row| (row[ix] * 1e6 - x).abs() <= 6e-5 && (row[iy] * 1e6 - y).abs() <= 6e-5),
        "after the seek to {pos} s the orbit shows ({x}, {y}) um, a row of the recording near that time"
    );
}
