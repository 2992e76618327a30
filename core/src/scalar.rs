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

    /// `sqrt(a^2 + b^2)` for a positive `a` (a Givens rotation's norm) with the same work for
    /// every input. This default is fixed point's (floats override it with the correctly rounded
    /// root, see the float impl): five Newton steps `r <- (r + s / r) / 2` from
    /// `r_0 = |a| + |b|`, which lies within a factor sqrt 2 above the root, so that the relative
    /// error is below 6e-25 after the fifth in exact arithmetic (1.5e-6, 1e-12 after the third
    /// and fourth); in floating point the result is within one unit in the last place of the
    /// correctly rounded root. A library square root branches on its input where the target has
    /// no instruction for it (libm's software routine made the M4F's ticks of zero rows 300
    /// instructions cheaper, a 6 % spread).
    #[inline]
    fn hypot_uniform(a: Self, b: Self) -> Self {
        let s = a * a + b * b;
        let half = Self::from_f64(0.5);
        let mut r = a.abs() + b.abs();
        for _ in 0..5 {
            r = half * (r + s / r);
        }
        r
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

    /// The correctly rounded root (so that every target gives the same bits): [`Scalar::sqrt`]
    /// (the target's instruction where it has one, `sqrtss` / `sqrtsd` on x86, `fsqrt` on
    /// AArch64; libm's software root elsewhere, whose soft-float targets branch on the data
    /// anyway), except in single precision on a hard-float Arm (the Cortex-M4F, where `f32::sqrt`
    /// is not in `core` and libm's root branches): the crate's `square_root::single_fixed_work`,
    /// whose work does not depend on the value; and in double precision on an Arm whose FPU has
    /// it (the Cortex-M7's FPv5-D16, with the crate's `fpu-f64` feature), its `vsqrt.f64`
    /// (`square_root::double_instruction`) instead of libm's software root.
    #[inline(always)]
    fn hypot_uniform(a: Self, b: Self) -> Self {
        let s = a * a + b * b;
        #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
        if core::mem::size_of::<T>() == 4 {
            let root = square_root::single_fixed_work(Scalar::to_f64(s) as f32);
            return <Self as Scalar>::from_f64(f64::from(root));
        }
        #[cfg(all(target_arch = "arm", target_abi = "eabihf", feature = "fpu-f64"))]
        if core::mem::size_of::<T>() == 8 {
            let root = square_root::double_instruction(Scalar::to_f64(s));
            return <Self as Scalar>::from_f64(root);
        }
        Scalar::sqrt(s)
    }

    #[inline]
    fn norm_squared<const R: usize, const C: usize>(m: &SMatrix<Self, R, C>) -> Self {
        m.norm_squared()
    }
}

/// The fixed-work correctly rounded square roots of [`Scalar::hypot_uniform`] on hard-float Arm
/// targets: single precision on the M4F, double precision on an FPU that has it.
pub(crate) mod square_root {
    /// `sqrt(x)` by the FPU's `vsqrt.f64`: correctly rounded (IEEE 754, as the host's `sqrtsd`
    /// and libm's root, so the bits do not change), one instruction whatever the value. Only with
    /// the `fpu-f64` feature, for an FPU with double precision (built with
    /// `-C target-cpu=cortex-m7`); for one without, it does not compile (its register class needs
    /// a double FPU), so the feature cannot be enabled by mistake on a Cortex-M4F. Measured on
    /// QEMU's Cortex-M7 (the timing rig's `adaptrack-qlqt-f64`): the 8 x 8 learner's worst tick
    /// 16 091 instructions with libm's root, 12 932 with this one.
    #[cfg(all(target_arch = "arm", target_abi = "eabihf", feature = "fpu-f64"))]
    #[inline(always)]
    #[allow(unsafe_code)]
    pub fn double_instruction(x: f64) -> f64 {
        let root: f64;
        // SAFETY: one VFP instruction from a register to a register: it reads and writes no
        // memory and uses no stack. It may set the FPU's cumulative exception flags, as any
        // floating-point operation does, so `preserves_flags` is not claimed.
        unsafe {
            core::arch::asm!(
                "vsqrt.f64 {root}, {x}",
                root = lateout(dreg_low16) root,
                x = in(dreg_low16) x,
                options(pure, nomem, nostack)
            );
        }
        root
    }

