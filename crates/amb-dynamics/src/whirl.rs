//! Whirl of an orbit (issue "drop tests"): which way the rotor's centre
//! goes round its touchdown bearing, and how fast, from the orbit itself
//! and from its two-sided spectrum.
//!
//! With the orbit as a complex signal `z = x + i y` (base axes, the spin
//! positive about +z, so counter-clockwise seen from +z), a forward whirl
//! (with the spin) puts its energy at positive frequencies and a backward
//! whirl at negative ones. The spectrum is the Hann-windowed DFT of `z`
//! minus its mean (the rotor resting off-centre is not a whirl); the peak
//! is the bin of largest magnitude over both sides, refined between bins
//! as [`crate::spectrum::spectrum`] does. The orbit's own figure is the mean angular
//! rate of `z - mean` (its unwrapped angle over the window's duration), a
//! time-domain reading independent of the DFT.
use std::f64::consts::PI;

use crate::fft::{fft, Complex};

/// Which way the orbit goes round.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WhirlDirection {
    /// With the spin (positive frequency).
    Forward,
    /// Against the spin (negative frequency).
    Backward,
    /// Neither: forward and backward within a factor of 2 in energy (the
    /// orbit is close to a line: bouncing or rocking, not whirling).
    Planar,
}

/// A whirl is forward (backward) when more than this fraction of the
/// orbit's energy is at positive (negative) frequencies.
pub const WHIRL_FRACTION: f64 = 2.0 / 3.0;

/// The whirl of one orbit.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Whirl {
    /// Direction, from the energy on each side of the spectrum
    /// ([`WHIRL_FRACTION`]).
    pub direction: WhirlDirection,
    /// The frequency of the largest peak on the side with more energy, Hz,
    /// signed (negative: backward).
    pub frequency_hz: f64,
    /// The peak's magnitude, m (amplitude of the circular component).
    pub amplitude_m: f64,
    /// Bin width of the spectrum, Hz.
    pub bin_hz: f64,
    /// Mean angular rate of the orbit round its centre, Hz, signed.
    pub orbit_rate_hz: f64,
    /// Whirl frequency ratio: `frequency_hz / spin_hz` (negative:
    /// backward); NaN for a spin of 0.
    pub frequency_ratio: f64,
    /// Energy at positive frequencies over the total (0..=1): 1 is a pure
    /// forward orbit, 0 a pure backward one.
    pub forward_fraction: f64,
}

/// Why an orbit has no whirl figure.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum WhirlError {
    /// Fewer than 16 samples, or `x` and `y` of different lengths.
    #[error("whirl of {0} samples: need at least 16 of x and y alike")]
    TooShort(usize),
    /// `dt` not finite or not > 0.
    #[error("whirl sample step {0} is not > 0")]
    BadStep(f64),
    /// A sample is not finite (its index).
    #[error("whirl: sample {0} is not finite")]
    NonFinite(usize),
}

/// The two-sided spectrum of `z = x + i y`: frequencies (Hz, from
/// `-1/(2 dt)` up, ascending) and magnitudes (m: a circle of radius `r`
/// whirling exactly on a bin reads `r`).
pub fn two_sided_spectrum(
    x: &[f64],
    y: &[f64],
    dt: f64,
) -> Result<(Vec<f64>, Vec<f64>), WhirlError> {
    let n = x.len();
    if n < 16 || y.len() != n {
        return Err(WhirlError::TooShort(n.min(y.len())));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(WhirlError::BadStep(dt));
    }
    if let Some(i) = (0..n).find(|&i| !(x[i].is_finite() && y[i].is_finite())) {
        return Err(WhirlError::NonFinite(i));
    }
    let (z, gain) = windowed(x, y);
    let big = fft(&z);
    // Bin k is frequency k / (N dt) for k <= N/2, (k - N) / (N dt) above.
    let mut freq = Vec::with_capacity(n);
    let mut mag = Vec::with_capacity(n);
    let half = n / 2;
    for j in 0..n {
        let k = (j + half + 1) % n; // ascending: most negative first
        let kf = if k > half {
            k as f64 - n as f64
        } else {
            k as f64
        };
        freq.push(kf / (n as f64 * dt));
        mag.push(big[k].abs() / gain);
    }
    Ok((freq, mag))
}

