//! Small fixed-size linear-algebra helpers shared by the learning loops.
//!
//! Everything here has a trip count fixed by the const-generic sizes and no early exit, so in the
//! source a tick that calls it does the same work whatever the data. The compiler may still turn a
//! select into a branch ([`commit_if_opaque`] says where it did); what the compiled tick does is
//! measured by the timing tests (`tests/tests/timing_mcu.rs`). Element access goes through `get`,
//! which cannot panic (the fallback is unreachable for in-range indices and optimises away).

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::status::Status;

/// Converts an `f64` constant into the scalar type.
#[inline(always)]
pub(crate) fn c<T: Scalar>(x: f64) -> T {
    T::from_f64(x)
}

/// Element `(i, j)` of `m`, or zero if out of range (never, for the loops in this crate).
#[inline(always)]
pub(crate) fn at<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>, i: usize, j: usize) -> T {
    m.get((i, j)).copied().unwrap_or_else(T::zero)
}

/// Element `i` of a column vector, or zero if out of range.
#[inline(always)]
pub(crate) fn el<T: Scalar, const R: usize>(v: &SVector<T, R>, i: usize) -> T {
    v.get(i).copied().unwrap_or_else(T::zero)
}

/// Selection: `a` if `cond`, else `b`. Both are computed before the call, so in the source the
/// work does not depend on `cond`; the plain `if` is left to LLVM, which for scalars and small
/// vectors emits a conditional select rather than a branch in the timing firmware (the timing
/// tests, `tests/tests/timing_mcu.rs`, hold every run's spread of instructions to 5 %). Not a
/// guarantee for every target or size: [`pick_branch_free`], [`pick_by_ref`], [`commit_if`] and
/// [`commit_if_opaque`] are the selections written to stay branch-free where `pick` was not.
#[inline(always)]
pub(crate) fn pick<T: Copy>(cond: bool, a: T, b: T) -> T {
    if cond { a } else { b }
}

/// [`pick`] that LLVM is asked to keep a selection (`core::hint::select_unpredictable`): for
/// operands whose work LLVM would otherwise move behind a branch on `cond` (computing only the side
/// that is chosen). Measured on the Cortex-M4F: the probing noise was computed on good ticks
/// only (a faulty tick of the `rls` runs ran 14 instructions fewer than a good one), and the
/// Q-learning learner's reference-jump count was updated through a branch on the fault.
#[inline(always)]
pub(crate) fn pick_branch_free<T>(cond: bool, a: T, b: T) -> T {
    core::hint::select_unpredictable(cond, a, b)
}

/// [`pick`] for a value larger than a register or two (a measured state vector): `*a` if `cond`,
/// else `*b`, by selecting which of the two to read and then reading it, so that the same copy
/// runs either way. A [`pick`] of the values themselves may compile to a branch around a copy:
/// measured on the Cortex-M4F, the paper controller's sanitize phase (the measurement replaced by
/// the last good one on a faulty tick) ran 5 more instructions on a faulty tick than on a good
/// one, which widened the OTA runs' spread from 8 to 13 instructions.
#[inline(always)]
pub(crate) fn pick_by_ref<T: Copy>(cond: bool, a: &T, b: &T) -> T {
    *pick_branch_free(cond, a, b)
}

/// True if every entry is finite (all entries are visited; no early exit).
#[inline]
pub(crate) fn all_finite<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>) -> bool {
    entries(m).iter().fold(true, |ok, x| ok & x.is_finite())
}

/// The entries of a static matrix as one contiguous slice (column-major). Folding over it is
/// several times cheaper on a Cortex-M than nalgebra's strided matrix iterator, which LLVM does
/// not reduce at opt-level 3 (measured: about 195 instructions an entry for the 21 x 21 RLS
/// covariance's finiteness check).
#[inline(always)]
pub(crate) fn entries<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>) -> &[T] {
    m.as_slice()
}

/// Overwrites `dst` with `src` if `cond`, entry by entry with a select, so that committing and
/// keeping cost the same (a whole-matrix `if` compiles to a branch around a copy). In the timing
/// firmware LLVM keeps it branch-free for the critics (up to 8 x 8) and the gains: the ticks that
/// keep their weights cost no less than those that commit them (the runs' spread is under 2 %).
/// Not so for the RLS covariances: see [`commit_if_opaque`].
#[inline]
pub(crate) fn commit_if<T: Scalar, const R: usize, const C: usize>(
    cond: bool,
    dst: &mut SMatrix<T, R, C>,
    src: &SMatrix<T, R, C>,
) {
    let index = usize::from(cond);
    for (d, s) in dst.as_mut_slice().iter_mut().zip(entries(src)) {
        // A load from a two-entry table indexed by the condition: always a store, never a branch.
        let choices = [*d, *s];
        *d = choices.get(index).copied().unwrap_or(*d);
    }
}

