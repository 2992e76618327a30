//! Policy evaluation by least squares in square-root form: the Bellman equation of the policy
//! under evaluation, one row per transition, solved by an orthogonal (QR) factorisation that is
//! updated with Givens rotations as the rows arrive.
//!
//! Each row is `phi_k . w = y_k`, with `phi_k = basis(z_k) - gamma basis(z'_{k+1})` and
//! `y_k` the stage cost (see [`crate::qlqt`]). Instead of the normal equations
//! `(Phi^T Phi) w = Phi^T y`, whose condition number is the square of the regressor's (fatal in
//! `f32` at a 1 ms sample time, where consecutive regressors are nearly collinear), the evaluator
//! keeps the upper-triangular `R` and the vector `d` of `Q^T [Phi | y]`, and rotates each new
//! row into them: `P (P + 1) / 2` rotations of pairs of entries, the same work for every row.
//! Solving `R w = d` by back substitution gives the least-squares weights.
//!
//! `R` starts as `sqrt(epsilon) I` (a ridge prior of weight `epsilon`, negligible against the
//! data, that keeps every pivot positive so no rotation divides by zero). A zero row (what a tick
//! that must not learn feeds in) is an exact no-op.
//!
//! The excitation of the window is measured per column: `(R_ii / |Phi_i|)^2`, the squared sine of the angle
//! between column i of the regressor and the span of the columns before it (1 for orthogonal
//! columns, 0 for a column that the others already explain). Its minimum over the columns is
//! scale-invariant; the supervisor adopts a new gain only when it clears a threshold.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::linalg::{c, el, pick};

/// The square-root least-squares state of one evaluation window over P weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QrEvaluator<T, const P: usize> {
    /// `R^T`, so that row i of `R` is column i of the storage (contiguous).
    r_transposed: SMatrix<T, P, P>,
    /// The rotated right-hand side `d`.
    rhs: SVector<T, P>,
    /// Sum of squares of each regressor column over the window.
    column_energy: SVector<T, P>,
    /// Rows rotated in since the last reset.
    rows: u32,
    /// Sum of the squared residuals left after each row's rotations (the least-squares residual
    /// energy of the window, accumulated as the rows arrive).
    residual_energy: T,
    /// Sum of the squared targets `y` of the window.
    target_energy: T,
}

impl<T: Scalar, const P: usize> QrEvaluator<T, P> {
    /// An empty window with prior `epsilon` (> 0).
    pub fn new(epsilon: T) -> Self {
        Self {
            r_transposed: SMatrix::identity() * epsilon.sqrt(),
            rhs: SVector::zeros(),
            column_energy: SVector::zeros(),
            rows: 0,
            residual_energy: T::zero(),
            target_energy: T::zero(),
        }
    }

    /// How badly the window's rows fit any quadratic: the accumulated residual energy over the
    /// targets' energy (0 for rows that a Q-function explains exactly, near 1 for rows it does
    /// not explain at all). For a plant that is linear and a reference of the assumed order it
    /// is at the level of rounding; model mismatch (a reference the reference state cannot
    /// represent, a plant that changes within the window) raises it.
    pub fn misfit(&self) -> T {
        let tiny: T = c(1e-30);
        pick(self.target_energy > tiny, self.residual_energy / self.target_energy, T::zero())
    }

    /// Rows rotated in since the last reset.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Rotates the row `phi . w = y` into the factorisation, after first resetting it to an
    /// empty window with prior `epsilon` when `reset` holds. With `weight` zero (a tick that must
    /// not learn) the row is zero and changes nothing but the row count's increment, which is
    /// skipped too. The work does not depend on `reset`, `weight` or the data.
    ///
    /// Returns what is left of `y` after the rotations: the row's residual under the updated fit,
    /// scaled by the product of the rotations' cosines (zero for a zero row).
    pub fn add_row(&mut self, phi: &SVector<T, P>, y: T, weight: bool, reset: bool, epsilon: T) -> T {
        let prior = epsilon.sqrt();
        let zero = T::zero();
        // Both choices go through indices the optimiser cannot see (0 or 1), so that it can
        // neither unswitch the rotation loop on them nor fold a select into a branch: a zero row
        // or a reset costs exactly what a learned row does (measured on the Cortex-M4F, see
        // tests/tests/timing_mcu.rs; with plain selects LLVM specialised the loop and the ticks
        // that learned nothing were 650 instructions cheaper).
        let use_row = core::hint::black_box(usize::from(weight)) & 1;
        let keep = core::hint::black_box(usize::from(!reset)) & 1;
        let choose = |choices: [T; 2], index: usize| choices.get(index).copied().unwrap_or(zero);
        let mut row = SVector::<T, P>::from_fn(|j, _| choose([zero, el(phi, j)], use_row));
        let mut y = choose([zero, y], use_row);
        let target = y;
        let r = self.r_transposed.as_mut_slice();
        for i in 0..P {
            let Some(column) = r.get_mut(i * P..(i + 1) * P) else { continue };
            let pivot = choose([prior, column.get(i).copied().unwrap_or(prior)], keep);
            let b = el(&row, i);
            let norm = T::hypot_uniform(pivot, b);
            let cos = pivot / norm;
            let sin = b / norm;
            if let Some(slot) = column.get_mut(i) {
                *slot = norm;
            }
            for j in (i + 1)..P {
                let (Some(rij), Some(xj)) = (column.get_mut(j), row.get_mut(j)) else { continue };
                let a = choose([zero, *rij], keep);
                let x = *xj;
                *rij = cos * a + sin * x;
                *xj = cos * x - sin * a;
            }
            if let Some(di) = self.rhs.get_mut(i) {
                let a = choose([zero, *di], keep);
                *di = cos * a + sin * y;
                y = cos * y - sin * a;
            }
        }
        for j in 0..P {
            if let Some(e) = self.column_energy.get_mut(j) {
                let v = choose([zero, el(phi, j)], use_row);
                *e = choose([zero, *e], keep) + v * v;
            }
        }
        self.rows = pick(reset, 0, self.rows).saturating_add(u32::from(weight));
        self.residual_energy = choose([zero, self.residual_energy], keep) + y * y;
        self.target_energy = choose([zero, self.target_energy], keep) + target * target;
        y
    }

