//! One actor–critic pair and its online value-iteration step: the machinery the tracker and the
//! optimizer loops share.
//!
//! Per tick, the learning step of [`ActorCritic`] does, for the transition k-1 -> k:
//! 1. the critic step with `z_{k-1}` (what was applied), its cost, and `z'_k = [s_k; K s_k]` built
//!    with the actor gain as it was (eq. `critic1` or `critic2`);
//! 2. a health check of the candidate critic (finite, within its limit, and optionally its control
//!    block above the guard); only a healthy candidate is committed;
//! 3. the actor step toward the greedy gain of the (possibly updated) critic (eq. `actor1` /
//!    `actor2`), skipped when the control block fails its guard (docs/DESIGN.md decision 7), and committed
//!    only if finite and within the gain limit.
//!
//! All candidates are computed every tick and kept or dropped by selection, so the work does not
//! depend on the data; weights are never overwritten by a value that failed its check.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::actor::LinearActor;
use crate::config::{ConfigError, LoopFields, cast_scalar, finite, finite_scalar, rate, spd};
use crate::critic::{CriticUpdate, Gradient, GradientSettings, QuadraticCritic, UpdateSettings};
use crate::linalg::{NarSweep, all_within, commit_if, is_symmetric, pick, stack, upper_within};
use crate::status::Status;

/// How the actor moves toward the critic's greedy gain G.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum ActorStep {
    /// The paper's gradient step (eqs. `actor1`/`actor2`): `K <- K - rate ((K - G) s) s^T`. It
    /// moves K only along the current state s, at a speed that scales with `|s|^2`.
    Gradient,
    /// Beyond the paper: `K <- K + rate (G - K)`, a first-order lag toward the greedy gain that does
    /// not depend on the data's scale (policy improvement smoothed over about 1/rate ticks).
    TowardGreedy,
}

/// How one loop learns: its critic update's settings (C: [`GradientSettings`] for Algorithms 1
/// and 2, [`crate::critic::RlsSettings`] for recursive least squares), its actor rate and the
/// guards on both.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: crate::config_serde::ConfigScalar, C: serde::Serialize",
            deserialize = "T: crate::config_serde::ConfigScalar, C: serde::de::DeserializeOwned"
        )
    )
)]
pub struct LearningSettings<T, C = GradientSettings<T>> {
    /// The critic update's settings (for the gradient updates: algorithm, regressor, rate,
    /// normalisation, discount).
    pub critic: C,
    /// The actor learning rate `alpha_a` / `eta_a`, in (0, 1).
    pub actor_rate: T,
    /// The form of the actor step.
    pub actor_step: ActorStep,
    /// The guard on the critic's control block: the actor step is skipped when `H_cc <= guard`
    /// (docs/DESIGN.md decision 7; 1e-8 in both presets).
    pub control_guard: T,
    /// Also refuse a critic update whose control block would fail the guard (keeps the last good
    /// critic instead). Off in `paper()`, which lets the critic go where the update takes it.
    pub reject_guard_failure: bool,
    /// Largest magnitude allowed for any critic entry; an update beyond it is refused.
    pub critic_limit: T,
    /// Largest magnitude allowed for any actor gain entry; an update beyond it is refused.
    pub gain_limit: T,
}

/// The status flags one loop reports under.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LoopFlags {
    pub guard: Status,
    pub critic_rejected: Status,
    pub actor_rejected: Status,
    pub covariance_reset: Status,
}

/// What one learning step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnOutcome<T> {
    /// The critic's temporal-difference error (zero when learning was disabled).
    pub td_error: T,
    /// Guard and rejection flags of this loop.
    pub status: Status,
}

impl<T: Scalar, C: UpdateSettings<T>> LearningSettings<T, C> {
    /// The same settings in another scalar type (each value through `f64`).
    pub fn cast<U: Scalar>(&self) -> LearningSettings<U, C::Cast<U>> {
        LearningSettings {
            critic: self.critic.cast(),
            actor_rate: cast_scalar(self.actor_rate),
            actor_step: self.actor_step,
            control_guard: cast_scalar(self.control_guard),
            reject_guard_failure: self.reject_guard_failure,
            critic_limit: cast_scalar(self.critic_limit),
            gain_limit: cast_scalar(self.gain_limit),
        }
    }

