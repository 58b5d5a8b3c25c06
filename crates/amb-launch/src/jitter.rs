//! `amb jitter`: the timing-jitter test of the loop, against the kernel's
//! own figure measured in the same invocation.
//!
//! It runs the real-time plant/controller pair (`amb hil --mode realtime`,
//! two processes over the chosen link) in `rounds` parts. With `--baseline
//! cyclictest` it runs cyclictest (rt-tests) between the parts, at the
//! plant's interval, SCHED_FIFO priority and CPU, so the two measurements
//! alternate and see the same machine phases. The histograms of all parts
//! are merged (1 us bins) and their percentiles reported; the headline
//! figure is `wakeup_p99_ratio` = plant wake-up p99 / cyclictest p99.
//!
//! With `--panel` the parts alternate between runs without the live
//! instrument panel and runs with it attached (`amb panel` on the part's
//! instance, one headless browser connected to it), and the report's
//! `panel` object sets each side's per-part wake-up p99 and late commands
//! side by side: whether the runs with the panel stay within the spread of
//! the runs without it.
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};

use amb_hil::Mode;

use crate::args::{CommonArgs, LinkKind};
use crate::{pair, setup};

use serde_json::{json, Value};

use crate::{ExitKind, LaunchError, Result};

/// A merged latency histogram: 1 us bins keyed by their upper edge.
#[derive(Clone, Debug, Default)]
pub struct Bins(pub BTreeMap<u64, u64>);

impl Bins {
    /// From `[[us, count], ...]` (the plant summary's `histograms_us`).
    #[cfg(test)]
    pub fn from_json(v: &Value) -> Self {
        let mut b = Bins::default();
        b.add_json(v);
        b
    }

    /// Adds `[[us, count], ...]`.
    pub fn add_json(&mut self, v: &Value) {
        for p in v.as_array().into_iter().flatten() {
            if let (Some(us), Some(c)) = (p[0].as_u64(), p[1].as_u64()) {
                *self.0.entry(us).or_default() += c;
            }
        }
    }

    /// Number of values.
    pub fn count(&self) -> u64 {
        self.0.values().sum()
    }

    /// The smallest bin edge at or below which a fraction `q` of the values
    /// lie, us (0 for an empty histogram).
    pub fn quantile(&self, q: f64) -> u64 {
        let n = self.count();
        if n == 0 {
            return 0;
        }
        let target = ((q * n as f64).ceil() as u64).clamp(1, n);
        let mut acc = 0;
        for (&us, &c) in &self.0 {
            acc += c;
            if acc >= target {
                return us;
            }
        }
        *self.0.keys().last().unwrap()
    }

    /// `{p50, p99, p999, max, count}`, us.
    pub fn percentiles(&self) -> Value {
        json!({
            "p50": self.quantile(0.5),
            "p99": self.quantile(0.99),
            "p999": self.quantile(0.999),
            "max": self.0.keys().last().copied().unwrap_or(0),
            "count": self.count(),
        })
    }
}

/// cyclictest's `-h` histogram output: lines `UUUUUU CCCCCC` (us, count
/// for one thread) and `# Histogram Overflows: N`; overflows are counted
/// in the bin just above the histogram's range (a lower bound of their
/// latency).
pub fn parse_cyclictest(out: &str, max_us: u64) -> Result<Bins> {
    let mut b = Bins::default();
    let mut saw = false;
    for line in out.lines() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("# Histogram Overflows:") {
            let n: u64 = rest
                .split_whitespace()
                .filter_map(|x| x.parse::<u64>().ok())
                .sum();
            if n > 0 {
                *b.0.entry(max_us + 1).or_default() += n;
            }
            continue;
        }
        if t.starts_with('#') || t.is_empty() {
            continue;
        }
        let mut f = t.split_whitespace();
        if let (Some(us), Some(c)) = (f.next(), f.next()) {
            if let (Ok(us), Ok(c)) = (us.parse::<u64>(), c.parse::<u64>()) {
                saw = true;
                if c > 0 {
                    // cyclictest's bin u holds latencies in [u, u+1) us:
                    // label it by its upper edge like the plant's bins.
                    *b.0.entry(us + 1).or_default() += c;
                }
            }
        }
    }
    if !saw {
        return Err(LaunchError::Peer(format!(
            "cyclictest printed no histogram: {out:?}"
        )));
    }
    Ok(b)
}

