//! Input checks, the safe command, and actuator protection (saturation and rate limit).
//!
//! A sample whose measurement or reference is non-finite or outside its configured range is a
//! fault: the controller applies a safe command (the last good command, held for
//! [`SafetyConfig::hold_ticks`] ticks, then [`SafetyConfig::neutral_command`]) and learns nothing
//! from that sample or from the transition after it. The command that reaches the actuator is
//! always rate-limited and saturated as configured, and the critics see that applied command.

use crate::Scalar;
use nalgebra::SVector;

use crate::linalg::{all_finite, clamp, el, pick, within_bounds};
use crate::status::Status;

/// Plausible ranges of the inputs and what to do while they are bad.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct SafetyConfig<T, const N: usize, const M: usize> {
    /// Lowest plausible value of each measured state (use a very negative value for none).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub measurement_lower: SVector<T, N>,
    /// Highest plausible value of each measured state.
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub measurement_upper: SVector<T, N>,
    /// Lowest plausible reference (in the units of the tracked state).
    pub reference_lower: T,
    /// Highest plausible reference.
    pub reference_upper: T,
    /// How many consecutive faulty ticks hold the last good command before switching to neutral.
    pub hold_ticks: u32,
    /// The command applied once the hold time has run out (must lie within the actuator limits).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub neutral_command: SVector<T, M>,
}

impl<T: Scalar, const N: usize, const M: usize> SafetyConfig<T, N, M> {
    /// Only finiteness is checked (ranges as wide as the scalar allows), hold 20 ticks, neutral 0.
    pub fn finite_only() -> Self {
        let big = T::max_finite();
        Self {
            measurement_lower: SVector::repeat(-big),
            measurement_upper: SVector::repeat(big),
            reference_lower: -big,
            reference_upper: big,
            hold_ticks: 20,
            neutral_command: SVector::zeros(),
        }
    }
}

/// Per-channel actuator range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct CommandRange<T, const M: usize> {
    /// Lowest command of each channel.
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub lower: SVector<T, M>,
    /// Highest command of each channel.
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub upper: SVector<T, M>,
}

/// What the learners do with a sample whose command the actuator protection changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum LimitedLearning {
    /// Learn nothing from a transition that starts with a saturated or rate-limited command
    /// (the default): such samples do not follow the linear policies the critics evaluate, and
    /// learning from them can destroy a gain under a tight limit (docs/REPRODUCTION.md measures it on
    /// the paper's example).
    Freeze,
    /// Learn from them, the critics seeing the command as applied (not as requested).
    LearnApplied,
}

/// Actuator protection applied to every command.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct ActuatorConfig<T, const M: usize> {
    /// Saturation limits (None: no saturation; both presets).
    pub limits: Option<CommandRange<T, M>>,
    /// Largest change of each channel per tick (None: no rate limit; both presets).
    #[cfg_attr(feature = "serde", serde(default, with = "crate::config_serde::optional_matrix"))]
    pub rate_limit: Option<SVector<T, M>>,
    /// Learning from samples the protection changed (only matters with limits).
    pub limited_learning: LimitedLearning,
}

impl<T, const M: usize> ActuatorConfig<T, M> {
    /// No saturation and no rate limit.
    pub const fn unlimited() -> Self {
        Self { limits: None, rate_limit: None, limited_learning: LimitedLearning::Freeze }
    }
}

/// Checks the inputs of one tick; returns the fault flags (empty if both are good).
pub(crate) fn check_inputs<T: Scalar, const N: usize, const M: usize>(
    config: &SafetyConfig<T, N, M>,
    measurement: &SVector<T, N>,
    reference: T,
) -> Status {
    let measurement_ok = all_finite(measurement)
        & within_bounds(measurement, &config.measurement_lower, &config.measurement_upper);
    let reference_ok =
        reference.is_finite() & (reference >= config.reference_lower) & (reference <= config.reference_upper);
    let mut status = Status::NONE;
    status.set_if(Status::MEASUREMENT_FAULT, !measurement_ok);
    status.set_if(Status::REFERENCE_FAULT, !reference_ok);
    status
}

/// The command after the rate limit (relative to `previous`) and the saturation, with the flags
/// that say which one acted.
pub(crate) fn shape_command<T: Scalar, const M: usize>(
    config: &ActuatorConfig<T, M>,
    requested: &SVector<T, M>,
    previous: &SVector<T, M>,
) -> (SVector<T, M>, Status) {
    let mut status = Status::NONE;
    let mut command = *requested;
    if let Some(rate) = &config.rate_limit {
        let limited = SVector::<T, M>::from_fn(|i, _| {
            let p = el(previous, i);
            let r = el(rate, i);
            clamp(el(&command, i), p - r, p + r)
        });
        status.set_if(Status::RATE_LIMITED, limited != command);
        command = limited;
    }
    if let Some(range) = &config.limits {
        let saturated =
            SVector::<T, M>::from_fn(|i, _| clamp(el(&command, i), el(&range.lower, i), el(&range.upper, i)));
        status.set_if(Status::SATURATED, saturated != command);
        command = saturated;
    }
    (command, status)
}

/// Per-channel share of the requested command that was applied: `applied / requested`, or 1
/// where nothing was requested or nothing was cut.
pub(crate) fn applied_ratio<T: Scalar, const M: usize>(
    requested: &SVector<T, M>,
    applied: &SVector<T, M>,
) -> SVector<T, M> {
    let tiny: T = crate::linalg::c(1e-30);
    SVector::from_fn(|i, _| {
        let r = el(requested, i);
        let a = el(applied, i);
        let usable = r.abs() > tiny;
        let safe_r = pick(usable, r, T::one());
        pick(usable & (a != r), a / safe_r, T::one())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn input_checks() {
        let mut cfg = SafetyConfig::<f64, 2, 1>::finite_only();
        assert!(check_inputs(&cfg, &Vector2::new(1.0, 2.0), 0.0).is_empty());
        assert_eq!(check_inputs(&cfg, &Vector2::new(f64::NAN, 2.0), 0.0), Status::MEASUREMENT_FAULT);
        assert_eq!(check_inputs(&cfg, &Vector2::new(1.0, 2.0), f64::INFINITY), Status::REFERENCE_FAULT);
        cfg.measurement_upper = Vector2::new(10.0, 1.0);
        assert_eq!(check_inputs(&cfg, &Vector2::new(1.0, 2.0), 0.0), Status::MEASUREMENT_FAULT);
    }

    #[test]
    fn rate_limit_then_saturation() {
        let cfg = ActuatorConfig {
            limits: Some(CommandRange { lower: Vector2::new(-1.0, -1.0), upper: Vector2::new(1.0, 1.0) }),
            rate_limit: Some(Vector2::new(0.5, 10.0)),
            limited_learning: LimitedLearning::Freeze,
        };
        let (cmd, status) = shape_command(&cfg, &Vector2::new(2.0, -3.0), &Vector2::new(0.0, 0.0));
        assert_eq!(cmd, Vector2::new(0.5, -1.0));
        assert!(status.contains(Status::RATE_LIMITED | Status::SATURATED));
        let (cmd, status) = shape_command(&cfg, &Vector2::new(0.1, 0.2), &Vector2::new(0.0, 0.0));
        assert_eq!(cmd, Vector2::new(0.1, 0.2));
        assert!(status.is_empty());
    }

    #[test]
    fn applied_ratio_by_hand() {
        let r = applied_ratio(&Vector2::new(2.0, 0.0), &Vector2::new(0.5, 0.0));
        assert_eq!(r, Vector2::new(0.25, 1.0));
    }
}
