//! The standard model-free policy iteration with batch least squares that the paper compares its
//! value iteration against ("Comparison to a Standard Policy Iteration Process").
//!
//! Each loop collects nu = D (D + 1) / 2 transitions under its current policy (21 for the 6 x 6
//! state critic, 10 for the 4 x 4 tracker critic), solves the Bellman equation of that policy,
//! `1/2 z_k^T H z_k - 1/2 z'_{k+1}^T H z'_{k+1} = cost_k` with `z'_{k+1} = [s_{k+1}; K s_{k+1}]`, for
//! the critic weights by least squares (SVD, minimum-norm solution when the batch is rank
//! deficient), and improves the policy to the greedy gain `K = -H_cc^{-1} H_cs` when `H_cc > 1e-8`
//! (otherwise the policy is kept). It starts from the admissible policies of the robust preset
//! (tracker gain [1, 0, 0] per degree, optimizer gain 0) and identity critics. No probing noise is
//! added, as in the paper, so on-policy batches are rank deficient (C = K E exactly); the counts of
//! rank-deficient batches are kept and reported.

use adaptrack::RateScale;
use adaptrack::critic::{from_weights, quadratic_basis};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::plant::State;
use crate::policy::{Output, Policy};

/// One loop's batch policy iteration: S inputs, one control, D = S + 1, W = D (D + 1) / 2.
#[derive(Clone, Debug)]
pub struct BatchLoop<const S: usize, const D: usize, const W: usize> {
    gain: SMatrix<f64, 1, S>,
    critic: SMatrix<f64, D, D>,
    rows: Vec<(SVector<f64, W>, f64)>,
    last: Option<(SVector<f64, D>, f64)>,
    /// Policy evaluations done.
    pub evaluations: usize,
    /// Evaluations whose batch was rank deficient.
    pub rank_deficient: usize,
    /// Evaluations whose critic failed the H_cc guard (policy kept).
    pub guard_failures: usize,
}

fn stack<const S: usize, const D: usize>(s: &SVector<f64, S>, a: f64) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|i, _| if i < S { s[i] } else { a })
}

impl<const S: usize, const D: usize, const W: usize> BatchLoop<S, D, W> {
    /// A loop with the given initial gain and identity critic.
    pub fn new(gain: SMatrix<f64, 1, S>) -> Self {
        Self {
            gain,
            critic: SMatrix::identity(),
            rows: Vec::with_capacity(W),
            last: None,
            evaluations: 0,
            rank_deficient: 0,
            guard_failures: 0,
        }
    }

    /// Learns from the transition into `s`, then acts; `cost` is the stage cost of the action.
    fn step(&mut self, s: &SVector<f64, S>, cost_of: impl Fn(f64) -> f64) -> f64 {
        if let Some((z, cost)) = self.last {
            let z_next: SVector<f64, D> = stack(s, (self.gain * s)[0]);
            let row = quadratic_basis::<f64, D, W>(&z) - quadratic_basis::<f64, D, W>(&z_next);
            self.rows.push((row, 2.0 * cost));
        }
        if self.rows.len() == W {
            self.evaluate();
        }
        let a = (self.gain * s)[0];
        self.last = Some((stack(s, a), cost_of(a)));
        a
    }

    fn evaluate(&mut self) {
        let phi = DMatrix::<f64>::from_fn(W, W, |i, j| self.rows[i].0[j]);
        let y = DVector::<f64>::from_fn(W, |i, _| self.rows[i].1);
        self.rows.clear();
        self.evaluations += 1;
        if !(phi.iter().all(|v| v.is_finite()) && y.iter().all(|v| v.is_finite())) {
            // The data already diverged: nothing to evaluate (nalgebra's SVD does not terminate on
            // non-finite input).
            self.rank_deficient += 1;
            return;
        }
        let svd = phi.svd(true, true);
        let sigma_max = svd.singular_values.max();
        let tol = 1e-10 * sigma_max.max(1e-300);
        let rank = svd.singular_values.iter().filter(|s| **s > tol).count();
        if rank < W {
            self.rank_deficient += 1;
        }
        let Ok(w) = svd.solve(&y, tol) else { return };
        let w = SVector::<f64, W>::from_fn(|i, _| w[i]);
        if !w.iter().all(|v| v.is_finite()) {
            return;
        }
        self.critic = from_weights::<f64, D, W>(&w);
        let hcc = self.critic[(S, S)];
        if hcc > 1e-8 {
            self.gain = SMatrix::<f64, 1, S>::from_fn(|_, j| -self.critic[(S, j)] / hcc);
        } else {
            self.guard_failures += 1;
        }
    }

    /// The current gain.
    pub fn gain(&self) -> &SMatrix<f64, 1, S> {
        &self.gain
    }
}

/// Both loops, as OTA does: `U_T = U + C`.
#[derive(Clone, Debug)]
pub struct PolicyIterationLs {
    /// The tracker loop over `[e_k, e_{k-1}, e_{k-2}; C_k]`.
    pub tracker: BatchLoop<3, 4, 10>,
    /// The optimizer loop over `[X_k; U_k]`.
    pub optimizer: BatchLoop<5, 6, 21>,
    errors: Option<[f64; 3]>,
    q: [f64; 5],
}

impl Default for PolicyIterationLs {
    fn default() -> Self {
        Self {
            tracker: BatchLoop::new(SMatrix::<f64, 1, 3>::new(1.0, 0.0, 0.0)),
            optimizer: BatchLoop::new(SMatrix::zeros()),
            errors: None,
            q: [0.0625, 25.0, 25.0, 100.0, 100.0],
        }
    }
}

impl Policy for PolicyIterationLs {
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        let e = flexwing::roll_error_deg(reference_rad, &[x[0], x[1], x[2], x[3], x[4]]);
        let errors = match self.errors {
            None => [e, e, e],
            Some([e0, e1, _]) => [e, e0, e1],
        };
        self.errors = Some(errors);
        let s = SVector::<f64, 3>::from(errors);
        let es: f64 = errors.iter().map(|v| 1e-4 * v * v).sum();
        let c = self.tracker.step(&s, |c| 0.5 * (es + 1e-4 * c * c));
        let xq: f64 = (0..5).map(|i| self.q[i] * x[i] * x[i]).sum();
        let u = self.optimizer.step(x, |u| 0.5 * (xq + 907.0 * u * u));
        Output { command: u + c, optimizer: u, tracker: c, ..Output::default() }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.tracker.gain().iter().copied().collect()
    }
    fn optimizer_gain(&self) -> [f64; 5] {
        let k = self.optimizer.gain();
        [k[0], k[1], k[2], k[3], k[4]]
    }
}
