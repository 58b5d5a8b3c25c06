//! The one number formatter of the project's messages (re-exported by
//! amb-plant and amb-config).

use std::ops::Range;

/// Format a number as an operator would write it: plain decimals in the
/// usual range, exponent notation for very small or large magnitudes, 12
/// significant digits at most (`0.0003`, `1e-5`, `3.14`, `1e7`).
pub fn format_number(v: f64) -> String {
    // 12 significant digits: hides binary noise such as 0.6799999999999999.
    let v: f64 = format!("{v:.11e}").parse().unwrap_or(v);
    format_number_in(v, 1e-4..1e7)
}

/// `v` as it is, in plain decimals when its magnitude is in `plain` (and
/// for 0, NaN and the infinities), else in exponent notation (`1e-5`,
/// `1e8`). [`format_number`] is this over `1e-4..1e7` after rounding to 12
/// significant digits; messages that print their values unrounded give
/// their own range.
pub fn format_number_in(v: f64, plain: Range<f64>) -> String {
    if v == 0.0 || !v.is_finite() || plain.contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_inside_the_range_exponent_outside() {
        assert_eq!(format_number_in(0.0, 1e-3..1e5), "0");
        assert_eq!(format_number_in(0.001, 1e-3..1e5), "0.001");
        assert_eq!(format_number_in(0.0009, 1e-3..1e5), "9e-4");
        assert_eq!(format_number_in(-1e5, 1e-3..1e5), "-1e5");
        assert_eq!(format_number_in(1e5, 1e-3..1e7), "100000");
        assert_eq!(format_number_in(f64::INFINITY, 1e-3..1e7), "inf");
        assert_eq!(format_number_in(f64::NAN, 1e-3..1e7), "NaN");
        assert_eq!(format_number(0.6799999999999999), "0.68");
        assert_eq!(format_number(1e-5), "1e-5");
        assert_eq!(format_number(-0.0003), "-0.0003");
    }
}
