//! Input checks, the safe command, and actuator protection (saturation and rate limit).
//!
//! A sample whose measurement or reference is non-finite or outside its configured range is a
//! fault: the controller applies a safe command (the last good command, held for
//! [`SafetyConfig::hold_ticks`] ticks, then [`SafetyConfig::neutral_command`]) and learns nothing
//! from that sample or from the transition after it; the safe-command latch (`SafeCommand`, one
//! type for the paper controller and the Q-learning learner) keeps what that needs across ticks.
//! The command that reaches the actuator is always rate-limited and saturated as configured, and
//! the critics see that applied command.

use crate::Scalar;
use nalgebra::SVector;

use crate::config::{ConfigError, cast_matrix, cast_scalar, finite, finite_scalar};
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
    /// Checks the input ranges (finite, lower at most upper) and that the neutral command is
    /// finite, naming the field under `safety.` (whether the neutral command lies within the
    /// actuator limits is [`crate::ControllerConfig::validate`]'s check).
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        finite(&self.measurement_lower, "safety.measurement_lower")?;
        finite(&self.measurement_upper, "safety.measurement_upper")?;
        if self.measurement_lower.iter().zip(self.measurement_upper.iter()).any(|(l, u)| l > u) {
            return Err(ConfigError::InvalidRange("safety.measurement"));
        }
        finite_scalar(self.reference_lower, "safety.reference_lower")?;
        finite_scalar(self.reference_upper, "safety.reference_upper")?;
        if self.reference_lower > self.reference_upper {
            return Err(ConfigError::InvalidRange("safety.reference"));
        }
        finite(&self.neutral_command, "safety.neutral_command")
    }

    /// The same configuration in another scalar type (each value through `f64`; for fixed point,
    /// bounds beyond the format's range saturate to it).
    pub fn cast<U: Scalar>(&self) -> SafetyConfig<U, N, M> {
        SafetyConfig {
            measurement_lower: cast_matrix(&self.measurement_lower),
            measurement_upper: cast_matrix(&self.measurement_upper),
            reference_lower: cast_scalar(self.reference_lower),
            reference_upper: cast_scalar(self.reference_upper),
            hold_ticks: self.hold_ticks,
            neutral_command: cast_matrix(&self.neutral_command),
        }
    }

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

impl<T: Scalar, const M: usize> ActuatorConfig<T, M> {
    /// Checks the limits (finite, each lower below its upper) and the rate limit (finite,
    /// positive), naming the field under `actuator.`.
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        if let Some(range) = &self.limits {
            finite(&range.lower, "actuator.limits.lower")?;
            finite(&range.upper, "actuator.limits.upper")?;
            if range.lower.iter().zip(range.upper.iter()).any(|(l, u)| l >= u) {
                return Err(ConfigError::InvalidRange("actuator.limits"));
            }
        }
        if let Some(rate) = &self.rate_limit {
            finite(rate, "actuator.rate_limit")?;
            if rate.iter().any(|r| *r <= T::zero()) {
                return Err(ConfigError::OutOfRange("actuator.rate_limit"));
            }
        }
        Ok(())
    }

    /// The same configuration in another scalar type (each value through `f64`).
    pub fn cast<U: Scalar>(&self) -> ActuatorConfig<U, M> {
        ActuatorConfig {
            limits: self
                .limits
                .as_ref()
                .map(|r| CommandRange { lower: cast_matrix(&r.lower), upper: cast_matrix(&r.upper) }),
            rate_limit: self.rate_limit.as_ref().map(cast_matrix),
            limited_learning: self.limited_learning,
        }
    }
}

/// The safe-command latch: the command applied on the previous tick (C, the rate limit's
/// reference), what a fault holds (H: the parts of the last command applied on a good tick) and
/// how many ticks in a row have been faulty. The paper controller holds its two loops' shares, the
/// Q-learning learner its one command.
///
/// A tick asks it for the parts to apply ([`Self::choose`]: the request on a good tick, the held
/// parts for [`SafetyConfig::hold_ticks`] faulty ticks, then the neutral command), shapes them,
/// and tells it what was applied ([`Self::update`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SafeCommand<H, C> {
    /// The command applied on the previous tick.
    pub last_command: C,
    /// The parts of the last command applied on a good tick.
    pub held: H,
    /// Consecutive faulty ticks so far.
    pub fault_ticks: u32,
}

