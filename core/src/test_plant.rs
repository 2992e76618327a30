//! A small generic plant for the core's own unit tests: a damped mass on a spring, states
//! `[position, velocity]`, one force command, sample time 10 ms, the position tracked. Its
//! presets come from [`crate::presets`] with weights and units of its own.

use nalgebra::{SMatrix, SVector};

use crate::config::Mode;
use crate::critic::Algorithm;
use crate::presets::{self, PlantSpec};
use crate::scalar::Scalar;

/// The test plant's configuration: 2 states, 1 command, a 3 x 3 state critic, 3 error samples, a
/// 4 x 4 tracker critic.
pub(crate) type TestConfig<T> = crate::controller_config_type!(T, 2, 1, 3, 0);

/// The test plant's controller.
pub(crate) type TestController<T> = crate::controller_type!(T, 2, 1, 3, 0);

/// Recursive least squares with a tracker state `[e_k, e_{k-1}, C_{k-1}]`: 6 weights for the state
/// critic, 10 for the tracker critic.
pub(crate) type TestRlsController<T> = crate::controller_type!(T, 2, 1, 2, 1, rls);

/// The configuration of [`TestRlsController`].
pub(crate) type TestRlsConfig<T> = crate::controller_config_type!(T, 2, 1, 2, 1, rls);

/// Tracking-error units per unit of position.
pub(crate) const ERROR_SCALE: f64 = 10.0;

/// The initial state.
pub(crate) fn x0() -> SVector<f64, 2> {
    SVector::from([1.0, 0.5])
}

/// One sample: `x_{k+1} = A x_k + B u` with `A = [[1, 0.01], [-0.01, 0.98]]`, `B = [0, 0.01]`.
pub(crate) fn step(x: &SVector<f64, 2>, u: f64) -> SVector<f64, 2> {
    let a = SMatrix::<f64, 2, 2>::new(1.0, 0.01, -0.01, 0.98);
    a * x + SVector::from([0.0, 0.01]) * u
}

/// Q = diag(1, 0.1), R = 1, S = 1e-2 I, M = 1e-2, the error scaled by [`ERROR_SCALE`].
pub(crate) fn spec<T: Scalar, const NE: usize>() -> PlantSpec<T, 2, 1, NE> {
    let c = T::from_f64;
    PlantSpec {
        tracked_state: 0,
        error_scale: c(ERROR_SCALE),
        state_weight: SMatrix::from_diagonal(&SVector::from([c(1.0), c(0.1)])),
        control_weight: SMatrix::identity(),
        error_weight: SMatrix::identity() * c(1e-2),
        command_weight: c(1e-2),
    }
}

/// The `robust` preset on the test plant.
pub(crate) fn robust<T: Scalar>(mode: Mode, algorithm: Algorithm) -> TestConfig<T> {
    spec().robust(mode, algorithm)
}

/// The `paper` preset on the test plant.
pub(crate) fn paper<T: Scalar>(mode: Mode, algorithm: Algorithm) -> TestConfig<T> {
    spec().paper(mode, algorithm)
}

/// Both critics by recursive least squares on the test plant, tracker state
/// `[e_k, e_{k-1}, C_{k-1}]`, with probing on the optimizer (so that its state is exercised).
pub(crate) fn rls(mode: Mode) -> TestRlsConfig<f64> {
    let robust: crate::controller_config_type!(f64, 2, 1, 2, 1) = spec().robust(mode, Algorithm::Modified);
    let mut config: TestRlsConfig<f64> = robust.with_learning(
        presets::rls_learning(0.9995, 0.1, 0.999, 0.1),
        presets::rls_learning(0.9999, 10.0, 0.995, 0.005),
    );
    config.optimizer.critic_action = crate::optimizer::CriticAction::AppliedCommand;
    config.optimizer.probing =
        Some(crate::probing::ProbingConfig { amplitude: 0.1, decay: 0.999, duration_ticks: 100, seed: 7 });
    config
}
