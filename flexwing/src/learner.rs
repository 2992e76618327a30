//! The Q-learning LQT learner's configuration for the wing (feature `learner`): the one place
//! that says how `adaptrack::qlqt` is set up for this plant, shared by host-sim and the timing
//! firmware.
//!
//! Augmented state `[x; w]` with `w = [phi_d, (phi_d,k - phi_d,k-1) / (omega Ts)]` (rad): an 8 x 8
//! critic ([`config`]); with NR reference states, the level and its scaled differences up to
//! order NR - 1 ([`config_of_order`]; NR = 4, a 10 x 10 critic, for two sinusoids). Stage cost
//! `3 S e_deg^2 + M u^2` with S = M = 1e-4 (the paper's tracker cost, twice host-sim's jtrk
//! stage), horizon 10 s (host-sim's LQT baseline discounts alike), state scales
//! `[40, 2, 1, 0.5, 0.5]`, reference scale 25 deg, command scale 20, tracking `phi`.

use adaptrack::qlqt::{LearnerConfig, PolicyGain};
use adaptrack::{ConfigError, Scalar};

/// The learner's type on the wing.
pub type WingLearner<T> = adaptrack::learner_type!(T, 5, 2, 0);

/// The learner on the wing that evaluates its policies through an identified model
/// (`adaptrack::qlqt::model`): the one that learns in `f32`.
pub type WingModelLearner<T> = adaptrack::model_learner_type!(T, 5, 2, 0);

/// The weight S of the paper's tracker cost on the squared error in degrees.
pub const TRACKING_WEIGHT_DEG: f64 = 1e-4;
/// The weight M of the paper's tracker cost on the squared command.
pub const COMMAND_WEIGHT: f64 = 1e-4;

/// The learner's configuration at sample time `ts` (s) for a reference whose fastest component
/// has angular frequency `omega` (rad/s), with evaluation windows of `window` seconds and the
/// given initial gain `[K_x (5); K_w (2)]` (zero if None).
pub fn config<T: Scalar>(
    ts: f64,
    omega: f64,
    window: f64,
    initial_gain: Option<&[f64; 7]>,
) -> Result<LearnerConfig<T, 5, 2, 0>, ConfigError> {
    config_of_order::<T, 2>(ts, omega, window, initial_gain.map(|k| &k[..]))
}

/// [`config`] with `NR` reference states (2 for one sinusoid, 4 for two: the reference's order),
/// the initial gain `[K_x (5); K_w (NR)]` (missing entries zero, entries beyond 5 + NR ignored:
/// callers that take it from a user check its length, as host-sim does).
pub fn config_of_order<T: Scalar, const NR: usize>(
    ts: f64,
    omega: f64,
    window: f64,
    initial_gain: Option<&[f64]>,
) -> Result<LearnerConfig<T, 5, NR, 0>, ConfigError> {
    let t = T::from_f64;
    let mut builder = LearnerConfig::<T, 5, NR, 0>::builder(t(ts), 3)
        .state_scales([t(40.0), t(2.0), t(1.0), t(0.5), t(0.5)])
        .reference_scale(t(25.0 * crate::RAD_PER_DEG))
        .reference_frequency(t(omega))
        .command_scale(t(20.0))
        .weights(t(3.0 * TRACKING_WEIGHT_DEG * crate::DEG_PER_RAD * crate::DEG_PER_RAD), t(COMMAND_WEIGHT))
        .horizon(t(10.0))
        .window(t(window));
    if let Some(k) = initial_gain {
        builder = builder.initial_gain(PolicyGain {
            state: nalgebra::SMatrix::from_fn(|_, j| t(k.get(j).copied().unwrap_or(0.0))),
            reference: nalgebra::SMatrix::from_fn(|_, j| t(k.get(5 + j).copied().unwrap_or(0.0))),
            integral: nalgebra::SMatrix::zeros(),
        });
    }
    builder.build()
}
