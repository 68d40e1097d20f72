//! The scalar type of states, twists and geometry: `f64` (the default) or `f32`.

#[allow(unused_imports)]
use crate::prelude::*;

use nalgebra::RealField;

/// A floating-point scalar that vislink's traits, buffers and estimator are generic over:
/// `f64`, the default everywhere (a trait named without its parameter, `dyn Feature`, is
/// `dyn Feature<f64>`), or `f32`, for controllers whose FPU is single precision and for
/// dense clouds (twice the SIMD lanes, half the memory traffic).
///
/// The arithmetic is nalgebra's [`RealField`] (itself built on num-traits: `FromPrimitive`,
/// `Signed`, ...), which the geometry needs (`Isometry3<T>`, rotations, the SE(3)
/// exponential) and which works without the standard library. Precisions never mix
/// silently: a `Feature<f32>` takes `f32` states, and an `f64` value enters `f32` code only
/// through [`Scalar::of`] or [`convert`].
///
/// ```
/// use vislink_core::Scalar;
/// assert_eq!(f32::of(0.1), 0.1f32);
/// assert_eq!(0.1f32.as_f64(), 0.1f32 as f64);
/// assert_eq!(<f32 as Scalar>::NAME, "f32");
/// ```
///
/// Mixing precisions does not compile: an `f64` twist is not an `f32` one.
///
/// ```compile_fail
/// use vislink_core::Twist;
/// let twist: Twist<f32> = Twist::<f64>::zero();
/// ```
pub trait Scalar: RealField + Copy + Default {
    /// The precision's name in setups and scenarios (`precision = "f32"`).
    const NAME: &'static str;

    /// `x` rounded to the nearest value of this type (exact for `f64`).
    fn of(x: f64) -> Self;

    /// The value as an `f64` (exact for both types): what errors and reports carry.
    fn as_f64(self) -> f64;

    /// Whether the value is NaN (the one value unordered with itself).
    #[inline(always)]
    fn is_nan(self) -> bool {
        self.partial_cmp(&self).is_none()
    }

    /// `self · a + b` rounded once (the fused multiply-add), for the kernels of the
    /// AVX2+FMA path ([`crate::simd`]), where it compiles to one packed FMA instruction.
    /// Without the standard library it is nalgebra's software `mul_add`.
    #[inline(always)]
    fn fused_mul_add(self, a: Self, b: Self) -> Self {
        nalgebra::ComplexField::mul_add(self, a, b)
    }
}

impl Scalar for f64 {
    const NAME: &'static str = "f64";

    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }

    #[inline(always)]
    fn as_f64(self) -> f64 {
        self
    }

    #[cfg(feature = "std")]
    #[inline(always)]
    fn fused_mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
}

impl Scalar for f32 {
    const NAME: &'static str = "f32";

    #[inline(always)]
    fn of(x: f64) -> Self {
        x as f32
    }

    #[inline(always)]
    fn as_f64(self) -> f64 {
        self as f64
    }

    #[cfg(feature = "std")]
    #[inline(always)]
    fn fused_mul_add(self, a: Self, b: Self) -> Self {
        f32::mul_add(self, a, b)
    }
}

/// Converts `from` into `to` element by element ([`Scalar::of`] of each value's `f64`):
/// the explicit way to hand an `f64` state to an `f32` estimator, or back.
///
/// # Errors
/// [`CoreError::DimensionMismatch`](crate::CoreError::DimensionMismatch) on unequal lengths.
pub fn convert<A: Scalar, B: Scalar>(from: &[A], to: &mut [B]) -> Result<(), crate::CoreError> {
    crate::CoreError::check_len("converted values", from.len(), to)?;
    for (t, f) in to.iter_mut().zip(from) {
        *t = B::of(f.as_f64());
    }
    Ok(())
}