    /// The last K weights of the least-squares fit (back substitution over the bottom-right K x K
    /// block of `R` only: the last unknowns do not depend on the others), into `tail`.
    pub fn solve_tail<const K: usize>(&self) -> SVector<T, K> {
        let r = self.r_transposed.as_slice();
        let mut w = SVector::<T, K>::zeros();
        let first = P.saturating_sub(K);
        for i in (first..P).rev() {
            let column = r.get(i * P..(i + 1) * P).unwrap_or(&[]);
            let mut v = el(&self.rhs, i);
            for j in (i + 1)..P {
                v -= column.get(j).copied().unwrap_or_else(T::zero) * el(&w, j - first);
            }
            let pivot = column.get(i).copied().unwrap_or_else(T::one);
            if let Some(slot) = w.get_mut(i - first) {
                *slot = v / pivot;
            }
        }
        w
    }

    /// The least-squares weights of the window so far (`R w = d`, back substitution).
    pub fn solve(&self) -> SVector<T, P> {
        let r = self.r_transposed.as_slice();
        let mut w = SVector::<T, P>::zeros();
        for i in (0..P).rev() {
            let column = r.get(i * P..(i + 1) * P).unwrap_or(&[]);
            let mut v = el(&self.rhs, i);
            for j in (i + 1)..P {
                v -= column.get(j).copied().unwrap_or_else(T::zero) * el(&w, j);
            }
            let pivot = column.get(i).copied().unwrap_or_else(T::one);
            if let Some(slot) = w.get_mut(i) {
                *slot = v / pivot;
            }
        }
        w
    }