/// What [`SafeCommand::choose`] decided for one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Latched<H> {
    /// The parts to apply, before the rate limit and the saturation.
    pub parts: H,
    /// [`Status::HOLDING`] or [`Status::NEUTRAL`] on a faulty tick, else nothing.
    pub status: Status,
    /// The tick is faulty.
    pub fault: bool,
    /// Consecutive faulty ticks including this one (0 on a good tick).
    fault_ticks: u32,
}

/// What a [`SafeCommand`] can hold: a scalar command, or a command in parts, each selected on
/// its own (a select of a whole struct may compile to a branch around a copy, and the tick's work
/// would then depend on the fault).
pub(crate) trait Held: Copy {
    /// `a` if `cond`, else `b`, by selection.
    fn select(cond: bool, a: Self, b: Self) -> Self;
}

impl<T: Scalar> Held for T {
    #[inline(always)]
    fn select(cond: bool, a: Self, b: Self) -> Self {
        pick(cond, a, b)
    }
}

impl<H: Held, C: Copy> SafeCommand<H, C> {
    /// The latch before the first tick: `last_command` applied, `held` held, no fault yet.
    pub fn start(last_command: C, held: H) -> Self {
        Self { last_command, held, fault_ticks: 0 }
    }

    /// The parts to apply: on a good tick the `request`, on a faulty one the held parts while
    /// this is at most the `hold_ticks`-th faulty tick in a row, then the `neutral` parts. Every
    /// candidate is computed and selected.
    #[inline(always)]
    pub fn choose(&self, fault: bool, request: H, neutral: H, hold_ticks: u32) -> Latched<H> {
        let fault_ticks = pick(fault, self.fault_ticks.saturating_add(1), 0);
        let holding = fault & (fault_ticks <= hold_ticks);
        let neutral_now = fault & !holding;
        let mut status = Status::NONE;
        status.set_if(Status::HOLDING, holding);
        status.set_if(Status::NEUTRAL, neutral_now);
        let parts = H::select(holding, self.held, H::select(neutral_now, neutral, request));
        Latched { parts, status, fault, fault_ticks }
    }

    /// After the tick: `command` was applied, `applied` its parts (held from now on if the tick
    /// was good).
    #[inline(always)]
    pub fn update(&mut self, latched: &Latched<H>, command: C, applied: H) {
        self.fault_ticks = latched.fault_ticks;
        self.held = H::select(latched.fault, self.held, applied);
        self.last_command = command;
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

    /// An edit that makes a valid configuration invalid.
    type Spoil<C> = fn(&mut C);

    /// Measurement in [-1, 1] x [-2, 2], reference in [-0.5, 0.5].
    fn ranged() -> SafetyConfig<f64, 2, 1> {
        SafetyConfig {
            measurement_lower: Vector2::new(-1.0, -2.0),
            measurement_upper: Vector2::new(1.0, 2.0),
            reference_lower: -0.5,
            reference_upper: 0.5,
            hold_ticks: 3,
            neutral_command: SVector::zeros(),
        }
    }

    #[test]
    fn each_bound_is_inclusive_and_a_finite_value_beyond_it_is_a_fault() {
        let cfg = ranged();
        let (m, r) = (Status::MEASUREMENT_FAULT, Status::REFERENCE_FAULT);
        // Every entry at each of its bounds, and the reference at each of its bounds, pass.
        for x in
            [Vector2::new(-1.0, 0.0), Vector2::new(1.0, 0.0), Vector2::new(0.0, -2.0), Vector2::new(0.0, 2.0)]
        {
            for reference in [-0.5, 0.5, 0.0] {
                assert_eq!(check_inputs(&cfg, &x, reference), Status::NONE, "{x:?} {reference}");
            }
        }
        // Each entry just beyond each of its bounds is a measurement fault, and only that.
        for x in [
            Vector2::new(-1.01, 0.0),
            Vector2::new(1.01, 0.0),
            Vector2::new(0.0, -2.01),
            Vector2::new(0.0, 2.01),
        ] {
            assert_eq!(check_inputs(&cfg, &x, 0.0), m, "{x:?}");
        }
        // A finite reference just beyond either bound is a reference fault, and only that.
        for reference in [-0.51, 0.51, -1e300, 1e300] {
            assert_eq!(check_inputs(&cfg, &Vector2::zeros(), reference), r, "{reference}");
        }
    }

    #[test]
    fn each_non_finite_input_is_a_fault_even_with_the_widest_ranges() {
        let cfg = SafetyConfig::<f64, 2, 1>::finite_only();
        let (m, r) = (Status::MEASUREMENT_FAULT, Status::REFERENCE_FAULT);
        let big = f64::MAX;
        assert_eq!(check_inputs(&cfg, &Vector2::new(-big, big), big), Status::NONE);
        assert_eq!(check_inputs(&cfg, &Vector2::new(-big, big), -big), Status::NONE);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(check_inputs(&cfg, &Vector2::new(bad, 0.0), 0.0), m, "first entry {bad}");
            assert_eq!(check_inputs(&cfg, &Vector2::new(0.0, bad), 0.0), m, "second entry {bad}");
            assert_eq!(check_inputs(&cfg, &Vector2::zeros(), bad), r, "reference {bad}");
        }
    }

