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
mod alloc;
mod closed_loop;

pub use alloc::{assert_counter_counts, count_allocations, CountingAlloc};
pub use closed_loop::{bias_command, OnePeriodDelay, Tick};
