//! Policy evaluation through an identified model: the indirect path of the learner, for real
//! sensors.
//!
//! The Bellman rows of [`super::evaluator`] are quadratic in nearly equal successive samples: at a
//! short sample time their condition number is 1e5 to 1e15, so measurement noise of 1e-5 of the
//! states' scales already moves the greedy gain by tens of percent, and `f32` cannot resolve the
//! command's weights at all on poorly excited plants. The regression of the plant's one-tick
//! increment on the state and the command is linear instead, and as well conditioned as the
//! states themselves are apart:
//!
//! - **Identify** `x_{k+1} - x_k = (A - I) x_k + B u_k + d` (scaled units; `d` absorbs a constant
//!   disturbance or operating point) by least squares in square-root form over the rows
//!   `[x_k; u_k; 1]`, with exponential forgetting (memory [`ModelSetup::forgetting`]), one row a
//!   tick, N right-hand sides on one triangular factor. The rows hold the command as applied, so
//!   saturated samples are data too; faulty ones are not. The reference state's own recursion
//!   `w_{k+1} - w_k = (F - I) w_k` is identified the same way from the (exact) reference samples;
//!   the integral's row is known.
//! - **Solve** the discounted LQT on the identified augmented model `T = I + E_T`, `B_1`, by
//!   policy iteration, spread over the ticks with the same work on every tick: a cycle of
//!   [`CYCLE`] ticks evaluates a policy by Smith's doubling of the Lyapunov sum, one matrix
//!   product a tick,
//!   `P = sum_j gamma^j (A_K^T)^j Q_K A_K^j` ([`DOUBLINGS`] doublings: `2^24` steps, far past any
//!   horizon at any sample time) and ends with the greedy gain
//!   `K' = -(m + gamma B_1^T P B_1)^{-1} gamma B_1^T P T`, which the next cycle evaluates. The
//!   transition matrices are kept as `I + E` with `E` formed directly (`E_{j+1} = 2 E_j + E_j^2`),
//!   so that nothing is lost to the cancellation of a transition near the identity.
//! - **Certify**: a cycle whose closed loop does not decay over the doubled steps (the policy
//!   does not stabilise the identified model) or whose numbers are not finite proposes nothing
//!   and restarts from the gain in force. The window's candidate is the last cycle's gain, and
//!   the window counts as excited only when the identified model is precise: the a posteriori
//!   relative standard error of each state's parameters ([`ModelEvaluator::uncertainty`], from
//!   the residuals and the factor's inverse) at most [`MAX_UNCERTAINTY`]. Noise that the data
//!   cannot average out, an unmodelled delay or too little excitation raise it.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::linalg::{all_finite, at, c, el, pick, pick_branch_free, pick_by_ref};

/// Smith doublings per policy evaluation: `2^24` steps of the closed loop.
pub const DOUBLINGS: u32 = 24;

/// Ticks per doubling: one matrix product each (`S E`, `E^T (S E)`, `E E`), so that a tick's work
/// is one product of the augmented state's size.
pub const TICKS_PER_DOUBLING: u32 = 3;

/// Ticks per policy-iteration cycle: one that starts it, then the doublings (the last one ends
/// with the greedy gain).
pub const CYCLE: u32 = 1 + DOUBLINGS * TICKS_PER_DOUBLING;

/// The largest a posteriori relative standard error of the identified parameters at which a
/// window may propose a gain.
pub const MAX_UNCERTAINTY: f64 = 1.0;

/// The identification's memory, in horizons: `1 - lambda = Ts / (MEMORY_HORIZONS tau)`, long
/// enough to average noise, short enough to follow a plant that drifts.
pub const MEMORY_HORIZONS: f64 = 0.5;

/// The identification's low-pass filter bandwidth, in lowest probing frequencies: it passes the
/// probing sinusoids (up to `e^3` times the lowest) and the plant's response to them, and keeps
/// white measurement noise out of the regressors, whose correlation with the increments' noise
/// biases least squares (errors in variables).
pub const FILTER_BANDWIDTH: f64 = 4.0;

/// The decay left of the closed loop after the doubled steps below which a policy counts as
/// stabilising the identified model.
const DECAYED: f64 = 1e-3;