    #[test]
    fn a_bad_measurement_and_a_bad_reference_raise_both_flags() {
        let both = Status::MEASUREMENT_FAULT | Status::REFERENCE_FAULT;
        let cfg = ranged();
        assert_eq!(check_inputs(&cfg, &Vector2::new(0.0, 3.0), 0.6), both);
        assert_eq!(check_inputs(&cfg, &Vector2::new(f64::NAN, 0.0), f64::NAN), both);
        assert_eq!(check_inputs(&cfg, &Vector2::new(-1.5, 0.0), -0.6), both);
    }

    #[test]
    fn the_safety_configuration_checks_name_the_field_at_fault() {
        assert_eq!(ranged().validate(), Ok(()));
        // Equal bounds are a valid (one-point) range.
        let mut point = ranged();
        point.measurement_lower = point.measurement_upper;
        point.reference_lower = point.reference_upper;
        assert_eq!(point.validate(), Ok(()));
        let cases: [(Spoil<SafetyConfig<f64, 2, 1>>, ConfigError); 7] = [
            (|c| c.measurement_lower[1] = f64::NAN, ConfigError::NonFinite("safety.measurement_lower")),
            (|c| c.measurement_upper[0] = f64::INFINITY, ConfigError::NonFinite("safety.measurement_upper")),
            (|c| c.measurement_lower[1] = 2.5, ConfigError::InvalidRange("safety.measurement")),
            (|c| c.reference_lower = f64::NEG_INFINITY, ConfigError::NonFinite("safety.reference_lower")),
            (|c| c.reference_upper = f64::NAN, ConfigError::NonFinite("safety.reference_upper")),
            (|c| c.reference_lower = 0.6, ConfigError::InvalidRange("safety.reference")),
            (|c| c.neutral_command[0] = f64::NAN, ConfigError::NonFinite("safety.neutral_command")),
        ];
        for (spoil, error) in cases {
            let mut cfg = ranged();
            spoil(&mut cfg);
            assert_eq!(cfg.validate(), Err(error));
        }
    }

    #[test]
    fn finite_only_spans_the_scalar_and_a_cast_keeps_every_field() {
        let wide = SafetyConfig::<f32, 2, 1>::finite_only();
        assert_eq!(wide.measurement_lower, Vector2::repeat(-f32::MAX));
        assert_eq!(wide.measurement_upper, Vector2::repeat(f32::MAX));
        assert_eq!((wide.reference_lower, wide.reference_upper), (-f32::MAX, f32::MAX));
        assert_eq!((wide.hold_ticks, wide.neutral_command), (20, SVector::zeros()));
        let mut cfg = ranged();
        cfg.neutral_command[0] = 0.25;
        let cast = cfg.cast::<f32>();
        assert_eq!(cast.measurement_lower, Vector2::new(-1.0f32, -2.0));
        assert_eq!(cast.measurement_upper, Vector2::new(1.0f32, 2.0));
        assert_eq!((cast.reference_lower, cast.reference_upper), (-0.5f32, 0.5));
        assert_eq!((cast.hold_ticks, cast.neutral_command[0]), (3, 0.25f32));
    }

