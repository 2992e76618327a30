//! The two presets of docs/DESIGN.md for the paper's flexible-wing example, and the pieces they are
//! built from (so that other plants can reuse them).
//!
//! | # | choice | `robust` | `paper` |
//! |---|---|---|---|
//! | 1 | tracking-error units | degrees (scale 180/pi) | degrees |
//! | 2 | Algorithm 2 regressor | `basis(z) - basis(z')` | `basis(z - z')` |
//! | 3 | initial critics, actors | tracker critic `[[I + g g^T, -g^T], [-g, 1]]`, g = [1, 0, 0]; state critic I; actors 0 | identity critics, zero actors |
//! | 4 | critic step | normalised by `1 + abs(phi)^2`, rate 0.1 | rate 1e-4, not normalised |
//! | 5 | Algorithm 1 | `H -= lr delta z z^T`, target from the current H | same |
//! | 6 | actor step | `K -= lr_a ((K - G) s) s^T`, lr_a = 1e-4 | same |
//! | 7 | control-entry guard | skip the actor step when `H_cc <= 1e-8` | same |
//! | 8 | probing noise, saturation | off | off |
//!
//! Beyond the table, `robust` refuses a critic update whose control entry would fail the guard
//! (the last good critic is kept); `paper` lets the critic go where its update takes it. Both
//! refuse non-finite updates, critic entries beyond 1e12 and gain entries beyond 1e6.
//! The weights are the paper's: `Q = diag(0.0625, 25, 25, 100, 100)`, `R = 907`,
//! `S = 1e-4 I_3`, `M = 1e-4`.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ControllerConfig, Mode};
use crate::critic::{Algorithm, CriticSettings, Regressor, RlsSettings};
use crate::learner::{ActorStep, LearningSettings};
use crate::linalg::c;
use crate::optimizer::{CriticAction, OptimizerConfig};
use crate::safety::{ActuatorConfig, SafetyConfig};
use crate::tracker::TrackerConfig;

/// Configuration of the paper's wing: 5 states, 1 control bar, a 6 x 6 state critic, 3 error
/// samples, no command memory, a 4 x 4 tracker critic.
pub type WingConfig<T> = ControllerConfig<T, 5, 1, 6, 3, 0, 3, 4>;

/// Index of the roll angle phi in the wing's state `X = [v_l, p, r, phi, psi]`.
pub const WING_ROLL_INDEX: usize = 3;

/// Degrees per radian, the wing's tracking-error scale.
pub const DEGREES_PER_RADIAN: f64 = 180.0 / core::f64::consts::PI;

/// Learning settings of the `paper()` preset: rate 1e-4 for critic and actor, not normalised,
/// the literal Algorithm 2 regressor, guard 1e-8.
pub fn paper_learning<T: Scalar>(algorithm: Algorithm) -> LearningSettings<T> {
    LearningSettings {
        critic: CriticSettings {
            algorithm,
            regressor: Regressor::BasisOfDifference,
            rate: c(1e-4),
            normalized: false,
            discount: T::one(),
            rls: RlsSettings::unused(),
        },
        actor_rate: c(1e-4),
        actor_step: ActorStep::Gradient,
        control_guard: c(1e-8),
        reject_guard_failure: false,
        critic_limit: c(1e12),
        gain_limit: c(1e6),
    }
}