/// What the model evaluation needs from the configuration (scaled units), built once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelSetup<T, const NS: usize> {
    /// The stage cost's state weight `Q_1` over the scaled augmented state.
    pub state_cost: SMatrix<T, NS, NS>,
    /// The stage cost's weight of the scaled command.
    pub command_cost: T,
    /// `E_T`'s integral row (the integral's known recursion), zero without an integral state.
    pub integral_row: SMatrix<T, 1, NS>,
    /// `1 - lambda`: the least squares' forgetting per learned row.
    pub forgetting: T,
    /// The ridge prior of the factorisations (their smallest pivot).
    pub prior: T,
    /// `1 - a` of the first-order low-pass `v_f,k = a v_f,k-1 + (1 - a) v_k` through which the
    /// plant rows' states and commands pass (1: none).
    pub filter: T,
    /// Ticks after a restart of the filter before its rows are data.
    pub settle_ticks: u32,
}

/// What one tick gives the model evaluation.
#[derive(Clone, Copy, Debug)]
pub struct ModelTick<'a, T, const NS: usize, const NZ: usize> {
    /// `z_{k-1}`: the last scaled augmented state and command as applied.
    pub last: &'a SVector<T, NZ>,
    /// `s_k`, the scaled augmented state now.
    pub state: &'a SVector<T, NS>,
    /// The plant transition `k-1 -> k` is data (no fault at either end).
    pub plant_valid: bool,
    /// The reference state's transition is data too (no jump in it).
    pub reference_valid: bool,
    /// The gain in force (scaled).
    pub gain: &'a SMatrix<T, 1, NS>,
    /// `1 - gamma` of the discount in force.
    pub discount_forgetting: T,
}

/// The identified model and the policy iteration on it (see the [module docs](self)).
///
/// Sizes: N measured states, NR reference states, NS = N + NR + NI, NQ = N + 2 regressors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelEvaluator<T, const N: usize, const NR: usize, const NS: usize, const NQ: usize> {
    setup: ModelSetup<T, NS>,
    /// Upper-triangular factor of the plant rows `[x; u; 1]`.
    factor: SMatrix<T, NQ, NQ>,
    /// The rotated right-hand sides (one column per state).
    rotated: SMatrix<T, NQ, N>,
    /// Forgotten sum of each state's squared residuals.
    residual: SVector<T, N>,
    /// Forgotten sum of each regressor's squares.
    energy: SVector<T, NQ>,
    /// Forgotten count of rows.
    rows: T,
    /// The filtered state and command.
    filtered_state: SVector<T, N>,
    filtered_command: T,
    /// Ticks until the filter has settled after its restart.
    settling: u32,
    /// Upper-triangular factor of the reference rows `w`.
    reference_factor: SMatrix<T, NR, NR>,
    /// Their rotated right-hand sides.
    reference_rotated: SMatrix<T, NR, NR>,
    /// Tick of the policy-iteration cycle, 0 to CYCLE - 1.
    step: u32,
    /// The policy the cycle evaluates.
    policy: SMatrix<T, 1, NS>,
    /// `E` of the doubled closed-loop transition `sqrt(gamma) A_K`.
    transition: SMatrix<T, NS, NS>,
    /// The Lyapunov sum so far.
    sum: SMatrix<T, NS, NS>,
    /// The doubling's products so far: `S E` and `E^T S E`.
    product: SMatrix<T, NS, NS>,
    outer: SMatrix<T, NS, NS>,
    /// The cycle's model: `E_T = T - I`, `B_1` and `gamma`.
    model: SMatrix<T, NS, NS>,
    input: SVector<T, NS>,
    discount: T,
    /// The last policy whose evaluation certified it (it stabilises the identified model), and
    /// whether the last cycle did.
    candidate: SMatrix<T, 1, NS>,
    certified: bool,
    /// The cycle's policy is the greedy gain of a certified one (not a start from the gain in
    /// force).
    improved: bool,
    /// Its curvature `m + gamma B_1^T P B_1`.
    curvature: T,
    uncertainty: T,
    excitation: T,
}

