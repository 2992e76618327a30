//! The core's one scalar bound, [`Scalar`]: what the learning loops need of a number, and nothing
//! more, so that the controller runs on floats and on fixed point alike.
//!
//! - Every `T: nalgebra::RealField + Copy` (`f32`, `f64`) is a [`Scalar`] through a blanket impl
//!   whose methods are exactly the `RealField` calls the core made before it had this trait, so
//!   float results are unchanged to the bit.
//! - [`crate::fixed_point::Fixed`] wraps a signed type of the `fixed` crate (`Fixed<I32F32>`,
//!   [`crate::fixed_point::Fix64`]) with checked arithmetic: an operation that overflows, or
//!   divides by zero, gives NaR ("not a real", the bit pattern of the format's minimum), which
//!   propagates like a NaN and which the core's existing non-finite checks catch.
//!
//! Why a trait of the core's own rather than simba's `partial_fixed_point_support`: simba's
//! fixed-point `RealField` wraps on overflow in release builds and panics in debug builds (the
//! `fixed` crate's plain operators), and panics or is unimplemented for several transcendental
//! functions; the tick must neither panic nor wrap. The core uses only `+ - * /`, negation,
//! comparison, `abs`, `sqrt` and constants, which the trait states, and nalgebra's static matrices
//! need only `nalgebra::Scalar` plus the closed arithmetic traits for the operations the core uses.

use nalgebra::{ClosedAddAssign, ClosedDivAssign, ClosedMulAssign, ClosedSubAssign, RealField, SMatrix};
use num_traits::{One, Zero};
use simba::scalar::ClosedNeg;

/// A number the controller can compute with (see the [module docs](self)).
///
/// Comparisons follow IEEE-754 for the special values: a NaN (floats) or a NaR (fixed point)
/// compares false with everything, so that `x <= limit` is false for a non-finite `x`.
pub trait Scalar:
    nalgebra::Scalar
    + Copy
    + PartialOrd
    + Zero
    + One
    + ClosedAddAssign
    + ClosedSubAssign
    + ClosedMulAssign
    + ClosedDivAssign
    + ClosedNeg
{
    /// Short name of the type, for reports (`"f32"`, `"i32f32"`).
    const NAME: &'static str;

    /// `x` in this type: rounded to nearest; for fixed point, NaN and infinities become NaR and a
    /// finite value beyond the range saturates to the largest value of its sign (so a limit of
    /// `1e12` in a configuration means "no limit" in a narrower format).
    fn from_f64(x: f64) -> Self;

    /// The value as an `f64` (NaN for a NaR).
    fn to_f64(self) -> f64;

    /// The magnitude.
    fn abs(self) -> Self;

    /// The square root (NaN or NaR for a negative value).
    fn sqrt(self) -> Self;

    /// False for NaN, infinities and NaR.
    fn is_finite(self) -> bool;

    /// The smaller of the two (as `RealField::min`).
    fn min(self, other: Self) -> Self;

    /// The larger of the two (as `RealField::max`).
    fn max(self, other: Self) -> Self;

    /// The largest finite value.
    fn max_finite() -> Self;

    /// True for types whose arithmetic can give a NaR ([`Self::is_nar`]); false for floats,
    /// so that the NaR checks compile to nothing there.
    const CAN_BE_NAR: bool = false;

    /// True if the value is the result of an overflow or a division by zero in fixed-point
    /// arithmetic (NaR). Always false for floats, whose overflow gives an infinity that the
    /// finiteness checks report on their own.
    #[inline(always)]
    fn is_nar(self) -> bool {
        false
    }

    /// `|m|_F^2`, the sum of the squares of the entries.
    #[inline]
    fn norm_squared<const R: usize, const C: usize>(m: &SMatrix<Self, R, C>) -> Self {
        m.iter().fold(Self::zero(), |acc, x| acc + *x * *x)
    }
}

impl<T: RealField + Copy> Scalar for T {
    const NAME: &'static str = if core::mem::size_of::<T>() == 4 { "f32" } else { "f64" };

    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        nalgebra::convert(x)
    }

    #[inline(always)]
    fn to_f64(self) -> f64 {
        nalgebra::try_convert::<T, f64>(self).unwrap_or(f64::NAN)
    }

    #[inline(always)]
    fn abs(self) -> Self {
        <T as nalgebra::ComplexField>::abs(self)
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        <T as nalgebra::ComplexField>::sqrt(self)
    }

    #[inline(always)]
    fn is_finite(self) -> bool {
        <T as nalgebra::ComplexField>::is_finite(&self)
    }

    #[inline(always)]
    fn min(self, other: Self) -> Self {
        <T as RealField>::min(self, other)
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        <T as RealField>::max(self, other)
    }

    #[inline(always)]
    fn max_finite() -> Self {
        <T as RealField>::max_value().unwrap_or_else(|| nalgebra::convert(1e30))
    }

    #[inline]
    fn norm_squared<const R: usize, const C: usize>(m: &SMatrix<Self, R, C>) -> Self {
        m.norm_squared()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_keep_their_realfield_behaviour() {
        assert_eq!(<f64 as Scalar>::from_f64(0.1), 0.1);
        assert_eq!(<f32 as Scalar>::from_f64(0.1), 0.1f32);
        assert_eq!(<f32 as Scalar>::NAME, "f32");
        assert_eq!(<f64 as Scalar>::NAME, "f64");
        assert!(!Scalar::is_finite(f64::NAN));
        assert!(!Scalar::is_nar(f64::INFINITY));
        assert_eq!(<f64 as Scalar>::max_finite(), f64::MAX);
        assert_eq!(Scalar::to_f64(1.5f32), 1.5);
    }
}