    /// The smallest `(R_ii / |Phi_i|)^2` over the columns from `first` on (module docs; the
    /// square of the sine, so that no square root is taken): 0 for a column with no energy, 1 at
    /// best. The weights of those columns are determined by the part of their columns orthogonal
    /// to all the earlier ones (back substitution solves them first), so near-collinear earlier
    /// columns do not spoil them.
    pub fn excitation(&self, first: usize) -> T {
        let tiny: T = c(1e-30);
        let mut worst = T::one();
        for i in first..P {
            let pivot = self.r_transposed.get((i, i)).copied().unwrap_or_else(T::zero);
            let energy = el(&self.column_energy, i);
            let ratio = pivot * pivot / energy.max(tiny);
            worst = worst.min(pick(energy > tiny, ratio, T::zero()));
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_exact_weights_and_ignores_zero_rows() {
        // y = 2 a - 3 b + 0.5 c over six rows.
        let rows = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
            [1.0, -2.0, 0.5],
            [0.3, 0.1, -4.0],
        ];
        let truth = SVector::<f64, 3>::new(2.0, -3.0, 0.5);
        let mut e = QrEvaluator::<f64, 3>::new(1e-12);
        for (k, r) in rows.iter().enumerate() {
            let phi = SVector::<f64, 3>::from(*r);
            e.add_row(&phi, phi.dot(&truth), true, false, 1e-12);
            // A row that must not be learned from changes nothing.
            let before = e;
            e.add_row(&phi, 1e9, false, false, 1e-12);
            assert_eq!(e, before, "row {k}");
        }
        assert_eq!(e.rows(), 6);
        assert!((e.solve() - truth).abs().max() < 1e-9, "{}", e.solve());
        let tail = e.solve_tail::<2>();
        assert_eq!(tail.as_slice(), &e.solve().as_slice()[1..]);
        // Exact data: the last row's residual is zero.
        let mut again = e;
        let phi = SVector::<f64, 3>::new(0.7, 0.2, -0.1);
        assert!(again.add_row(&phi, phi.dot(&truth), true, false, 1e-12).abs() < 1e-9);
        // R^T R = Phi^T Phi + epsilon I.
        let phi = nalgebra::SMatrix::<f64, 6, 3>::from_fn(|i, j| rows[i][j]);
        let info = e.r_transposed * e.r_transposed.transpose();
        let want = phi.transpose() * phi + nalgebra::SMatrix::<f64, 3, 3>::identity() * 1e-12;
        assert!((info - want).abs().max() < 1e-12);
    }

    #[test]
    fn hand_computed_single_rotation() {
        // Prior 1 (epsilon = 1), one row [3, 4] with y = 5: first rotation on (1, 3): r = sqrt(10),
        // c = 1/sqrt(10), s = 3/sqrt(10); row[1] = c 4 - s 0 = 4/sqrt(10), d0 = s 5 = 15/sqrt(10),
        // y = c 5 = 5/sqrt(10); R_01 = s 4 = 12/sqrt(10). Second rotation on (1, 4/sqrt(10)):
        // r = sqrt(1 + 1.6) = sqrt(2.6).
        let mut e = QrEvaluator::<f64, 2>::new(1.0);
        e.add_row(&SVector::<f64, 2>::new(3.0, 4.0), 5.0, true, false, 1.0);
        let s10 = 10f64.sqrt();
        assert!((e.r_transposed[(0, 0)] - s10).abs() < 1e-12);
        assert!((e.r_transposed[(1, 0)] - 12.0 / s10).abs() < 1e-12);
        assert!((e.r_transposed[(1, 1)] - 2.6f64.sqrt()).abs() < 1e-12);
        assert!((e.rhs[0] - 15.0 / s10).abs() < 1e-12);
        // Ridge solution: (Phi^T Phi + I) w = Phi^T y.
        let a = nalgebra::Matrix2::new(10.0, 12.0, 12.0, 17.0);
        let want = a.try_inverse().unwrap() * nalgebra::Vector2::new(15.0, 20.0);
        assert!((e.solve() - want).abs().max() < 1e-12);
    }

    #[test]
    fn reset_starts_a_new_window_with_this_row() {
        let mut e = QrEvaluator::<f64, 2>::new(1e-12);
        e.add_row(&SVector::<f64, 2>::new(1.0, 2.0), 7.0, true, false, 1e-12);
        e.add_row(&SVector::<f64, 2>::new(5.0, -1.0), 3.0, true, false, 1e-12);
        let mut fresh = QrEvaluator::<f64, 2>::new(1e-12);
        fresh.add_row(&SVector::<f64, 2>::new(0.5, 0.25), 1.0, true, false, 1e-12);
        e.add_row(&SVector::<f64, 2>::new(0.5, 0.25), 1.0, true, true, 1e-12);
        assert_eq!(e, fresh);
        assert_eq!(e.rows(), 1);
    }

    #[test]
    fn misfit_is_zero_for_consistent_rows_and_large_for_contradicting_ones() {
        let mut exact = QrEvaluator::<f64, 2>::new(1e-20);
        let mut noisy = QrEvaluator::<f64, 2>::new(1e-20);
        for k in 0..40 {
            let t = k as f64 * 0.3;
            let phi = SVector::<f64, 2>::new(t.sin(), t.cos());
            let y = 2.0 * phi[0] - phi[1];
            exact.add_row(&phi, y, true, false, 1e-20);
            noisy.add_row(&phi, y + if k % 2 == 0 { 0.5 } else { -0.5 }, true, false, 1e-20);
        }
        assert!(exact.misfit() < 1e-20, "{}", exact.misfit());
        assert!(noisy.misfit() > 0.05, "{}", noisy.misfit());
        // A reset forgets the residuals of the old window.
        noisy.add_row(&SVector::<f64, 2>::new(1.0, 0.0), 2.0, true, true, 1e-20);
        assert!(noisy.misfit() < 1e-12);
    }

    #[test]
    fn excitation_is_scale_invariant_and_sees_collinear_columns() {
        let mut e = QrEvaluator::<f64, 2>::new(1e-20);
        let mut scaled = QrEvaluator::<f64, 2>::new(1e-20);
        let mut collinear = QrEvaluator::<f64, 2>::new(1e-20);
        for k in 0..50 {
            let t = k as f64 * 0.1;
            let phi = SVector::<f64, 2>::new(t.sin(), t.cos());
            e.add_row(&phi, 1.0, true, false, 1e-20);
            scaled.add_row(&SVector::<f64, 2>::new(1e3 * phi[0], 1e-3 * phi[1]), 1.0, true, false, 1e-20);
            collinear.add_row(&SVector::<f64, 2>::new(phi[0], 2.0 * phi[0]), 1.0, true, false, 1e-20);
        }
        // Measured 0.964 (a sine and a cosine over 4.9 s: nearly orthogonal).
        assert!(e.excitation(0) > 0.9, "{}", e.excitation(0));
        assert!((e.excitation(0) - scaled.excitation(0)).abs() < 1e-6);
        assert!(collinear.excitation(0) < 1e-12, "{}", collinear.excitation(0));
    }
}
