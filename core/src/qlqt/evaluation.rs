//! How the learner evaluates the policy in force and proposes the next gain: one interface, two
//! ways.
//!
//! - [`QrEvaluator`] (the default, `learner_type!`): the Bellman rows of the Q-function, fitted by
//!   least squares per window; model-free, exact on exact data, but its rows are quadratic in
//!   nearly equal successive samples, so noise and `f32` rounding spoil the gain
//!   ([`super::evaluator`]).
//! - [`ModelEvaluator`] (`model_learner_type!`): the plant's one-tick increment identified by
//!   linear least squares, and the LQT gain of that model by policy iteration spread over the
//!   ticks ([`super::model`]); for noisy measurements and `f32`.
//!
//! Both are asked, every tick, for a [`Proposal`] (used by the supervisor at a window's end) and
//! given the tick's [`Transition`]; the same work every tick.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use super::bellman_regressor;
use super::config::SupervisorConfig;
use super::evaluator::QrEvaluator;
use super::model::{MAX_UNCERTAINTY, ModelEvaluator, ModelSetup, ModelTick};
use crate::linalg::{all_finite, all_within, c, el, pick};

/// What an evaluation proposes at this tick (the supervisor uses it at a window's end).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proposal<T, const NS: usize> {
    /// The greedy gain (scaled units).
    pub gain: SMatrix<T, 1, NS>,
    /// Finite, bounded by the gain limit, its curvature above the guard (and, for the model,
    /// certified: from a policy that stabilises the identified model).
    pub healthy: bool,
    /// The data determine the gain: excited enough (Bellman rows) or the identified model
    /// precise enough (model).
    pub excited: bool,
    /// The excitation measure reported ([`QrEvaluator::excitation`], [`ModelEvaluator::excitation`]).
    pub excitation: T,
    /// The misfit reported: the Bellman rows' residual over their targets' energy, or the
    /// identified model's relative uncertainty ([`ModelEvaluator::uncertainty`]).
    pub misfit: T,
}

/// One tick's data for the evaluation.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a, T, const NS: usize, const NZ: usize> {
    /// `z_{k-1}`: the last scaled augmented state and the command as applied.
    pub last: &'a SVector<T, NZ>,
    /// `z'_k = [s_k; K s_k]`: this state and the command of the policy in force.
    pub next: &'a SVector<T, NZ>,
    /// `s_k` (scaled).
    pub state: &'a SVector<T, NS>,
    /// The last stage cost (scaled).
    pub cost: T,
    /// The Bellman row of `k-1 -> k` may be learned from (good samples, no limited command, no
    /// reference jump).
    pub learn: bool,
    /// The plant's transition `k-1 -> k` is data (good samples at both ends; limited commands
    /// are data too, as applied).
    pub plant_valid: bool,
    /// The reference state's transition is data (and not a jump).
    pub reference_valid: bool,
    /// This row starts a new window.
    pub new_window: bool,
    /// `1 - gamma` of the discount in force.
    pub forgetting: T,
    /// The gain in force (scaled).
    pub gain: &'a SMatrix<T, 1, NS>,
    /// The ridge prior.
    pub prior: T,
}

/// A way to evaluate the policy in force and propose the next gain (see the [module docs](self)).
pub trait Evaluation<T: Scalar, const NS: usize, const NZ: usize>: Copy + core::fmt::Debug {
    /// Which way, for the snapshot's configuration hash (0: the Bellman rows).
    const KIND: u8;
    /// A fresh evaluation for the learner's setup, its policy `initial`.
    fn start(setup: &ModelSetup<T, NS>, initial: &SMatrix<T, 1, NS>) -> Self;
    /// The gain proposed from the data so far.
    fn propose(&self, config: &SupervisorConfig<T>) -> Proposal<T, NS>;
    /// Takes in this tick's data; returns the row's residual (reported as the TD error).
    fn update(&mut self, transition: &Transition<'_, T, NS, NZ>) -> T;
    /// After a restart of the plant: what depends on the last transitions is forgotten.
    fn restart(&mut self, setup: &ModelSetup<T, NS>, gain: &SMatrix<T, 1, NS>);
}

impl<T: Scalar, const NS: usize, const NZ: usize, const P: usize> Evaluation<T, NS, NZ>
    for QrEvaluator<T, P>
{
    const KIND: u8 = 0;

    fn start(setup: &ModelSetup<T, NS>, _initial: &SMatrix<T, 1, NS>) -> Self {
        QrEvaluator::new(setup.prior)
    }

    fn propose(&self, config: &SupervisorConfig<T>) -> Proposal<T, NS> {
        // Only the command's NZ weights decide the gain; they are the last unknowns (see
        // `for_each_pair`), solved from the bottom-right block of the factorisation: H_us, H_uu.
        let tail: SVector<T, NZ> = self.solve_tail::<NZ>();
        let h_uu = el(&tail, NZ - 1);
        let curvature_ok = h_uu > config.curvature_guard;
        let divisor = pick(curvature_ok, h_uu, T::one());
        let gain = SMatrix::<T, 1, NS>::from_fn(|_, j| -el(&tail, j) / divisor);
        let excitation = self.excitation(P - NZ);
        let misfit = self.misfit();
        let fits = misfit <= config.max_misfit;
        let healthy = curvature_ok
            & fits
            & all_finite(&tail)
            & all_finite(&gain)
            & all_within(&gain, config.gain_limit);
        let excited = (excitation >= config.min_excitation) & (self.rows() as usize >= 2 * P);
        Proposal { gain, healthy, excited, excitation, misfit }
    }

    fn update(&mut self, t: &Transition<'_, T, NS, NZ>) -> T {
        let phi: SVector<T, P> = bellman_regressor(t.last, t.next, t.forgetting);
        -self.add_row(&phi, t.cost, t.learn, t.new_window, t.prior)
    }

    fn restart(&mut self, setup: &ModelSetup<T, NS>, _gain: &SMatrix<T, 1, NS>) {
        *self = QrEvaluator::new(setup.prior);
    }
}

impl<T: Scalar, const N: usize, const NR: usize, const NS: usize, const NZ: usize, const NQ: usize>
    Evaluation<T, NS, NZ> for ModelEvaluator<T, N, NR, NS, NQ>
{
    const KIND: u8 = 1;

    fn start(setup: &ModelSetup<T, NS>, initial: &SMatrix<T, 1, NS>) -> Self {
        ModelEvaluator::new(*setup, initial)
    }

    fn propose(&self, config: &SupervisorConfig<T>) -> Proposal<T, NS> {
        let gain = *self.candidate();
        let healthy = self.certified()
            & (self.curvature() > config.curvature_guard)
            & all_finite(&gain)
            & all_within(&gain, config.gain_limit);
        let uncertainty = self.uncertainty();
        let excited = uncertainty <= c(MAX_UNCERTAINTY);
        Proposal { gain, healthy, excited, excitation: self.excitation(), misfit: uncertainty }
    }

    fn update(&mut self, t: &Transition<'_, T, NS, NZ>) -> T {
        self.update(&ModelTick {
            last: t.last,
            state: t.state,
            plant_valid: t.plant_valid,
            reference_valid: t.reference_valid,
            gain: t.gain,
            discount_forgetting: t.forgetting,
        })
    }

    fn restart(&mut self, _setup: &ModelSetup<T, NS>, _gain: &SMatrix<T, 1, NS>) {
        // The identified model outlives a restart of the plant: it is what was learned.
    }
}
