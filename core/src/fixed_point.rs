//! Fixed-point scalars for microcontrollers without a floating-point unit (Cortex-M0/M0+/M3).
//!
//! [`Fixed<F>`] wraps a signed fixed-point type `F` of the `fixed` crate and implements
//! [`Scalar`] with **checked** arithmetic: no operation panics or wraps. An
//! addition, subtraction, multiplication, negation or `abs` whose exact result leaves the format,
//! and a division by zero or beyond the range, gives **NaR** ("not a real", the bit pattern of
//! `F::MIN`, which is therefore not a number: the usable range is the symmetric `[-MAX, MAX]`).
//! NaR behaves like a float's NaN: every operation with a NaR operand gives NaR, every comparison
//! with it is false, and [`Scalar::is_finite`] is false for it. So the
//! core's existing checks handle it without a line of fixed-point-specific code in the learning
//! loops: a critic or actor update holding a NaR fails its health check and is not committed (the
//! `*_REJECTED` flags), a NaR command is a `COMMAND_FAULT` and gets the safe command, and the
//! controller raises [`Status::FIXED_NAR`](crate::Status::FIXED_NAR) on every tick in which a
//! NaR occurred. Learned weights never hold a NaR.
//!
//! Why NaR and not clamping to `+-MAX`: a clamped intermediate is a wrong number that looks right
//! (a clamped `1 + |phi|^2` gives a critic step that is too large, and the next tick computes
//! with it); NaR makes the whole dependent result invalid, so it is refused rather than committed,
//! and the status says why. Conversions from `f64` ([`Scalar::from_f64`])
//! do clamp finite values (a configured limit of 1e12 means "no limit" in I32F32), and turn NaN
//! and infinities into NaR.
//!
//! # Formats
//!
//! One format for every quantity keeps the code free of conversions: [`Fix64`] = I32F32 (range
//! +-2.1e9, resolution 2.3e-10) carries every quantity of the paper's example with a head room
//! above 100 (the ranges it was chosen from, measured by `tests/tests/fixed_point.rs`, are tabled
//! with that plant's presets). [`Fix32`] = I16F16 (range 32768, resolution 1.5e-5) is too narrow
//! for the squared norms of the normalised critic step and rounds the smallest steps to zero.

use core::cmp::Ordering;
use core::fmt;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use fixed::traits::FixedSigned;
use fixed::types::{I16F16, I32F32};

use crate::scalar::Scalar;
use crate::snapshot::SnapshotScalar;

/// A signed fixed-point number with checked arithmetic (see the [module docs](self)).
#[derive(Clone, Copy, Default)]
#[repr(transparent)]
pub struct Fixed<F>(F);

/// 64-bit fixed point with 32 integer and 32 fractional bits: range +-2.1e9, resolution 2.3e-10.
/// The format that carries the tracker and the robust optimizer (see the [module docs](self)).
pub type Fix64 = Fixed<I32F32>;

/// 32-bit fixed point with 16 integer and 16 fractional bits: range +-32768, resolution 1.5e-5.
/// Too narrow for the normalised critic step (`|phi|^2` reaches 1.5e6, the step 6.8e-8); kept to show
/// that with numbers.
pub type Fix32 = Fixed<I16F16>;

impl<F: FixedSigned> Fixed<F> {
    /// Not a real: the result of an overflow or of a division by zero.
    pub const NAR: Self = Fixed(F::MIN);
    /// The largest value.
    pub const MAX: Self = Fixed(F::MAX);
    /// Zero.
    pub const ZERO: Self = Fixed(F::ZERO);
    /// The smallest positive value (one unit in the last place).
    pub const DELTA: Self = Fixed(F::DELTA);

    /// Wraps a value of the `fixed` crate (`F::MIN` is NaR).
    pub const fn from_fixed(value: F) -> Self {
        Fixed(value)
    }

    /// The value of the `fixed` crate (`F::MIN` for NaR).
    pub const fn to_fixed(self) -> F {
        self.0
    }

    /// True for NaR.
    #[inline(always)]
    pub fn is_nar(self) -> bool {
        self.0 == F::MIN
    }

    /// The result of a checked operation: NaR on overflow or if it landed on `F::MIN`.
    #[inline(always)]
    fn checked(result: Option<F>) -> Self {
        match result {
            Some(v) if v != F::MIN => Fixed(v),
            _ => Self::NAR,
        }
    }

    /// `op(a, b)`, or NaR if either operand is NaR or the result overflows.
    #[inline(always)]
    fn binary(a: Self, b: Self, op: impl FnOnce(F, F) -> Option<F>) -> Self {
        if a.is_nar() | b.is_nar() { Self::NAR } else { Self::checked(op(a.0, b.0)) }
    }

