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

/// `Real` for `f32` and `f64`: the `libm` functions of that width
/// (`libm`), the standard `is_finite`/`is_nan` (`test`) and `max`/`min`
/// (`binary`; `f64::max`/`min` as before this trait existed: a
/// bit-identical f64 path), `as` into the type (exact for `f64`, to
/// nearest for `f32`) and `f64::from` out of it (exact).
macro_rules! impl_real {
    ($t:ident, libm: [$($m:ident => $f:ident),*], test: [$($p:ident),*], binary: [$($b:ident),*]) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline]
            #[allow(clippy::unnecessary_cast)]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                f64::from(self)
            }
            $(#[inline] fn $m(self) -> Self { libm::$f(self) })*
            $(#[inline] fn $p(self) -> bool { $t::$p(self) })*
            $(#[inline] fn $b(self, other: Self) -> Self { $t::$b(self, other) })*
        }
    };
}

impl_real!(
    f64,
    libm: [abs => fabs, sqrt => sqrt, tan => tan, round => round],
    test: [is_finite, is_nan],
    binary: [max, min]
);
impl_real!(
    f32,
    libm: [abs => fabsf, sqrt => sqrtf, tan => tanf, round => roundf],
    test: [is_finite, is_nan],
    binary: [max, min]
);