impl<T: Scalar, const N: usize, const NR: usize, const NS: usize, const NQ: usize>
    ModelEvaluator<T, N, NR, NS, NQ>
{
    const SIZES_OK: () = {
        assert!(NQ == N + 2, "ModelEvaluator: NQ must equal N + 2");
        assert!(NS >= N + NR, "ModelEvaluator: NS must hold N + NR");
    };

    /// Nothing identified yet; the first cycle evaluates `initial`.
    pub fn new(setup: ModelSetup<T, NS>, initial: &SMatrix<T, 1, NS>) -> Self {
        let () = Self::SIZES_OK;
        let prior = setup.prior.sqrt();
        Self {
            setup,
            factor: SMatrix::identity() * prior,
            rotated: SMatrix::zeros(),
            residual: SVector::zeros(),
            energy: SVector::zeros(),
            rows: T::zero(),
            filtered_state: SVector::zeros(),
            filtered_command: T::zero(),
            settling: setup.settle_ticks,
            reference_factor: SMatrix::identity() * prior,
            reference_rotated: SMatrix::zeros(),
            step: 0,
            policy: *initial,
            transition: SMatrix::zeros(),
            sum: SMatrix::zeros(),
            product: SMatrix::zeros(),
            outer: SMatrix::zeros(),
            model: SMatrix::zeros(),
            input: SVector::zeros(),
            discount: T::one(),
            candidate: *initial,
            certified: false,
            improved: false,
            curvature: T::zero(),
            uncertainty: T::max_finite(),
            excitation: T::zero(),
        }
    }

    /// The last cycle's greedy gain (scaled).
    pub fn candidate(&self) -> &SMatrix<T, 1, NS> {
        &self.candidate
    }

    /// True when the last cycle certified its policy: it stabilises the
    /// identified model, and it is finite.
    pub fn certified(&self) -> bool {
        self.certified
    }

    /// The candidate's curvature `m + gamma B_1^T P B_1` (scaled).
    pub fn curvature(&self) -> T {
        self.curvature
    }

    /// The a posteriori relative standard error of the identified parameters, the largest over
    /// the states: for state i, `sigma_i |R^{-1}|` over the rows of `A - I` and `B` divided by
    /// the size of those parameters (`sigma_i^2` the residual variance). `max_finite` before
    /// there are more rows than unknowns.
    pub fn uncertainty(&self) -> T {
        self.uncertainty
    }

    /// The smallest `(R_ii / |Phi_i|)^2` over the regressors `[x; u; 1]` (1 for orthogonal
    /// columns, 0 for one that the others explain).
    pub fn excitation(&self) -> T {
        self.excitation
    }

    /// The forgotten count of rows.
    pub fn rows(&self) -> T {
        self.rows
    }

    /// The identified `[A - I, B, d]^T` (NQ x N, scaled units: row j is regressor j's
    /// coefficients in each state's increment).
    pub fn parameters(&self) -> SMatrix<T, NQ, N> {
        back_substitute(&self.factor, &self.rotated, self.setup.prior.sqrt())
    }

    /// The identified `(F - I)^T` of the reference state.
    pub fn reference_parameters(&self) -> SMatrix<T, NR, NR> {
        back_substitute(&self.reference_factor, &self.reference_rotated, self.setup.prior.sqrt())
    }

    /// The identified augmented model `(E_T, B_1)`, `T = I + E_T` (scaled units).
    pub fn augmented(&self) -> (SMatrix<T, NS, NS>, SVector<T, NS>) {
        self.augmented_of(&self.parameters())
    }

    /// [`Self::augmented`] from the identified parameters `theta` ([`Self::parameters`]).
    fn augmented_of(&self, theta: &SMatrix<T, NQ, N>) -> (SMatrix<T, NS, NS>, SVector<T, NS>) {
        let theta = *theta;
        let f = self.reference_parameters();
        let integral = NS > N + NR;
        let e = SMatrix::<T, NS, NS>::from_fn(|i, j| {
            if i < N {
                pick(j < N, at(&theta, j, i), T::zero())
            } else if i < N + NR {
                pick((N..N + NR).contains(&j), at(&f, j.wrapping_sub(N), i - N), T::zero())
            } else {
                pick(integral, at(&self.setup.integral_row, 0, j), T::zero())
            }
        });
        let b = SVector::<T, NS>::from_fn(|i, _| pick(i < N, at(&theta, N, i), T::zero()));
        (e, b)
    }

    /// One tick: rotates the transition `k-1 -> k` into the identification (when it is data) and
    /// runs one tick of the policy-iteration cycle on the model so far. The same work every tick.
    /// Returns the plant rows' residual under the updated fit (the first state's, scaled by the
    /// rotations' cosines; zero when nothing was learned).
    pub fn update<const NZ: usize>(&mut self, tick: &ModelTick<'_, T, NS, NZ>) -> T {
        let residual = self.identify(tick);
        let theta = self.parameters();
        self.assess(&theta);
        self.iterate(tick, &theta);
        residual
    }

    /// Identification: the plant row `[x_{k-1}; u_{k-1}; 1] -> x_k - x_{k-1}` and the reference
    /// row `w_{k-1} -> w_k - w_{k-1}`, each rotated in with forgetting when it is data (a row
    /// that is not is zero and its forgetting one: an exact no-op, at the same cost).
    fn identify<const NZ: usize>(&mut self, tick: &ModelTick<'_, T, NS, NZ>) -> T {
        let zero = T::zero();
        let keep = (T::one() - self.setup.forgetting).sqrt();
        let floor = self.setup.prior.sqrt();
        // The filter: u_f,k-1 from u_{k-1}, then x_f,k from x_k; the row is
        // [x_f,k-1; u_f,k-1; 1] -> x_f,k - x_f,k-1 = (1 - a) (x_k - x_f,k-1). A transition that is
        // not data restarts the filter at this sample, and its rows wait for it to settle.
        let gain = self.setup.filter;
        let command = el(tick.last, NZ - 1);
        let filtered_command = self.filtered_command + gain * (command - self.filtered_command);
        let increment =
            SVector::<T, N>::from_fn(|i, _| gain * (el(tick.state, i) - el(&self.filtered_state, i)));
        let settled = tick.plant_valid & (self.settling == 0);
        let use_plant = core::hint::black_box(usize::from(settled)) & 1;
        let choose = |choices: [T; 2], index: usize| choices.get(index).copied().unwrap_or(zero);
        let regressor = SVector::<T, NQ>::from_fn(|j, _| {
            let v = if j < N {
                el(&self.filtered_state, j)
            } else if j == N {
                filtered_command
            } else {
                T::one()
            };
            choose([zero, v], use_plant)
        });
        let target = SVector::<T, N>::from_fn(|i, _| choose([zero, el(&increment, i)], use_plant));
        let restart = !tick.plant_valid;
        let next_state = self.filtered_state + increment;
        self.filtered_state = SVector::from_fn(|i, _| pick(restart, el(tick.state, i), el(&next_state, i)));
        self.filtered_command = pick(restart, command, filtered_command);
        self.settling = pick(restart, self.setup.settle_ticks, self.settling.saturating_sub(1));
        let lambda = choose([T::one(), keep], use_plant);
        self.factor *= lambda;
        self.rotated *= lambda;
        for j in 0..NQ {
            if let Some(e) = self.energy.get_mut(j) {
                *e = *e * lambda * lambda + el(&regressor, j) * el(&regressor, j);
            }
        }
        let left = rotate_in(&mut self.factor, &mut self.rotated, regressor, target, floor);
        for i in 0..N {
            if let Some(r) = self.residual.get_mut(i) {
                *r = *r * lambda * lambda + el(&left, i) * el(&left, i);
            }
        }
        self.rows = self.rows * lambda * lambda + choose([zero, T::one()], use_plant);

        let use_reference = core::hint::black_box(usize::from(tick.reference_valid)) & 1;
        let w = SVector::<T, NR>::from_fn(|j, _| choose([zero, el(tick.last, N + j)], use_reference));
        let dw = SVector::<T, NR>::from_fn(|j, _| {
            choose([zero, el(tick.state, N + j) - el(tick.last, N + j)], use_reference)
        });
        let lambda = choose([T::one(), keep], use_reference);
        self.reference_factor *= lambda;
        self.reference_rotated *= lambda;
        rotate_in(&mut self.reference_factor, &mut self.reference_rotated, w, dw, floor);
        el(&left, 0)
    }

    /// The a posteriori error estimate and the excitation of the identification so far.
    fn assess(&mut self, theta: &SMatrix<T, NQ, N>) {
        let floor = self.setup.prior.sqrt();
        // R^{-1} (upper triangular): the parameters' covariance is sigma^2 R^{-1} R^{-T}.
        let inverse = back_substitute(&self.factor, &SMatrix::<T, NQ, NQ>::identity(), floor);
        // The variance factor of the dynamics' parameters (A - I and B, not the offset d).
        let mut spread = T::zero();
        for j in 0..(N + 1) {
            for k in 0..NQ {
                spread += at(&inverse, j, k) * at(&inverse, j, k);
            }
        }
        let dof = (self.rows - T::from_f64(NQ as f64)).max(T::one());
        let enough = self.rows > T::from_f64((2 * NQ) as f64);
        let tiny: T = c(1e-30);
        let mut worst = T::zero();
        for i in 0..N {
            let mut size = T::zero();
            for j in 0..(N + 1) {
                size += at(theta, j, i) * at(theta, j, i);
            }
            let variance = el(&self.residual, i) / dof;
            let relative = variance * spread / size.max(tiny);
            worst = worst.max(relative);
        }
        self.uncertainty = pick(enough & worst.is_finite(), worst.sqrt(), T::max_finite());
        let mut least = T::one();
        for j in 0..NQ {
            let pivot = at(&self.factor, j, j);
            let energy = el(&self.energy, j);
            least = least.min(pick(energy > tiny, pivot * pivot / energy.max(tiny), T::zero()));
        }
        self.excitation = least;
    }

    /// One tick of the policy-iteration cycle: tick 0 starts evaluating the cycle's policy on the
    /// model so far, the others double the Lyapunov sum, and the last one ends with the greedy
    /// gain. Every branch's work is done on every tick and the results are selected.
    fn iterate<const NZ: usize>(&mut self, tick: &ModelTick<'_, T, NS, NZ>, theta: &SMatrix<T, NQ, N>) {
        let one = T::one();
        // Doubling: S' = S + (I + E)^T S (I + E) = 2 S + G + G^T + E^T G with G = S E, and
        // E' = 2 E + E^2.
        // One product a tick: `G = S E` (phase 0), `E^T G` (phase 1), `E E` (phase 2, which then
        // completes the doubling).
        let two: T = c(2.0);
        let e = self.transition;
        let e_t = e.transpose();
        let phase = self.step.wrapping_sub(1) % TICKS_PER_DOUBLING;
        let left = *pick_branch_free(phase == 0, &self.sum, pick_branch_free(phase == 1, &e_t, &e));
        let right = pick_by_ref(phase == 1, &self.product, &e);
        let product: SMatrix<T, NS, NS> = left * right;
        let g = self.product;
        // Symmetric in exact arithmetic; formed from the upper triangle so that rounding cannot
        // grow an antisymmetric part (the sum doubles with it).
        let raw: SMatrix<T, NS, NS> = self.sum * two + g + g.transpose() + self.outer;
        let doubled_sum = SMatrix::<T, NS, NS>::from_fn(|i, j| pick(i <= j, at(&raw, i, j), at(&raw, j, i)));
        let doubled: SMatrix<T, NS, NS> = e * two + product;
        let completes = phase + 1 == TICKS_PER_DOUBLING;

        // Start: E_0 = sqrt(gamma) (E_T + B_1 K) + (sqrt(gamma) - 1) I, S_0 = Q_1 + m K^T K, on
        // the model and discount of this tick, for the cycle's policy.
        let (model, input) = self.augmented_of(theta);
        let forgetting = tick.discount_forgetting;
        let root = (one - forgetting).sqrt();
        // sqrt(gamma) - 1 = -(1 - gamma) / (1 + sqrt(gamma)), without the cancellation.
        let shrink = -forgetting / (one + root);
        let feedback: SMatrix<T, NS, NS> = input * self.policy;
        let closed: SMatrix<T, NS, NS> = model + feedback;
        let start: SMatrix<T, NS, NS> = closed * root + SMatrix::<T, NS, NS>::identity() * shrink;
        let effort: SMatrix<T, NS, NS> = self.policy.transpose() * self.policy;
        let start_sum: SMatrix<T, NS, NS> = self.setup.state_cost + effort * self.setup.command_cost;

        // Greedy gain from the sum after this tick's doubling, on the cycle's model.
        let discount = self.discount;
        let pb: SVector<T, NS> = doubled_sum * self.input;
        let curvature = self.setup.command_cost + discount * self.input.dot(&pb);
        let row: SMatrix<T, 1, NS> = pb.transpose();
        let cross: SMatrix<T, 1, NS> = row + row * self.model;
        let guard: T = c(1e-12);
        let divisor = pick(curvature > guard, curvature, one);
        let greedy = cross * (-discount / divisor);
        let remaining: SMatrix<T, NS, NS> = doubled + SMatrix::<T, NS, NS>::identity();
        let decay = remaining.iter().fold(T::zero(), |m, v| m.max(v.abs()));
        let certified =
            (curvature > guard) & all_finite(&doubled_sum) & all_finite(&greedy) & (decay < c(DECAYED));

        let starting = self.step == 0;
        let ending = self.step + 1 >= CYCLE;
        let completes = completes & !starting;
        self.product = pick_by_ref(phase == 0, &product, &self.product);
        self.outer = pick_by_ref(phase == 1, &product, &self.outer);
        self.transition =
            *pick_branch_free(starting, &start, pick_branch_free(completes, &doubled, &self.transition));
        self.sum =
            *pick_branch_free(starting, &start_sum, pick_branch_free(completes, &doubled_sum, &self.sum));
        self.model = pick(starting, model, self.model);
        self.input = pick(starting, input, self.input);
        self.discount = pick(starting, one - forgetting, self.discount);
        // The candidate is the policy this cycle evaluated when it stabilises the identified model
        // (its greedy successor is certified only by the next cycle).
        // Only a policy that is itself a greedy step counts: a cycle that started over from the
        // gain in force would otherwise propose that gain again, which the supervisor would take
        // for convergence.
        let proposes = certified & self.improved;
        self.candidate = pick(ending & proposes, self.policy, self.candidate);
        self.curvature = pick(ending & proposes, curvature, self.curvature);
        self.certified = pick(ending, proposes, self.certified);
        // The next cycle improves on a certified gain; otherwise it starts over from the gain in
        // force.
        let next = pick(certified, greedy, *tick.gain);
        self.policy = pick(ending, next, self.policy);
        self.improved = pick(ending, certified, self.improved);
        self.step = pick(ending, 0, self.step + 1);
    }
}