/// What to run, resolved.
#[derive(Clone, Debug)]
struct JitterPlan {
    /// The `amb` executable (for `amb hil`).
    pub amb: PathBuf,
    /// Arguments of `amb hil` shared by every part (link, rig, ctrl, rate,
    /// priority, cpu, busy tail...), without `--duration`.
    pub hil_args: Vec<String>,
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Total plant time, s (split over the parts).
    pub duration_s: f64,
    /// Parts (plant runs, alternating with cyclictest runs).
    pub rounds: u32,
    /// Run cyclictest between the parts.
    pub cyclictest: bool,
    /// SCHED_FIFO priority for cyclictest (the plant's).
    pub priority: u8,
    /// CPU for cyclictest (the plant's), if pinned.
    pub cpu: Option<usize>,
    /// Alternate parts without and with the panel (and this browser).
    pub panel: Option<String>,
    /// Alternate parts without and with an XCP DAQ list at the loop tick.
    pub xcp_daq: bool,
}

/// The instance name of part `round` of the jitter run of process `pid`.
pub fn part_instance(pid: u32, round: u32) -> String {
    format!("jitter-{pid}-{round}")
}

/// `args` with the value of `--instance` set to `name` (added if absent).
fn with_instance(args: &[String], name: &str) -> Vec<String> {
    let mut v = args.to_vec();
    match v.iter().position(|a| a == "--instance") {
        Some(i) if i + 1 < v.len() => v[i + 1] = name.to_string(),
        _ => v.extend(["--instance".into(), name.into()]),
    }
    v
}

/// Refuses `--panel` with rounds that do not split into pairs.
pub fn check_panel_rounds(panel: bool, rounds: u32) -> Result<()> {
    check_alternating(panel.then_some(("--panel", "the panel")), rounds)
}

/// Refuses an alternating comparison (`flag`, `what` the parts alternate
/// without and with) with rounds that do not split into pairs.
fn check_alternating(side: Option<(&str, &str)>, rounds: u32) -> Result<()> {
    if let Some((flag, what)) = side {
        if rounds < 2 || !rounds.is_multiple_of(2) {
            crate::refuse!(
                "--rounds {rounds} is not allowed with {flag} (allowed: an even number 2 ..= 100: the parts alternate without and with {what})"
            );
        }
    }
    Ok(())
}

/// How long the browser may take to connect to the panel.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a stopped panel or browser may take to exit before SIGKILL.
const STOP_TIMEOUT: Duration = Duration::from_secs(5);

/// `GET path` on `addr` (HTTP/1.1, `Connection: close`): the body of a
/// 200 answer.
fn http_get(addr: SocketAddr, path: &str) -> std::io::Result<String> {
    let t = Duration::from_secs(2);
    let mut s = TcpStream::connect_timeout(&addr, t)?;
    s.set_read_timeout(Some(t))?;
    s.set_write_timeout(Some(t))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: application/json\r\nConnection: close\r\n\r\n"
    )?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw)?;
    let text = String::from_utf8_lossy(&raw);
    let (head, body) = text
        .split_once("\r\n\r\n")
        .ok_or_else(|| std::io::Error::other(format!("no HTTP answer: {text:?}")))?;
    let status = head.lines().next().unwrap_or("");
    if status.split_whitespace().nth(1) != Some("200") {
        return Err(std::io::Error::other(format!("GET {path}: {status}")));
    }
    let chunked = head.lines().any(|l| {
        let l = l.to_ascii_lowercase();
        l.starts_with("transfer-encoding:") && l.contains("chunked")
    });
    Ok(if chunked {
        dechunk(body)
    } else {
        body.to_string()
    })
}

/// The body of a chunked HTTP/1.1 answer.
fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.split(';').next().unwrap_or("").trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].strip_prefix("\r\n").unwrap_or(&rest[n..]);
    }
    out
}

/// Browsers connected to the panel at `addr` (`GET /api/state`).
fn panel_clients(addr: SocketAddr) -> std::io::Result<u64> {
    let body = http_get(addr, "/api/state")?;
    let v: Value = serde_json::from_str(&body)
        .map_err(|e| std::io::Error::other(format!("/api/state is not JSON ({e}): {body:?}")))?;
    v["clients"]
        .as_u64()
        .ok_or_else(|| std::io::Error::other(format!("/api/state has no clients: {body:?}")))
}

/// Sends `sig` to `pid` (a negative pid: its process group).
fn kill(pid: i32, sig: i32) -> bool {
    // SAFETY: kill(2) on a child's pid or process group.
    unsafe { libc::kill(pid, sig) == 0 }
}

