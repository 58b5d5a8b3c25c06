//! Nonlinear-analysis toolkit for the rig (physics reference section 6,
//! "Nonlinear analysis").
//!
//! - [`Flow`]: a deterministic dynamical system advanced in fixed
//!   intervals (a forcing period, or a renormalisation interval), with a
//!   scaled state for separations. Built-in systems in [`systems`]:
//!   [`Lorenz`], [`Rossler`], [`ForcedOscillator`] (damped, periodically
//!   forced, linear or Duffing), [`TwoFrequencyTorus`] (quasi-periodic),
//!   [`LogisticMap`] (a map wrapped as a flow).
//! - [`largest_lyapunov`]: the two-trajectory (Benettin) method.
//! - [`poincare()`], [`count_distinct`], [`classify`]: Poincaré samples and
//!   the periodic / quasi-periodic / chaotic rule ([`MotionKind`]).
//! - [`spectrum()`]: Hann-windowed amplitude spectrum (own FFT: radix-2,
//!   Bluestein for other lengths) and its dominant peaks.
//! - [`sweep`]: parameter sweeps over every core, sharded for SLURM array
//!   jobs and Kubernetes Indexed Jobs, written as deterministic JSON and
//!   merged back into exactly the bytes of a whole run.
//!
//! Everything is plain `f64` arithmetic in a fixed order: the same input
//! gives the same bits, on any number of threads.
#![forbid(unsafe_code)]

pub mod analyse;
pub mod fft;
pub mod flow;
pub mod lyapunov;
pub mod poincare;
pub mod progress;
pub mod spectrum;
pub mod sweep;
pub mod systems;
pub mod whirl;

pub use analyse::{analyse_point, PointOptions};
pub use flow::Flow;
pub use lyapunov::{
    largest_lyapunov, ConvergenceSample, LyapunovError, LyapunovOptions, LyapunovResult,
};
pub use poincare::{
    classify, count_distinct, count_distinct_with, poincare, ClassifyOptions, MotionKind,
    DISTINCT_ABS_FLOOR,
};
pub use spectrum::{spectrum, Peak, Spectrum, SpectrumError};
pub use sweep::{
    merge, merge_files, run_sweep, Shard, SweepError, SweepFile, SweepPoint, SweepSpec, FILE_FORMAT,
};
pub use systems::{ForcedOscillator, LogisticMap, Lorenz, Rossler, TwoFrequencyTorus};
