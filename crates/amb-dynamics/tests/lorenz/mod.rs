//! The classical Lorenz system's sweep point over `rho`, shared by the
//! tests and the bench (`#[path]` from `benches/sweep.rs`).
use amb_dynamics::{analyse_point, Lorenz, PointOptions, SweepPoint};

/// Sweep point `i` of the classical Lorenz system at `rho`, analysed with
/// `[transient, samples, lyapunov]` intervals (the rest of
/// [`PointOptions`] at its defaults).
pub fn point(i: usize, rho: f64, intervals: [usize; 3]) -> Result<SweepPoint, String> {
    let [transient_intervals, samples, lyapunov_intervals] = intervals;
    let mut l = Lorenz::classical();
    l.set_param("rho", rho)?;
    let opts = PointOptions {
        transient_intervals,
        samples,
        lyapunov_intervals,
        ..Default::default()
    };
    analyse_point(i, rho, &l, &opts)
}
