//! Comparing receptances (frequency responses) of a reduced rotor model
//! against the full one.

/// A receptance: per frequency, the matrix (outputs x inputs) of complex
/// values as (re, im).
pub type Receptance = [Vec<Vec<(f64, f64)>>];

/// The worst relative Frobenius error of `h` against `reference` over the
/// frequencies `f` (one per matrix), and the frequency where it is.
pub fn worst_error(h: &Receptance, reference: &Receptance, f: &[f64]) -> (f64, f64) {
    let mut out = (0.0, 0.0);
    for (k, (a, b)) in h.iter().zip(reference).enumerate() {
        let mut num = 0.0;
        let mut den = 0.0;
        for (ra, rb) in a.iter().zip(b) {
            for (x, y) in ra.iter().zip(rb) {
                num += (x.0 - y.0).powi(2) + (x.1 - y.1).powi(2);
                den += y.0 * y.0 + y.1 * y.1;
            }
        }
        let e = (num / den).sqrt();
        if e > out.0 {
            out = (e, f[k]);
        }
    }
    out
}

/// Asserts what the static correction of a reduction buys: the corrected
/// model within 1 % of the full one (`corrected`, its worst error) and
/// plain truncation (`plain`, its worst error) more than ten times worse.
pub fn assert_static_correction_matters(corrected: f64, plain: f64) {
    assert!(corrected < 0.01, "corrected vs full {corrected}");
    assert!(
        plain > 10.0 * corrected,
        "static correction must matter: plain truncation {plain} vs corrected {corrected}"
    );
}
