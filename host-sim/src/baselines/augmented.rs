//! The model-based discounted LQT over a Q-learning learner's augmented state `s = [x; w; xi]`
//! (the optimum the learner should converge to; for comparison only): the reference's generator
//! in the learner's coordinates (`w_j = Delta^j r_k / (omega Ts)^j`,
//! `adaptrack::qlqt::reference`), the augmented system and its Riccati solution. Used for the
//! wing ([`crate::qlqt`]) and for plant files ([`crate::plant_file`]).

use anyhow::{Context, Result};
use nalgebra::{DMatrix, DVector};

use crate::linalg::{dare, dare_residual, lqr_gain};

/// `C(n, k)`.
fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |c, i| c * (n - i) as f64 / (i + 1) as f64)
}

/// The generator `w_{k+1} = F w_k` of the reference in the learner's coordinates
/// (`w_j = Delta^j r_k / (omega Ts)^j`, `adaptrack::qlqt::reference`), for a reference of order
/// `nr` whose sinusoid (if any) has angular frequency `omega`.
pub fn reference_generator(nr: usize, omega: f64, ts: f64) -> DMatrix<f64> {
    let h = omega * ts;
    // r_{k+1} = sum_j c_j r_{k-j}: the characteristic polynomial's coefficients.
    let c: Vec<f64> = match nr {
        1 => vec![1.0],
        2 => vec![2.0 * h.cos(), -1.0],
        _ => vec![2.0 * h.cos() + 1.0, -(2.0 * h.cos() + 1.0), 1.0],
    };
    generator_in_differences(&c, omega, ts)
}

/// The generator `w_{k+1} = F w_k` in the learner's coordinates (as [`reference_generator`]) of
/// a reference that obeys `r_{k+1} = sum_j c_j r_{k-j}`, j = 0..NR-1 (NR = `c.len()`), its
/// differences scaled by `1 / (omega Ts)`.
pub fn generator_in_differences(c: &[f64], omega: f64, ts: f64) -> DMatrix<f64> {
    let (nr, h) = (c.len(), omega * ts);
    let mut companion = DMatrix::<f64>::zeros(nr, nr);
    for (j, cj) in c.iter().enumerate() {
        companion[(0, j)] = *cj;
    }
    for i in 1..nr {
        companion[(i, i - 1)] = 1.0;
    }
    // w = D [r_k, r_{k-1}, ...]: D_jm = (-1)^m C(j, m) / h^j.
    let d = DMatrix::<f64>::from_fn(nr, nr, |j, m| {
        if m > j { 0.0 } else { (-1f64).powi(m as i32) * binomial(j, m) / h.powi(j as i32) }
    });
    let d_inv = d.clone().try_inverse().unwrap_or_else(|| DMatrix::identity(nr, nr));
    &d * companion * d_inv
}

/// The structure of the learner's augmented state `s = [x; w; xi]` and its stage cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Augmented {
    /// Measured states n.
    pub n: usize,
    /// Reference states NR.
    pub nr: usize,
    /// Integral states NI (0 or 1).
    pub ni: usize,
    /// Index of the tracked state.
    pub tracked: usize,
    /// Angular frequency that scales the reference's differences.
    pub omega: f64,
    /// Sample time.
    pub ts: f64,
    /// Weights S, M and S_i of `S e^2 + M u^2 + S_i xi^2`.
    pub weights: [f64; 3],
    /// Discount gamma.
    pub discount: f64,
}

impl Augmented {
    /// Entries of `s`.
    pub fn len(&self) -> usize {
        self.n + self.nr + self.ni
    }

    /// Always false (`s` has at least a state and a reference entry).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The discounted LQT gain `u = K s` for the plant `(a, b)` (discrete), and the Riccati
    /// equation's relative residual: the optimum the learner should converge to.
    pub fn lqt_gain(&self, a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(Vec<f64>, f64)> {
        self.lqt_gain_for(a, b, &reference_generator(self.nr, self.omega, self.ts))
    }

    /// [`Self::lqt_gain`] for a reference whose generator in the learner's coordinates is
    /// `generator` (NR x NR, as [`generator_in_differences`] gives it).
    pub fn lqt_gain_for(
        &self,
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        generator: &DMatrix<f64>,
    ) -> Result<(Vec<f64>, f64)> {
        let (n, nr, len) = (self.n, self.nr, self.len());
        let mut aa = DMatrix::<f64>::zeros(len, len);
        aa.view_mut((0, 0), (n, n)).copy_from(a);
        aa.view_mut((n, n), (nr, nr)).copy_from(generator);
        let mut c = DMatrix::<f64>::zeros(1, len);
        c[(0, self.tracked)] = -1.0;
        c[(0, n)] = 1.0;
        let [s, m, si] = self.weights;
        let mut q = c.transpose() * &c * s;
        if self.ni == 1 {
            let xi = n + nr;
            aa[(xi, xi)] = 1.0;
            aa[(xi, self.tracked)] = -self.ts;
            aa[(xi, n)] = self.ts;
            q[(xi, xi)] = si;
        }
        let mut bb = DMatrix::<f64>::zeros(len, 1);
        bb.view_mut((0, 0), (n, 1)).copy_from(b);
        let r = DMatrix::from_element(1, 1, m);
        let p = dare(&aa, &bb, &q, &r, self.discount).context("the LQT Riccati equation did not converge")?;
        let residual = dare_residual(&aa, &bb, &q, &r, &p, self.discount);
        let k = lqr_gain(&aa, &bb, &r, &p, self.discount).context("singular LQT gain")?;
        Ok(((0..len).map(|j| k[(0, j)]).collect(), residual))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::qlqt::reference::ReferenceMemory;

    #[test]
    fn the_generator_reproduces_the_learners_reference_state() {
        let (ts, period, offset) = (0.01, 2.0, 0.7);
        let omega = 2.0 * std::f64::consts::PI / period;
        for nr in [1usize, 2, 3] {
            let f = reference_generator(nr, omega, ts);
            let r = |k: usize| {
                let t = k as f64 * ts;
                match nr {
                    1 => 0.3,
                    2 => (omega * t).sin(),
                    _ => offset + (omega * t).sin(),
                }
            };
            // The learner's w from samples, against F applied to the previous w.
            let inverse_step = 1.0 / (omega * ts);
            macro_rules! check {
                ($nr:expr) => {{
                    let mut memory = ReferenceMemory::<f64, $nr>::new();
                    let mut previous: Option<DVector<f64>> = None;
                    for k in 0..400 {
                        memory = memory.after(r(k), k == 0);
                        let w = DVector::from_column_slice(memory.state(inverse_step).as_slice());
                        if let Some(p) = &previous
                            && k > $nr
                        {
                            let predicted = &f * p;
                            assert!((predicted - &w).abs().max() < 1e-9, "nr {} k {k}", $nr);
                        }
                        previous = Some(w);
                    }
                }};
            }
            match nr {
                1 => check!(1),
                2 => check!(2),
                _ => check!(3),
            }
        }
    }
}
