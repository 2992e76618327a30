//! The presets of docs/DESIGN.md for any plant: the paper's method as printed (`paper`), its
//! working variant (`robust`) and recursive least squares (`rls`), as learning settings and as
//! whole configurations built from a plant's weights and units ([`PlantSpec::paper`],
//! [`PlantSpec::robust`]).
//!
//! | # | choice | `robust` | `paper` |
//! |---|---|---|---|
//! | 1 | tracking-error units | [`PlantSpec::error_scale`] | same |
//! | 2 | Algorithm 2 regressor | `basis(z) - basis(z')` | `basis(z - z')` |
//! | 3 | initial critics, actors | tracker critic `[[I + g g^T, -g^T], [-g, 1]]`, g = [1, 0, ...]; state critic I; actors 0 | identity critics, zero actors |
//! | 4 | critic step | normalised by `1 + abs(phi)^2`, rate 0.1 | rate 1e-4, not normalised |
//! | 5 | Algorithm 1 | `H -= lr delta z z^T`, target from the current H | same |
//! | 6 | actor step | `K -= lr_a ((K - G) s) s^T`, lr_a = 1e-4 | same |
//! | 7 | control-entry guard | skip the actor step when `H_cc <= 1e-8` | same |
//! | 8 | probing noise, saturation | off | off |
//!
//! Beyond the table, `robust` refuses a critic update whose control entry would fail the guard
//! (the last good critic is kept); `paper` lets the critic go where its update takes it. Both
//! refuse non-finite updates, critic entries beyond 1e12 and gain entries beyond 1e6.
//!
//! ```
//! use adaptrack::presets::PlantSpec;
//! use adaptrack::{Algorithm, Mode};
//! use nalgebra::SVector;
//!
//! // Two states [position, velocity], one command, the position tracked; unit weights.
//! let config = PlantSpec::<f32, 2, 1, 3>::unit(0).robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut controller = <adaptrack::controller_type!(f32, 2, 1, 3, 0)>::try_new(config).unwrap();
//! let report = controller.tick(&SVector::from([0.5, 0.0]), 1.0);
//! assert!(report.command[0].is_finite());
//! ```

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ControllerConfig, Mode};
use crate::critic::{Algorithm, GradientSettings, Regressor, RlsSettings};
use crate::learner::{ActorStep, LearningSettings};
use crate::linalg::c;
use crate::optimizer::{CriticAction, OptimizerConfig};
use crate::safety::{ActuatorConfig, SafetyConfig};
use crate::tracker::TrackerConfig;

/// What a whole-configuration preset needs to know of a plant with N states, M controls and a
/// tracker of NE error samples: the tracked state, the tracking error's units and the weights of
/// the two stage costs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantSpec<T, const N: usize, const M: usize, const NE: usize> {
    /// Index of the tracked entry of the measurement ([`TrackerConfig::tracked_state`]).
    pub tracked_state: usize,
    /// Tracking-error units per unit of the tracked state ([`TrackerConfig::error_scale`]).
    pub error_scale: T,
    /// The state weight Q (N x N).
    pub state_weight: SMatrix<T, N, N>,
    /// The control weight R (M x M).
    pub control_weight: SMatrix<T, M, M>,
    /// The error weight S (NE x NE).
    pub error_weight: SMatrix<T, NE, NE>,
    /// The tracker command weight M.
    pub command_weight: T,
}

impl<T: Scalar, const N: usize, const M: usize, const NE: usize> PlantSpec<T, N, M, NE> {
    /// Error scale 1 and identity weights, tracking state `tracked_state`.
    pub fn unit(tracked_state: usize) -> Self {
        Self {
            tracked_state,
            error_scale: T::one(),
            state_weight: SMatrix::identity(),
            control_weight: SMatrix::identity(),
            error_weight: SMatrix::identity(),
            command_weight: T::one(),
        }
    }

    /// The paper as printed (docs/DESIGN.md `paper()`) on this plant: identity critics, zero
    /// actors, rate 1e-4 not normalised, the literal Algorithm 2 regressor.
    ///
    /// Read literally, nothing learns: with zero actors every basis term that contains C or U is
    /// zero, so the critics' cross terms, and with them the greedy gains, never move.
    pub fn paper<const D: usize, const NC: usize, const NS: usize, const DE: usize>(
        &self,
        mode: Mode,
        algorithm: Algorithm,
    ) -> ControllerConfig<T, N, M, D, NE, NC, NS, DE> {
        self.config(mode, paper_learning(algorithm))
    }

    /// The working variant (docs/DESIGN.md `robust()`, the default) on this plant: normalised
    /// critic steps, the difference-of-bases regressor, and a tracker critic whose greedy gain is
    /// g = [1, 0, ...] per tracking-error unit ([`robust_tracker_critic`]).
    pub fn robust<const D: usize, const NC: usize, const NS: usize, const DE: usize>(
        &self,
        mode: Mode,
        algorithm: Algorithm,
    ) -> ControllerConfig<T, N, M, D, NE, NC, NS, DE> {
        let mut config = self.config(mode, robust_learning(algorithm));
        let g = SMatrix::<T, 1, NS>::from_fn(|_, j| if j == 0 { T::one() } else { T::zero() });
        config.tracker.initial_critic = robust_tracker_critic(&g);
        config
    }