/// [`commit_if`] for the RLS covariances (the learner's commit; `rls_step`'s reset is
/// [`reset_to_identity_if_opaque`]). There
/// LLVM unswitches the loop on the loop-invariant condition into a branch around the copy, however
/// the select is written (`core::hint::select_unpredictable` compiles to the same): measured on
/// the Cortex-M4F, a tick that kept its weights ran 381 instructions fewer than one that committed
/// them with the 10 x 10 covariance (rls-sta, 3 297 at most) and 1 878 fewer with the 10 x 10 and
/// 21 x 21 ones (rls-ota, 30 764 at most), whose ticks spread by 12 and 13 % in all. Here the
/// table index goes through `core::hint::black_box` once, so the optimiser can neither branch on
/// it nor fold the table into a select: every entry costs the same six instructions either way.
#[inline]
pub(crate) fn commit_if_opaque<T: Scalar, const R: usize, const C: usize>(
    cond: bool,
    dst: &mut SMatrix<T, R, C>,
    src: &SMatrix<T, R, C>,
) {
    // The index is 0 or 1, but the optimiser cannot tell (nor that it came from a bool).
    let index = core::hint::black_box(usize::from(cond)) & 1;
    for (d, s) in dst.as_mut_slice().iter_mut().zip(entries(src)) {
        let choices = [*d, *s];
        *d = choices.get(index).copied().unwrap_or(*d);
    }
}

/// [`commit_if_opaque`] from `value I` (the RLS covariance's reset to `P_0 = p0 I`), without
/// building that matrix: the same selection, entry by entry, with `value` on the diagonal and zero
/// off it.
#[inline]
pub(crate) fn reset_to_identity_if_opaque<T: Scalar, const W: usize>(
    cond: bool,
    dst: &mut SMatrix<T, W, W>,
    value: T,
) {
    let index = core::hint::black_box(usize::from(cond)) & 1;
    for (j, column) in dst.as_mut_slice().chunks_exact_mut(W.max(1)).enumerate() {
        for (i, d) in column.iter_mut().enumerate() {
            let choices = [*d, pick(i == j, value, T::zero())];
            *d = choices.get(index).copied().unwrap_or(*d);
        }
    }
}

/// True if any entry is a fixed-point NaR (never, for floats: the fold then compiles to nothing).
#[inline]
pub(crate) fn any_nar<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>) -> bool {
    entries(m).iter().fold(false, |any, x| any | x.is_nar())
}

/// The fixed-point NaR sweep of one step: folds every value and matrix given into one flag, then
/// raises [`Status::FIXED_NAR`] with it. For floats (no NaR, [`Scalar::CAN_BE_NAR`] false) it
/// compiles to nothing.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NarSweep<T> {
    found: bool,
    scalar: core::marker::PhantomData<T>,
}

impl<T: Scalar> NarSweep<T> {
    /// Nothing swept yet.
    #[inline(always)]
    pub fn new() -> Self {
        Self { found: false, scalar: core::marker::PhantomData }
    }

    /// Adds one value.
    #[inline(always)]
    pub fn value(self, x: T) -> Self {
        self.found(x.is_nar())
    }

    /// Adds every entry of a matrix.
    #[inline(always)]
    pub fn matrix<const R: usize, const C: usize>(self, m: &SMatrix<T, R, C>) -> Self {
        self.found(any_nar(m))
    }

    /// Adds a finding of its own (a state that sweeps itself).
    #[inline(always)]
    pub fn found(self, nar: bool) -> Self {
        Self { found: self.found | nar, scalar: self.scalar }
    }

    /// Raises [`Status::FIXED_NAR`] in `status` if anything swept was a NaR.
    #[inline(always)]
    pub fn report(self, status: &mut Status) {
        if T::CAN_BE_NAR {
            status.set_if(Status::FIXED_NAR, self.found);
        }
    }
}

/// True if every entry has magnitude at most `limit` (false for NaN entries).
#[inline]
pub(crate) fn all_within<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>, limit: T) -> bool {
    entries(m).iter().fold(true, |ok, x| ok & (x.abs() <= limit))
}

