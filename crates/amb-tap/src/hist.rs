//! The latency histogram of the live side channel: fixed, log-spaced
//! buckets in microseconds, cumulative as Prometheus counts them.

/// Upper bounds of the buckets, µs; the last bucket (`+Inf`) follows.
pub const HIST_LE_US: [f64; 14] = [
    1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1_000.0, 2_000.0, 5_000.0, 10_000.0,
    100_000.0,
];

/// Buckets, with the `+Inf` one.
pub const HIST_BUCKETS: usize = HIST_LE_US.len() + 1;

/// A latency histogram: counts per bucket (not cumulative), and the sum.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct Histogram {
    /// Counts per bucket; `counts[i]` holds values in
    /// `(HIST_LE_US[i-1], HIST_LE_US[i]]`, the last one those above
    /// every bound.
    pub counts: [u64; HIST_BUCKETS],
    /// Sum of the recorded values, ns.
    pub sum_ns: u64,
}

impl Histogram {
    /// Records one value, ns. No allocation.
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        let us = ns as f64 * 1e-3;
        let i = HIST_LE_US
            .iter()
            .position(|&le| us <= le)
            .unwrap_or(HIST_LE_US.len());
        self.counts[i] += 1;
        self.sum_ns = self.sum_ns.saturating_add(ns);
    }

    /// Values recorded.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The cumulative counts (`le` buckets as Prometheus has them).
    pub fn cumulative(&self) -> [u64; HIST_BUCKETS] {
        let mut c = self.counts;
        for i in 1..HIST_BUCKETS {
            c[i] += c[i - 1];
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_land_in_the_bucket_whose_bound_is_the_first_not_below_them() {
        let mut h = Histogram::default();
        for ns in [0, 1_000, 1_001, 99_999, 100_000, 200_000_000] {
            h.record_ns(ns);
        }
        assert_eq!(h.counts[0], 2); // 0 and exactly 1 us
        assert_eq!(h.counts[1], 1); // 1.001 us
        assert_eq!(h.counts[6], 2); // 99.999 and 100 us
        assert_eq!(h.counts[HIST_BUCKETS - 1], 1); // 200 ms: +Inf
        assert_eq!(h.cumulative()[HIST_BUCKETS - 1], 6);
        assert_eq!(h.sum_ns, 200_202_000);
    }
}
