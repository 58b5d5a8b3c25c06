//! Largest Lyapunov exponent by the two-trajectory (Benettin) method.

use crate::flow::{advance_n, state_vec, Flow};

/// Settings of [`largest_lyapunov`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LyapunovOptions {
    /// Intervals run before the perturbed copy is made (the transient is
    /// discarded), >= 0. Default 100.
    pub transient_intervals: usize,
    /// Intervals averaged over, >= 1 (hundreds or more for a steady
    /// estimate). Default 1000.
    pub intervals: usize,
    /// Initial and renormalised separation in scaled coordinates, > 0 and
    /// small against the attractor (O(1)) but far above rounding
    /// (1e-16 of it). Default 1e-8.
    pub d0: f64,
}

impl Default for LyapunovOptions {
    fn default() -> Self {
        LyapunovOptions {
            transient_intervals: 100,
            intervals: 1000,
            d0: 1e-8,
        }
    }
}

/// One point of the running estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvergenceSample {
    /// Intervals averaged so far (1 ..= `intervals`).
    pub intervals: usize,
    /// The estimate after them, per time unit.
    pub lambda: f64,
}

/// What [`largest_lyapunov`] measured.
#[derive(Clone, Debug, PartialEq)]
pub struct LyapunovResult {
    /// Largest Lyapunov exponent, per time unit of the flow (1/s for rigs;
    /// per iteration for maps): `sum ln(d_k / d0) / (intervals * interval)`.
    pub lambda_max: f64,
    /// Intervals averaged over.
    pub intervals: usize,
    /// Length of one interval, time units.
    pub interval: f64,
    /// The separation used, scaled coordinates.
    pub d0: f64,
    /// The running estimate after every 10 % of the intervals (10 samples,
    /// fewer for under 10 intervals); the last one is `lambda_max`. Its
    /// spread over the second half tells how well the estimate converged.
    pub convergence: Vec<ConvergenceSample>,
}

impl LyapunovResult {
    /// Largest minus smallest estimate over the second half of
    /// [`LyapunovResult::convergence`], per time unit: a convergence figure.
    pub fn late_spread(&self) -> f64 {
        let n = self.convergence.len();
        let late = &self.convergence[n / 2..];
        let (lo, hi) = late
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, s| {
                (a.0.min(s.lambda), a.1.max(s.lambda))
            });
        if late.is_empty() {
            0.0
        } else {
            hi - lo
        }
    }
}

/// Why [`largest_lyapunov`] gave no exponent.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LyapunovError {
    /// An option is out of range: which, and the allowed range.
    #[error("Lyapunov options: {0}")]
    BadOptions(String),
    /// The two trajectories coincided after an interval (separation 0): the
    /// perturbation was lost to rounding or the flow collapsed to a point
    /// in finite time. Use a larger `d0` or a shorter interval.
    #[error(
        "the perturbed trajectory coincided with the reference after interval {interval} \
         (separation 0): raise d0 or shorten the interval"
    )]
    ZeroSeparation {
        /// Interval (0-based, after the transient) at which it happened.
        interval: usize,
    },
    /// The separation, or a state, was not finite after an interval: the
    /// integration diverged. Use a smaller step or check the parameters.
    #[error(
        "the separation became {separation} after interval {interval}: the integration \
         diverged (smaller step, or check the parameters)"
    )]
    NonFinite {
        /// Interval (0-based, after the transient) at which it happened.
        interval: usize,
        /// The separation measured (NaN or infinite).
        separation: f64,
    },
}

/// The largest Lyapunov exponent of `flow` (Benettin's two-trajectory
/// method).
///
/// The reference runs `transient_intervals` first. A perturbed copy is then
/// made at distance `d0` along `(1, 1, ..., 1) / sqrt(dim)`. After each
/// interval both have been advanced by the same fixed-step code; the
/// separation `d` (Euclidean, scaled coordinates) is measured, `ln(d / d0)`
/// summed, and the copy is put back at distance `d0` from the reference
/// along the separation ([`Flow::displace_from`]). The exponent is the sum
/// over the total time. `flow` itself is not changed.
pub fn largest_lyapunov<F: Flow>(
    flow: &F,
    opts: LyapunovOptions,
) -> Result<LyapunovResult, LyapunovError> {
    if opts.intervals == 0 {
        return Err(LyapunovError::BadOptions(
            "intervals 0 is out of range (allowed >= 1)".into(),
        ));
    }
    if !(opts.d0.is_finite() && opts.d0 > 0.0 && opts.d0 <= 1e-2) {
        return Err(LyapunovError::BadOptions(format!(
            "d0 {} is out of range (allowed > 0 ..= 1e-2, scaled coordinates)",
            opts.d0
        )));
    }
    let interval = flow.interval();
    if !(interval.is_finite() && interval > 0.0) {
        return Err(LyapunovError::BadOptions(format!(
            "the flow's interval {interval} is not > 0"
        )));
    }
    let n = flow.dim();
    let mut reference = flow.clone();
    advance_n(&mut reference, opts.transient_intervals);
    let mut delta = vec![opts.d0 / (n as f64).sqrt(); n];
    let mut perturbed = reference.clone();
    perturbed.displace_from(&reference, &delta);
    let (mut sr, mut sp) = (state_vec(&reference), state_vec(&reference));
    let every = (opts.intervals / 10).max(1);
    let mut convergence = Vec::new();
    let mut sum = 0.0;
    for k in 0..opts.intervals {
        reference.advance();
        perturbed.advance();
        reference.state(&mut sr);
        perturbed.state(&mut sp);
        let mut d2 = 0.0;
        for i in 0..n {
            delta[i] = sp[i] - sr[i];
            d2 += delta[i] * delta[i];
        }
        let d = d2.sqrt();
        if !d.is_finite() || sr.iter().any(|v| !v.is_finite()) {
            return Err(LyapunovError::NonFinite {
                interval: k,
                separation: d,
            });
        }
        if d == 0.0 {
            return Err(LyapunovError::ZeroSeparation { interval: k });
        }
        sum += (d / opts.d0).ln();
        let s = opts.d0 / d;
        for v in delta.iter_mut() {
            *v *= s;
        }
        perturbed.displace_from(&reference, &delta);
        if (k + 1) % every == 0 || k + 1 == opts.intervals {
            let lambda = sum / ((k + 1) as f64 * interval);
            if convergence
                .last()
                .is_none_or(|c: &ConvergenceSample| c.intervals != k + 1)
            {
                convergence.push(ConvergenceSample {
                    intervals: k + 1,
                    lambda,
                });
            }
        }
    }
    Ok(LyapunovResult {
        lambda_max: sum / (opts.intervals as f64 * interval),
        intervals: opts.intervals,
        interval,
        d0: opts.d0,
        convergence,
    })
}