/// The magnitude check on the upper triangle of a symmetric matrix (false for NaN or infinite
/// entries, the limit being finite).
pub(crate) fn upper_within<T: Scalar, const D: usize>(m: &SMatrix<T, D, D>, limit: T) -> bool {
    let mut ok = true;
    for (j, col) in m.data.0.iter().enumerate() {
        for x in col.iter().take(j + 1) {
            ok &= x.abs() <= limit;
        }
    }
    ok
}

/// True if every entry lies in `[lo_i, hi_i]` (false for NaN entries).
#[inline]
pub(crate) fn within_bounds<T: Scalar, const R: usize>(
    v: &SVector<T, R>,
    lo: &SVector<T, R>,
    hi: &SVector<T, R>,
) -> bool {
    entries(v)
        .iter()
        .zip(entries(lo).iter().zip(entries(hi)))
        .fold(true, |ok, (x, (l, h))| ok & (*x >= *l) & (*x <= *h))
}

/// Clamps `x` into `[lo, hi]` without the panicking `clamp` of the standard library (a NaN `x`
/// comes out as `lo`).
#[inline(always)]
pub(crate) fn clamp<T: Scalar>(x: T, lo: T, hi: T) -> T {
    let above = pick(x >= lo, x, lo);
    pick(above <= hi, above, hi)
}

/// Stacks `s` (length S) over `u` (length M) into `z` (length D = S + M).
#[inline]
pub(crate) fn stack<T: Scalar, const S: usize, const M: usize, const D: usize>(
    s: &SVector<T, S>,
    u: &SVector<T, M>,
) -> SVector<T, D> {
    const { assert!(D == S + M, "stack: D must equal S + M") };
    SVector::<T, D>::from_fn(|i, _| if i < S { el(s, i) } else { el(u, i - S) })
}

/// The control block `H_cc` (the last M rows and columns) and the cross block `H_cs` (last M rows,
/// first S columns) of a D x D critic matrix.
#[inline]
pub(crate) fn control_blocks<T: Scalar, const S: usize, const M: usize, const D: usize>(
    h: &SMatrix<T, D, D>,
) -> (SMatrix<T, M, M>, SMatrix<T, M, S>) {
    const { assert!(D == S + M, "control_blocks: D must equal S + M") };
    let cc = SMatrix::<T, M, M>::from_fn(|i, j| at(h, S + i, S + j));
    let cs = SMatrix::<T, M, S>::from_fn(|i, j| at(h, S + i, j));
    (cc, cs)
}

/// Solves `A X = B` for a symmetric `A` (M x M) by an LDL^T factorisation with a fixed trip count.
///
/// Returns `(X, ok)`. `ok` is false if any pivot of the factorisation is not above `guard` (which
/// for M = 1 is the plain test `A > guard`); the pivot is then replaced by one so that the result
/// stays finite, and the caller must discard it. For a symmetric A, all pivots above a positive
/// guard means A is positive definite.
pub(crate) fn guarded_solve<T: Scalar, const M: usize, const S: usize>(
    a: &SMatrix<T, M, M>,
    b: &SMatrix<T, M, S>,
    guard: T,
) -> (SMatrix<T, M, S>, bool) {
    let mut l = SMatrix::<T, M, M>::identity();
    let mut d = SVector::<T, M>::zeros();
    let mut ok = true;
    for j in 0..M {
        let mut dj = at(a, j, j);
        for k in 0..j {
            let ljk = at(&l, j, k);
            dj -= ljk * ljk * el(&d, k);
        }
        let good = dj > guard;
        ok &= good;
        let dj = pick(good, dj, T::one());
        if let Some(slot) = d.get_mut(j) {
            *slot = dj;
        }
        for i in (j + 1)..M {
            let mut lij = at(a, i, j);
            for k in 0..j {
                lij -= at(&l, i, k) * at(&l, j, k) * el(&d, k);
            }
            if let Some(slot) = l.get_mut((i, j)) {
                *slot = lij / dj;
            }
        }
    }
    // Forward substitution (L y = b), diagonal (D w = y), back substitution (L^T x = w).
    let mut x = *b;
    for col in 0..S {
        for i in 0..M {
            let mut v = at(&x, i, col);
            for k in 0..i {
                v -= at(&l, i, k) * at(&x, k, col);
            }
            if let Some(slot) = x.get_mut((i, col)) {
                *slot = v;
            }
        }
        for i in 0..M {
            if let Some(slot) = x.get_mut((i, col)) {
                *slot /= el(&d, i);
            }
        }
        for i in (0..M).rev() {
            let mut v = at(&x, i, col);
            for k in (i + 1)..M {
                v -= at(&l, k, i) * at(&x, k, col);
            }
            if let Some(slot) = x.get_mut((i, col)) {
                *slot = v;
            }
        }
    }
    (x, ok)
}

