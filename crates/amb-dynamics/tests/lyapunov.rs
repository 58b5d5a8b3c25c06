//! Largest Lyapunov exponents against known values.
use amb_dynamics::{
    largest_lyapunov, Flow, ForcedOscillator, LogisticMap, Lorenz, LyapunovError, LyapunovOptions,
    Rossler,
};

fn opts(transient: usize, intervals: usize) -> LyapunovOptions {
    LyapunovOptions {
        transient_intervals: transient,
        intervals,
        d0: 1e-8,
    }
}

/// Lorenz (10, 28, 8/3): the literature value is 0.9056 (Sprott); RK4 at
/// dt 0.01, renormalised every 0.1, averaged over 5000 time units.
#[test]
fn lorenz_classical_is_0_906() {
    let r = largest_lyapunov(&Lorenz::classical(), opts(1000, 50_000)).unwrap();
    println!(
        "lorenz lambda_max {} (late spread {})",
        r.lambda_max,
        r.late_spread()
    );
    assert!((r.lambda_max - 0.906).abs() <= 0.02, "{}", r.lambda_max);
    assert_eq!(r.convergence.len(), 10);
    assert_eq!(r.convergence.last().unwrap().lambda, r.lambda_max);
}

/// The damped, forced linear oscillator: the exponent is the largest real
/// part of the eigenvalues, -zeta omega_n, independent of the forcing.
#[test]
fn forced_linear_oscillator_matches_minus_zeta_omega_n() {
    for (zeta, wn, w) in [
        (0.05, 1.0, 1.3),
        (0.2, 2.0 * std::f64::consts::PI * 50.0, 300.0),
    ] {
        let o = ForcedOscillator::linear(zeta, wn, 1.0, w);
        let exact = o.closed_form_lambda().unwrap();
        let r = largest_lyapunov(&o, opts(50, 2000)).unwrap();
        let rel = (r.lambda_max - exact).abs() / exact.abs();
        println!(
            "oscillator zeta {zeta} omega_n {wn}: lambda {} vs closed form {exact} (rel err {rel:.2e})",
            r.lambda_max
        );
        assert!(rel < 1e-3, "lambda {} vs {exact}", r.lambda_max);
    }
}

/// Overdamped: the slow real eigenvalue -omega_n (zeta - sqrt(zeta^2 - 1)).
#[test]
fn overdamped_oscillator_matches_slow_eigenvalue() {
    let o = ForcedOscillator::linear(2.0, 1.0, 1.0, 1.0);
    let exact = o.closed_form_lambda().unwrap();
    let r = largest_lyapunov(&o, opts(10, 400)).unwrap();
    assert!(
        ((r.lambda_max - exact) / exact).abs() < 0.01,
        "{} vs {exact}",
        r.lambda_max
    );
}

/// Logistic map at r = 4: lambda = ln 2 per iteration (closed form); at
/// r = 3.2 the 2-cycle's multiplier -r^2 + 2 r + 4 = 0.16 gives ln(0.16) / 2.
#[test]
fn logistic_map_closed_forms() {
    let r = largest_lyapunov(&LogisticMap::new(4.0), opts(100, 100_000)).unwrap();
    assert!((r.lambda_max - 2f64.ln()).abs() < 0.01, "{}", r.lambda_max);
    let r = largest_lyapunov(&LogisticMap::new(3.2), opts(1000, 1000)).unwrap();
    let exact = 0.16f64.ln() / 2.0;
    assert!(
        (r.lambda_max - exact).abs() < 1e-3,
        "{} vs {exact}",
        r.lambda_max
    );
}

/// Rössler (0.2, 0.2, 5.7): about 0.0714 (Sprott).
#[test]
fn rossler_classical_is_about_0_071() {
    let r = largest_lyapunov(&Rossler::classical(), opts(200, 5000)).unwrap();
    println!("rossler lambda_max {}", r.lambda_max);
    assert!((r.lambda_max - 0.0714).abs() < 0.01, "{}", r.lambda_max);
}

#[test]
fn same_bits_twice() {
    let a = largest_lyapunov(&Lorenz::classical(), opts(100, 2000)).unwrap();
    let b = largest_lyapunov(&Lorenz::classical(), opts(100, 2000)).unwrap();
    assert_eq!(a.lambda_max.to_bits(), b.lambda_max.to_bits());
    assert_eq!(a, b);
}

/// A one-dimensional flow whose state becomes `self.1` after every
/// interval (interval 1).
#[derive(Clone)]
struct Jump(f64, f64);
impl Flow for Jump {
    fn dim(&self) -> usize {
        1
    }
    fn state(&self, out: &mut [f64]) {
        out[0] = self.0;
    }
    fn advance(&mut self) {
        self.0 = self.1;
    }
    fn interval(&self) -> f64 {
        1.0
    }
    fn displace_from(&mut self, r: &Self, d: &[f64]) {
        self.0 = r.0 + d[0];
    }
}

/// A flow that collapses onto a point: the two copies coincide and the
/// result is an error, not ln(0) = -inf.
const COLLAPSE: Jump = Jump(1.0, 0.0);

/// A flow that blows up: NaN after the first interval.
const BLOWUP: Jump = Jump(1.0, f64::NAN);

#[test]
fn zero_and_non_finite_separations_are_errors_not_nan() {
    let e = largest_lyapunov(&COLLAPSE, opts(0, 10)).unwrap_err();
    assert_eq!(e, LyapunovError::ZeroSeparation { interval: 0 });
    assert!(e.to_string().contains("raise d0"), "{e}");
    let e = largest_lyapunov(&BLOWUP, opts(0, 10)).unwrap_err();
    assert!(
        matches!(e, LyapunovError::NonFinite { interval: 0, .. }),
        "{e:?}"
    );
    let e = largest_lyapunov(&Lorenz::classical(), opts(0, 0)).unwrap_err();
    assert!(matches!(e, LyapunovError::BadOptions(_)));
    let mut o = opts(0, 10);
    o.d0 = f64::NAN;
    assert!(largest_lyapunov(&Lorenz::classical(), o).is_err());
}