/// Waits for `c` up to `t`, then SIGKILLs and reaps it.
fn wait_or_kill(c: &mut Child, t: Duration) {
    let end = Instant::now() + t;
    while Instant::now() < end {
        if let Ok(Some(_)) | Err(_) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
}

/// Has the kernel send SIGTERM to the child started by `c` when the thread
/// starting it ends (`amb jitter` killed by a signal runs no destructor):
/// a part's `amb hil`, panel and browser do not outlive the run.
fn term_with_parent(c: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: only prctl(2), async-signal-safe, runs between fork and exec.
    unsafe {
        c.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong);
            Ok(())
        })
    }
}

/// PIDs of processes whose command line contains `needle`.
fn pids_with(needle: &str) -> Vec<i32> {
    let me = std::process::id() as i32;
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<i32>().ok()) else {
            continue;
        };
        if pid == me {
            continue;
        }
        if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
            if String::from_utf8_lossy(&c).contains(needle) {
                v.push(pid);
            }
        }
    }
    v
}

/// The panel and the headless browser of one part with the panel. Drop
/// stops both (SIGTERM, then SIGKILL after [`STOP_TIMEOUT`]), waits for
/// them and every process of the browser's, and removes its profile, on
/// every path out of the part.
struct PanelPart {
    panel: Option<Child>,
    browser: Option<Child>,
    /// The browser's profile (`--user-data-dir`, also its XDG dirs, so
    /// that every process it starts names it on its command line).
    profile: Option<PathBuf>,
}