    /// Checks every value, naming the field of the loop `f` describes.
    pub(crate) fn validate(&self, f: &LoopFields) -> Result<(), ConfigError> {
        self.critic.validate(f)?;
        rate(self.actor_rate, f.actor_rate)?;
        finite_scalar(self.control_guard, f.guard)?;
        if self.control_guard < T::zero() {
            return Err(ConfigError::OutOfRange(f.guard));
        }
        finite_scalar(self.critic_limit, f.critic_limit)?;
        if self.critic_limit <= T::zero() {
            return Err(ConfigError::OutOfRange(f.critic_limit));
        }
        finite_scalar(self.gain_limit, f.gain_limit)?;
        if self.gain_limit <= T::zero() {
            return Err(ConfigError::OutOfRange(f.gain_limit));
        }
        Ok(())
    }
}

impl<T: Scalar, C> LearningSettings<T, C> {
    /// Checks a loop's initial critic `h` over S inputs and M actions against these settings
    /// (symmetric positive definite, within the critic limit, its control block above the guard).
    pub(crate) fn validate_initial_critic<const D: usize, const S: usize, const M: usize>(
        &self,
        h: &SMatrix<T, D, D>,
        f: &LoopFields,
    ) -> Result<(), ConfigError> {
        spd(h, f.initial_critic)?;
        if !is_symmetric(h) || h.iter().any(|x| x.abs() > self.critic_limit) {
            return Err(ConfigError::OutOfRange(f.initial_critic));
        }
        if !QuadraticCritic::new(*h).control_block_ok::<S, M>(self.control_guard) {
            return Err(ConfigError::OutOfRange(f.initial_critic));
        }
        Ok(())
    }

    /// Checks a loop's initial gain `k` (finite, within the gain limit).
    pub(crate) fn validate_initial_gain<const R: usize, const K: usize>(
        &self,
        k: &SMatrix<T, R, K>,
        f: &LoopFields,
    ) -> Result<(), ConfigError> {
        finite(k, f.initial_gain)?;
        if k.iter().any(|x| x.abs() > self.gain_limit) {
            return Err(ConfigError::OutOfRange(f.initial_gain));
        }
        Ok(())
    }
}

/// A quadratic critic of dimension D over `[s; a]` that learns by the update U, and a linear
/// actor `a = K s` (M x S), with the state–action vector and cost of the previous tick and the
/// update's state (for recursive least squares, the covariance over the critic's weights).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActorCritic<T: Scalar, const S: usize, const M: usize, const D: usize, U: CriticUpdate = Gradient>
{
    critic: QuadraticCritic<T, D>,
    actor: LinearActor<T, M, S>,
    update: U::State<T>,
    last_z: SVector<T, D>,
    last_cost: T,
}

impl<T: Scalar, const S: usize, const M: usize, const D: usize, U: CriticUpdate> ActorCritic<T, S, M, D, U> {
    /// A pair with the given initial critic matrix and actor gain, its update as `settings` start it
    /// (for recursive least squares, the covariance `p0 I`).
    pub fn new(critic: SMatrix<T, D, D>, gain: SMatrix<T, M, S>, settings: &U::Settings<T>) -> Self {
        const { assert!(D == S + M, "ActorCritic: D must equal S + M") };
        Self {
            critic: QuadraticCritic::new(critic),
            actor: LinearActor::new(gain),
            update: U::start(settings),
            last_z: SVector::zeros(),
            last_cost: T::zero(),
        }
    }

    /// The update's state: the recursive-least-squares covariance P (nothing for the gradient
    /// updates).
    pub fn update_state(&self) -> &U::State<T> {
        &self.update
    }

    /// Overwrites the update's state (used by snapshot restore, after its checks).
    pub(crate) fn set_update_state(&mut self, state: U::State<T>) {
        self.update = state;
    }

    /// The critic.
    pub fn critic(&self) -> &QuadraticCritic<T, D> {
        &self.critic
    }

    /// The actor (its gain is public as [`crate::Controller::tracker_gain`] and
    /// [`crate::Controller::optimizer_gain`]).
    pub(crate) fn actor(&self) -> &LinearActor<T, M, S> {
        &self.actor
    }

    /// The state–action vector remembered from the previous tick.
    pub fn last_state_action(&self) -> &SVector<T, D> {
        &self.last_z
    }

    /// The stage cost remembered from the previous tick.
    pub fn last_cost(&self) -> T {
        self.last_cost
    }

    /// Overwrites the learned weights (used by snapshot restore, after its checks).
    pub(crate) fn set_weights(&mut self, critic: SMatrix<T, D, D>, gain: SMatrix<T, M, S>) {
        self.critic.set_matrix(critic);
        self.actor.set_gain(gain);
    }

