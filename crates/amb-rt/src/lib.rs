//! Real-time support for the plant and controller loops.
//!
//! - [`DeadlineClock`]: ticks on absolute deadlines of `CLOCK_MONOTONIC`
//!   (`clock_nanosleep(TIMER_ABSTIME)`), so jitter never accumulates into
//!   drift; measures each wake-up's latency past its deadline.
//! - [`RtSetup`]: `mlockall`, `SCHED_FIFO`, CPU affinity and timer slack,
//!   each applied when permitted and reported when not; the program runs
//!   either way.
//! - [`LatencyHistogram`]: an HdrHistogram sized at construction so that
//!   recording in a real-time loop never allocates.
use std::fmt;

use hdrhistogram::Histogram;

/// Nanoseconds of `CLOCK_MONOTONIC`, the clock shared by every process on the
/// machine (so a plant and a controller process can compare timestamps).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `deadline_ns`.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// What to do when a tick is processed after its successor's deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverrunPolicy {
    /// Run the missed ticks back to back until on time again (plant time
    /// stays locked to wall time on average; the default for a plant).
    CatchUp,
    /// Drop the missed deadlines and restart the grid from now.
    Skip,
}

/// A fixed-rate clock on absolute deadlines.
#[derive(Debug)]
pub struct DeadlineClock {
    period_ns: u64,
    next_ns: u64,
    policy: OverrunPolicy,
    /// Ticks that began after the following tick's deadline had passed.
    pub overruns: u64,
    /// Deadlines dropped by [`OverrunPolicy::Skip`].
    pub skipped: u64,
    busy_tail_ns: u64,
}

impl DeadlineClock {
    /// A clock with period `period_ns` (> 0) whose first deadline is
    /// `start_ns`. `busy_tail_ns` > 0 sleeps until that long before each
    /// deadline and spins the rest (lower wake-up latency, one core busy).
    pub fn new(period_ns: u64, start_ns: u64, policy: OverrunPolicy, busy_tail_ns: u64) -> Self {
        assert!(period_ns > 0, "period must be positive");
        Self {
            period_ns,
            next_ns: start_ns,
            policy,
            overruns: 0,
            skipped: 0,
            busy_tail_ns,
        }
    }

    /// Period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the next [`wait`](Self::wait) sleeps to.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// Waits for the next deadline and returns `(deadline_ns, woke_ns)`; the
    /// wake-up latency is `woke_ns - deadline_ns`.
    pub fn wait(&mut self) -> (u64, u64) {
        let deadline = self.next_ns;
        let now = monotonic_ns();
        if now < deadline {
            if self.busy_tail_ns > 0 {
                if deadline - now > self.busy_tail_ns {
                    sleep_until_ns(deadline - self.busy_tail_ns);
                }
                while monotonic_ns() < deadline {
                    std::hint::spin_loop();
                }
            } else {
                sleep_until_ns(deadline);
            }
        }
        let woke = monotonic_ns();
        self.next_ns = deadline + self.period_ns;
        if woke >= self.next_ns {
            self.overruns += 1;
            if self.policy == OverrunPolicy::Skip {
                let behind = (woke - deadline) / self.period_ns;
                self.skipped += behind;
                self.next_ns = deadline + (behind + 1) * self.period_ns;
            }
        }
        (deadline, woke)
    }
}

/// Requested real-time setup.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RtSetup {
    /// Lock all current and future pages in RAM (`mlockall`) and prefault
    /// the stack.
    pub lock_memory: bool,
    /// `SCHED_FIFO` priority 1..=99, or `None` for the normal scheduler.
    pub fifo_priority: Option<u8>,
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
    /// Timer slack in ns for the calling thread (1 for deadline loops;
    /// the kernel default is 50 000).
    pub timer_slack_ns: Option<u64>,
}

/// What [`RtSetup::apply`] achieved: one line per requested item.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RtReport {
    /// Items applied, e.g. `"SCHED_FIFO 80"`.
    pub applied: Vec<String>,
    /// Items refused, with the OS's reason.
    pub refused: Vec<String>,
}

impl fmt::Display for RtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "applied [{}]", self.applied.join(", "))?;
        if !self.refused.is_empty() {
            write!(f, "; refused [{}]", self.refused.join(", "))?;
        }
        Ok(())
    }
}

fn errno_str() -> String {
    std::io::Error::last_os_error().to_string()
}

impl RtSetup {
    /// Applies what is requested to the calling thread (and process, for
    /// memory locking). Never fails: refusals are reported.
    pub fn apply(&self) -> RtReport {
        let mut r = RtReport::default();
        if let Some(ns) = self.timer_slack_ns {
            // SAFETY: prctl with integer arguments.
            let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
            if rc == 0 {
                r.applied.push(format!("timer slack {ns} ns"));
            } else {
                r.refused
                    .push(format!("timer slack {ns} ns: {}", errno_str()));
            }
        }
        if self.lock_memory {
            // SAFETY: plain syscall.
            let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if rc == 0 {
                prefault_stack();
                r.applied.push("mlockall + stack prefault".into());
            } else {
                r.refused.push(format!("mlockall: {}", errno_str()));
            }
        }
        if let Some(cpu) = self.cpu {
            // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checked below.
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                if cpu < libc::CPU_SETSIZE as usize {
                    libc::CPU_SET(cpu, &mut set);
                    if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
                    {
                        r.applied.push(format!("cpu {cpu}"));
                    } else {
                        r.refused.push(format!("cpu {cpu}: {}", errno_str()));
                    }
                } else {
                    r.refused.push(format!("cpu {cpu}: beyond CPU_SETSIZE"));
                }
            }
        }
        if let Some(p) = self.fifo_priority {
            let param = libc::sched_param {
                sched_priority: p as libc::c_int,
            };
            // SAFETY: valid sched_param.
            let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if rc == 0 {
                r.applied.push(format!("SCHED_FIFO {p}"));
            } else {
                r.refused.push(format!("SCHED_FIFO {p}: {}", errno_str()));
            }
        }
        r
    }
}