    /// The smallest value, `-MAX` (`F::MIN` is NaR).
    pub fn lowest() -> Self {
        Fixed(F::MIN + F::DELTA)
    }

    fn from_f64_value(x: f64) -> Self {
        if !x.is_finite() {
            return Self::NAR;
        }
        let v = F::saturating_from_num(x);
        if v == F::MIN { Self::lowest() } else { Fixed(v) }
    }

    fn to_f64_value(self) -> f64 {
        if self.is_nar() { f64::NAN } else { self.0.to_num::<f64>() }
    }
}

impl<F: FixedSigned> Add for Fixed<F> {
    type Output = Self;
    #[inline]
    fn add(self, rhs: Self) -> Self {
        Self::binary(self, rhs, F::checked_add)
    }
}

impl<F: FixedSigned> Sub for Fixed<F> {
    type Output = Self;
    #[inline]
    fn sub(self, rhs: Self) -> Self {
        Self::binary(self, rhs, F::checked_sub)
    }
}

impl<F: FixedSigned> Mul for Fixed<F> {
    type Output = Self;
    #[inline]
    fn mul(self, rhs: Self) -> Self {
        Self::binary(self, rhs, F::checked_mul)
    }
}

/// Division of the formats [`Fixed`] supports, with the same work for every pair of operands.
///
/// The `fixed` crate's `checked_div` divides a double-width integer by compiler-builtins'
/// `__divti3` / `__divdi3`, whose loops and fast paths depend on the operands: measured on the
/// Cortex-M3, the three divisions of the tracker's greedy gain took 11 428 to 12 472 instructions
/// from one tick to the next. [`FixedDivision::checked_div_fixed_work`] is a restoring long
/// division of the magnitudes, one quotient bit an iteration, a fixed number of iterations, with
/// the conditional subtraction done by a mask. Its result is the `fixed` crate's `checked_div`
/// (the quotient truncated toward zero; `None` for a zero divisor or a quotient out of range),
/// except that a quotient of exactly `F::MIN` gives `None` here (it is NaR either way): the unit
/// tests compare the two bit for bit, and [`Fixed`]'s `/` against exact i128 arithmetic.
pub trait FixedDivision: Sized {
    /// `self / rhs` truncated toward zero, or `None` if `rhs` is zero or the quotient does not fit.
    fn checked_div_fixed_work(self, rhs: Self) -> Option<Self>;
}

macro_rules! fixed_division_impl {
    ($fixed:ty, $bits:ty, $unsigned:ty, $frac:literal) => {
        impl FixedDivision for $fixed {
            #[inline]
            fn checked_div_fixed_work(self, rhs: Self) -> Option<Self> {
                const WIDTH: u32 = <$unsigned>::BITS;
                let (a, b) = (self.to_bits(), rhs.to_bits());
                let negative = (a < 0) ^ (b < 0);
                let (a, d) = (a.unsigned_abs(), b.unsigned_abs());
                // The dividend |a| 2^FRAC as two words: high (< 2^(WIDTH - FRAC)) and low.
                let high = a >> (WIDTH - $frac);
                let low = a << $frac;
                // The quotient fits in WIDTH bits iff high < d (false for d = 0). When it does, the
                // remainder stays below d <= 2^(WIDTH - 1), so shifting it left by one loses no bit;
                // when it does not, bits shift out harmlessly and the result is discarded.
                let fits = high < d;
                // One word holds the dividend's low bits not yet brought down (at the top) and the
                // quotient bits found so far (at the bottom): each step moves both along by one.
                let mut remainder = high;
                let mut quotient = low;
                for _ in 0..WIDTH {
                    remainder = (remainder << 1) | (quotient >> (WIDTH - 1));
                    let take = <$unsigned>::from(remainder >= d);
                    remainder = remainder.wrapping_sub(d & take.wrapping_neg());
                    quotient = (quotient << 1) | take;
                }
                // |q| must be at most MAX (q = 2^(WIDTH-1) would be MIN, which is NaR anyway).
                let magnitude = <$bits>::try_from(quotient).ok().filter(|_| fits)?;
                Some(<$fixed>::from_bits(if negative { -magnitude } else { magnitude }))
            }
        }
    };
}

fixed_division_impl!(I32F32, i64, u64, 32);
fixed_division_impl!(I16F16, i32, u32, 16);

