//! The controller's configuration, kept apart from its learned state, and its one-time validation.
//!
//! [`ControllerConfig::validate`] checks every value once (finite, weights symmetric positive
//! definite, rates in range, limits consistent) and returns a [`ConfigError`] naming the field; a
//! validated configuration lets the tick run without ever failing. Each part's own checks and
//! its conversion to another scalar type live next to its type (`validate` and `cast` of the
//! tracker's, the optimizer's, the learning, probing, actuator and safety settings); here are
//! the checks across parts and the helpers they share.

use core::fmt;

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::critic::{GradientSettings, UpdateSettings};
use crate::learner::LearningSettings;
use crate::linalg::{all_finite, is_spd};
use crate::optimizer::OptimizerConfig;
use crate::safety::{ActuatorConfig, SafetyConfig};
use crate::tracker::TrackerConfig;

/// Which loops run (the paper's operating modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Mode {
    /// Standalone tracker (STA1 / STA2): `U_T = C_k`.
    TrackerOnly,
    /// Optimized tracker (OTA1 / OTA2): `U_T = U_k + C_k`, both loops learning.
    TrackerAndOptimizer,
    /// Beyond the paper: the optimizer alone, `U_T = U_k` (a learned regulator; the tracker is idle).
    OptimizerOnly,
}

/// The whole configuration of a controller with N states, M controls, a D = N + M state critic,
/// NE error samples, NC past tracker commands, NS = NE + NC tracker inputs and a DE = NS + 1
/// tracker critic; CX and CE are the settings of the state and tracker critics' updates
/// ([`GradientSettings`] or [`RlsSettings`](crate::critic::RlsSettings)). Name its type with
/// [`controller_config_type!`](crate::controller_config_type).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: crate::config_serde::ConfigScalar, CX: serde::Serialize, CE: serde::Serialize",
            deserialize = "T: crate::config_serde::ConfigScalar, CX: serde::de::DeserializeOwned, \
                           CE: serde::de::DeserializeOwned"
        )
    )
)]
pub struct ControllerConfig<
    T,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    CX = GradientSettings<T>,
    CE = GradientSettings<T>,
> {
    /// Tracker only or tracker plus optimizer.
    pub mode: Mode,
    /// The tracker loop.
    pub tracker: TrackerConfig<T, NE, NC, NS, DE, CE>,
    /// The optimizer loop (unused in [`Mode::TrackerOnly`], but still validated).
    pub optimizer: OptimizerConfig<T, N, M, D, CX>,
    /// How the scalar tracker command C enters the M controls: `U_T = U + allocation C`.
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub tracker_allocation: SVector<T, M>,
    /// Saturation and rate limit of the command.
    pub actuator: ActuatorConfig<T, M>,
    /// Input ranges and the safe command.
    pub safety: SafetyConfig<T, N, M>,
}