/// Learning settings of the `robust()` preset: normalised critic step with rate 0.1, the
/// difference-of-bases regressor, actor rate 1e-4, guard 1e-8 (also refusing critic updates that
/// would fail it).
pub fn robust_learning<T: Scalar>(algorithm: Algorithm) -> LearningSettings<T> {
    LearningSettings {
        critic: CriticSettings {
            algorithm,
            regressor: Regressor::DifferenceOfBases,
            rate: c(0.1),
            normalized: true,
            discount: T::one(),
            rls: RlsSettings::unused(),
        },
        reject_guard_failure: true,
        ..paper_learning(algorithm)
    }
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

fn wing_base<T: Scalar>(mode: Mode, learning: LearningSettings<T>) -> WingConfig<T> {
    let q = SVector::<T, 5>::from([c(0.0625), c(25.0), c(25.0), c(100.0), c(100.0)]);
    ControllerConfig {
        mode,
        tracker: TrackerConfig {
            tracked_state: WING_ROLL_INDEX,
            error_scale: c(DEGREES_PER_RADIAN),
            error_weight: SMatrix::identity() * c::<T>(1e-4),
            command_weight: c(1e-4),
            learning,
            initial_critic: SMatrix::identity(),
            initial_gain: SMatrix::zeros(),
            probing: None,
        },
        optimizer: OptimizerConfig {
            state_weight: SMatrix::from_diagonal(&q),
            control_weight: SMatrix::from_element(c(907.0)),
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

/// The paper as printed (docs/DESIGN.md `paper()`): identity critics, zero actors, rate 1e-4 not
/// normalised, the literal Algorithm 2 regressor.
///
/// Read literally, nothing learns: with zero actors every basis term that contains C or U is
/// zero, so the critics' cross terms, and with them the greedy gains, never move.
pub fn wing_paper<T: Scalar>(mode: Mode, algorithm: Algorithm) -> WingConfig<T> {
    wing_base(mode, paper_learning(algorithm))
}

/// The working variant (docs/DESIGN.md `robust()`, the default): normalised critic steps, the
/// difference-of-bases regressor, and a tracker critic whose greedy gain is g = [1, 0, 0] per
/// degree.
///
/// ```
/// use adaptrack::{presets, Algorithm, Mode, WingController};
/// use nalgebra::SVector;
/// let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// let mut controller = WingController::try_new(config).unwrap();
/// let x = SVector::<f32, 5>::from([40.0, 1.6, 0.8, -0.8, 0.2]);
/// let report = controller.tick(&x, 0.0);
/// assert!(report.command[0].is_finite());
/// ```
pub fn wing_robust<T: Scalar>(mode: Mode, algorithm: Algorithm) -> WingConfig<T> {
    let mut config = wing_base(mode, robust_learning(algorithm));
    let g = SMatrix::<T, 1, 3>::new(T::one(), T::zero(), T::zero());
    config.tracker.initial_critic = robust_tracker_critic(&g);
    config
}

/// Configuration of the wing for the `rls` preset: the tracker's state is
/// `s_k = [e_k, e_{k-1}, C_{k-1}]` (two errors and the last command: the smallest window from which
/// the roll channel's state, roll angle and rate, can be reconstructed), a 4 x 4 tracker critic.
pub type WingRlsConfig<T> = ControllerConfig<T, 5, 1, 6, 2, 1, 3, 4>;

/// The controller of the `rls` preset (both critics by recursive least squares: 21 weights for the
/// state critic, 10 for the tracker critic).
pub type WingRlsController<T> = crate::Controller<T, 5, 1, 6, 2, 1, 3, 4, 21, 10>;

/// Learning settings of the `rls` preset for one loop: recursive least squares with forgetting
/// factor `forgetting`, initial covariance `p0 I`, discount `discount`, and the actor moving
/// toward the greedy gain with time constant 1/`actor_rate` ticks.
pub fn rls_learning<T: Scalar>(
    forgetting: f64,
    p0: f64,
    discount: f64,
    actor_rate: f64,
) -> LearningSettings<T> {
    LearningSettings {
        critic: CriticSettings {
            algorithm: Algorithm::RecursiveLeastSquares,
            regressor: Regressor::DifferenceOfBases,
            rate: c(0.5),
            normalized: false,
            discount: c(discount),
            rls: RlsSettings {
                forgetting: c(forgetting),
                initial_covariance: c(p0),
                max_covariance_trace: c(p0 * 1e6),
            },
        },
        actor_rate: c(actor_rate),
        actor_step: ActorStep::TowardGreedy,
        reject_guard_failure: true,
        ..paper_learning(Algorithm::RecursiveLeastSquares)
    }
}

/// Beyond the paper (issue "learners that really learn"), chosen by the measurements in
/// `docs/REPRODUCTION.md`:
/// - both critics learn by recursive least squares on the Bellman equation of Algorithm 2;
/// - the tracker's state holds its last command, `[e_k, e_{k-1}, C_{k-1}]` (the output-feedback
///   form of data-driven Q-learning, so that C_k, which only reaches the roll angle two samples
///   later, is credited); discount 0.999, forgetting 0.9995, `P_0 = 0.1 I` (with `I` it diverged
///   from g = [0.5, 0, 0]), its actor moving toward
///   the greedy gain with rate 0.1 per tick and its gains bounded by 5 per degree (faster or
///   less bounded actors lost 1 to 5 of 100 uncertain seeds), no probing (the reference and the
///   initial error
///   excite it);
/// - the state critic sees the whole applied command `U_T` (the tracker's share acts as
///   exploration, so the plant's Q-function is learned off-policy), starts from a prior built from
///   the design weights alone (`Q / (1 - gamma)` on the states, R on the command, no cross terms)
///   with `P_0 = 1e10 I`, discount 0.995, forgetting 0.9999, its actor at rate 0.005, its gains
///   bounded by 0.1 per SI unit (ten times the largest entry of the discounted DARE gain), and a
///   probing noise of amplitude 1 decaying with a 2 s time constant over the first 4 s.
///
/// The weights Q, R, S, M (S scaled to the two-sample window), the tracking-error units and the
/// initial tracker gain (g = [1, 0, 0] per degree, as in `robust()`) are the paper's.
pub fn wing_rls<T: Scalar>(mode: Mode) -> WingRlsConfig<T> {
    wing_rls_sized(mode)
}

/// [`wing_rls`] for any tracker state of NE errors and NC past commands (S is scaled by 3/NE so
/// that `E^T S E` weighs a steady error as in the paper's 3-sample tracker).
pub fn wing_rls_sized<T: Scalar, const NE: usize, const NC: usize, const NS: usize, const DE: usize>(
    mode: Mode,
) -> ControllerConfig<T, 5, 1, 6, NE, NC, NS, DE> {
    let base = wing_robust::<T>(mode, Algorithm::Modified);
    let g = SMatrix::<T, 1, NS>::from_fn(|_, j| if j == 0 { T::one() } else { T::zero() });
    let tracker_learning = LearningSettings { gain_limit: c(5.0), ..rls_learning(0.9995, 0.1, 0.999, 0.1) };
    let optimizer_learning =
        LearningSettings { gain_limit: c(0.1), ..rls_learning(0.9999, 1e10, 0.995, 0.005) };
    let gamma = optimizer_learning.critic.discount;
    let q = base.optimizer.state_weight / (T::one() - gamma);
    let r = base.optimizer.control_weight;
    ControllerConfig {
        mode,
        tracker: TrackerConfig {
            tracked_state: base.tracker.tracked_state,
            error_scale: base.tracker.error_scale,
            error_weight: SMatrix::identity() * c::<T>(1e-4 * 3.0 / NE as f64),
            command_weight: base.tracker.command_weight,
            learning: tracker_learning,
            initial_critic: robust_tracker_critic(&g),
            initial_gain: g,
            probing: None,
        },
        optimizer: OptimizerConfig {
            learning: optimizer_learning,
            critic_action: CriticAction::AppliedCommand,
            // A prior from the design weights alone (no model): Q / (1 - gamma) on the states, R on
            // the command, no cross terms (greedy gain 0, the initial policy).
            initial_critic: SMatrix::from_fn(|i, j| match (i < 5, j < 5) {
                (true, true) => q.get((i, j)).copied().unwrap_or_else(T::zero),
                (false, false) => r.get((0, 0)).copied().unwrap_or_else(T::zero),
                _ => T::zero(),
            }),
            probing: Some(crate::probing::ProbingConfig {
                amplitude: c(1.0),
                decay: c(0.9995),
                duration_ticks: 4000,
                seed: 0x5EED_0002,
            }),
            ..base.optimizer
        },
        tracker_allocation: base.tracker_allocation,
        actuator: base.actuator,
        safety: base.safety,
    }
}