#[inline(never)]
fn prefault_stack() {
    // Touch 256 KiB of stack so later deep calls do not page-fault.
    let mut buf = [0u8; 256 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: in-bounds volatile write to keep the optimiser from removing it.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

/// CPUs for a real-time plant/controller pair: the plant on the last CPU,
/// the controller on the one before; `(None, None)` on a single CPU. Two
/// SCHED_FIFO loops of equal priority on one CPU wait for each other
/// (measured on a 2-vCPU VM: 30-40 % late commands unpinned, under 1 %
/// pinned).
pub fn pair_cpus() -> (Option<usize>, Option<usize>) {
    let n = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    if n >= 2 {
        (Some(n - 1), Some(n - 2))
    } else {
        (None, None)
    }
}

/// Percentiles of a latency distribution, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Percentiles {
    /// Median, us.
    pub p50: f64,
    /// 99th percentile, us.
    pub p99: f64,
    /// 99.9th percentile, us.
    pub p999: f64,
    /// Maximum, us.
    pub max: f64,
    /// Number of values recorded.
    pub count: u64,
}

/// Latency histogram in nanoseconds, 1 ns .. 10 s at 3 significant digits,
/// allocated once; recording never allocates. Values outside the range are
/// clamped to it (and counted in `clamped`).
pub struct LatencyHistogram {
    h: Histogram<u64>,
    /// Values clamped into range.
    pub clamped: u64,
}

impl fmt::Debug for LatencyHistogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "LatencyHistogram {:?}", self.percentiles_us())
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    const MAX_NS: u64 = 10_000_000_000;

    /// Allocates the histogram.
    pub fn new() -> Self {
        let mut h = Histogram::new_with_bounds(1, Self::MAX_NS, 3).expect("static bounds");
        h.auto(false);
        Self { h, clamped: 0 }
    }

    /// Records one value in ns. No allocation.
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        let v = ns.clamp(1, Self::MAX_NS);
        if v != ns {
            self.clamped += 1;
        }
        // In range by construction, so this cannot fail or resize.
        let _ = self.h.record(v);
    }

    /// Merges another histogram into this one.
    pub fn add(&mut self, other: &LatencyHistogram) {
        let _ = self.h.add(&other.h);
        self.clamped += other.clamped;
    }

    /// Number of values.
    pub fn len(&self) -> u64 {
        self.h.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// p50, p99, p99.9 and max in microseconds.
    pub fn percentiles_us(&self) -> Percentiles {
        if self.h.is_empty() {
            return Percentiles::default();
        }
        let us = |ns: u64| ns as f64 / 1000.0;
        Percentiles {
            p50: us(self.h.value_at_quantile(0.5)),
            p99: us(self.h.value_at_quantile(0.99)),
            p999: us(self.h.value_at_quantile(0.999)),
            max: us(self.h.max()),
            count: self.h.len(),
        }
    }

    /// Iterates `(value_ns, count)` over recorded buckets, for plots.
    pub fn buckets(&self) -> Vec<(u64, u64)> {
        self.h
            .iter_recorded()
            .map(|v| (v.value_iterated_to(), v.count_at_value()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_match_a_known_distribution() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000u64 {
            h.record_ns(v * 1000); // 1..1000 us
        }
        let p = h.percentiles_us();
        assert_eq!(p.count, 1000);
        assert!((p.p50 - 500.0).abs() <= 1.0, "{p:?}");
        assert!((p.p99 - 990.0).abs() <= 1.0, "{p:?}");
        assert!((p.max - 1000.0).abs() <= 1.0, "{p:?}");
    }

    #[test]
    fn out_of_range_values_are_clamped_and_counted() {
        let mut h = LatencyHistogram::new();
        h.record_ns(0);
        h.record_ns(u64::MAX);
        assert_eq!(h.clamped, 2);
        assert_eq!(h.len(), 2);
    }

    #[test]
    fn deadline_clock_never_drifts() {
        // 200 ticks of 200 us: the last deadline is exactly start + 199 T,
        // whatever the wake-up latencies were.
        let t = 200_000;
        let start = monotonic_ns() + 1_000_000;
        let mut c = DeadlineClock::new(t, start, OverrunPolicy::CatchUp, 0);
        let mut last = (0, 0);
        for _ in 0..200 {
            last = c.wait();
            assert!(last.1 >= last.0, "woke before its deadline");
        }
        assert_eq!(last.0, start + 199 * t);
    }

    #[test]
    fn skip_policy_drops_missed_deadlines() {
        let t = 1_000_000;
        let start = monotonic_ns();
        let mut c = DeadlineClock::new(t, start, OverrunPolicy::Skip, 0);
        c.wait();
        std::thread::sleep(std::time::Duration::from_millis(5));
        c.wait();
        assert!(c.overruns >= 1 && c.skipped >= 3, "{c:?}");
        assert!(c.next_deadline_ns() > monotonic_ns() - t);
    }

    #[test]
    fn setup_reports_every_item() {
        let r = RtSetup {
            lock_memory: false,
            fifo_priority: None,
            cpu: Some(0),
            timer_slack_ns: Some(1),
        }
        .apply();
        assert_eq!(r.applied.len() + r.refused.len(), 2, "{r}");
    }
}