    /// Overwrites the remembered transition start (used by snapshot restore).
    pub(crate) fn set_memory(&mut self, z: SVector<T, D>, cost: T) {
        self.last_z = z;
        self.last_cost = cost;
    }

    /// One learning step from the remembered `z_{k-1}` to the current state `s_k`.
    ///
    /// `enabled` false computes everything and commits nothing. `critic_scale` and `actor_scale`
    /// multiply the configured rates (1 nominally).
    pub(crate) fn learn(
        &mut self,
        settings: &LearningSettings<T, U::Settings<T>>,
        flags: LoopFlags,
        s: &SVector<T, S>,
        enabled: bool,
        critic_scale: T,
        actor_scale: T,
    ) -> LearnOutcome<T> {
        let next_action = self.actor.act(s);
        let z_next: SVector<T, D> = stack(s, &next_action);
        let update = U::step(
            &self.critic,
            &settings.critic,
            &self.update,
            critic_scale,
            &self.last_z,
            &z_next,
            self.last_cost,
        );
        let step = update.critic;

        let candidate = QuadraticCritic::new(step.matrix);
        let guard_holds = candidate.control_block_ok::<S, M>(settings.control_guard);
        // |x| <= limit is false for NaN and, the limit being finite, for infinities.
        let critic_healthy = upper_within(&step.matrix, settings.critic_limit)
            & U::state_finite(&update.state)
            & (guard_holds | !settings.reject_guard_failure);
        let commit_critic = enabled & critic_healthy;
        let mut critic = *self.critic.matrix();
        commit_if(commit_critic, &mut critic, &step.matrix);
        self.critic.set_matrix(critic);
        U::commit_if(commit_critic, &mut self.update, &update.state);

        let (target, guard_ok) = self.critic.greedy_gain::<S, M>(settings.control_guard);
        let rate = settings.actor_rate * actor_scale;
        let new_gain = match settings.actor_step {
            ActorStep::Gradient => self.actor.step(&target, s, rate),
            ActorStep::TowardGreedy => {
                let blend = crate::linalg::clamp(rate, T::zero(), T::one());
                self.actor.gain() + (target - self.actor.gain()) * blend
            }
        };
        let actor_healthy = all_within(&new_gain, settings.gain_limit);
        let commit_actor = enabled & guard_ok & actor_healthy;
        let mut gain = *self.actor.gain();
        commit_if(commit_actor, &mut gain, &new_gain);
        self.actor.set_gain(gain);

        let mut status = Status::NONE;
        status.set_if(flags.critic_rejected, enabled & !critic_healthy);
        status.set_if(flags.guard, enabled & !guard_ok);
        status.set_if(flags.actor_rejected, enabled & guard_ok & !actor_healthy);
        status.set_if(flags.covariance_reset, commit_critic & update.reset);
        // Fixed point: a NaR anywhere in this step's candidates (they were refused above).
        NarSweep::new()
            .value(step.td_error)
            .matrix(&step.matrix)
            .found(U::state_nar(&update.state))
            .matrix(&target)
            .matrix(&new_gain)
            .report(&mut status);
        LearnOutcome { td_error: pick(enabled, step.td_error, T::zero()), status }
    }

    /// The action `K s` of the current gain.
    pub fn act(&self, s: &SVector<T, S>) -> SVector<T, M> {
        self.actor.act(s)
    }