/// Rotates the row `regressor -> target` into the upper-triangular `factor` and its right-hand
/// sides by Givens rotations (pivots kept at least `floor`, so that none divides by zero);
/// returns what is left of the targets (the row's residuals, scaled by the cosines).
fn rotate_in<T: Scalar, const K: usize, const C: usize>(
    factor: &mut SMatrix<T, K, K>,
    rotated: &mut SMatrix<T, K, C>,
    mut regressor: SVector<T, K>,
    mut target: SVector<T, C>,
    floor: T,
) -> SVector<T, C> {
    for i in 0..K {
        let pivot = at(factor, i, i).max(floor);
        let b = el(&regressor, i);
        let norm = T::hypot_uniform(pivot, b);
        let (cos, sin) = (pivot / norm, b / norm);
        if let Some(slot) = factor.get_mut((i, i)) {
            *slot = norm;
        }
        for j in (i + 1)..K {
            let (a, x) = (at(factor, i, j), el(&regressor, j));
            if let Some(slot) = factor.get_mut((i, j)) {
                *slot = cos * a + sin * x;
            }
            if let Some(slot) = regressor.get_mut(j) {
                *slot = cos * x - sin * a;
            }
        }
        for o in 0..C {
            let (a, y) = (at(rotated, i, o), el(&target, o));
            if let Some(slot) = rotated.get_mut((i, o)) {
                *slot = cos * a + sin * y;
            }
            if let Some(slot) = target.get_mut(o) {
                *slot = cos * y - sin * a;
            }
        }
    }
    target
}