impl PanelPart {
    /// Starts `amb panel` on `instance` and `browser` on its page; returns
    /// once the panel reports a browser connected.
    fn start(amb: &Path, instance: &str, browser: &str) -> Result<(Self, SocketAddr)> {
        let mut part = PanelPart {
            panel: None,
            browser: None,
            profile: None,
        };
        let mut panel = term_with_parent(&mut Command::new(amb))
            .args(["panel", "--instance", instance, "--listen", "127.0.0.1:0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| LaunchError::io("starting amb panel", e))?;
        let stderr = panel.stderr.take();
        part.panel = Some(panel);
        let stderr = stderr.ok_or_else(|| LaunchError::Peer("amb panel: no stderr".into()))?;
        // The panel's stderr, read to its end (so it never blocks on a full
        // pipe); the address goes back once it is printed, or what it said
        // if it ends without one.
        let (tx, rx) = std::sync::mpsc::channel::<std::result::Result<SocketAddr, String>>();
        std::thread::spawn(move || {
            let mut seen = String::new();
            let mut tx = Some(tx);
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                let Some(t) = &tx else { continue };
                let addr = line
                    .split_once("serving http://")
                    .and_then(|(_, r)| r.split('/').next())
                    .and_then(|a| a.parse::<SocketAddr>().ok());
                match addr {
                    Some(a) => {
                        let _ = t.send(Ok(a));
                        tx = None;
                    }
                    None if seen.len() < 4000 => {
                        seen.push_str(&line);
                        seen.push('\n');
                    }
                    None => {}
                }
            }
            if let Some(t) = tx {
                let _ = t.send(Err(seen));
            }
        });
        let addr = match rx.recv_timeout(CONNECT_TIMEOUT) {
            Ok(Ok(a)) => a,
            Ok(Err(text)) => {
                return Err(LaunchError::Peer(format!(
                    "amb panel --instance {instance} ended before serving: {}",
                    text.trim()
                )))
            }
            Err(_) => {
                return Err(LaunchError::Peer(format!(
                    "amb panel --instance {instance} printed no address within {} s",
                    CONNECT_TIMEOUT.as_secs()
                )))
            }
        };
        let profile = std::env::temp_dir().join(format!("amb-{instance}-browser"));
        let _ = std::fs::remove_dir_all(&profile);
        std::fs::create_dir(&profile).map_err(|e| {
            LaunchError::io(
                format!("creating the browser profile {}", profile.display()),
                e,
            )
        })?;
        part.profile = Some(profile.clone());
        let url = format!("http://{addr}/");
        {
            use std::os::unix::process::CommandExt;
            let b = term_with_parent(&mut Command::new(browser))
                .args(["--headless=new", "--no-sandbox", "--disable-gpu"])
                .arg(format!("--user-data-dir={}", profile.display()))
                .args(["--window-size=1280,800", &url])
                .env("XDG_CONFIG_HOME", &profile)
                .env("XDG_CACHE_HOME", &profile)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .process_group(0)
                .spawn()
                .map_err(|e| {
                    LaunchError::io(format!("starting the browser {browser:?} (--browser)"), e)
                })?;
            part.browser = Some(b);
        }
        let end = Instant::now() + CONNECT_TIMEOUT;
        loop {
            let last = match panel_clients(addr) {
                Ok(n) if n >= 1 => break,
                Ok(n) => format!("clients {n}"),
                Err(e) => e.to_string(),
            };
            if let Some(Ok(Some(st))) = part.browser.as_mut().map(|b| b.try_wait()) {
                return Err(LaunchError::Peer(format!(
                    "the browser {browser:?} exited ({st}) before connecting to the panel at {url}"
                )));
            }
            if let Some(Ok(Some(st))) = part.panel.as_mut().map(|p| p.try_wait()) {
                return Err(LaunchError::Peer(format!(
                    "amb panel --instance {instance} exited ({st}) before a browser connected"
                )));
            }
            if Instant::now() >= end {
                return Err(LaunchError::Peer(format!(
                    "the browser {browser:?} did not connect to the panel at {url} within {} s (GET /api/state: {last})",
                    CONNECT_TIMEOUT.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok((part, addr))
    }
}

impl Drop for PanelPart {
    fn drop(&mut self) {
        if let Some(b) = &self.browser {
            kill(-(b.id() as i32), libc::SIGTERM);
        }
        if let Some(p) = &self.panel {
            kill(p.id() as i32, libc::SIGTERM);
        }
        if let Some(mut b) = self.browser.take() {
            let pgid = -(b.id() as i32);
            wait_or_kill(&mut b, STOP_TIMEOUT);
            // The rest of its process group (renderers, zygotes).
            let end = Instant::now() + STOP_TIMEOUT;
            while kill(pgid, 0) && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(20));
            }
            kill(pgid, libc::SIGKILL);
        }
        if let Some(mut p) = self.panel.take() {
            wait_or_kill(&mut p, STOP_TIMEOUT);
        }
        if let Some(dir) = self.profile.take() {
            // Helpers that left the group (crash handlers) end with the
            // browser; they name the profile on their command line.
            let needle = dir.display().to_string();
            let end = Instant::now() + STOP_TIMEOUT;
            while !pids_with(&needle).is_empty() && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(50));
            }
            for pid in pids_with(&needle) {
                kill(pid, libc::SIGKILL);
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

/// Median of `v` (mean of the middle two of an even count; 0 if empty).
fn median(v: &[u64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    match s.len() {
        0 => 0.0,
        n if n % 2 == 1 => s[n / 2] as f64,
        n => (s[n / 2 - 1] + s[n / 2]) as f64 / 2.0,
    }
}

/// `[min, max]` of `v` (`[0, 0]` if empty).
fn spread(v: &[u64]) -> [u64; 2] {
    [
        v.iter().copied().min().unwrap_or(0),
        v.iter().copied().max().unwrap_or(0),
    ]
}

/// The report's `panel` object from each part's wake-up p99, late
/// commands and (parts with the panel) browsers connected.
fn panel_report(browser: &str, without: (&[u64], &[u64]), with: (&[u64], &[u64], &[u64])) -> Value {
    let mut v = side_by_side(without, (with.0, with.1));
    v["browser"] = json!(browser);
    v["with"]["clients"] = json!(with.2);
    v
}

/// Per-part wake-up p99 and late commands without and with an attachment,
/// and whether the median with stays within the spread without.
fn side_by_side(without: (&[u64], &[u64]), with: (&[u64], &[u64])) -> Value {
    let sp = spread(without.0);
    let sl = spread(without.1);
    let mp = median(with.0);
    let ml = median(with.1);
    json!({
        "without": {"wakeup_p99_us": without.0, "late_commands": without.1},
        "with": {"wakeup_p99_us": with.0, "late_commands": with.1},
        "spread_without_p99_us": sp,
        "spread_without_late": sl,
        "median_with_p99_us": mp,
        "median_with_late": ml,
        "p99_within_spread": mp <= sp[1] as f64,
        "late_within_spread": ml <= sl[1] as f64,
    })
}

/// A UDP port on 127.0.0.1 free now, for a part's XCP slave.
fn free_udp_port() -> Result<u16> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| LaunchError::io("finding a free UDP port for XCP", e))
}

/// The master of a part with XCP: connects to the part's slave as soon as
/// it answers, runs one DAQ list of every measurement at the loop tick
/// until `done`, and returns the samples received (0 if it never
/// connected).
fn xcp_daq_master(port: u16, done: &std::sync::atomic::AtomicBool) -> amb_xcp::master::DaqCount {
    use std::sync::atomic::Ordering;
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let mut entries = Vec::new();
    let (base, size) = (amb_hil::xcp::MEAS_BASE, amb_hil::xcp::RECORD_BYTES as u32);
    let mut at = 0;
    while at < size {
        let n = (size - at).min(248);
        entries.push((base + at, n as u8));
        at += n;
    }
    while !done.load(Ordering::Acquire) {
        if let Ok(mut m) = amb_xcp::master::UdpMaster::connect(addr, Duration::from_millis(200)) {
            if m.start_daq(amb_hil::xcp::EVENT_TICK, &entries).is_ok() {
                let c = m.receive_until(&|| done.load(Ordering::Acquire));
                return c.unwrap_or_default();
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Default::default()
}

/// Runs the plan; returns the JSON report and the merged plant wake-up and
/// baseline histograms (for the plot).
fn run_plan(p: &JitterPlan) -> Result<(Value, Bins, Option<Bins>)> {
    if !(p.rounds >= 1 && p.rounds <= 100) {
        crate::refuse!("--rounds {} is out of range (allowed 1 ..= 100)", p.rounds);
    }
    check_panel_rounds(p.panel.is_some(), p.rounds)?;
    check_alternating(
        p.xcp_daq.then_some(("--xcp-daq", "an XCP DAQ list")),
        p.rounds,
    )?;
    let part_s = p.duration_s / p.rounds as f64;
    let interval_us = (1e6 / p.rate_hz).round() as u64;
    let max_us = 10_000;
    let names = ["wakeup", "period_jitter", "compute", "loop_latency"];
    let mut merged: Vec<Bins> = vec![Bins::default(); names.len()];
    let mut base = Bins::default();
    let (mut late, mut overruns, mut steps) = (0u64, 0u64, 0u64);
    let mut levitated = true;
    let mut rt = Value::Null;
    // Per part, without and with the panel: wake-up p99, late commands,
    // browsers connected.
    let (mut p99_off, mut late_off) = (Vec::new(), Vec::new());
    let (mut p99_on, mut late_on, mut clients_on) = (Vec::new(), Vec::new(), Vec::new());
    // Parts with XCP: DAQ samples received, records the loop left.
    let (mut daq_on, mut sent_on, mut records_on) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..p.rounds {
        let instance = part_instance(std::process::id(), r);
        // Odd parts have the panel; it and the browser stop when `attached`
        // drops, whatever the way out of this iteration.
        let attached = match &p.panel {
            Some(browser) if r % 2 == 1 => Some(PanelPart::start(&p.amb, &instance, browser)?),
            _ => None,
        };
        let xcp_port = (p.xcp_daq && r % 2 == 1).then(free_udp_port).transpose()?;
        let mut hil = Command::new(&p.amb);
        term_with_parent(&mut hil)
            .arg("hil")
            .args(with_instance(&p.hil_args, &instance))
            .args([
                "--mode",
                "realtime",
                "--duration",
                &part_s.to_string(),
                "--json",
            ]);
        if let Some(port) = xcp_port {
            hil.args(["--xcp", &format!("udp:127.0.0.1:{port}")]);
        }
        let xcp_done = std::sync::atomic::AtomicBool::new(false);
        let mut daq = None;
        let (out, clients) = std::thread::scope(|s| {
            let master = xcp_port.map(|port| {
                let done = &xcp_done;
                s.spawn(move || xcp_daq_master(port, done))
            });
            // Asks the panel how many browsers it serves half-way through
            // the part (or at its end if it ends sooner).
            let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
            let poll = attached.as_ref().map(|(_, addr)| {
                let addr = *addr;
                s.spawn(move || {
                    let _ = done_rx.recv_timeout(Duration::from_secs_f64(part_s / 2.0));
                    panel_clients(addr).unwrap_or(0)
                })
            });
            let out = hil.output();
            drop(done_tx);
            xcp_done.store(true, std::sync::atomic::Ordering::Release);
            daq = master.map(|h| h.join().unwrap_or_default());
            (out, poll.map(|h| h.join().unwrap_or(0)))
        });
        let out = out.map_err(|e| LaunchError::io("starting amb hil", e))?;
        // Exit 1: the part ran, but the machine's load dropped the rotor;
        // its timing is still what this measures (`levitated` says it).
        let dropped = out.status.code() == Some(ExitKind::CriteriaFailed.code().into());
        if !out.status.success() && !dropped {
            return Err(LaunchError::Peer(format!(
                "part {r}: amb hil failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            )));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text
            .lines()
            .rev()
            .find(|l| l.starts_with('{'))
            .unwrap_or("");
        let v: Value = serde_json::from_str(line).map_err(|_| {
            LaunchError::Peer(format!("part {r}: amb hil printed no JSON: {text:?}"))
        })?;
        for (k, n) in names.iter().enumerate() {
            merged[k].add_json(&v["plant"]["histograms_us"][n]);
        }
        let part_late = v["late_commands"].as_u64().unwrap_or(0);
        late += part_late;
        // A comparison run (--panel or --xcp-daq): this part's figures go
        // to the side it ran on.
        if p.panel.is_some() || p.xcp_daq {
            let mut w = Bins::default();
            w.add_json(&v["plant"]["histograms_us"]["wakeup"]);
            let part_p99 = w.quantile(0.99);
            let (p99s, lates) = if clients.is_some() || daq.is_some() {
                (&mut p99_on, &mut late_on)
            } else {
                (&mut p99_off, &mut late_off)
            };
            p99s.push(part_p99);
            lates.push(part_late);
        }
        if let Some(c) = clients {
            clients_on.push(c);
        }
        if let Some(c) = daq {
            daq_on.push(c.samples);
            let x = &v["ctrl"]["live"]["xcp"];
            sent_on.push(x["daq_samples"].as_u64().unwrap_or(0));
            records_on.push(x["records"].as_u64().unwrap_or(0));
        }
        drop(attached);
        overruns += v["overruns"].as_u64().unwrap_or(0);
        steps += v["steps"].as_u64().unwrap_or(0);
        levitated &= v["levitated"] == true;
        rt = v["plant"]["rt"].clone();
        if p.cyclictest {
            let loops = (part_s * p.rate_hz).round().max(1.0) as u64;
            let mut c = Command::new("cyclictest");
            c.args(["-m", "-q"])
                .args(["-p", &p.priority.max(1).to_string()])
                .args(["-i", &interval_us.to_string()])
                .args(["-l", &loops.to_string()])
                .args(["-h", &max_us.to_string()]);
            if let Some(cpu) = p.cpu {
                c.args(["-a", &cpu.to_string()]);
            }
            let out = c.output().map_err(|e| {
                LaunchError::io(
                    "starting cyclictest (package rt-tests; hil/install-deps installs it)",
                    e,
                )
            })?;
            if !out.status.success() {
                return Err(LaunchError::Peer(format!(
                    "cyclictest failed ({}): {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr)
                )));
            }
            let b = parse_cyclictest(&String::from_utf8_lossy(&out.stdout), max_us)?;
            for (us, n) in b.0 {
                *base.0.entry(us).or_default() += n;
            }
        }
    }
    let mut v = json!({
        "link": p.hil_args.iter().position(|a| a == "--link").and_then(|i| p.hil_args.get(i + 1)),
        "rate_hz": p.rate_hz,
        "duration_s": p.duration_s,
        "rounds": p.rounds,
        "steps": steps,
        "late_commands": late,
        "overruns": overruns,
        "levitated": levitated,
        "rt": rt,
    });
    let keys = [
        "wakeup_latency_us",
        "period_jitter_us",
        "compute_us",
        "loop_latency_us",
    ];
    for (k, key) in keys.iter().enumerate() {
        v[*key] = merged[k].percentiles();
    }
    if let Some(browser) = &p.panel {
        v["panel"] = panel_report(
            browser,
            (&p99_off, &late_off),
            (&p99_on, &late_on, &clients_on),
        );
    }
    if p.xcp_daq {
        let mut x = side_by_side((&p99_off, &late_off), (&p99_on, &late_on));
        x["with"]["daq_samples_received"] = json!(daq_on);
        x["with"]["daq_samples_sent"] = json!(sent_on);
        x["with"]["records"] = json!(records_on);
        v["xcp"] = x;
    }
    let baseline = if p.cyclictest {
        let bp = base.percentiles();
        let ratio = merged[0].quantile(0.99) as f64 / (base.quantile(0.99).max(1) as f64);
        v["baseline"] = json!({
            "tool": "cyclictest",
            "command": format!(
                "cyclictest -m -q -p {} -i {interval_us} -l <rate x part> -h {max_us}{}",
                p.priority.max(1),
                p.cpu.map(|c| format!(" -a {c}")).unwrap_or_default()
            ),
            "wakeup_latency_us": bp,
        });
        v["wakeup_p99_ratio"] = json!(ratio);
        Some(base)
    } else {
        None
    };
    Ok((v, merged.swap_remove(0), baseline))
}

/// The latency plot: counts per 1 us bin on a logarithmic axis, the plant's
/// wake-up latency and (if measured) cyclictest's, as the usual latency
/// plots draw them.
pub fn plot(path: &Path, plant: &Bins, baseline: Option<&Bins>, title: &str) -> Result<()> {
    use amb_plot::{write_png, Figure, Line, Panel};
    // Every 1 us bin up to the largest, empty ones as 0 (not drawn on the
    // log axis), so a sparse tail is not drawn as one wide bar.
    let line = |name: &str, b: &Bins| {
        let top = b.0.keys().last().copied().unwrap_or(1);
        Line::new(
            name,
            (0..top).map(|u| u as f64).collect(),
            (1..=top)
                .map(|u| b.0.get(&u).copied().unwrap_or(0) as f64)
                .collect(),
        )
    };
    let mut p = Panel::new("wake-up latency", "latency (us)", "count (log)");
    p.log_y = true;
    p.steps = true;
    p.lines.push(line("plant loop", plant));
    if let Some(b) = baseline {
        p.lines.push(line("cyclictest", b));
    }
    write_png(path, &Figure::new(title, vec![p])).map_err(|e| {
        LaunchError::io(
            format!("writing {}", path.display()),
            std::io::Error::other(e.to_string()),
        )
    })
}

/// The baseline measured alongside the plant.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Baseline {
    /// cyclictest (rt-tests) at the plant's interval, priority and CPU.
    Cyclictest,
}

/// What `amb jitter` measures.
#[derive(Args, Clone, Debug)]
pub struct JitterSpec {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Total plant time, s (split over the rounds).
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Plant runs, alternating with the baseline's.
    #[arg(long, default_value_t = 4)]
    pub rounds: u32,
    /// Measure the kernel's wake-up latency too, alternating with the plant.
    #[arg(long, value_enum)]
    pub baseline: Option<Baseline>,
    /// Write the latency histogram (log counts) as PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Alternate parts without and with the live panel attached (`amb
    /// panel` on the part's instance, one headless browser on its page);
    /// report each side's per-part wake-up p99 and late commands. Needs an
    /// even --rounds.
    #[arg(long)]
    pub panel: bool,
    /// The browser of --panel (Chromium-like: started with `--headless=new
    /// --no-sandbox --disable-gpu --user-data-dir=DIR`).
    #[arg(long, value_name = "PROGRAM", default_value = "chromium")]
    pub browser: String,
    /// Alternate parts without and with an XCP master running a DAQ list
    /// of every measurement at the loop tick (the controller serving XCP on
    /// a free UDP port); report each side's per-part wake-up p99 and late
    /// commands, and the DAQ samples received. Needs an even --rounds.
    #[arg(long = "xcp-daq")]
    pub xcp_daq: bool,
}

/// Runs the jitter test: `rounds` real-time runs of `amb hil` (the `amb`
/// executable given), alternating with the baseline; the JSON report.
pub fn run(spec: &JitterSpec, amb: &Path) -> Result<Value> {
    let a = spec;
    check_panel_rounds(a.panel, a.rounds)?;
    check_alternating(
        a.xcp_daq.then_some(("--xcp-daq", "an XCP DAQ list")),
        a.rounds,
    )?;
    if a.xcp_daq && (a.panel || a.common.xcp.is_some()) {
        crate::refuse!("--xcp-daq takes neither --panel (one comparison per run) nor --xcp (each part with XCP gets its own port)");
    }
    if !(a.duration.is_finite() && a.duration > 0.0) {
        crate::refuse!("--duration {} is out of range (allowed > 0 s)", a.duration);
    }
    let rig = setup::load_rig(&a.common)?;
    setup::load_ctrl(&a.common, &rig)?;
    setup::build_plant(&a.common, &rig)?;
    if !(1..=100).contains(&a.rounds) {
        crate::refuse!("--rounds {} is out of range (allowed 1 ..= 100)", a.rounds);
    }
    crate::can::check_bus_load(&a.common, Mode::Realtime, rig.exchange_rate_hz)?;
    if a.common.link == LinkKind::Can {
        crate::can::layout(&a.common)?;
    }
    let (pcpu, _) = setup::pair_cpus(&a.common);
    // `amb hil` sets the mode of the children itself; each part gets its
    // own instance (`jitter-<pid>-<round>`, set in `run_plan`).
    let mut hil_args = pair::child_args(&a.common, None, "default");
    if let Some(c) = a.common.cpu {
        hil_args.extend(["--cpu".into(), c.to_string()]);
    }
    hil_args.extend(["--busy-tail-us".into(), a.common.busy_tail_us.to_string()]);
    let plan = JitterPlan {
        amb: amb.to_path_buf(),
        hil_args,
        rate_hz: rig.exchange_rate_hz,
        duration_s: a.duration,
        rounds: a.rounds,
        cyclictest: a.baseline == Some(Baseline::Cyclictest),
        priority: a.common.rt_priority,
        cpu: pcpu,
        panel: a.panel.then(|| a.browser.clone()),
        xcp_daq: a.xcp_daq,
    };
    let (mut v, plant, base) = run_plan(&plan)?;
    if let Some(p) = &a.plot {
        plot(
            p,
            &plant,
            base.as_ref(),
            &format!(
                "{} at {} Hz, {} s",
                a.common.link.as_str(),
                rig.exchange_rate_hz,
                a.duration
            ),
        )?;
        v["plot"] = json!(p);
    }
    v["cpu"] = json!(pcpu);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_merged_bins() {
        let mut b = Bins::from_json(&json!([[1, 50], [2, 40], [10, 9], [100, 1]]));
        assert_eq!(b.count(), 100);
        assert_eq!(b.quantile(0.5), 1);
        assert_eq!(b.quantile(0.9), 2);
        assert_eq!(b.quantile(0.99), 10);
        assert_eq!(b.quantile(0.999), 100);
        b.add_json(&json!([[1, 100]]));
        assert_eq!(b.count(), 200);
        assert_eq!(b.quantile(0.5), 1);
        assert_eq!(b.percentiles()["max"], 100);
    }

    #[test]
    fn cyclictest_histogram_is_read_with_overflows() {
        let out = "# /dev/cpu_dma_latency set to 0us\n000000 000000\n000001 000005\n000002 000003\n000003 000000\n# Total: 000000010\n# Min Latencies: 00001\n# Avg Latencies: 00001\n# Max Latencies: 04000\n# Histogram Overflows: 00002\n# Histogram Overflow at cycle number:\n# Thread 0: 00004 00007\n";
        let b = parse_cyclictest(out, 3).unwrap();
        assert_eq!(b.count(), 10);
        assert_eq!(b.0.get(&2), Some(&5));
        assert_eq!(b.0.get(&3), Some(&3));
        assert_eq!(b.0.get(&4), Some(&2), "overflows above the range");
        assert!(parse_cyclictest("nothing", 3).is_err());
    }

    /// `amb jitter` with `args` parsed as the command line does.
    fn spec(args: &[&str]) -> JitterSpec {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            spec: JitterSpec,
        }
        let argv = std::iter::once("amb-jitter").chain(args.iter().copied());
        Cli::try_parse_from(argv).unwrap().spec
    }

    #[test]
    fn panel_needs_an_even_number_of_rounds() {
        let amb = Path::new("/nonexistent/amb");
        for rounds in ["1", "3", "7", "0"] {
            let e = run(&spec(&["--panel", "--rounds", rounds]), amb).unwrap_err();
            assert!(matches!(e, LaunchError::Refused(_)), "{e:?}");
            assert_eq!(e.kind().code(), 2);
            let msg = e.to_string();
            assert!(
                msg.contains(&format!("--rounds {rounds}"))
                    && msg.contains("--panel")
                    && msg.contains("allowed: an even number"),
                "{msg}"
            );
        }
        check_panel_rounds(true, 2).unwrap();
        check_panel_rounds(true, 6).unwrap();
        check_panel_rounds(false, 3).unwrap();
        let s = spec(&["--panel"]);
        assert_eq!((s.rounds, s.browser.as_str()), (4, "chromium"));
    }

    #[test]
    fn each_part_gets_its_own_instance() {
        let args: Vec<String> = [
            "--link",
            "iceoryx2",
            "--instance",
            "default",
            "--rt-priority",
            "80",
        ]
        .map(String::from)
        .to_vec();
        let v = with_instance(&args, &part_instance(42, 3));
        assert_eq!(v[3], "jitter-42-3");
        assert_eq!(v.len(), args.len());
        assert_eq!(v.iter().filter(|a| *a == "--instance").count(), 1);
        crate::claim::check_instance(&part_instance(u32::MAX, 99)).unwrap();
    }

    #[test]
    fn panel_report_compares_the_median_with_to_the_spread_without() {
        let v = panel_report(
            "chromium",
            (&[12, 20, 15], &[0, 3, 1]),
            (&[14, 30, 16], &[4, 5, 0], &[1, 1, 1]),
        );
        assert_eq!(v["spread_without_p99_us"], json!([12, 20]));
        assert_eq!(v["spread_without_late"], json!([0, 3]));
        assert_eq!(v["median_with_p99_us"], 16.0);
        assert_eq!(v["median_with_late"], 4.0);
        assert_eq!(v["p99_within_spread"], true);
        assert_eq!(v["late_within_spread"], false);
        assert_eq!(v["with"]["clients"], json!([1, 1, 1]));
        assert_eq!(v["without"]["wakeup_p99_us"], json!([12, 20, 15]));
        assert_eq!(median(&[4, 1, 3, 2]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }

    #[test]
    fn chunked_bodies_are_joined() {
        assert_eq!(dechunk("4\r\n{\"a\"\r\n3\r\n:1}\r\n0\r\n\r\n"), "{\"a\":1}");
    }
}
