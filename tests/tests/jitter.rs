//! `amb jitter` against the baseline measured in the same invocation
//! (cyclictest at the plant's interval, priority and CPU, alternating with
//! the plant in short parts). No fixed absolute threshold: these machines
//! are shared and noisy, and a 2 s run's p99 moves with the VM's stalls
//! (ratios of 1.3 to 5.8 seen here). So by default the test bounds the
//! median wake-up latency at 2.5x cyclictest's and the p99 at 10x (gross
//! breakage: no absolute deadline, no RT priority, a busy plant); on RT
//! hardware set `AMB_JITTER_MAX_RATIO` (e.g. 1.1) to bound the p99 ratio
//! strictly.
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
    let limit: f64 = std::env::var("AMB_JITTER_MAX_RATIO")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    // The ratio is judged on a shared VM: a stall of the whole machine for
    // tens of ms during one run can put the plant's p99 far past
    // cyclictest's (which ran in other parts). A real regression fails
    // twice; a stall of the machine does not repeat on cue. So a run over
    // the limit is measured once more, and the test fails only if both are.
    let mut tries = 0;
    let v = loop {
        tries += 1;
        let v = measure(&plot_s);
        let ratio = v["wakeup_p99_ratio"].as_f64().unwrap();
        let p50 = v["wakeup_latency_us"]["p50"].as_f64().unwrap();
        let base50 = v["baseline"]["wakeup_latency_us"]["p50"].as_f64().unwrap();
        let ok = ratio <= limit && p50 <= 2.5 * base50.max(1.0);
        if ok || tries == 2 {
            break v;
        }
        eprintln!(
            "try 1 over the limit (p99 ratio {ratio:.2}, median {p50} us vs cyclictest {base50} us; plant max {} us, cyclictest max {} us): measuring again",
            v["wakeup_latency_us"]["max"], v["baseline"]["wakeup_latency_us"]["max"]
        );
    };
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
    let p50 = v["wakeup_latency_us"]["p50"].as_f64().unwrap();
    let base50 = v["baseline"]["wakeup_latency_us"]["p50"].as_f64().unwrap();
    assert!(
        p50 <= 2.5 * base50.max(1.0),
        "median {p50} us vs cyclictest {base50} us (try {tries}): {v}"
    );
    eprintln!(
        "plant wake-up p99 {plant} us, cyclictest p99 {base} us, ratio {ratio:.2} (limit {limit}, try {tries})"
    );
    assert!(
        ratio <= limit,
        "plant p99 {plant} us is {ratio:.2}x cyclictest's {base} us (try {tries}): {v}"
    );
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let _ = std::fs::remove_file(&plot);
}