impl<F: FixedSigned + FixedDivision> Div for Fixed<F> {
    type Output = Self;
    #[inline]
    fn div(self, rhs: Self) -> Self {
        Self::binary(self, rhs, F::checked_div_fixed_work)
    }
}

impl<F: FixedSigned> Neg for Fixed<F> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        // -NaR = -F::MIN overflows: NaR again.
        Self::checked(self.0.checked_neg())
    }
}

impl<F: FixedSigned> AddAssign for Fixed<F> {
    #[inline]
    fn add_assign(&mut self, rhs: Self) {
        *self = *self + rhs;
    }
}

impl<F: FixedSigned> SubAssign for Fixed<F> {
    #[inline]
    fn sub_assign(&mut self, rhs: Self) {
        *self = *self - rhs;
    }
}

impl<F: FixedSigned> MulAssign for Fixed<F> {
    #[inline]
    fn mul_assign(&mut self, rhs: Self) {
        *self = *self * rhs;
    }
}

impl<F: FixedSigned + FixedDivision> DivAssign for Fixed<F> {
    #[inline]
    fn div_assign(&mut self, rhs: Self) {
        *self = *self / rhs;
    }
}

/// Equality as for floats: NaR equals nothing, itself included.
impl<F: FixedSigned> PartialEq for Fixed<F> {
    #[inline]
    fn eq(&self, other: &Self) -> bool {
        (self.0 == other.0) & !self.is_nar()
    }
}

/// Ordering as for floats: NaR is unordered.
impl<F: FixedSigned> PartialOrd for Fixed<F> {
    #[inline]
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        if self.is_nar() | other.is_nar() { None } else { Some(self.0.cmp(&other.0)) }
    }
}

impl<F: FixedSigned> num_traits::Zero for Fixed<F> {
    #[inline]
    fn zero() -> Self {
        Self::ZERO
    }
    #[inline]
    fn is_zero(&self) -> bool {
        self.0 == F::ZERO
    }
}

impl<F: FixedSigned> num_traits::One for Fixed<F> {
    #[inline]
    fn one() -> Self {
        F::TRY_ONE.map_or(Self::MAX, Fixed)
    }
}

impl<F: FixedSigned> fmt::Debug for Fixed<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_nar() { f.write_str("NaR") } else { fmt::Display::fmt(&self.0, f) }
    }
}

impl<F: FixedSigned> fmt::Display for Fixed<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

#[cfg(feature = "defmt")]
impl<F: FixedSigned> defmt::Format for Fixed<F> {
    fn format(&self, f: defmt::Formatter<'_>) {
        if self.is_nar() {
            defmt::write!(f, "NaR");
        } else {
            defmt::write!(f, "{=f64}", self.to_f64_value());
        }
    }
}

macro_rules! scalar_impl {
    ($fixed:ty, $name:literal, $bytes:literal, $tag:literal) => {
        impl Scalar for Fixed<$fixed> {
            const NAME: &'static str = $name;
            const CAN_BE_NAR: bool = true;

            #[inline]
            fn from_f64(x: f64) -> Self {
                Self::from_f64_value(x)
            }

            #[inline]
            fn to_f64(self) -> f64 {
                self.to_f64_value()
            }

            #[inline]
            fn abs(self) -> Self {
                Self::checked(self.0.checked_abs())
            }

            #[inline]
            fn sqrt(self) -> Self {
                if self.is_nar() { Self::NAR } else { Self::checked(self.0.checked_sqrt()) }
            }

            #[inline(always)]
            fn is_finite(self) -> bool {
                !self.is_nar()
            }

            #[inline]
            fn min(self, other: Self) -> Self {
                if self.is_nar() | other.is_nar() {
                    Self::NAR
                } else if other.0 < self.0 {
                    other
                } else {
                    self
                }
            }

            #[inline]
            fn max(self, other: Self) -> Self {
                if self.is_nar() | other.is_nar() {
                    Self::NAR
                } else if other.0 > self.0 {
                    other
                } else {
                    self
                }
            }

            #[inline(always)]
            fn max_finite() -> Self {
                Self::MAX
            }

            #[inline(always)]
            fn is_nar(self) -> bool {
                self.is_nar()
            }
        }

        impl SnapshotScalar for Fixed<$fixed> {
            const BYTES: usize = $bytes;
            const TAG: u8 = $tag;
            fn write_le(self, out: &mut [u8]) {
                if let Some(dst) = out.get_mut(..$bytes) {
                    dst.copy_from_slice(&self.0.to_bits().to_le_bytes());
                }
            }
            fn read_le(bytes: &[u8]) -> Option<Self> {
                let bits = bytes.get(..$bytes)?.try_into().ok()?;
                Some(Fixed(<$fixed>::from_le_bytes(bits)))
            }
        }

        impl From<Fixed<$fixed>> for f64 {
            fn from(x: Fixed<$fixed>) -> f64 {
                x.to_f64_value()
            }
        }
    };
}