    /// Remembers the state–action vector applied this tick and its stage cost.
    pub(crate) fn remember(&mut self, s: &SVector<T, S>, applied: &SVector<T, M>, cost: T) {
        self.last_z = stack(s, applied);
        self.last_cost = cost;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::critic::{Algorithm, Regressor};
    use nalgebra::{Matrix2, RowVector1, Vector1};

    const FLAGS: LoopFlags = LoopFlags {
        guard: Status::TRACKER_GUARD,
        critic_rejected: Status::TRACKER_CRITIC_REJECTED,
        actor_rejected: Status::TRACKER_ACTOR_REJECTED,
        covariance_reset: Status::TRACKER_COVARIANCE_RESET,
    };

    fn settings() -> LearningSettings<f64> {
        LearningSettings {
            critic: GradientSettings {
                algorithm: Algorithm::Direct,
                regressor: Regressor::DifferenceOfBases,
                rate: 0.1,
                normalized: false,
                discount: 1.0,
            },
            actor_rate: 0.5,
            actor_step: ActorStep::Gradient,
            control_guard: 1e-8,
            reject_guard_failure: false,
            critic_limit: 1e12,
            gain_limit: 1e6,
        }
    }

    #[test]
    fn one_learning_step_by_hand() {
        // H = [[1, 0.5], [0.5, 1]], K = 0, z_{k-1} = [1, 1], cost 0.5, s_k = 2.
        // z' = [2, 0]: V(z) = 1/2 (1 + 1 + 1) = 1.5, V(z') = 2, target = 2.5, delta = -1.
        // H' = H + 0.1 [[1, 1], [1, 1]] = [[1.1, 0.6], [0.6, 1.1]]; G = -0.6 / 1.1.
        // K' = 0 - 0.5 (0 - G) 2 * 2 = 2 G.
        let mut pair = ActorCritic::<f64, 1, 1, 2>::new(
            Matrix2::new(1.0, 0.5, 0.5, 1.0),
            RowVector1::new(0.0),
            &settings().critic,
        );
        pair.remember(&Vector1::new(1.0), &Vector1::new(1.0), 0.5);
        let out = pair.learn(&settings(), FLAGS, &Vector1::new(2.0), true, 1.0, 1.0);
        assert!((out.td_error + 1.0).abs() < 1e-15);
        assert!(out.status.is_empty());
        assert!((pair.critic().matrix() - Matrix2::new(1.1, 0.6, 0.6, 1.1)).abs().max() < 1e-15);
        let g = -0.6 / 1.1;
        assert!((pair.actor().gain()[0] - 2.0 * g).abs() < 1e-15);
    }

    #[test]
    fn toward_greedy_actor_step_by_hand() {
        // Same transition as above: G = -0.6 / 1.1; K' = 0 + 0.5 (G - 0) = G / 2.
        let mut pair = ActorCritic::<f64, 1, 1, 2>::new(
            Matrix2::new(1.0, 0.5, 0.5, 1.0),
            RowVector1::new(0.0),
            &settings().critic,
        );
        pair.remember(&Vector1::new(1.0), &Vector1::new(1.0), 0.5);
        let mut s = settings();
        s.actor_step = ActorStep::TowardGreedy;
        pair.learn(&s, FLAGS, &Vector1::new(2.0), true, 1.0, 1.0);
        assert!((pair.actor().gain()[0] - 0.5 * (-0.6 / 1.1)).abs() < 1e-15);
    }

    #[test]
    fn guard_skips_the_actor_step() {
        // H_cc = 1e-9 <= guard: the critic still moves (no rejection), the actor does not.
        let mut pair = ActorCritic::<f64, 1, 1, 2>::new(
            Matrix2::new(1.0, 0.0, 0.0, 1e-9),
            RowVector1::new(0.25),
            &settings().critic,
        );
        pair.remember(&Vector1::new(0.0), &Vector1::new(0.0), 0.0);
        let out = pair.learn(&settings(), FLAGS, &Vector1::new(1.0), true, 1.0, 1.0);
        assert!(out.status.contains(Status::TRACKER_GUARD));
        assert_eq!(pair.actor().gain()[0], 0.25);
    }

    #[test]
    fn disabled_learning_commits_nothing() {
        let h = Matrix2::new(1.0, 0.5, 0.5, 1.0);
        let mut pair = ActorCritic::<f64, 1, 1, 2>::new(h, RowVector1::new(0.1), &settings().critic);
        pair.remember(&Vector1::new(1.0), &Vector1::new(1.0), 0.5);
        let out = pair.learn(&settings(), FLAGS, &Vector1::new(2.0), false, 1.0, 1.0);
        assert_eq!(out.td_error, 0.0);
        assert_eq!(*pair.critic().matrix(), h);
        assert_eq!(pair.actor().gain()[0], 0.1);
    }

    #[test]
    fn non_finite_update_is_rejected_and_weights_kept() {
        let h = Matrix2::new(1.0, 0.5, 0.5, 1.0);
        let mut pair = ActorCritic::<f64, 1, 1, 2>::new(h, RowVector1::new(0.1), &settings().critic);
        pair.remember(&Vector1::new(1e200), &Vector1::new(1e200), 0.5);
        let out = pair.learn(&settings(), FLAGS, &Vector1::new(2.0), true, 1.0, 1.0);
        assert!(out.status.contains(Status::TRACKER_CRITIC_REJECTED));
        assert_eq!(*pair.critic().matrix(), h);
    }
}