/// True if `m` is symmetric to a relative tolerance of 1e-6.
pub(crate) fn is_symmetric<T: Scalar, const D: usize>(m: &SMatrix<T, D, D>) -> bool {
    let tol: T = c(1e-6);
    let mut ok = true;
    for i in 0..D {
        for j in 0..D {
            let a = at(m, i, j);
            let b = at(m, j, i);
            ok &= (a - b).abs() <= tol * (T::one() + a.abs().max(b.abs()));
        }
    }
    ok
}

/// True if `m` is symmetric and positive definite (all LDL^T pivots strictly positive).
pub(crate) fn is_spd<T: Scalar, const D: usize>(m: &SMatrix<T, D, D>) -> bool {
    let (_, ok) = guarded_solve::<T, D, 1>(m, &SMatrix::<T, D, 1>::zeros(), T::zero());
    ok && is_symmetric(m) && all_finite(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3, Vector2};

    #[test]
    fn the_branch_free_picks_choose_as_pick_does() {
        let (good, last) = (Vector2::new(1.0, f64::NAN), Vector2::new(3.0, 4.0));
        assert_eq!(pick_by_ref(false, &good, &last), last);
        let chosen = pick_by_ref(true, &good, &last);
        assert_eq!((chosen[0], chosen[1].is_nan()), (1.0, true));
        assert_eq!(pick_branch_free(true, 2u32, 7), 2);
        assert_eq!(pick_branch_free(false, 2u32, 7), 7);
    }

    #[test]
    fn guarded_solve_one_by_one_is_division() {
        let a = SMatrix::<f64, 1, 1>::new(4.0);
        let b = SMatrix::<f64, 1, 3>::new(2.0, -8.0, 1.0);
        let (x, ok) = guarded_solve(&a, &b, 1e-8);
        assert!(ok);
        assert_eq!(x, SMatrix::<f64, 1, 3>::new(0.5, -2.0, 0.25));
    }

    #[test]
    fn guarded_solve_flags_small_pivot_and_stays_finite() {
        let a = SMatrix::<f64, 1, 1>::new(1e-9);
        let b = SMatrix::<f64, 1, 2>::new(1.0, 1.0);
        let (x, ok) = guarded_solve(&a, &b, 1e-8);
        assert!(!ok);
        assert!(x.iter().all(|v| v.is_finite()));
        let (_, ok) = guarded_solve(&SMatrix::<f64, 1, 1>::new(f64::NAN), &b, 1e-8);
        assert!(!ok);
    }

    #[test]
    fn guarded_solve_two_by_two_matches_inverse() {
        let a = Matrix2::new(4.0, 1.0, 1.0, 3.0);
        let b = SMatrix::<f64, 2, 3>::new(1.0, 2.0, 3.0, -1.0, 0.5, 2.0);
        let (x, ok) = guarded_solve(&a, &b, 1e-8);
        assert!(ok);
        let expected = a.try_inverse().unwrap() * b;
        assert!((x - expected).norm() < 1e-12);
    }

    #[test]
    fn spd_check() {
        assert!(is_spd(&Matrix3::<f64>::identity()));
        assert!(!is_spd(&Matrix2::new(1.0, 2.0, 2.0, 1.0)));
        assert!(!is_spd(&Matrix2::new(1.0, 0.5, 0.0, 1.0)));
        assert!(!is_spd(&Matrix2::new(1.0, 0.0, 0.0, f64::NAN)));
    }

    #[test]
    fn clamp_never_panics() {
        assert_eq!(clamp(5.0, -1.0, 1.0), 1.0);
        assert_eq!(clamp(-5.0, -1.0, 1.0), -1.0);
        assert_eq!(clamp(0.25, -1.0, 1.0), 0.25);
        assert_eq!(clamp(f64::NAN, -1.0, 1.0), -1.0);
    }

    #[test]
    fn stack_and_blocks() {
        let s = Vector2::new(1.0, 2.0);
        let u = SVector::<f64, 1>::new(3.0);
        let z: SVector<f64, 3> = stack(&s, &u);
        assert_eq!(z, SVector::<f64, 3>::new(1.0, 2.0, 3.0));
        let h = Matrix3::new(1.0, 2.0, 3.0, 2.0, 5.0, 6.0, 3.0, 6.0, 9.0);
        let (cc, cs) = control_blocks::<f64, 2, 1, 3>(&h);
        assert_eq!(cc[(0, 0)], 9.0);
        assert_eq!(cs, SMatrix::<f64, 1, 2>::new(3.0, 6.0));
    }
}
