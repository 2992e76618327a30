//! The wing's controller presets (feature `presets`): the paper's sizes, weights and units for the
//! `paper`, `robust` and `rls` presets of `adaptrack::presets`, shared by host-sim, the firmware
//! and the tests.
//!
//! State `X = [v_l, p, r, phi, psi]` (SI, rad), one control bar, the roll angle tracked with its
//! error in degrees (scale 180/pi, docs/DESIGN.md decision 1). The weights are the paper's:
//! `Q = diag(0.0625, 25, 25, 100, 100)`, `R = 907`, `S = 1e-4 I_3`, `M = 1e-4`. The choices of
//! each preset are tabled in `adaptrack::presets`.
//!
//! ```
//! use adaptrack::{Algorithm, Mode};
//! use flexwing::presets::{self, WingController};
//! use nalgebra::SVector;
//! let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut controller = WingController::try_new(config).unwrap();
//! let x = SVector::<f32, 5>::from(flexwing::X0_PAPER.map(|v| v as f32));
//! let report = controller.tick(&x, 0.0);
//! assert!(report.command[0].is_finite());
//! ```
//!
//! # Fixed-point ranges
//!
//! `adaptrack::fixed_point::Fix64` (I32F32) was chosen from the largest magnitudes in f64 runs of
//! the robust preset on the wing (measured by `tests/tests/fixed_point.rs`, which prints them and
//! checks the head room; nominal / uncertain scenario):
//!
//! | quantity | nominal | uncertain |
//! | --- | ---: | ---: |
//! | tracking error (deg) | 45.8 | 60.8 |
//! | states (SI; v_l dominates) | 40.0 | 40.0 |
//! | command U_T | 64.6 | 94.6 |
//! | tracker critic entries | 2.0 | 2.0 |
//! | state critic entries (OTA2) | 5.0e3 | 1.6e3 |
//! | tracker gains | 0.59 | 0.57 |
//! | TD errors, tracker / state critic | 8.7 / 1.1e3 | 137 / 2.1e3 |
//! | `|phi|^2` of the tracker's Algorithm 2 step | 3.1e4 | 1.5e6 |
//! | smallest normalised step `0.1 / (1 + |phi|^2)` | 3.3e-6 | 6.8e-8 |
//!
//! Every quantity has a head room above 100 in I32F32, and the smallest step is 290 of its units.
//! The exact state Q-function at Ts = 1 ms (entries up to 2.9e5, its largest term at the initial
//! state 1.2e6) fits too; the `rls` preset's state covariance (1e10) does not. `Fix32` = I16F16
//! (range 32768, resolution 1.5e-5) holds the signals but not `|phi|^2` of the uncertain transient,
//! and rounds the smallest steps to zero.

use adaptrack::presets::{PlantSpec, rls_learning, robust_tracker_critic};
use adaptrack::probing::ProbingConfig;
use adaptrack::{Algorithm, ControllerConfig, LearningSettings, Mode, RlsSettings, Scalar};
use nalgebra::{SMatrix, SVector};

use crate::{DEG_PER_RAD, ROLL, STATES};

/// Configuration of the paper's wing: 5 states, 1 control bar, a 6 x 6 state critic, 3 error
/// samples, no command memory, a 4 x 4 tracker critic.
pub type WingConfig<T> = adaptrack::controller_config_type!(T, STATES, 1, 3, 0);

/// The controller for the paper's flexible wing: 5 states, 1 control, a 6 x 6 state critic,
/// 3 error samples and a 4 x 4 tracker critic.
pub type WingController<T> = adaptrack::controller_type!(T, STATES, 1, 3, 0);

/// Configuration of the wing for the `rls` preset: the tracker's state is
/// `s_k = [e_k, e_{k-1}, C_{k-1}]` (two errors and the last command: the smallest window from which
/// the roll channel's state, roll angle and rate, can be reconstructed), a 4 x 4 tracker critic.
pub type WingRlsConfig<T> = adaptrack::controller_config_type!(T, STATES, 1, 2, 1, rls);

/// The controller of the `rls` preset (both critics by recursive least squares: 21 weights for the
/// state critic, 10 for the tracker critic).
pub type WingRlsController<T> = adaptrack::controller_type!(T, STATES, 1, 2, 1, rls);

/// The wing's tracked state, error units and the paper's weights Q, R, S, M.
pub fn wing_spec<T: Scalar>() -> PlantSpec<T, 5, 1, 3> {
    let c = T::from_f64;
    let q = SVector::<T, 5>::from([c(0.0625), c(25.0), c(25.0), c(100.0), c(100.0)]);
    PlantSpec {
        tracked_state: ROLL,
        error_scale: c(DEG_PER_RAD),
        state_weight: SMatrix::from_diagonal(&q),
        control_weight: SMatrix::from_element(c(907.0)),
        error_weight: SMatrix::identity() * c(1e-4),
        command_weight: c(1e-4),
    }
}

/// The paper as printed (docs/DESIGN.md `paper()`) on the wing: see `adaptrack::presets::PlantSpec::paper`.
pub fn wing_paper<T: Scalar>(mode: Mode, algorithm: Algorithm) -> WingConfig<T> {
    wing_spec().paper(mode, algorithm)
}

/// The working variant (docs/DESIGN.md `robust()`, the default) on the wing, its tracker critic's
/// greedy gain g = [1, 0, 0] per degree: see `adaptrack::presets::PlantSpec::robust`.
pub fn wing_robust<T: Scalar>(mode: Mode, algorithm: Algorithm) -> WingConfig<T> {
    wing_spec().robust(mode, algorithm)
}

