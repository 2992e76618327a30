//! The optimizer loop: the state critic `Upsilon_c` / `Delta_c` over `z_X = [X_k; U_k]` and the
//! state-feedback actor `U_k = Upsilon_a X_k`, which shapes the closed loop toward the
//! minimum-energy path while the tracker follows the reference.
//!
//! Sizes are const generics: N measured states, M controls and D = N + M critic entries (the
//! paper's 6 x 6 critic for its 5 states and one control; up to 8 x 8 is supported and tested). The stage cost is the paper's `O(X_k, U_k) = 1/2 (X_k^T Q X_k + U_k^T R U_k)`.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ConfigError, LoopFields, cast_matrix, spd};
use crate::critic::{CriticUpdate, Gradient, GradientSettings, UpdateSettings};
use crate::learner::{ActorCritic, LearningSettings};
use crate::linalg::c;
use crate::probing::{Probe, ProbingConfig};

/// Which command the state critic sees as its action `U` in `z_X = [X_k; U]` and in the cost
/// `O(X_k, U)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum CriticAction {
    /// The optimizer's own command `U_k = Upsilon_a X_k`, as printed (`Z_X = [X_k; U_k]`). With a
    /// zero initial gain this is zero forever, so the critic's cross terms, and the gain, never
    /// move.
    #[cfg_attr(feature = "serde", serde(alias = "own"))]
    OwnCommand,
    /// The whole command the plant received, `U_T = U_k + C_k` (after saturation). The tracker's
    /// share then acts as exploration and the critic learns the plant's Q-function off-policy;
    /// its greedy gain is the regulator for the applied command.
    #[cfg_attr(feature = "serde", serde(alias = "applied"))]
    AppliedCommand,
}

/// Configuration of the optimizer loop (C: its critic update's settings).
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
pub struct OptimizerConfig<T, const N: usize, const M: usize, const D: usize, C = GradientSettings<T>> {
    /// The state weight Q (N x N, symmetric positive definite).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub state_weight: SMatrix<T, N, N>,
    /// The control weight R (M x M, symmetric positive definite).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub control_weight: SMatrix<T, M, M>,
    /// How the critic and actor learn.
    pub learning: LearningSettings<T, C>,
    /// The action the critic sees (the optimizer's own command or the whole applied command).
    pub critic_action: CriticAction,
    /// The initial critic matrix `Upsilon_c^0` (D x D, symmetric positive definite).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub initial_critic: SMatrix<T, D, D>,
    /// The initial actor gain `Upsilon_a^0` (M x N).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub initial_gain: SMatrix<T, M, N>,
    /// Probing noise added to U while learning (None: off; both paper presets).
    pub probing: Option<ProbingConfig<T>>,
}

/// The optimizer's field names in configuration errors.
const OPTIMIZER_FIELDS: LoopFields = LoopFields {
    critic_rate: "optimizer.learning.critic.rate",
    actor_rate: "optimizer.learning.actor_rate",
    discount: "optimizer.learning.critic.discount",
    guard: "optimizer.learning.control_guard",
    critic_limit: "optimizer.learning.critic_limit",
    gain_limit: "optimizer.learning.gain_limit",
    initial_critic: "optimizer.initial_critic",
    initial_gain: "optimizer.initial_gain",
    forgetting: "optimizer.learning.critic.forgetting",
    initial_covariance: "optimizer.learning.critic.initial_covariance",
    max_covariance_trace: "optimizer.learning.critic.max_covariance_trace",
};

/// The optimizer loop's learned and remembered state (U: how its critic learns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optimizer<T: Scalar, const N: usize, const M: usize, const D: usize, U: CriticUpdate = Gradient> {
    pub(crate) pair: ActorCritic<T, N, M, D, U>,
    pub(crate) probe: Probe<T>,
}

impl<T: Scalar, const N: usize, const M: usize, const D: usize, U: CriticUpdate> Optimizer<T, N, M, D, U> {
    /// An optimizer at its initial weights.
    pub fn new(config: &OptimizerConfig<T, N, M, D, U::Settings<T>>) -> Self {
        const {
            assert!(N >= 1 && M >= 1, "Optimizer: at least one state and one control");
            assert!(D == N + M, "Optimizer: D must equal N + M");
        };
        Self {
            pair: ActorCritic::new(config.initial_critic, config.initial_gain, &config.learning.critic),
            probe: Probe::new(&config.probing),
        }
    }

    /// The actor–critic pair (`Upsilon_a`, `Upsilon_c`).
    pub fn actor_critic(&self) -> &ActorCritic<T, N, M, D, U> {
        &self.pair
    }

    /// The current optimizer gain `Upsilon_a` (M x N); public as
    /// [`crate::Controller::optimizer_gain`].
    pub(crate) fn gain(&self) -> &SMatrix<T, M, N> {
        self.pair.actor().gain()
    }

    /// The current state critic matrix `Upsilon_c` (D x D).
    pub fn critic_matrix(&self) -> &SMatrix<T, D, D> {
        self.pair.critic().matrix()
    }
}

impl<T: Scalar, const N: usize, const M: usize, const D: usize, C: UpdateSettings<T>>
    OptimizerConfig<T, N, M, D, C>
{
    /// The stage cost `O(X_k, U_k) = 1/2 (X_k^T Q X_k + U_k^T R U_k)`.
    pub fn stage_cost(&self, x: &SVector<T, N>, u: &SVector<T, M>) -> T {
        let half: T = c(0.5);
        half * (x.dot(&(self.state_weight * x)) + u.dot(&(self.control_weight * u)))
    }

    /// Checks every value, naming the field under `optimizer.` (also when the mode leaves the
    /// optimizer out).
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        spd(&self.state_weight, "optimizer.state_weight (Q)")?;
        spd(&self.control_weight, "optimizer.control_weight (R)")?;
        self.learning.validate(&OPTIMIZER_FIELDS)?;
        self.learning.validate_initial_critic::<D, N, M>(&self.initial_critic, &OPTIMIZER_FIELDS)?;
        self.learning.validate_initial_gain(&self.initial_gain, &OPTIMIZER_FIELDS)?;
        if let Some(p) = &self.probing {
            p.validate("optimizer.probing")?;
        }
        Ok(())
    }

    /// The same configuration in another scalar type (each value through `f64`).
    pub fn cast<U: Scalar>(&self) -> OptimizerConfig<U, N, M, D, C::Cast<U>> {
        OptimizerConfig {
            state_weight: cast_matrix(&self.state_weight),
            control_weight: cast_matrix(&self.control_weight),
            learning: self.learning.cast(),
            critic_action: self.critic_action,
            initial_critic: cast_matrix(&self.initial_critic),
            initial_gain: cast_matrix(&self.initial_gain),
            probing: self.probing.as_ref().map(ProbingConfig::cast),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_by_hand() {
        // Q = diag(0.0625, 25), R = 907, X = [4, 0.2], U = 0.01:
        // X^T Q X = 1 + 1 = 2; U R U = 0.0907 -> cost = 1.04535.
        let mut config =
            crate::test_plant::paper::<f64>(crate::Mode::TrackerAndOptimizer, crate::Algorithm::Direct)
                .optimizer;
        config.state_weight = SMatrix::from_diagonal(&SVector::from([0.0625, 25.0]));
        config.control_weight = SMatrix::from_element(907.0);
        let x = SVector::<f64, 2>::from([4.0, 0.2]);
        let cost = config.stage_cost(&x, &SVector::<f64, 1>::new(0.01));
        assert!((cost - 1.04535).abs() < 1e-12, "{cost}");
    }
}
