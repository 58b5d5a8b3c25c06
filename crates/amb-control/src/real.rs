//! The float type of the controller's per-sample arithmetic.
//!
//! The parameters are `f64` (the configuration domain) and every
//! coefficient is designed in `f64` once, in the constructors; the state and
//! the per-sample arithmetic are in `R: Real`, `f64` (the default, the
//! simulation) or `f32` (firmware on a single-precision FPU such as a
//! Cortex-M4F/M7). `libm` supplies the few functions `core` lacks without
//! `std`.
use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point type the controller core can run in: `f32` or `f64`.
pub trait Real:
    Copy
    + Debug
    + Default
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Send
    + Sync
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Round an `f64` to this type (to nearest; exact for `f64`).
    fn from_f64(x: f64) -> Self;
    /// Widen to `f64` (exact).
    fn to_f64(self) -> f64;
    /// `|x|`.
    fn abs(self) -> Self;
    /// Square root (`libm`).
    fn sqrt(self) -> Self;
    /// Tangent (`libm`).
    fn tan(self) -> Self;
    /// Round half away from zero (`libm`).
    fn round(self) -> Self;
    /// Whether finite (not NaN, not infinite).
    fn is_finite(self) -> bool;
    /// Whether NaN.
    fn is_nan(self) -> bool;
    /// The larger of two (`f64::max`/`f32::max`: a NaN operand loses).
    fn max(self, other: Self) -> Self;
    /// The smaller of two (`f64::min`/`f32::min`: a NaN operand loses).
    fn min(self, other: Self) -> Self;
}

/// `Real` for `f32` and `f64`: the `libm` functions of that width, the
/// standard `is_finite`/`is_nan`/`max`/`min` (`f64::max`/`min` as before
/// this trait existed: a bit-identical f64 path), `as` for the
/// conversions (exact for `f64`, to nearest for `f32`).
macro_rules! impl_real {
    ($t:ident, $abs:ident, $sqrt:ident, $tan:ident, $round:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline]
            #[allow(clippy::unnecessary_cast)]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            #[allow(clippy::unnecessary_cast)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn abs(self) -> Self {
                libm::$abs(self)
            }
            #[inline]
            fn sqrt(self) -> Self {
                libm::$sqrt(self)
            }
            #[inline]
            fn tan(self) -> Self {
                libm::$tan(self)
            }
            #[inline]
            fn round(self) -> Self {
                libm::$round(self)
            }
            #[inline]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
            #[inline]
            fn is_nan(self) -> bool {
                $t::is_nan(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                $t::max(self, other)
            }
            #[inline]
            fn min(self, other: Self) -> Self {
                $t::min(self, other)
            }
        }
    };
}

impl_real!(f64, fabs, sqrt, tan, round);
impl_real!(f32, fabsf, sqrtf, tanf, roundf);
