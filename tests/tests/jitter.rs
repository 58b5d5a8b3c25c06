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
