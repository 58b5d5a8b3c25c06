//! Sweep throughput: Lorenz sweep points per second on 1 thread and on
//! every thread, in the same run, and their ratio.
//!
//! `cargo bench -p amb-dynamics --bench sweep` runs the two criterion cases
//! (`lorenz_sweep/threads_1`, `lorenz_sweep/threads_all`, throughput in
//! points) and then prints `points/s 1 thread`, `points/s N threads` and the
//! ratio, from alternating batches measured in this same run (absolute
//! numbers on a shared machine mean little; the ratio does).
//!
//! A rig sweep case goes beside `lorenz_point` (same `run_sweep`, a rig
//! flow in place of `Lorenz`).
#[path = "../tests/lorenz/mod.rs"]
mod lorenz;

use std::hint::black_box;
use std::time::Instant;

use amb_dynamics::sweep::resolve_threads;
use amb_dynamics::{run_sweep, SweepPoint, SweepSpec};
use criterion::{Criterion, Throughput};

const STEPS: usize = 16;

fn spec() -> SweepSpec {
    SweepSpec {
        param: "rho".into(),
        from: 24.0,
        to: 30.0,
        steps: STEPS,
    }
}

fn lorenz_point(i: usize, v: f64) -> Result<SweepPoint, String> {
    lorenz::point(i, v, [100, 100, 2000])
}

fn sweep(threads: usize) -> Vec<SweepPoint> {
    run_sweep(&spec(), None, threads, false, lorenz_point).expect("lorenz sweep")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let all = resolve_threads(0);
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    {
        let mut g = c.benchmark_group("lorenz_sweep");
        g.throughput(Throughput::Elements(STEPS as u64));
        g.bench_function("threads_1", |b| b.iter(|| black_box(sweep(1))));
        g.bench_function("threads_all", |b| b.iter(|| black_box(sweep(all))));
        g.finish();
    }
    c.final_summary();

    // Same-run ratio: alternate the two so drift on a shared machine hits both.
    let (mut one, mut many) = (Vec::new(), Vec::new());
    for _ in 0..7 {
        let t = Instant::now();
        black_box(sweep(1));
        one.push(STEPS as f64 / t.elapsed().as_secs_f64());
        let t = Instant::now();
        black_box(sweep(all));
        many.push(STEPS as f64 / t.elapsed().as_secs_f64());
    }
    let (p1, pn) = (median(one), median(many));
    println!("lorenz sweep ({STEPS} points, 100+100+2000 intervals each):");
    println!("  points/s 1 thread:    {p1:.1}");
    println!("  points/s {all} threads:   {pn:.1}");
    println!("  ratio all/1:          {:.2} (ideal {all})", pn / p1);
    // Other work on the machine takes cores from the parallel case: say how
    // much there was.
    if let Ok(l) = std::fs::read_to_string("/proc/loadavg") {
        println!(
            "  load average (1/5/15 min, incl. this bench): {}",
            l.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
        );
    }
}