/// The wing's tracker on another plant of N states (the 8 x 8 instance of the benchmarks and the
/// timing rig: a 7-state chain, an 8 x 8 state critic): `base`'s tracker, with its error taken on
/// `tracked_state`, and its optimizer's learning, critic action and probing, with identity state
/// weight and initial critic, unit control weight, zero initial optimizer gain, unit allocation,
/// `base`'s actuator, and finite-only input checks (the wing's ranges mean nothing on that plant).
///
/// ```
/// use adaptrack::{Algorithm, Mode};
/// use flexwing::presets;
/// let base = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// let config: adaptrack::controller_config_type!(f32, 7, 1, 3, 0) = presets::wing_tracker_on(&base, 5);
/// assert_eq!(config.tracker.tracked_state, 5);
/// assert_eq!(config.optimizer.initial_critic, nalgebra::SMatrix::<f32, 8, 8>::identity());
/// assert!(<adaptrack::controller_type!(f32, 7, 1, 3, 0)>::try_new(config).is_ok());
/// ```
pub fn wing_tracker_on<T: Scalar, const N: usize, const D: usize>(
    base: &WingConfig<T>,
    tracked_state: usize,
) -> ControllerConfig<T, N, 1, D, 3, 0, 3, 4> {
    let mut tracker = base.tracker;
    tracker.tracked_state = tracked_state;
    ControllerConfig {
        mode: base.mode,
        tracker,
        optimizer: adaptrack::optimizer::OptimizerConfig {
            state_weight: SMatrix::identity(),
            control_weight: SMatrix::identity(),
            learning: base.optimizer.learning,
            critic_action: base.optimizer.critic_action,
            initial_critic: SMatrix::identity(),
            initial_gain: SMatrix::zeros(),
            probing: base.optimizer.probing,
        },
        tracker_allocation: SVector::repeat(T::one()),
        actuator: base.actuator,
        safety: adaptrack::safety::SafetyConfig::finite_only(),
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
) -> ControllerConfig<T, 5, 1, 6, NE, NC, NS, DE, RlsSettings<T>, RlsSettings<T>> {
    let c = T::from_f64;
    let base = wing_robust::<T>(mode, Algorithm::Modified);
    let g = SMatrix::<T, 1, NS>::from_fn(|_, j| if j == 0 { T::one() } else { T::zero() });
    let tracker_learning = LearningSettings { gain_limit: c(5.0), ..rls_learning(0.9995, 0.1, 0.999, 0.1) };
    let optimizer_learning =
        LearningSettings { gain_limit: c(0.1), ..rls_learning(0.9999, 1e10, 0.995, 0.005) };
    let gamma = optimizer_learning.critic.discount;
    let o = base.optimizer;
    let q = base.optimizer.state_weight / (T::one() - gamma);
    let r = base.optimizer.control_weight;
    ControllerConfig {
        mode,
        tracker: adaptrack::tracker::TrackerConfig {
            tracked_state: base.tracker.tracked_state,
            error_scale: base.tracker.error_scale,
            error_weight: SMatrix::identity() * c(1e-4 * 3.0 / NE as f64),
            command_weight: base.tracker.command_weight,
            learning: tracker_learning,
            initial_critic: robust_tracker_critic(&g),
            initial_gain: g,
            probing: None,
        },
        optimizer: adaptrack::optimizer::OptimizerConfig {
            state_weight: o.state_weight,
            control_weight: o.control_weight,
            learning: optimizer_learning,
            critic_action: adaptrack::optimizer::CriticAction::AppliedCommand,
            // A prior from the design weights alone (no model): Q / (1 - gamma) on the states, R on
            // the command, no cross terms (greedy gain 0, the initial policy).
            initial_critic: SMatrix::from_fn(|i, j| match (i < STATES, j < STATES) {
                (true, true) => q.get((i, j)).copied().unwrap_or_else(T::zero),
                (false, false) => r.get((0, 0)).copied().unwrap_or_else(T::zero),
                _ => T::zero(),
            }),
            initial_gain: o.initial_gain,
            probing: Some(ProbingConfig {
                amplitude: c(1.0),
                decay: c(0.9995),
                duration_ticks: 4000,
                seed: 0x5EED_0002,
            }),
        },
        tracker_allocation: base.tracker_allocation,
        actuator: base.actuator,
        safety: base.safety,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid() {
        for mode in [Mode::TrackerOnly, Mode::TrackerAndOptimizer, Mode::OptimizerOnly] {
            for algorithm in [Algorithm::Direct, Algorithm::Modified] {
                assert!(WingController::<f64>::try_new(wing_paper(mode, algorithm)).is_ok());
                assert!(WingController::<f32>::try_new(wing_robust(mode, algorithm)).is_ok());
            }
            assert!(WingRlsController::<f64>::try_new(wing_rls(mode)).is_ok());
        }
    }

    #[test]
    fn robust_tracks_the_roll_in_degrees() {
        let config = wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        let mut c = WingController::try_new(config).unwrap();
        let r = c.tick(&SVector::from(crate::X0_PAPER), 0.0);
        assert_eq!(r.tracking_error, -crate::X0_PAPER[ROLL] * DEG_PER_RAD);
    }

    #[test]
    fn wing_f32_snapshot_length() {
        assert_eq!(WingController::<f32>::SNAPSHOT_SCALARS, 86);
        assert_eq!(WingController::<f32>::SNAPSHOT_LEN, 384);
    }
}
