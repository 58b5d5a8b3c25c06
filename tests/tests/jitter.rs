//! `amb jitter` against the baseline measured in the same invocation
//! (cyclictest at the plant's interval, priority and CPU, alternating with
//! the plant in short parts). The test checks what the tool guarantees:
//! every tick measured, every histogram consistent, the ratio computed
//! from the two p99s, the RT setup applied (SCHED_FIFO, locked memory),
//! the plot written. It bounds no latency by default: these machines are
//! shared and noisy, and a 2 s run's p99 ratio moves with the VM's stalls
//! (1.3 to 5.8 seen here, more under a full test run), so a bound would
//! test the machine, not the code. On RT hardware set
//! `AMB_JITTER_MAX_RATIO` (e.g. 1.1) to bound the p99 ratio and the
//! median (at 2.5x cyclictest's); the figures themselves live in
//! docs/timing.md and the benchmarks.
use amb_integration_tests::{amb_json, serial};

/// 2 s of the loop in 8 parts alternating with cyclictest, with a plot.
fn measure(plot: &str) -> serde_json::Value {
    amb_json(&[
        "jitter",
        "--link",
        "iceoryx2",
        "--rate",
        "10000",
        "--duration",
        "2",
        "--rounds",
        "8",
        "--baseline",
        "cyclictest",
        "--plot",
        plot,
        "--json",
    ])
}

#[test]
fn jitter_reports_every_histogram_and_the_ratio_to_cyclictest() {
    let _serial = serial();
    let plot = std::env::temp_dir().join(format!("amb-jitter-{}.png", std::process::id()));
    let plot_s = plot.display().to_string();
    let limit: Option<f64> = std::env::var("AMB_JITTER_MAX_RATIO")
        .ok()
        .and_then(|s| s.parse().ok());
    let v = measure(&plot_s);
    for h in [
        "wakeup_latency_us",
        "period_jitter_us",
        "compute_us",
        "loop_latency_us",
    ] {
        let p = |k: &str| v[h][k].as_f64().unwrap_or(-1.0);
        assert!(p("p50") >= 0.0 && p("p50") <= p("p99"), "{h}: {v}");
        assert!(p("p99") <= p("p999") && p("p999") <= p("max"), "{h}: {v}");
    }
    // Every tick was measured: 2 s at 10 kHz, less the first tick of each
    // part for the period jitter.
    assert_eq!(v["steps"], 20_000, "{v}");
    assert_eq!(v["wakeup_latency_us"]["count"], 20_000, "{v}");
    assert_eq!(v["baseline"]["wakeup_latency_us"]["count"], 20_000, "{v}");
    let ratio = v["wakeup_p99_ratio"].as_f64().unwrap();
    let plant = v["wakeup_latency_us"]["p99"].as_f64().unwrap();
    let base = v["baseline"]["wakeup_latency_us"]["p99"].as_f64().unwrap();
    assert!((ratio - plant / base.max(1.0)).abs() < 1e-9, "{v}");
    // The plant ran with the real-time setup it was asked for.
    let rt = v["rt"].as_str().unwrap_or("");
    assert!(
        rt.starts_with("applied") && rt.contains("SCHED_FIFO") && rt.contains("mlockall"),
        "{v}"
    );
    eprintln!("plant wake-up p99 {plant} us, cyclictest p99 {base} us, ratio {ratio:.2}");
    if let Some(limit) = limit {
        let p50 = v["wakeup_latency_us"]["p50"].as_f64().unwrap();
        let base50 = v["baseline"]["wakeup_latency_us"]["p50"].as_f64().unwrap();
        assert!(
            p50 <= 2.5 * base50.max(1.0),
            "median {p50} us vs cyclictest {base50} us: {v}"
        );
        assert!(
            ratio <= limit,
            "plant p99 {plant} us is {ratio:.2}x cyclictest's {base} us (limit {limit}): {v}"
        );
    }
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let _ = std::fs::remove_file(&plot);
}

/// PIDs of live processes whose command line contains `needle` (this
/// test's own excluded).
fn processes_with(needle: &str) -> Vec<String> {
    let me = std::process::id().to_string();
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name == me || !name.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Ok(c) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let c = String::from_utf8_lossy(&c).replace('\0', " ");
        if c.contains(needle) {
            v.push(format!("{name}: {c}"));
        }
    }
    v
}