    /// A configuration with this plant's weights and units, identity critics, zero actors, no
    /// probing, no actuator limits and finite-only input checks, both loops learning by `learning`.
    fn config<const D: usize, const NC: usize, const NS: usize, const DE: usize>(
        &self,
        mode: Mode,
        learning: LearningSettings<T>,
    ) -> ControllerConfig<T, N, M, D, NE, NC, NS, DE> {
        ControllerConfig {
            mode,
            tracker: TrackerConfig {
                tracked_state: self.tracked_state,
                error_scale: self.error_scale,
                error_weight: self.error_weight,
                command_weight: self.command_weight,
                learning,
                initial_critic: SMatrix::identity(),
                initial_gain: SMatrix::zeros(),
                probing: None,
            },
            optimizer: OptimizerConfig {
                state_weight: self.state_weight,
                control_weight: self.control_weight,
                learning,
                critic_action: CriticAction::OwnCommand,
                initial_critic: SMatrix::identity(),
                initial_gain: SMatrix::zeros(),
                probing: None,
            },
            tracker_allocation: SVector::repeat(T::one()),
            actuator: ActuatorConfig::unlimited(),
            safety: SafetyConfig::finite_only(),
        }
    }
}

/// Learning settings of the `paper()` preset: rate 1e-4 for critic and actor, not normalised,
/// the literal Algorithm 2 regressor, guard 1e-8.
pub fn paper_learning<T: Scalar>(algorithm: Algorithm) -> LearningSettings<T> {
    let critic = GradientSettings {
        algorithm,
        regressor: Regressor::BasisOfDifference,
        rate: c(1e-4),
        normalized: false,
        discount: T::one(),
    };
    guarded(critic, c(1e-4), ActorStep::Gradient, false)
}

/// Learning settings with the presets' guards (control entry 1e-8, critic entries up to 1e12,
/// gain entries up to 1e6) around a critic update's settings and an actor.
fn guarded<T: Scalar, C>(
    critic: C,
    actor_rate: T,
    actor_step: ActorStep,
    reject_guard_failure: bool,
) -> LearningSettings<T, C> {
    LearningSettings {
        critic,
        actor_rate,
        actor_step,
        control_guard: c(1e-8),
        reject_guard_failure,
        critic_limit: c(1e12),
        gain_limit: c(1e6),
    }
}

/// Learning settings of the `robust()` preset: normalised critic step with rate 0.1, the
/// difference-of-bases regressor, actor rate 1e-4, guard 1e-8 (also refusing critic updates that
/// would fail it).
pub fn robust_learning<T: Scalar>(algorithm: Algorithm) -> LearningSettings<T> {
    let critic = GradientSettings {
        algorithm,
        regressor: Regressor::DifferenceOfBases,
        rate: c(0.1),
        normalized: true,
        discount: T::one(),
    };
    guarded(critic, c(1e-4), ActorStep::Gradient, true)
}

/// The tracker critic `[[I + g g^T, -g^T], [-g, 1]]`, symmetric positive definite (its Schur
/// complement is I) with greedy gain exactly g.
pub fn robust_tracker_critic<T: Scalar, const NS: usize, const DE: usize>(
    g: &SMatrix<T, 1, NS>,
) -> SMatrix<T, DE, DE> {
    const { assert!(DE == NS + 1, "robust_tracker_critic: DE must equal NS + 1") };
    SMatrix::<T, DE, DE>::from_fn(|i, j| {
        let gi = if i < NS { g.get(i).copied().unwrap_or_else(T::zero) } else { T::zero() };
        let gj = if j < NS { g.get(j).copied().unwrap_or_else(T::zero) } else { T::zero() };
        match (i < NS, j < NS) {
            (true, true) => gi * gj + if i == j { T::one() } else { T::zero() },
            (true, false) => -gi,
            (false, true) => -gj,
            (false, false) => T::one(),
        }
    })
}

/// Learning settings of one loop of the `rls` preset (docs/DESIGN.md): recursive least squares with forgetting
/// factor `forgetting`, initial covariance `p0 I` (its trace bounded by 1e6 p0), discount
/// `discount`, and the actor moving toward the greedy gain with time constant 1/`actor_rate`
/// ticks. A loop with these settings learns by [`crate::critic::Rls`].
pub fn rls_learning<T: Scalar>(
    forgetting: f64,
    p0: f64,
    discount: f64,
    actor_rate: f64,
) -> LearningSettings<T, RlsSettings<T>> {
    let critic = RlsSettings {
        discount: c(discount),
        forgetting: c(forgetting),
        initial_covariance: c(p0),
        max_covariance_trace: c(p0 * 1e6),
    };
    guarded(critic, c(actor_rate), ActorStep::TowardGreedy, true)
}
