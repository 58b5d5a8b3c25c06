//! Test helpers shared by the workspace's tests, examples and benches
//! (dev-only, not published):
//!
//! - [`CountingAlloc`]: a global allocator that counts, per thread, the
//!   allocations made inside [`count_allocations`], for the tests that
//!   check a hot path never allocates.
//! - [`OnePeriodDelay`]: plant and controller in one thread with the
//!   project's timing rule (the command answering sample k is applied from
//!   tick k+1 on), for the tests, examples and benches that drive a loop
//!   by hand. The library runner with traces is `amb_hil::sim::run_direct`.
//! - [`worst_error`], [`assert_static_correction_matters`]: a reduced rotor
//!   model's receptance against the full model's.
mod alloc;
mod closed_loop;
mod receptance;

pub use alloc::{assert_counter_counts, count_allocations, CountingAlloc};
pub use closed_loop::{bias_command, OnePeriodDelay, Tick};
pub use receptance::{assert_static_correction_matters, worst_error, Receptance};

/// xorshift64*: deterministic test randomness (not for anything else).
#[derive(Clone, Copy, Debug)]
pub struct XorShift(pub u64);

impl XorShift {
    /// The next number, uniform in `[0, 1)` (53 bits).
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The next number, uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// The text of a shipped configuration file, `rel` below the repository's
/// `configs/` (e.g. `rigs/zhang2023-rigid.toml`); panics naming the file.
pub fn shipped_config(rel: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
