//! Planner cost: median ns per one-axis time-optimal plan (general states
//! and rest-to-rest), per 6-axis synchronised plan, and a trivial baseline
//! (one `sqrt` + `cbrt` closed form) measured in the same run for a ratio.
//! Run: `cargo bench -p amb-motion --bench plan`.

use amb_motion::plan::{admissible, plan_axis, plan_sync, AxisTask, Limits, State};
use std::hint::black_box;
use std::time::Instant;

use amb_testkit::XorShift as Rng;

/// Random admissible states.
trait Random {
    fn state(&mut self, l: &Limits, target: bool, rest: bool) -> State;
}

impl Random for Rng {
    fn state(&mut self, l: &Limits, target: bool, rest: bool) -> State {
        loop {
            let s = State {
                p: 4.0 * self.next_f64() - 2.0,
                v: if rest {
                    0.0
                } else {
                    l.v_max * (2.0 * self.next_f64() - 1.0)
                },
                a: if rest {
                    0.0
                } else {
                    l.a_max * (2.0 * self.next_f64() - 1.0)
                },
            };
            if admissible(s, l, target).is_ok() {
                return s;
            }
        }
    }
}

/// Median over batches of the per-call cost, ns.
fn median_ns(mut f: impl FnMut(usize), calls_per_batch: usize, batches: usize) -> f64 {
    let mut v: Vec<f64> = (0..batches)
        .map(|b| {
            let t = Instant::now();
            for i in 0..calls_per_batch {
                f(b * calls_per_batch + i);
            }
            t.elapsed().as_nanos() as f64 / calls_per_batch as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut r = Rng(2024);
    let lim = Limits {
        v_max: 1.0,
        a_max: 2.0,
        j_max: 10.0,
    };
    let n = 4096;
    let general: Vec<(State, State)> = (0..n)
        .map(|_| (r.state(&lim, false, false), r.state(&lim, true, false)))
        .collect();
    let rest: Vec<(State, State)> = (0..n)
        .map(|_| (r.state(&lim, false, true), r.state(&lim, true, true)))
        .collect();
    // 256 six-axis tasks, from rest to rest (`rest`) or moving.
    let mut sync_tasks = |rest: bool| -> Vec<Vec<AxisTask>> {
        (0..256)
            .map(|_| {
                (0..6)
                    .map(|_| AxisTask {
                        start: r.state(&lim, false, rest),
                        target: r.state(&lim, true, rest),
                        limits: lim,
                    })
                    .collect()
            })
            .collect()
    };
    let six = sync_tasks(true);
    let six_moving = sync_tasks(false);

    let base = median_ns(
        |i| {
            let (a, b) = general[i % n];
            black_box(((b.p - a.p).abs() / lim.a_max).sqrt() + (b.v - a.v).abs().cbrt());
        },
        4096,
        101,
    );
    let one = median_ns(
        |i| {
            drop(black_box(plan_axis(
                general[i % n].0,
                general[i % n].1,
                &lim,
            )))
        },
        512,
        101,
    );
    let one_rest = median_ns(
        |i| drop(black_box(plan_axis(rest[i % n].0, rest[i % n].1, &lim))),
        512,
        101,
    );
    let sync6 = median_ns(|i| drop(black_box(plan_sync(&six[i % six.len()]))), 16, 51);
    let sync6m = median_ns(
        |i| drop(black_box(plan_sync(&six_moving[i % six.len()]))),
        16,
        51,
    );
    println!("baseline (sqrt + cbrt closed form)      : {base:10.1} ns");
    println!(
        "one-axis plan, arbitrary states         : {one:10.1} ns  ({:.0} x baseline)",
        one / base
    );
    println!(
        "one-axis plan, rest to rest             : {one_rest:10.1} ns  ({:.0} x baseline)",
        one_rest / base
    );
    println!(
        "6-axis synchronised plan, rest to rest  : {sync6:10.1} ns  ({:.0} x baseline)",
        sync6 / base
    );
    println!(
        "6-axis synchronised plan, arbitrary     : {sync6m:10.1} ns  ({:.0} x baseline)",
        sync6m / base
    );
}