/// Back substitution of the upper-triangular `r` (pivots at least `floor`) against every column
/// of `rhs`.
fn back_substitute<T: Scalar, const K: usize, const C: usize>(
    r: &SMatrix<T, K, K>,
    rhs: &SMatrix<T, K, C>,
    floor: T,
) -> SMatrix<T, K, C> {
    let mut x = SMatrix::<T, K, C>::zeros();
    for col in 0..C {
        for i in (0..K).rev() {
            let mut v = at(rhs, i, col);
            for j in (i + 1)..K {
                v -= at(r, i, j) * at(&x, j, col);
            }
            let pivot = at(r, i, i).max(floor);
            if let Some(slot) = x.get_mut((i, col)) {
                *slot = v / pivot;
            }
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scaled 2-state plant (N = 2, NR = 1, NI = 0: NS = 3, NQ = 4), driven by a seeded input.
    fn run<T: Scalar>(ticks: usize) -> (ModelEvaluator<T, 2, 1, 3, 4>, SMatrix<f64, 4, 2>) {
        let a = [[0.99, 0.01], [-0.002, 0.98]];
        let b = [0.0, 0.02];
        let q = SMatrix::<f64, 3, 3>::from_fn(|i, j| match (i, j) {
            (0, 0) | (2, 2) => 1.0,
            (0, 2) | (2, 0) => -1.0,
            _ => 0.0,
        });
        let setup = ModelSetup {
            state_cost: q.map(T::from_f64),
            command_cost: T::from_f64(0.01),
            integral_row: SMatrix::zeros(),
            forgetting: T::from_f64(1e-4),
            prior: T::from_f64(1e-12),
            filter: T::one(),
            settle_ticks: 0,
        };
        let gain = SMatrix::<T, 1, 3>::zeros();
        let mut m = ModelEvaluator::<T, 2, 1, 3, 4>::new(setup, &gain);
        let mut x = [0.0f64, 0.0];
        let mut rng = 12345u32;
        let mut last = SVector::<T, 4>::zeros();
        for k in 0..ticks {
            rng ^= rng << 13;
            rng ^= rng >> 17;
            rng ^= rng << 5;
            let u = f64::from(rng) / f64::from(u32::MAX) - 0.5 + (k as f64 * 0.01).sin();
            let r = if (k / 500) % 2 == 0 { 1.0 } else { -0.5 };
            let s = SVector::<T, 3>::new(T::from_f64(x[0]), T::from_f64(x[1]), T::from_f64(r));
            m.update(&ModelTick {
                last: &last,
                state: &s,
                plant_valid: k > 0,
                reference_valid: k > 0 && k % 500 != 0,
                gain: &gain,
                discount_forgetting: T::from_f64(1e-3),
            });
            last = SVector::<T, 4>::new(s[0], s[1], s[2], T::from_f64(u));
            x = [a[0][0] * x[0] + a[0][1] * x[1] + b[0] * u, a[1][0] * x[0] + a[1][1] * x[1] + b[1] * u];
        }
        let truth =
            SMatrix::<f64, 4, 2>::new(a[0][0] - 1.0, a[1][0], a[0][1], a[1][1] - 1.0, b[0], b[1], 0.0, 0.0);
        (m, truth)
    }

    #[test]
    fn identifies_the_plant_and_agrees_in_both_precisions() {
        let (m64, truth) = run::<f64>(4000);
        let (m32, _) = run::<f32>(4000);
        let p64 = m64.parameters();
        let p32 = m32.parameters().map(f64::from);
        println!("{p64}{p32}{truth}");
        assert!((p64 - truth).abs().max() < 1e-9);
        assert!((p32 - truth).abs().max() < 1e-5);
        let k64 = *m64.candidate();
        let k32 = m32.candidate().map(f64::from);
        println!("{k64}{k32} {} {}", m64.certified(), m32.certified());
        assert!(m64.certified() && m32.certified());
        assert!((k32 - k64).abs().max() < 1e-3 * k64.abs().max());
    }
}