scalar_impl!(I32F32, "i32f32", 8, 3);
scalar_impl!(I16F16, "i16f16", 4, 4);

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    fn f(x: f64) -> Fix64 {
        Fix64::from_f64(x)
    }

    #[test]
    fn arithmetic_matches_the_reals_within_a_unit_in_the_last_place() {
        let ulp = Fix64::DELTA.to_f64();
        assert_eq!(ulp, 2f64.powi(-32));
        assert!(((f(1.5) * f(-2.25)).to_f64() + 3.375).abs() <= ulp);
        assert!(((f(1.0) / f(3.0)).to_f64() - 1.0 / 3.0).abs() <= ulp);
        assert_eq!((f(2.0) + f(-0.5)).to_f64(), 1.5);
        assert_eq!((f(2.0) - f(0.5)).to_f64(), 1.5);
        assert_eq!((-f(2.0)).to_f64(), -2.0);
        assert!((Scalar::sqrt(f(2.0)).to_f64() - 2f64.sqrt()).abs() <= ulp);
        assert_eq!(Scalar::abs(f(-3.0)).to_f64(), 3.0);
        assert_eq!(<Fix64 as num_traits::One>::one().to_f64(), 1.0);
    }

    #[test]
    fn overflow_and_division_by_zero_give_nar_which_propagates() {
        let max = Fix64::MAX;
        assert!((max + Fix64::DELTA).is_nar());
        assert!((Fix64::lowest() - Fix64::DELTA).is_nar());
        assert!((max * f(2.0)).is_nar());
        assert!((f(1.0) / Fix64::ZERO).is_nar());
        assert!((max / f(0.5)).is_nar());
        assert!(Scalar::sqrt(f(-1.0)).is_nar());
        let nar = Fix64::NAR;
        for x in [f(0.0), f(1.0), f(-7.5), max, Fix64::lowest()] {
            assert!((nar + x).is_nar() && (x + nar).is_nar());
            assert!((nar - x).is_nar() && (x - nar).is_nar());
            assert!((nar * x).is_nar() && (x * nar).is_nar());
            assert!((nar / x).is_nar() && (x / nar).is_nar());
            assert!(nar.partial_cmp(&x).is_none() && x.partial_cmp(&nar).is_none() && nar != x);
        }
        assert!((-nar).is_nar() && Scalar::abs(nar).is_nar() && nar != nar);
        assert!(!Scalar::is_finite(nar) && Scalar::is_nar(nar));
        assert!(Scalar::to_f64(nar).is_nan());
    }

    #[test]
    fn conversions_clamp_finite_values_and_turn_nan_and_infinities_into_nar() {
        assert_eq!(f(1e12), Fix64::MAX);
        assert_eq!(f(-1e12), Fix64::lowest());
        assert!(f(f64::NAN).is_nar() && f(f64::INFINITY).is_nar() && f(f64::NEG_INFINITY).is_nar());
        assert_eq!(Fix32::from_f64(1e6), Fix32::MAX);
        assert_eq!(Fix64::lowest().to_f64(), -Fix64::MAX.to_f64());
        assert_eq!(<Fix64 as Scalar>::NAME, "i32f32");
        assert_eq!(<Fix32 as Scalar>::NAME, "i16f16");
    }

    #[test]
    fn fixed_work_division_matches_the_fixed_crate_at_the_edges() {
        let edges =
            [i64::MAX, i64::MIN + 1, 1, -1, 0, 1 << 32, -(1 << 32), 1 << 31, 3 << 32, 1 << 62, -(1 << 62)];
        for a in edges {
            for b in edges {
                let (x, y) = (I32F32::from_bits(a), I32F32::from_bits(b));
                let reference = x.checked_div(y).filter(|q| *q != I32F32::MIN);
                assert_eq!(x.checked_div_fixed_work(y), reference, "{x} / {y}");
            }
        }
        let edges =
            [i32::MAX, i32::MIN + 1, 1, -1, 0, 1 << 16, -(1 << 16), 1 << 15, 3 << 16, 1 << 30, -(1 << 30)];
        for a in edges {
            for b in edges {
                let (x, y) = (I16F16::from_bits(a), I16F16::from_bits(b));
                let reference = x.checked_div(y).filter(|q| *q != I16F16::MIN);
                assert_eq!(x.checked_div_fixed_work(y), reference, "{x} / {y}");
            }
        }
    }

    #[test]
    fn snapshot_bytes_round_trip() {
        let mut buf = [0u8; 8];
        f(-12.625).write_le(&mut buf);
        assert_eq!(Fix64::read_le(&buf), Some(f(-12.625)));
        assert_eq!(Fix64::read_le(&buf[..7]), None);
    }

    /// Operand bits: any pattern a third of the time (sums and differences in range half the
    /// time, products almost never), magnitudes below 2^40 (products in range) and below 2^20
    /// (fractions, products that round) the rest, so every branch of the exactness checks runs.
    fn operand_bits() -> impl Strategy<Value = i64> {
        prop_oneof![any::<i64>(), -(1i64 << 40)..(1i64 << 40), -(1i64 << 20)..(1i64 << 20)]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, rng_seed: RngSeed::Fixed(6), .. ProptestConfig::default() })]
        /// The fixed-work division gives the `fixed` crate's result bit for bit (`F::MIN`, NaR,
        /// counted as no result), in both formats.
        #[test]
        fn fixed_work_division_is_the_fixed_crates(a in any::<i64>(), b in any::<i64>(), small in any::<bool>()) {
            // Small divisors and dividends too, where the quotient's range matters most.
            let (a, b) = if small { (a >> 24, b >> 40) } else { (a, b) };
            prop_assume!(a != i64::MIN && b != i64::MIN);
            let (x, y) = (I32F32::from_bits(a), I32F32::from_bits(b));
            let reference = x.checked_div(y).filter(|q| *q != I32F32::MIN);
            prop_assert_eq!(x.checked_div_fixed_work(y), reference, "{} / {}", x, y);
            // I16F16 operands of their own: full range, or small (the `small` shifts above would
            // leave an I16F16 divisor of 0 or -1 only).
            let (a, b) = if small { ((a >> 8) as i32, (b >> 8) as i32) } else { ((a >> 32) as i32, (b >> 32) as i32) };
            prop_assume!(a != i32::MIN && b != i32::MIN);
            let (x, y) = (I16F16::from_bits(a), I16F16::from_bits(b));
            let reference = x.checked_div(y).filter(|q| *q != I16F16::MIN);
            prop_assert_eq!(x.checked_div_fixed_work(y), reference, "{} / {}", x, y);
        }

        /// Any two bit patterns: every operation returns either the real result to within one unit
        /// in the last place, or NaR, and NaR exactly when the real result is out of range (or an
        /// operand was NaR, or the divisor zero). Never a wrapped value. The reference is exact
        /// integer arithmetic on the bits (i128).
        #[test]
        fn operations_are_exact_or_nar_never_wrapped(a in operand_bits(), b in operand_bits()) {
            let (x, y) = (Fixed(I32F32::from_bits(a)), Fixed(I32F32::from_bits(b)));
            let either_nar = x.is_nar() || y.is_nar();
            let (a, b) = (i128::from(a), i128::from(b));
            let max = i128::from(i64::MAX);
            let one = 1i128 << 32;
            // (result, exact result times 2^32, so that one unit in the last place is 2^32).
            let cases = [(x + y, (a + b) * one), (x - y, (a - b) * one), (x * y, a * b)];
            for (got, exact) in cases {
                let exact_bits_floor = exact.div_euclid(one);
                if either_nar || exact_bits_floor.abs() > max + 1 {
                    prop_assert!(got.is_nar(), "{x:?} {y:?} -> {got:?}");
                } else if exact_bits_floor.abs() < max - 1 {
                    prop_assert!(!got.is_nar(), "{x:?} {y:?} -> NaR");
                    let got = i128::from(got.0.to_bits()) * one;
                    prop_assert!((got - exact).abs() < one, "{x:?} {y:?}: off by more than one ulp");
                }
            }
            let q = x / y;
            if either_nar || b == 0 {
                prop_assert!(q.is_nar());
            } else {
                let exact_floor = (a * one).div_euclid(b);
                if exact_floor.abs() > max + 1 {
                    prop_assert!(q.is_nar(), "{x:?} / {y:?} -> {q:?}");
                } else if exact_floor.abs() < max - 1 {
                    prop_assert!(!q.is_nar(), "{x:?} / {y:?} -> NaR");
                    // |q b - a 2^32| < |b|: within one unit in the last place.
                    let qb = i128::from(q.0.to_bits()) * b;
                    prop_assert!((qb - a * one).abs() < b.abs(), "{x:?} / {y:?} -> {q:?}");
                }
            }
        }
    }
}
