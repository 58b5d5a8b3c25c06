//! The live side channel of a run, over iceoryx2 shared memory, per
//! instance (`amb/<instance>/...`, beside the link's own services):
//!
//! - [`telemetry`]: decimated telemetry of the plant ([`PlantTelemetry`]:
//!   displacements, coil currents, contact forces, the loop's counters and
//!   latency histograms) and of the controller ([`CtrlTelemetry`]: the
//!   supervisor state and the PID terms per axis), published every Nth
//!   tick;
//! - [`events`]: what happened and when ([`Event`]: faults, watchdog trips,
//!   touchdowns, levitation gained and lost, parameter changes, drop logs
//!   saved);
//! - [`tune`]: online tuning, a request-response service of the controller
//!   process (set parameters by their controller-file keys, read the live
//!   set, read it as a controller file);
//! - [`trigger`]: a drop-log trigger from a front end to the plant.
//!
//! Nothing here runs in a real-time loop: the loops hand their data to
//! helper threads through preallocated lock-free queues, and those threads
//! publish. Every publisher discards what a full subscriber buffer cannot
//! take (a slow reader loses samples, never stalls a writer); telemetry and
//! events carry sequence numbers, so a reader counts what it lost.
pub mod events;
pub mod hist;
pub mod service;
pub mod telemetry;
pub mod trigger;
pub mod tune;

pub use events::{Event, EventKind, EventSource};
pub use hist::{Histogram, HIST_BUCKETS, HIST_LE_US};
pub use service::TapError;
pub use telemetry::{CtrlCounters, CtrlTelemetry, PlantCounters, PlantTelemetry};

/// Copies `s` into a fixed, zero-padded byte field (cut at a character
/// boundary if too long).
pub fn put_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut n = s.len().min(N);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    out[..n].copy_from_slice(&s.as_bytes()[..n]);
    out
}

/// The text of a zero-padded byte field (invalid UTF-8 replaced).
pub fn get_str(b: &[u8]) -> String {
    let n = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..n]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_strings_round_trip_and_cut_at_a_character() {
        let b: [u8; 8] = put_str("axis.x1");
        assert_eq!(get_str(&b), "axis.x1");
        let b: [u8; 4] = put_str("aµµ"); // a, then 2-byte characters
        assert_eq!(get_str(&b), "aµ");
    }
}