    fn protected() -> ActuatorConfig<f64, 2> {
        ActuatorConfig {
            limits: Some(CommandRange { lower: Vector2::new(-1.0, -2.0), upper: Vector2::new(1.0, 2.0) }),
            rate_limit: Some(Vector2::new(0.5, 0.25)),
            limited_learning: LimitedLearning::LearnApplied,
        }
    }

    #[test]
    fn the_actuator_configuration_checks_name_the_field_at_fault() {
        assert_eq!(protected().validate(), Ok(()));
        assert_eq!(ActuatorConfig::<f64, 2>::unlimited().validate(), Ok(()));
        let cases: [(Spoil<ActuatorConfig<f64, 2>>, ConfigError); 6] = [
            (
                |c| c.limits.as_mut().unwrap().lower[0] = f64::NAN,
                ConfigError::NonFinite("actuator.limits.lower"),
            ),
            (
                |c| c.limits.as_mut().unwrap().upper[1] = f64::INFINITY,
                ConfigError::NonFinite("actuator.limits.upper"),
            ),
            // A limit range must not be empty: equal bounds are refused.
            (|c| c.limits.as_mut().unwrap().lower[1] = 2.0, ConfigError::InvalidRange("actuator.limits")),
            (
                |c| c.rate_limit = Some(Vector2::new(0.5, f64::NAN)),
                ConfigError::NonFinite("actuator.rate_limit"),
            ),
            // A rate limit must be positive: zero is refused.
            (|c| c.rate_limit = Some(Vector2::new(0.0, 1.0)), ConfigError::OutOfRange("actuator.rate_limit")),
            (
                |c| c.rate_limit = Some(Vector2::new(1.0, -1.0)),
                ConfigError::OutOfRange("actuator.rate_limit"),
            ),
        ];
        for (spoil, error) in cases {
            let mut cfg = protected();
            spoil(&mut cfg);
            assert_eq!(cfg.validate(), Err(error));
        }
    }

    #[test]
    fn unlimited_protects_nothing_and_a_cast_keeps_every_field() {
        let none = ActuatorConfig::<f64, 2>::unlimited();
        assert_eq!(
            (none.limits, none.rate_limit, none.limited_learning),
            (None, None, LimitedLearning::Freeze)
        );
        let (cmd, status) = shape_command(&none, &Vector2::new(1e9, -1e9), &Vector2::zeros());
        assert_eq!((cmd, status), (Vector2::new(1e9, -1e9), Status::NONE));
        let cast = protected().cast::<f32>();
        let limits = cast.limits.unwrap();
        assert_eq!((limits.lower, limits.upper), (Vector2::new(-1.0f32, -2.0), Vector2::new(1.0f32, 2.0)));
        assert_eq!(cast.rate_limit, Some(Vector2::new(0.5f32, 0.25)));
        assert_eq!(cast.limited_learning, LimitedLearning::LearnApplied);
    }

    #[test]
    fn the_rate_limit_acts_each_way_around_the_previous_command_and_says_so() {
        let rate_only = ActuatorConfig { limits: None, ..protected() };
        let previous = Vector2::new(0.5, -1.0);
        // Within the rate limit of the previous command (both edges included): untouched.
        for requested in [Vector2::new(1.0, -1.25), Vector2::new(0.0, -0.75), previous] {
            assert_eq!(shape_command(&rate_only, &requested, &previous), (requested, Status::NONE));
        }
        // Up on one channel, down on the other, by more than the limit: held to it.
        let (cmd, status) = shape_command(&rate_only, &Vector2::new(3.0, -3.0), &previous);
        assert_eq!((cmd, status), (Vector2::new(1.0, -1.25), Status::RATE_LIMITED));
        let (cmd, status) = shape_command(&rate_only, &Vector2::new(-3.0, 3.0), &previous);
        assert_eq!((cmd, status), (Vector2::new(0.0, -0.75), Status::RATE_LIMITED));
    }

