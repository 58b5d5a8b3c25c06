//! Hann-windowed, amplitude-corrected one-sided spectra and their peaks.
use std::f64::consts::PI;

use crate::fft::{fft, Complex};

/// A one-sided amplitude spectrum.
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum {
    /// Bin frequencies `k / (N dt)`, Hz (per time unit of `dt`),
    /// k = 0 ..= N/2.
    pub freq_hz: Vec<f64>,
    /// Amplitude per bin in the signal's unit: a sine of amplitude A
    /// exactly on a bin reads A there (Hann coherent gain and the one-sided
    /// factor 2 corrected); the DC bin reads the mean.
    pub amplitude: Vec<f64>,
}

/// One spectral peak.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    /// Bin index of the local maximum.
    pub bin: usize,
    /// Frequency refined between bins (Gaussian interpolation of the three
    /// bins around the maximum; for a lone sine between bins within about
    /// 0.02 bin), Hz.
    pub freq_hz: f64,
    /// Amplitude corrected for the Hann window's scalloping at the refined
    /// frequency (signal units; within ~1 % for a sine between bins).
    pub amplitude: f64,
}

/// Why no spectrum.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SpectrumError {
    /// Fewer than 4 samples.
    #[error("spectrum of {0} samples: need at least 4")]
    TooShort(usize),
    /// `dt` not finite or not > 0.
    #[error("spectrum sample step {0} is not > 0")]
    BadStep(f64),
    /// A sample is not finite (its index).
    #[error("spectrum: sample {0} is not finite")]
    NonFinite(usize),
}

/// The Hann window's (periodic, `0.5 - 0.5 cos(2 pi n / N)`) amplitude
/// response at `delta` bins from a sine, relative to on-bin:
/// `sinc(delta) / (1 - delta^2)`.
fn hann_response(delta: f64) -> f64 {
    let d = delta.abs();
    if d < 1e-9 {
        return 1.0;
    }
    if (d - 1.0).abs() < 1e-9 {
        return 0.5;
    }
    (PI * d).sin() / (PI * d) / (1.0 - d * d)
}

/// The amplitude spectrum of `signal` sampled every `dt` (s, or the
/// signal's time unit) with a periodic Hann window, on the full length
/// (no zero padding; any length, FFT of [`crate::fft`]).
pub fn spectrum(signal: &[f64], dt: f64) -> Result<Spectrum, SpectrumError> {
    let n = signal.len();
    if n < 4 {
        return Err(SpectrumError::TooShort(n));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SpectrumError::BadStep(dt));
    }
    if let Some(i) = signal.iter().position(|v| !v.is_finite()) {
        return Err(SpectrumError::NonFinite(i));
    }
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect();
    let gain: f64 = w.iter().sum();
    let x: Vec<Complex> = signal
        .iter()
        .zip(&w)
        .map(|(s, w)| Complex::new(s * w, 0.0))
        .collect();
    let big = fft(&x);
    let half = n / 2;
    let freq_hz = (0..=half).map(|k| k as f64 / (n as f64 * dt)).collect();
    let amplitude = (0..=half)
        .map(|k| {
            let a = big[k].abs() / gain;
            // DC and (even N) Nyquist have no mirror bin.
            if k == 0 || (n.is_multiple_of(2) && k == half) {
                a
            } else {
                2.0 * a
            }
        })
        .collect();
    Ok(Spectrum { freq_hz, amplitude })
}

impl Spectrum {
    /// Frequency resolution (bin spacing), Hz.
    pub fn resolution_hz(&self) -> f64 {
        self.freq_hz.get(1).copied().unwrap_or(0.0)
    }

    /// The `k` largest local maxima (DC excluded), largest first; ties in
    /// bin order. A bin is a local maximum when it is above its lower
    /// neighbour and not below its upper one.
    pub fn dominant(&self, k: usize) -> Vec<Peak> {
        let a = &self.amplitude;
        let n = a.len();
        let mut peaks: Vec<Peak> = (1..n)
            .filter(|&i| a[i] > a[i - 1] && (i + 1 == n || a[i] >= a[i + 1]) && a[i] > 0.0)
            .map(|i| self.refine(i))
            .collect();
        peaks.sort_by(|p, q| q.amplitude.total_cmp(&p.amplitude).then(p.bin.cmp(&q.bin)));
        peaks.truncate(k);
        peaks
    }

    fn refine(&self, i: usize) -> Peak {
        let a = &self.amplitude;
        let df = self.resolution_hz();
        let mut delta = 0.0;
        if i + 1 < a.len() && a[i - 1] > 0.0 && a[i + 1] > 0.0 {
            let (l, c, r) = (a[i - 1].ln(), a[i].ln(), a[i + 1].ln());
            let den = l - 2.0 * c + r;
            if den < 0.0 {
                delta = (0.5 * (l - r) / den).clamp(-0.5, 0.5);
            }
        }
        Peak {
            bin: i,
            freq_hz: (i as f64 + delta) * df,
            amplitude: a[i] / hann_response(delta),
        }
    }
}