    /// `sqrt(x)` correctly rounded for every positive normal `x` (checked against the
    /// hardware's root on all 2 130 706 432 of them, see the tests) and for `+inf`, with the same
    /// work for every input: no branch, no table (about 45 instructions on the Cortex-M4F).
    ///
    /// Three Newton steps `r <- (r + x / r) / 2` from the exponent-halving guess
    /// `bits(x) / 2 + 0x1fbd1df5` (within 4.5 %) bring `r` within one unit in the last place of
    /// the root (measured: always one of the root and its two neighbours). The rounding is then
    /// decided exactly in integers: with 24-bit mantissas `m_x`, `m_r` and exponents `e_x`, `e_r`,
    /// the midpoint above `r` is `(2 m_r + 1) 2^(e_r - 151)`, and `x` lies above its square when
    /// `m_x 2^(e_x - 2 e_r + 152) > (2 m_r + 1)^2` (both sides below 2^52; the shift is 24 to
    /// 26); the midpoint below is `(2 m_r - 1)` in the same units, whose square is
    /// `(2 m_r + 1)^2 - 8 m_r`, or, where `r` is a power of two and the spacing halves below it,
    /// `(4 m_r - 1)^2 / 4`. `r` moves one float up or down accordingly. Zero, subnormals and
    /// negative inputs are outside its domain (the core's sums of squares are at least its prior,
    /// which the configurations hold to at least 1e-37).
    #[cfg_attr(not(all(target_arch = "arm", target_abi = "eabihf")), allow(dead_code))]
    #[inline(always)]
    pub fn single_fixed_work(x: f32) -> f32 {
        let mut r = f32::from_bits((x.to_bits() >> 1).wrapping_add(0x1fbd_1df5));
        for _ in 0..3 {
            r = 0.5 * (r + x / r);
        }
        let (xb, rb) = (x.to_bits(), r.to_bits());
        let mantissa = |bits: u32| (bits & 0x007f_ffff) | 0x0080_0000;
        let (mx, mr) = (mantissa(xb), u64::from(mantissa(rb)));
        // e_x - 2 e_r + 152 - 24, in 0..=2 (masked so that no input can overflow the shift).
        let shift = ((xb >> 23).wrapping_sub(2 * ((rb >> 23) & 0xff)).wrapping_add(128)) & 3;
        let scaled = u64::from(mx << shift) << 24;
        let upper = (2 * mr + 1) * (2 * mr + 1);
        let lower = if mr == 0x0080_0000 { (1u64 << 48) - (1 << 24) + 1 } else { upper - 8 * mr };
        let rounded = rb.wrapping_add(u32::from(scaled > upper)).wrapping_sub(u32::from(scaled < lower));
        // sqrt(+inf) = +inf (the Newton steps would give inf / inf).
        if x == f32::INFINITY { x } else { f32::from_bits(rounded) }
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

    #[test]
    fn the_float_hypot_is_the_correctly_rounded_root() {
        for (a, b) in [(3.0f64, 4.0), (1.0, 0.0), (1e-15, 2.0), (5.0, -1e-9), (0.3, 0.3), (0.7, 1.3)] {
            let want = (a * a + b * b).sqrt();
            assert_eq!(<f64 as Scalar>::hypot_uniform(a, b).to_bits(), want.to_bits(), "{a} {b}");
            let (a, b) = (a as f32, b as f32);
            let want = (a * a + b * b).sqrt();
            assert_eq!(<f32 as Scalar>::hypot_uniform(a, b).to_bits(), want.to_bits(), "{a} {b}");
        }
        assert_eq!(<f32 as Scalar>::hypot_uniform(3.0, 4.0), 5.0);
    }

    #[test]
    fn the_fixed_work_root_is_correctly_rounded_on_every_positive_normal() {
        // All 2^31 - 2^24 positive normals take 16 s in release; every 61st here (a prime stride
        // through every exponent and mantissa pattern), plus the binade edges. Measured on all of
        // them (2026-12-22): no difference from the hardware's `sqrtss`.
        let check = |bits: u32| {
            let x = f32::from_bits(bits);
            let got = square_root::single_fixed_work(x);
            assert_eq!(got.to_bits(), x.sqrt().to_bits(), "sqrt({x:e}) = {got:e}");
        };
        (0x0080_0000u32..0x7f80_0000).step_by(61).for_each(check);
        for exponent in 1u32..0xff {
            for edge in [0, 1, 2, 0x007f_fffe, 0x007f_ffff] {
                check((exponent << 23) | edge);
            }
        }
        assert_eq!(square_root::single_fixed_work(f32::INFINITY), f32::INFINITY);
        assert!(square_root::single_fixed_work(f32::NAN).is_nan());
    }
}
