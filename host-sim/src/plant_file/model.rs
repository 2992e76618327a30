//! The plant of a plant file sampled by zero-order hold, and the angular frequency that scales
//! its reference's differences (the LQT over the learner's augmented state is
//! [`crate::baselines::augmented`]'s).

use nalgebra::{DMatrix, DVector};

use super::spec::{PlantSpec, ReferenceSpec};

/// A linear plant `x_{k+1} = A x_k + B u_k`, the ZOH discretisation of `x' = A_c x + B_c u`.
#[derive(Clone, Debug)]
pub struct SampledPlant {
    /// Discrete A.
    pub a: DMatrix<f64>,
    /// Discrete B.
    pub b: DVector<f64>,
    /// `[A | B]` row by row, for the fast [`Self::step`].
    rows: Vec<Vec<f64>>,
    state: [f64; 6],
    n: usize,
}

impl SampledPlant {
    /// Discretises `(a, b)` at `ts` (the exponential of `ts [[A_c, B_c], [0, 0]]`) from `x0`.
    pub fn new(a: &DMatrix<f64>, b: &DVector<f64>, ts: f64, x0: &DVector<f64>) -> Self {
        let n = a.nrows();
        let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
        m.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
        m.view_mut((0, n), (n, 1)).copy_from(&(b * ts));
        let e = m.exp();
        let rows = (0..n).map(|i| (0..=n).map(|j| e[(i, j)]).collect()).collect();
        Self {
            a: e.view((0, 0), (n, n)).into_owned(),
            b: e.view((0, n), (n, 1)).column(0).into_owned(),
            rows,
            state: std::array::from_fn(|i| x0.get(i).copied().unwrap_or(0.0)),
            n,
        }
    }

    /// The state.
    pub fn state(&self) -> &[f64] {
        &self.state[..self.n]
    }

    /// The plant of a plant file.
    pub fn of(spec: &PlantSpec) -> Self {
        Self::new(&spec.a, &spec.b, spec.ts, &spec.x0)
    }

    /// One sample with command `u`.
    pub fn step(&mut self, u: f64) {
        let n = self.n;
        let mut next = [0.0; 6];
        for (x, row) in next.iter_mut().zip(&self.rows) {
            *x = row[..n].iter().zip(&self.state).map(|(a, x)| a * x).sum::<f64>() + row[n] * u;
        }
        self.state = next;
    }

    /// The largest magnitude of the discrete poles (above 1: unstable).
    pub fn spectral_radius(&self) -> f64 {
        self.a.complex_eigenvalues().iter().fold(0.0, |m, l| m.max(l.norm()))
    }
}

/// The angular frequency of the reference's sinusoid, or 1 rad/s for steps (the value only
/// scales the differences, and steps have none).
pub fn reference_omega(reference: &ReferenceSpec) -> f64 {
    match reference {
        ReferenceSpec::Sine { period, .. } => 2.0 * std::f64::consts::PI / period,
        ReferenceSpec::Steps { .. } => 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::augmented::Augmented;

    #[test]
    fn zoh_of_a_first_order_lag_is_exact() {
        let (a, b) = (DMatrix::from_element(1, 1, -2.0), DVector::from_element(1, 3.0));
        let p = SampledPlant::new(&a, &b, 0.1, &DVector::zeros(1));
        let e = (-0.2f64).exp();
        assert!((p.a[(0, 0)] - e).abs() < 1e-15);
        assert!((p.b[0] - 1.5 * (1.0 - e)).abs() < 1e-15);
    }

    #[test]
    fn the_lqt_with_integral_state_solves_its_riccati_equation_and_stabilises() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -10.0]);
        let b = DVector::from_vec(vec![0.0, 20.0]);
        let plant = SampledPlant::new(&a, &b, 0.01, &DVector::zeros(2));
        let aug = Augmented {
            n: 2,
            nr: 1,
            ni: 1,
            tracked: 0,
            omega: 1.0,
            ts: 0.01,
            weights: [1.0, 0.01, 1.0],
            discount: 0.999,
        };
        let (k, residual) = aug.lqt_gain(&plant.a, &plant.b).unwrap();
        assert!(residual < 1e-9, "{residual}");
        assert_eq!(k.len(), 4);
        // Feedback on position negative, feedforward positive: u pushes x0 toward r.
        assert!(k[0] < 0.0 && k[2] > 0.0, "{k:?}");
        let closed = &plant.a + &plant.b * DMatrix::from_row_slice(1, 2, &k[..2]);
        assert!(closed.complex_eigenvalues().iter().all(|l| l.norm() < 1.0));
    }
}