    #[test]
    fn the_saturation_acts_at_each_limit_and_says_so() {
        let limits_only = ActuatorConfig { rate_limit: None, ..protected() };
        let at_limits = Vector2::new(1.0, -2.0);
        assert_eq!(shape_command(&limits_only, &at_limits, &Vector2::zeros()), (at_limits, Status::NONE));
        let (cmd, status) = shape_command(&limits_only, &Vector2::new(1.5, -2.5), &Vector2::zeros());
        assert_eq!((cmd, status), (Vector2::new(1.0, -2.0), Status::SATURATED));
        let (cmd, status) = shape_command(&limits_only, &Vector2::new(-1.5, 2.5), &Vector2::zeros());
        assert_eq!((cmd, status), (Vector2::new(-1.0, 2.0), Status::SATURATED));
        // The rate limit comes first: a command it already brought within the limits is not
        // saturated.
        let (cmd, status) = shape_command(&protected(), &Vector2::new(5.0, 0.0), &Vector2::new(0.25, 0.0));
        assert_eq!((cmd, status), (Vector2::new(0.75, 0.0), Status::RATE_LIMITED));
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
    fn the_latch_holds_for_hold_ticks_then_goes_neutral_and_recovers() {
        // hold_ticks = 2: faulty ticks 1 and 2 hold the last good parts (3), tick 3 on is neutral
        // (-1); a good tick applies the request and resets the count.
        let mut latch = SafeCommand::<f64, f64>::start(0.0, 0.0);
        let good = latch.choose(false, 3.0, -1.0, 2);
        assert_eq!((good.parts, good.status, good.fault), (3.0, Status::NONE, false));
        latch.update(&good, 3.0, 3.0);
        let mut seen = [(0.0, Status::NONE); 4];
        for slot in &mut seen {
            let l = latch.choose(true, 7.0, -1.0, 2);
            *slot = (l.parts, l.status);
            latch.update(&l, l.parts, 99.0);
        }
        let (hold, neutral) = (Status::HOLDING, Status::NEUTRAL);
        assert_eq!(seen, [(3.0, hold), (3.0, hold), (-1.0, neutral), (-1.0, neutral)]);
        // Faulty ticks never replace what is held; the rate limit's reference follows the command.
        assert_eq!((latch.held, latch.last_command, latch.fault_ticks), (3.0, -1.0, 4));
        let good = latch.choose(false, 5.0, -1.0, 2);
        assert_eq!((good.parts, good.status), (5.0, Status::NONE));
        latch.update(&good, 4.0, 4.5);
        assert_eq!((latch.held, latch.last_command, latch.fault_ticks), (4.5, 4.0, 0));
        // hold_ticks = 0: neutral from the first faulty tick.
        assert_eq!(latch.choose(true, 5.0, -1.0, 0).status, Status::NEUTRAL);
    }

    #[test]
    fn applied_ratio_by_hand() {
        let r = applied_ratio(&Vector2::new(2.0, 0.0), &Vector2::new(0.5, 0.0));
        assert_eq!(r, Vector2::new(0.25, 1.0));
    }

    #[test]
    fn applied_ratio_is_one_where_nothing_was_cut_or_nothing_was_requested() {
        // Cut on either sign: the share applied.
        let r = applied_ratio(&Vector2::new(-2.0, 4.0), &Vector2::new(-0.5, 3.0));
        assert_eq!(r, Vector2::new(0.25, 0.75));
        // Uncut: 1 (not a / r, which rounding could move off 1).
        assert_eq!(applied_ratio(&Vector2::new(3.0, -7.0), &Vector2::new(3.0, -7.0)), Vector2::new(1.0, 1.0));
        // A request of at most 1e-30 in magnitude counts as none, whatever was applied.
        let r = applied_ratio(&Vector2::new(1e-30, -1e-30), &Vector2::new(0.0, 0.5));
        assert_eq!(r, Vector2::new(1.0, 1.0));
        // Just above it, a request counts.
        let r = applied_ratio(&Vector2::new(2e-30, -2e-30), &Vector2::new(1e-30, 0.0));
        assert_eq!(r, Vector2::new(0.5, 0.0));
    }
}
