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
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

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
}

/// Runs the plan; returns the JSON report and the merged plant wake-up and
/// baseline histograms (for the plot).
fn run_plan(p: &JitterPlan) -> Result<(Value, Bins, Option<Bins>)> {
    if !(p.rounds >= 1 && p.rounds <= 100) {
        crate::refuse!("--rounds {} is out of range (allowed 1 ..= 100)", p.rounds);
    }
    let part_s = p.duration_s / p.rounds as f64;
    let interval_us = (1e6 / p.rate_hz).round() as u64;
    let max_us = 10_000;
    let names = ["wakeup", "period_jitter", "compute", "loop_latency"];
    let mut merged: Vec<Bins> = vec![Bins::default(); names.len()];
    let mut base = Bins::default();
    let (mut late, mut overruns, mut steps) = (0u64, 0u64, 0u64);
    let mut levitated = true;
    let mut rt = Value::Null;
    for r in 0..p.rounds {
        let out = Command::new(&p.amb)
            .arg("hil")
            .args(&p.hil_args)
            .args([
                "--mode",
                "realtime",
                "--duration",
                &part_s.to_string(),
                "--json",
            ])
            .output()
            .map_err(|e| LaunchError::io("starting amb hil", e))?;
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
        late += v["late_commands"].as_u64().unwrap_or(0);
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
}

/// Runs the jitter test: `rounds` real-time runs of `amb hil` (the `amb`
/// executable given), alternating with the baseline; the JSON report.
pub fn run(spec: &JitterSpec, amb: &Path) -> Result<Value> {
    let a = spec;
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
    // `amb hil` sets the mode of the children itself.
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
}