/// `(x + i y - mean)` times a Hann window, and the window's sum (its
/// coherent gain times `N`).
fn windowed(x: &[f64], y: &[f64]) -> (Vec<Complex>, f64) {
    let n = x.len();
    let (mx, my) = (
        x.iter().sum::<f64>() / n as f64,
        y.iter().sum::<f64>() / n as f64,
    );
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect();
    let z = (0..n)
        .map(|i| Complex::new((x[i] - mx) * w[i], (y[i] - my) * w[i]))
        .collect();
    (z, w.iter().sum())
}

/// The whirl of the orbit `x, y` (m) sampled every `dt` s, with the spin at
/// `spin_hz` (for the ratio).
pub fn whirl(x: &[f64], y: &[f64], dt: f64, spin_hz: f64) -> Result<Whirl, WhirlError> {
    let (freq, mag) = two_sided_spectrum(x, y, dt)?;
    let n = freq.len();
    let (mut pos, mut total) = (0.0, 0.0);
    for (j, &m) in mag.iter().enumerate() {
        // The zero bin is the mean's leakage, not a whirl.
        if freq[j] != 0.0 {
            total += m * m;
            if freq[j] > 0.0 {
                pos += m * m;
            }
        }
    }
    let forward_fraction = if total > 0.0 { pos / total } else { 0.5 };
    let forward_side = forward_fraction >= 0.5;
    let (mut k, mut best) = (0, -1.0);
    for (j, &m) in mag.iter().enumerate() {
        if freq[j] != 0.0 && (freq[j] > 0.0) == forward_side && m > best {
            best = m;
            k = j;
        }
    }
    let bin_hz = 1.0 / (n as f64 * dt);
    // Gaussian interpolation between the neighbouring bins.
    let mut f = freq[k];
    if k > 0 && k + 1 < n {
        let (a, b, c) = (mag[k - 1], mag[k], mag[k + 1]);
        if a > 0.0 && b > 0.0 && c > 0.0 {
            let (la, lb, lc) = (a.ln(), b.ln(), c.ln());
            let den = la - 2.0 * lb + lc;
            if den < 0.0 {
                f += 0.5 * (la - lc) / den * bin_hz;
            }
        }
    }
    let (mx, my) = (
        x.iter().sum::<f64>() / x.len() as f64,
        y.iter().sum::<f64>() / y.len() as f64,
    );
    let mut angle = 0.0;
    let mut prev = (y[0] - my).atan2(x[0] - mx);
    for i in 1..x.len() {
        let a = (y[i] - my).atan2(x[i] - mx);
        let mut d = a - prev;
        if d > PI {
            d -= 2.0 * PI;
        } else if d < -PI {
            d += 2.0 * PI;
        }
        angle += d;
        prev = a;
    }
    let orbit_rate_hz = angle / (2.0 * PI * (x.len() - 1) as f64 * dt);
    Ok(Whirl {
        direction: if forward_fraction > WHIRL_FRACTION {
            WhirlDirection::Forward
        } else if forward_fraction < 1.0 - WHIRL_FRACTION {
            WhirlDirection::Backward
        } else {
            WhirlDirection::Planar
        },
        frequency_hz: f,
        amplitude_m: best,
        bin_hz,
        orbit_rate_hz,
        frequency_ratio: if spin_hz != 0.0 {
            f / spin_hz
        } else {
            f64::NAN
        },
        forward_fraction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fft::dft_naive;

    fn circle(r: f64, f_hz: f64, dt: f64, n: usize, c: (f64, f64)) -> (Vec<f64>, Vec<f64>) {
        let t = |i: usize| i as f64 * dt;
        (
            (0..n)
                .map(|i| c.0 + r * (2.0 * PI * f_hz * t(i)).cos())
                .collect(),
            (0..n)
                .map(|i| c.1 + r * (2.0 * PI * f_hz * t(i)).sin())
                .collect(),
        )
    }

    #[test]
    fn a_forward_and_a_backward_circle_are_told_apart_with_their_frequency() {
        let dt = 1e-4;
        for f in [37.5, -212.0, 50.3, -1234.7] {
            let (x, y) = circle(20e-6, f, dt, 4000, (-100e-6, 5e-6));
            let w = whirl(&x, &y, dt, 50.0).unwrap();
            let want = if f > 0.0 {
                WhirlDirection::Forward
            } else {
                WhirlDirection::Backward
            };
            assert_eq!(w.direction, want, "{f}");
            assert!((w.frequency_hz - f).abs() < 0.05 * w.bin_hz, "{f}: {w:?}");
            assert!((w.orbit_rate_hz - f).abs() < 0.01 * f.abs(), "{f}: {w:?}");
            assert!((w.frequency_ratio - f / 50.0).abs() < 1e-3 * (f / 50.0).abs());
            let frac = if f > 0.0 {
                w.forward_fraction
            } else {
                1.0 - w.forward_fraction
            };
            assert!(frac > 0.99, "{f}: {w:?}");
        }
    }

    /// A line is a forward and a backward circle of one radius: planar.
    #[test]
    fn a_line_does_not_whirl() {
        let dt = 1e-4;
        let x: Vec<f64> = (0..2000)
            .map(|i| -120e-6 + 5e-6 * (2.0 * PI * 38.0 * i as f64 * dt).sin())
            .collect();
        let y = vec![3e-6; 2000];
        let w = whirl(&x, &y, dt, 100.0).unwrap();
        assert_eq!(w.direction, WhirlDirection::Planar, "{w:?}");
        assert!(
            (w.frequency_hz.abs() - 38.0).abs() < 0.1 * w.bin_hz,
            "{w:?}"
        );
    }

    /// An ellipse is a forward and a backward circle; the larger wins.
    #[test]
    fn an_ellipse_whirls_the_way_of_its_larger_circle() {
        let dt = 1e-4;
        let n = 2000;
        let (xf, yf) = circle(10e-6, 100.0, dt, n, (0.0, 0.0));
        let (xb, yb) = circle(4e-6, -100.0, dt, n, (0.0, 0.0));
        let x: Vec<f64> = xf.iter().zip(&xb).map(|(a, b)| a + b).collect();
        let y: Vec<f64> = yf.iter().zip(&yb).map(|(a, b)| a + b).collect();
        let w = whirl(&x, &y, dt, 100.0).unwrap();
        assert_eq!(w.direction, WhirlDirection::Forward);
        // Energy split 100 : 16 between the two circles.
        assert!((w.forward_fraction - 100.0 / 116.0).abs() < 1e-2, "{w:?}");
        // Exactly on a bin the magnitude reads the radius.
        assert!((w.amplitude_m - 10e-6).abs() < 1e-8, "{w:?}");
    }

    /// The spectrum (the FFT of the windowed orbit) against the naive DFT
    /// of the same windowed orbit, bin by bin (a non-power-of-two length
    /// takes the Bluestein path).
    #[test]
    fn the_two_sided_spectrum_matches_the_naive_dft() {
        let n = 300;
        let dt = 1e-3;
        let x: Vec<f64> = (0..n).map(|i| ((i * 7) % 13) as f64 * 1e-6).collect();
        let y: Vec<f64> = (0..n).map(|i| ((i * 5) % 11) as f64 * 1e-6).collect();
        let (freq, mag) = two_sided_spectrum(&x, &y, dt).unwrap();
        let (z, gain) = windowed(&x, &y);
        let reference = dft_naive(&z);
        for (j, f) in freq.iter().enumerate() {
            let k = ((f * n as f64 * dt).round() as i64).rem_euclid(n as i64) as usize;
            assert!((mag[j] - reference[k].abs() / gain).abs() < 1e-15, "{j}");
        }
        assert!(freq.windows(2).all(|p| p[1] > p[0]));
    }
}