/// Why a configuration was rejected; the string names the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// A value is NaN or infinite.
    NonFinite(&'static str),
    /// A matrix that must be symmetric positive definite is not.
    NotSymmetricPositiveDefinite(&'static str),
    /// A learning rate is outside (0, 1).
    RateOutOfRange(&'static str),
    /// A value is outside its allowed range (discount, guard, limit, scale, index, allocation).
    OutOfRange(&'static str),
    /// A lower bound is above its upper bound.
    InvalidRange(&'static str),
    /// A scalar weight that must be positive is not.
    NotPositive(&'static str),
    /// The neutral command lies outside the actuator limits (it could never be applied).
    NeutralOutsideLimits(&'static str),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::NonFinite(field) => write!(f, "{field}: value is not finite"),
            ConfigError::NotSymmetricPositiveDefinite(field) => {
                write!(f, "{field}: matrix is not symmetric positive definite")
            }
            ConfigError::RateOutOfRange(field) => write!(f, "{field}: learning rate must lie in (0, 1)"),
            ConfigError::OutOfRange(field) => write!(f, "{field}: value out of range"),
            ConfigError::InvalidRange(field) => write!(f, "{field}: lower bound above upper bound"),
            ConfigError::NotPositive(field) => write!(f, "{field}: value must be positive"),
            ConfigError::NeutralOutsideLimits(field) => {
                write!(f, "{field}: neutral command outside the actuator limits")
            }
        }
    }
}

impl core::error::Error for ConfigError {}

/// `m` is finite, else [`ConfigError::NonFinite`] naming `field`.
pub(crate) fn finite<T: Scalar, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
    field: &'static str,
) -> Result<(), ConfigError> {
    if all_finite(m) { Ok(()) } else { Err(ConfigError::NonFinite(field)) }
}

/// `x` is finite, else [`ConfigError::NonFinite`] naming `field`.
pub(crate) fn finite_scalar<T: Scalar>(x: T, field: &'static str) -> Result<(), ConfigError> {
    if x.is_finite() { Ok(()) } else { Err(ConfigError::NonFinite(field)) }
}

/// `m` is finite and symmetric positive definite.
pub(crate) fn spd<T: Scalar, const D: usize>(
    m: &SMatrix<T, D, D>,
    field: &'static str,
) -> Result<(), ConfigError> {
    finite(m, field)?;
    if is_spd(m) { Ok(()) } else { Err(ConfigError::NotSymmetricPositiveDefinite(field)) }
}

/// `x` is a learning rate: finite, in (0, 1).
pub(crate) fn rate<T: Scalar>(x: T, field: &'static str) -> Result<(), ConfigError> {
    finite_scalar(x, field)?;
    if x > T::zero() && x < T::one() { Ok(()) } else { Err(ConfigError::RateOutOfRange(field)) }
}

mod fields {
    /// Field names of one loop, so errors say which loop they are about.
    pub struct LoopFields {
        pub(crate) critic_rate: &'static str,
        pub(crate) actor_rate: &'static str,
        pub(crate) discount: &'static str,
        pub(crate) guard: &'static str,
        pub(crate) critic_limit: &'static str,
        pub(crate) gain_limit: &'static str,
        pub(crate) initial_critic: &'static str,
        pub(crate) initial_gain: &'static str,
        pub(crate) forgetting: &'static str,
        pub(crate) initial_covariance: &'static str,
        pub(crate) max_covariance_trace: &'static str,
    }
}
pub(crate) use fields::LoopFields;

impl<
    T: Scalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    CX: UpdateSettings<T>,
    CE: UpdateSettings<T>,
> ControllerConfig<T, N, M, D, NE, NC, NS, DE, CX, CE>
{
    /// Checks every value once. The first problem found is returned, naming its field.
    ///
    /// ```
    /// use adaptrack::presets::PlantSpec;
    /// use adaptrack::{Algorithm, ConfigError, Mode};
    /// let plant = PlantSpec::<f32, 2, 1, 3>::unit(0);
    /// let mut config: adaptrack::controller_config_type!(f32, 2, 1, 3, 0) =
    ///     plant.robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
    /// assert!(config.validate().is_ok());
    /// config.tracker.learning.critic.rate = 1.5;
    /// assert_eq!(config.validate(), Err(ConfigError::RateOutOfRange("tracker.learning.critic.rate")));
    /// ```
    pub fn validate(&self) -> Result<(), ConfigError> {
        const {
            assert!(D == N + M, "ControllerConfig: D must equal N + M");
            assert!(NS == NE + NC, "ControllerConfig: NS must equal NE + NC");
            assert!(DE == NS + 1, "ControllerConfig: DE must equal NS + 1");
            assert!(NE >= 1 && N >= 1 && M >= 1, "ControllerConfig: empty loop");
        };
        self.tracker.validate(N)?;
        self.optimizer.validate()?;
        finite(&self.tracker_allocation, "tracker_allocation")?;
        if self.tracker_allocation.iter().all(|x| *x == T::zero()) {
            return Err(ConfigError::OutOfRange("tracker_allocation"));
        }
        self.actuator.validate()?;
        self.safety.validate()?;
        if let Some(range) = &self.actuator.limits {
            let inside = self
                .safety
                .neutral_command
                .iter()
                .zip(range.lower.iter().zip(range.upper.iter()))
                .all(|(n, (l, u))| n >= l && n <= u);
            if !inside {
                return Err(ConfigError::NeutralOutsideLimits("safety.neutral_command"));
            }
        }
        Ok(())
    }

    /// The same configuration in another scalar type, each value converted through `f64` (rounded
    /// to nearest; for fixed point, values beyond the format's range saturate to it, so a limit of
    /// 1e12 means "no limit"). Validate the result: a value that is representable in `T` may round
    /// to zero in `U`.
    ///
    /// ```
    /// use adaptrack::fixed_point::Fix64;
    /// use adaptrack::presets::PlantSpec;
    /// use adaptrack::{Algorithm, Mode};
    /// let plant = PlantSpec::<f64, 2, 1, 3>::unit(0);
    /// let config = plant.robust(Mode::TrackerOnly, Algorithm::Modified).cast::<Fix64>();
    /// assert!(<adaptrack::controller_type!(Fix64, 2, 1, 3, 0)>::try_new(config).is_ok());
    /// ```
    pub fn cast<U: Scalar>(&self) -> ControllerConfig<U, N, M, D, NE, NC, NS, DE, CX::Cast<U>, CE::Cast<U>> {
        ControllerConfig {
            mode: self.mode,
            tracker: self.tracker.cast(),
            optimizer: self.optimizer.cast(),
            tracker_allocation: cast_matrix(&self.tracker_allocation),
            actuator: self.actuator.cast(),
            safety: self.safety.cast(),
        }
    }

    /// The same configuration with other learning settings for the tracker and the optimizer, and
    /// so possibly another critic update: from the `robust` preset, say, a configuration whose
    /// critics learn by recursive least squares ([`crate::presets::rls_learning`]).
    pub fn with_learning<CX2, CE2>(
        self,
        tracker: LearningSettings<T, CE2>,
        optimizer: LearningSettings<T, CX2>,
    ) -> ControllerConfig<T, N, M, D, NE, NC, NS, DE, CX2, CE2> {
        let (t, o) = (self.tracker, self.optimizer);
        ControllerConfig {
            mode: self.mode,
            tracker: TrackerConfig {
                tracked_state: t.tracked_state,
                error_scale: t.error_scale,
                error_weight: t.error_weight,
                command_weight: t.command_weight,
                learning: tracker,
                initial_critic: t.initial_critic,
                initial_gain: t.initial_gain,
                probing: t.probing,
            },
            optimizer: OptimizerConfig {
                state_weight: o.state_weight,
                control_weight: o.control_weight,
                learning: optimizer,
                critic_action: o.critic_action,
                initial_critic: o.initial_critic,
                initial_gain: o.initial_gain,
                probing: o.probing,
            },
            tracker_allocation: self.tracker_allocation,
            actuator: self.actuator,
            safety: self.safety,
        }
    }
}

/// `x` converted to another scalar type through `f64` (see [`Scalar::from_f64`]); a finite value
/// beyond the target's range becomes its largest finite value of that sign (so `f64::MAX`, "no
/// bound", stays finite in `f32`).
#[inline]
pub(crate) fn cast_scalar<T: Scalar, U: Scalar>(x: T) -> U {
    let v = x.to_f64();
    let big = U::max_finite().to_f64();
    let v = if v > big && v.is_finite() {
        big
    } else if v < -big && v.is_finite() {
        -big
    } else {
        v
    };
    U::from_f64(v)
}

/// `m` converted entry by entry to another scalar type through `f64`.
pub(crate) fn cast_matrix<T: Scalar, U: Scalar, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
) -> SMatrix<U, R, C> {
    m.map(cast_scalar)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::critic::Algorithm;
    use crate::safety::CommandRange;
    use crate::test_plant::{TestConfig, TestController, TestRlsController, paper, rls, robust};

    fn good() -> TestConfig<f64> {
        robust(Mode::TrackerAndOptimizer, Algorithm::Modified)
    }

    fn rejects(edit: impl FnOnce(&mut TestConfig<f64>), expected: ConfigError) {
        let mut config = good();
        edit(&mut config);
        assert_eq!(config.validate(), Err(expected));
        assert!(TestController::try_new(config).is_err());
    }

    #[test]
    fn presets_are_valid() {
        assert_eq!(good().validate(), Ok(()));
        assert_eq!(paper::<f32>(Mode::TrackerOnly, Algorithm::Direct).validate(), Ok(()));
    }

    #[test]
    fn rejects_non_finite_values() {
        rejects(|c| c.tracker.error_scale = f64::NAN, ConfigError::NonFinite("tracker.error_scale"));
        rejects(
            |c| c.optimizer.state_weight[(1, 1)] = f64::INFINITY,
            ConfigError::NonFinite("optimizer.state_weight (Q)"),
        );
        rejects(|c| c.tracker.initial_gain[0] = f64::NAN, ConfigError::NonFinite("tracker.initial_gain"));
        rejects(
            |c| c.optimizer.learning.critic.discount = f64::NAN,
            ConfigError::NonFinite("optimizer.learning.critic.discount"),
        );
        rejects(|c| c.safety.neutral_command[0] = f64::NAN, ConfigError::NonFinite("safety.neutral_command"));
    }

    #[test]
    fn rejects_weights_that_are_not_spd() {
        rejects(
            |c| c.optimizer.state_weight[(0, 0)] = -1.0,
            ConfigError::NotSymmetricPositiveDefinite("optimizer.state_weight (Q)"),
        );
        rejects(
            |c| c.optimizer.state_weight[(0, 1)] = 0.5,
            ConfigError::NotSymmetricPositiveDefinite("optimizer.state_weight (Q)"),
        );
        rejects(
            |c| c.optimizer.control_weight[(0, 0)] = 0.0,
            ConfigError::NotSymmetricPositiveDefinite("optimizer.control_weight (R)"),
        );
        rejects(
            |c| c.tracker.error_weight = SMatrix::zeros(),
            ConfigError::NotSymmetricPositiveDefinite("tracker.error_weight (S)"),
        );
        rejects(|c| c.tracker.command_weight = -1e-4, ConfigError::NotPositive("tracker.command_weight (M)"));
        rejects(|c| c.tracker.command_weight = 0.0, ConfigError::NotPositive("tracker.command_weight (M)"));
        rejects(
            |c| c.tracker.initial_critic[(3, 3)] = -1.0,
            ConfigError::NotSymmetricPositiveDefinite("tracker.initial_critic"),
        );
    }

    #[test]
    fn rejects_rates_out_of_range() {
        rejects(
            |c| c.tracker.learning.critic.rate = 0.0,
            ConfigError::RateOutOfRange("tracker.learning.critic.rate"),
        );
        rejects(
            |c| c.tracker.learning.actor_rate = 1.0,
            ConfigError::RateOutOfRange("tracker.learning.actor_rate"),
        );
        rejects(
            |c| c.optimizer.learning.critic.rate = -0.1,
            ConfigError::RateOutOfRange("optimizer.learning.critic.rate"),
        );
        rejects(
            |c| c.optimizer.learning.actor_rate = 2.0,
            ConfigError::RateOutOfRange("optimizer.learning.actor_rate"),
        );
    }

    #[test]
    fn rejects_other_values_out_of_range() {
        rejects(|c| c.tracker.tracked_state = 2, ConfigError::OutOfRange("tracker.tracked_state"));
        rejects(|c| c.tracker.error_scale = 0.0, ConfigError::OutOfRange("tracker.error_scale"));
        rejects(
            |c| c.tracker.learning.critic.discount = 1.5,
            ConfigError::OutOfRange("tracker.learning.critic.discount"),
        );
        rejects(
            |c| c.tracker.learning.control_guard = -1.0,
            ConfigError::OutOfRange("tracker.learning.control_guard"),
        );
        rejects(
            |c| c.tracker.learning.gain_limit = 0.0,
            ConfigError::OutOfRange("tracker.learning.gain_limit"),
        );
        rejects(|c| c.tracker.initial_gain[0] = 2e6, ConfigError::OutOfRange("tracker.initial_gain"));
        rejects(|c| c.tracker_allocation[0] = 0.0, ConfigError::OutOfRange("tracker_allocation"));
        rejects(
            |c| c.actuator.rate_limit = Some(SVector::<f64, 1>::new(0.0)),
            ConfigError::OutOfRange("actuator.rate_limit"),
        );
    }

    #[test]
    fn rejects_inconsistent_ranges() {
        rejects(
            |c| {
                c.actuator.limits = Some(CommandRange {
                    lower: SVector::<f64, 1>::new(1.0),
                    upper: SVector::<f64, 1>::new(-1.0),
                })
            },
            ConfigError::InvalidRange("actuator.limits"),
        );
        rejects(
            |c| {
                c.actuator.limits = Some(CommandRange {
                    lower: SVector::<f64, 1>::new(1.0),
                    upper: SVector::<f64, 1>::new(2.0),
                })
            },
            ConfigError::NeutralOutsideLimits("safety.neutral_command"),
        );
        rejects(
            |c| {
                c.safety.measurement_lower[1] = 5.0;
                c.safety.measurement_upper[1] = 1.0;
            },
            ConfigError::InvalidRange("safety.measurement"),
        );
        rejects(
            |c| {
                c.safety.reference_lower = 1.0;
                c.safety.reference_upper = 0.0;
            },
            ConfigError::InvalidRange("safety.reference"),
        );
    }

    #[test]
    fn rls_settings_are_validated_by_field() {
        let config = rls(Mode::TrackerAndOptimizer);
        assert!(TestRlsController::try_new(config).is_ok());
        let refused = |edit: fn(&mut crate::critic::RlsSettings<f64>), expected: ConfigError| {
            let mut bad = config;
            edit(&mut bad.optimizer.learning.critic);
            assert_eq!(bad.validate(), Err(expected));
            assert!(TestRlsController::try_new(bad).is_err());
        };
        refused(|s| s.forgetting = 1.5, ConfigError::OutOfRange("optimizer.learning.critic.forgetting"));
        refused(|s| s.forgetting = 0.0, ConfigError::OutOfRange("optimizer.learning.critic.forgetting"));
        refused(|s| s.discount = f64::NAN, ConfigError::NonFinite("optimizer.learning.critic.discount"));
        refused(
            |s| s.initial_covariance = 0.0,
            ConfigError::NotPositive("optimizer.learning.critic.initial_covariance"),
        );
        refused(
            |s| s.max_covariance_trace = s.initial_covariance,
            ConfigError::OutOfRange("optimizer.learning.critic.max_covariance_trace"),
        );
        let mut bad = config;
        bad.tracker.learning.critic.forgetting = f64::INFINITY;
        assert_eq!(bad.validate(), Err(ConfigError::NonFinite("tracker.learning.critic.forgetting")));
        let mut bad = config;
        bad.optimizer.probing =
            Some(crate::probing::ProbingConfig { amplitude: 1.0, decay: 2.0, duration_ticks: 1, seed: 1 });
        assert_eq!(bad.validate(), Err(ConfigError::OutOfRange("optimizer.probing")));
    }

    #[test]
    fn with_learning_keeps_everything_else() {
        let base = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let learning = crate::presets::rls_learning::<f64>(0.99, 1.0, 0.9, 0.1);
        let config = base.with_learning(learning, learning);
        assert_eq!(config.tracker.learning, learning);
        assert_eq!(config.optimizer.learning, learning);
        // Back to the gradient settings: the same configuration as before.
        assert_eq!(config.with_learning(base.tracker.learning, base.optimizer.learning), base);
    }

    #[test]
    fn errors_display_their_field() {
        let msg = ConfigError::RateOutOfRange("tracker.learning.actor_rate").to_string();
        assert_eq!(msg, "tracker.learning.actor_rate: learning rate must lie in (0, 1)");
        let msg = ConfigError::NeutralOutsideLimits("safety.neutral_command").to_string();
        assert_eq!(msg, "safety.neutral_command: neutral command outside the actuator limits");
        let msg = ConfigError::NotPositive("tracker.command_weight (M)").to_string();
        assert_eq!(msg, "tracker.command_weight (M): value must be positive");
    }
}
