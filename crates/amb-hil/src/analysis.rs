//! Offline analysis of a run's displacement records: the figures the seed
//! paper reports (peak-to-peak after a low-pass, dominant frequency).
//!
//! Everything here runs after the loop, never inside it.

use std::f64::consts::PI;

use amb_dynamics::fft::{fft, Complex};

/// Zero-phase low-pass: a second-order Butterworth section (bilinear
/// transform with pre-warping) run forward and then backward, so the
/// result has no delay and a magnitude response `|H|^2` (-6 dB at
/// `cutoff_hz`), as offline analysis tools do (`filtfilt`). The signal is
/// padded by reflection (one cut-off period) at both ends to keep the end
/// transients out. `dt_s` is the sample period, s; `cutoff_hz` must be
/// below the Nyquist frequency.
pub fn lowpass_zero_phase(x: &[f64], dt_s: f64, cutoff_hz: f64) -> Vec<f64> {
    if x.len() < 3 {
        return x.to_vec();
    }
    let wc = (PI * cutoff_hz * dt_s).tan();
    let k = wc * wc;
    let q = std::f64::consts::SQRT_2;
    let norm = 1.0 / (1.0 + q * wc + k);
    let b = [k * norm, 2.0 * k * norm, k * norm];
    let a1 = 2.0 * (k - 1.0) * norm;
    let a2 = (1.0 - q * wc + k) * norm;
    let pad = ((1.0 / (cutoff_hz * dt_s)).ceil() as usize).min(x.len() - 1);
    // Odd reflection about the end points keeps value and slope continuous.
    let mut y: Vec<f64> = Vec::with_capacity(x.len() + 2 * pad);
    for i in (1..=pad).rev() {
        y.push(2.0 * x[0] - x[i]);
    }
    y.extend_from_slice(x);
    let last = x[x.len() - 1];
    for i in 1..=pad {
        y.push(2.0 * last - x[x.len() - 1 - i]);
    }
    let run = |v: &mut Vec<f64>| {
        let (mut x1, mut x2, mut y1, mut y2) = (v[0], v[0], v[0], v[0]);
        for s in v.iter_mut() {
            let x0 = *s;
            let y0 = b[0] * x0 + b[1] * x1 + b[2] * x2 - a1 * y1 - a2 * y2;
            x2 = x1;
            x1 = x0;
            y2 = y1;
            y1 = y0;
            *s = y0;
        }
    };
    run(&mut y);
    y.reverse();
    run(&mut y);
    y.reverse();
    y[pad..pad + x.len()].to_vec()
}

/// Largest minus smallest value.
pub fn peak_to_peak(x: &[f64]) -> f64 {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if x.is_empty() {
        0.0
    } else {
        hi - lo
    }
}

/// One-sided amplitude spectrum of `x` (mean removed, Hann window, zero
/// padded to at least 8 times its length): `(frequency_hz, amplitude)`
/// pairs, amplitude in the unit of `x` (a sine of amplitude A shows as ~A
/// at its bin). The transform is [`amb_dynamics::fft::fft`] (radix-2 here).
pub fn amplitude_spectrum(x: &[f64], dt_s: f64) -> Vec<(f64, f64)> {
    let n = x.len();
    if n < 4 {
        return Vec::new();
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let m = (8 * n).next_power_of_two();
    let mut z = vec![Complex::default(); m];
    let mut wsum = 0.0;
    for i in 0..n {
        let w = 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos();
        z[i].re = (x[i] - mean) * w;
        wsum += w;
    }
    // `m` is a power of two: the radix-2 path of the one FFT.
    let z = fft(&z);
    (0..=m / 2)
        .map(|k| {
            let f = k as f64 / (m as f64 * dt_s);
            (
                f,
                2.0 * (z[k].re * z[k].re + z[k].im * z[k].im).sqrt() / wsum,
            )
        })
        .collect()
}

/// The frequency of the largest spectral peak above `min_hz`, Hz, refined
/// by a parabola through the peak bin and its neighbours; `None` for a
/// record too short or flat.
pub fn dominant_hz(x: &[f64], dt_s: f64, min_hz: f64) -> Option<f64> {
    let s = amplitude_spectrum(x, dt_s);
    let (mut best, mut k) = (0.0, 0);
    for (i, &(f, a)) in s.iter().enumerate() {
        if f >= min_hz && a > best && i > 0 && i + 1 < s.len() {
            best = a;
            k = i;
        }
    }
    if k == 0 || best <= 0.0 {
        return None;
    }
    let (l, c, r) = (s[k - 1].1, s[k].1, s[k + 1].1);
    let den = l - 2.0 * c + r;
    let d = if den.abs() > 0.0 {
        0.5 * (l - r) / den
    } else {
        0.0
    };
    let df = s[1].0 - s[0].0;
    Some(s[k].0 + d.clamp(-0.5, 0.5) * df)
}

/// Keep every `factor`-th sample after a block mean (a crude anti-alias
/// for records far above the frequencies of interest).
pub fn decimate(x: &[f64], factor: usize) -> Vec<f64> {
    if factor <= 1 {
        return x.to_vec();
    }
    x.chunks(factor)
        .filter(|c| c.len() == factor)
        .map(|c| c.iter().sum::<f64>() / factor as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(f: f64, a: f64, dt: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| a * (2.0 * PI * f * i as f64 * dt).sin())
            .collect()
    }

    #[test]
    fn lowpass_passes_slow_and_stops_fast() {
        let dt = 1e-3;
        let n = 20_000;
        let slow = sine(0.2, 1.0, dt, n);
        let fast = sine(50.0, 1.0, dt, n);
        let mix: Vec<f64> = slow.iter().zip(&fast).map(|(a, b)| a + b).collect();
        let y = lowpass_zero_phase(&mix, dt, 5.0);
        // Butterworth squared at 0.2 / 5: 1 - 1e-11; at 50 / 5: 1e-8.
        let err = y[2000..18000]
            .iter()
            .zip(&slow[2000..18000])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-3, "max error {err}");
        // At the cut-off the forward-backward magnitude is |H|^2 = 1/2.
        let at_fc = lowpass_zero_phase(&sine(5.0, 1.0, dt, n), dt, 5.0);
        let p = peak_to_peak(&at_fc[5000..15000]) / 2.0;
        assert!((p - 0.5).abs() < 0.01, "gain at cut-off {p}");
    }

    #[test]
    fn dominant_frequency_and_amplitude_of_a_sum_of_sines() {
        let dt = 1e-3;
        let x: Vec<f64> = sine(0.4, 0.3, dt, 30_000)
            .iter()
            .zip(sine(1.0, 1.0, dt, 30_000))
            .map(|(a, b)| a + b)
            .collect();
        let f = dominant_hz(&x, dt, 0.05).unwrap();
        assert!((f - 1.0).abs() < 0.01, "{f}");
        let s = amplitude_spectrum(&x, dt);
        let near = |f0: f64| {
            s.iter()
                .filter(|(f, _)| (f - f0).abs() < 0.05)
                .map(|p| p.1)
                .fold(0.0, f64::max)
        };
        assert!((near(1.0) - 1.0).abs() < 0.02, "{}", near(1.0));
        assert!((near(0.4) - 0.3).abs() < 0.02, "{}", near(0.4));
    }

    #[test]
    fn peak_to_peak_of_a_sine() {
        let x = sine(1.0, 2.5, 1e-3, 1000);
        assert!((peak_to_peak(&x) - 5.0).abs() < 1e-3);
    }
}