/// `amb jitter --panel`: one part without the panel, one with `amb panel`
/// and a headless Chromium on its page. Checks the mechanics, not the
/// figures (timing is measured, docs/timing.md): a browser was connected
/// while the plant ran, each side's per-part figures are there and
/// consistent, and nothing of the run is left running.
#[test]
fn jitter_with_the_panel_attached_side_by_side() {
    let _serial = serial();
    let (pid, v) = jitter_json(&["--panel", "--rounds", "2", "--duration", "4", "--json"]);
    let p = &v["panel"];
    assert_eq!(p["browser"], "chromium", "{v}");
    let n = |side: &str, k: &str| p[side][k].as_array().map_or(0, |a| a.len());
    for (side, k) in [
        ("without", "wakeup_p99_us"),
        ("without", "late_commands"),
        ("with", "wakeup_p99_us"),
        ("with", "late_commands"),
        ("with", "clients"),
    ] {
        assert_eq!(n(side, k), 1, "one part {side} the panel ({k}): {v}");
    }
    assert!(
        p["with"]["clients"][0].as_u64().unwrap() >= 1,
        "no browser connected: {v}"
    );
    for side in ["without", "with"] {
        assert!(
            p[side]["wakeup_p99_us"][0].as_u64().unwrap() > 0,
            "{side}: {v}"
        );
        assert!(p[side]["late_commands"][0].is_u64(), "{side}: {v}");
    }
    // One part each side: the spread and the median are that part's.
    let without = p["without"]["wakeup_p99_us"][0].as_u64().unwrap();
    assert_eq!(
        p["spread_without_p99_us"],
        serde_json::json!([without, without]),
        "{v}"
    );
    assert_eq!(
        p["median_with_p99_us"].as_f64().unwrap(),
        p["with"]["wakeup_p99_us"][0].as_f64().unwrap(),
        "{v}"
    );
    assert_eq!(
        p["p99_within_spread"].as_bool().unwrap(),
        p["median_with_p99_us"].as_f64().unwrap() <= without as f64,
        "{v}"
    );
    assert!(p["late_within_spread"].is_boolean(), "{v}");
    // The merged figures cover both parts: 4 s at the rig's rate.
    let steps = v["steps"].as_u64().unwrap();
    assert!(steps > 0 && v["wakeup_latency_us"]["count"] == steps, "{v}");
    // Nothing of the run is left: no panel, browser or plant of a part
    // (the browser's processes name the part's instance in their profile).
    let left = processes_with(&format!("jitter-{pid}-"));
    assert!(left.is_empty(), "left running: {left:#?}");
    let profile = std::env::temp_dir().join(format!("amb-jitter-{pid}-1-browser"));
    assert!(!profile.exists(), "{} not removed", profile.display());
    eprintln!(
        "panel: without p99 {} us late {}, with p99 {} us late {} clients {}",
        p["without"]["wakeup_p99_us"],
        p["without"]["late_commands"],
        p["with"]["wakeup_p99_us"],
        p["with"]["late_commands"],
        p["with"]["clients"]
    );
}

/// `--panel` with an odd `--rounds` is refused before anything starts.
#[test]
fn jitter_panel_with_odd_rounds_is_refused() {
    let (out, stderr) = amb_integration_tests::run(
        "amb",
        &[
            "jitter",
            "--panel",
            "--rounds",
            "3",
            "--duration",
            "1",
            "--json",
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--rounds 3") && stderr.contains("--panel") && stderr.contains("even"),
        "{stderr}"
    );
}

/// `amb jitter --xcp-daq`: one part without XCP, one with the controller
/// serving XCP and a master running a DAQ list of every measurement at the
/// loop tick. Checks the mechanics, not the figures (docs/timing.md): the
/// DAQ samples sent reached the master, nearly one per record the loop
/// left, and nothing of the run is left running.
#[test]
fn jitter_with_an_xcp_daq_list_side_by_side() {
    let _serial = serial();
    let (pid, v) = jitter_json(&["--xcp-daq", "--rounds", "2", "--duration", "4", "--json"]);
    let x = &v["xcp"];
    let one = |side: &str, k: &str| -> u64 {
        let a = x[side][k]
            .as_array()
            .unwrap_or_else(|| panic!("{side}.{k}: {v}"));
        assert_eq!(a.len(), 1, "one part {side} XCP ({k}): {v}");
        a[0].as_u64().unwrap()
    };
    assert!(one("without", "wakeup_p99_us") > 0, "{v}");
    assert!(one("with", "wakeup_p99_us") > 0, "{v}");
    let (received, sent, records) = (
        one("with", "daq_samples_received"),
        one("with", "daq_samples_sent"),
        one("with", "records"),
    );
    // 2 s at 10 kHz: the master connects within the first 0.5 s and
    // receives every sample the slave sent to it but those in flight at
    // the end.
    assert!(records >= 19_000, "{v}");
    assert!(sent >= records * 3 / 4 && sent <= records, "{v}");
    assert!(
        received <= sent && received + 100 >= sent,
        "lost on loopback: {v}"
    );
    assert_eq!(
        x["p99_within_spread"].as_bool().unwrap(),
        x["median_with_p99_us"].as_f64().unwrap() <= one("without", "wakeup_p99_us") as f64,
        "{v}"
    );
    let left = processes_with(&format!("jitter-{pid}-"));
    assert!(left.is_empty(), "left running: {left:#?}");
    eprintln!(
        "xcp: without p99 {} us late {}, with p99 {} us late {}, DAQ {received}/{sent} of {records}",
        x["without"]["wakeup_p99_us"],
        x["without"]["late_commands"],
        x["with"]["wakeup_p99_us"],
        x["with"]["late_commands"],
    );
}

/// `amb jitter ARGS`: its process id and JSON report (it must succeed).
fn jitter_json(args: &[&str]) -> (u32, serde_json::Value) {
    let child = std::process::Command::new(amb_integration_tests::bin_dir().join("amb"))
        .arg("jitter")
        .args(args)
        .current_dir(amb_integration_tests::root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn amb jitter");
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "amb jitter {args:?} failed with {}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout.lines().rev().find(|l| l.starts_with('{')).unwrap();
    (pid, serde_json::from_str(line).unwrap())
}
