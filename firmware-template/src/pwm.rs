//! A control bar driven through one PWM channel: any `embedded_hal::pwm::SetDutyCycle` becomes a
//! [`ControlBar`] that clamps the command to the bar's [`BarLimits`] and maps it linearly onto a
//! span of duty cycles, scaled to the channel's `max_duty_cycle()`.
//!
//! The default span is the whole duty range (lower limit -> 0 %, upper limit -> 100 %), which
//! suits an H-bridge or a linear amplifier. A hobby servo driven at 50 Hz wants 1 ms .. 2 ms of a
//! 20 ms period, i.e. `DutySpan::new(0.05, 0.10)`.
//!
//! ```
//! use adaptrack_firmware::hal::actuator::{BarLimits, ControlBar};
//! use adaptrack_firmware::pwm::{DutySpan, PwmControlBar};
//! use embedded_hal::pwm::{ErrorType, SetDutyCycle};
//!
//! // A stand-in for a HAL's PWM channel with a 1000-step timer.
//! struct Channel { duty: u16 }
//! impl ErrorType for Channel { type Error = core::convert::Infallible; }
//! impl SetDutyCycle for Channel {
//!     fn max_duty_cycle(&self) -> u16 { 1000 }
//!     fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> { self.duty = duty; Ok(()) }
//! }
//!
//! let limits = BarLimits::new(-0.5, 0.5).unwrap();
//! let mut bar = PwmControlBar::new(Channel { duty: 0 }, limits).ok().unwrap();
//! assert_eq!(bar.set_command(0.25).unwrap(), 0.25);
//! assert_eq!(bar.pwm().duty, 750);
//! assert_eq!(bar.set_command(9.0).unwrap(), 0.5); // clamped
//! assert_eq!(bar.pwm().duty, 1000);
//!
//! // A servo: -0.5 -> 1 ms, +0.5 -> 2 ms of a 20 ms period.
//! let servo = PwmControlBar::with_span(Channel { duty: 0 }, limits, DutySpan::new(0.05, 0.10).unwrap());
//! let servo = servo.ok().unwrap();
//! assert_eq!((servo.duty_for(-0.5), servo.duty_for(0.0), servo.duty_for(0.5)), (50, 75, 100));
//! ```

use embedded_hal::pwm::SetDutyCycle;

use crate::hal::actuator::{self, BarLimits, ControlBar, ErrorKind, ErrorType};

/// The duty-cycle fractions (0 ..= 1) that the lower and the upper bar limit map to.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DutySpan {
    at_lower: f32,
    at_upper: f32,
}

impl DutySpan {
    /// Lower limit -> 0 %, upper limit -> 100 %.
    pub const FULL: DutySpan = DutySpan { at_lower: 0.0, at_upper: 1.0 };

    /// A span from `at_lower` to `at_upper` (fractions of the full duty cycle, both in
    /// `0 ..= 1`, distinct; `at_lower > at_upper` reverses the bar). `None` otherwise.
    pub fn new(at_lower: f32, at_upper: f32) -> Option<Self> {
        let unit = 0.0..=1.0;
        (unit.contains(&at_lower) && unit.contains(&at_upper) && at_lower != at_upper)
            .then_some(Self { at_lower, at_upper })
    }

    /// Duty fraction at the lower limit.
    pub fn at_lower(&self) -> f32 {
        self.at_lower
    }

    /// Duty fraction at the upper limit.
    pub fn at_upper(&self) -> f32 {
        self.at_upper
    }
}

/// The error of a [`PwmControlBar`]: a refused command, or the PWM channel's own error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PwmBarError<E> {
    /// The command was NaN or infinite; the duty cycle was left as it was.
    NonFinite,
    /// The PWM channel failed to take the duty cycle.
    Pwm(E),
}

impl<E: embedded_hal::pwm::Error> actuator::Error for PwmBarError<E> {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::NonFinite => ErrorKind::NonFinite,
            Self::Pwm(_) => ErrorKind::Hardware,
        }
    }
}

/// A [`ControlBar`] on a PWM channel (see the [module docs](self)).
#[derive(Debug)]
pub struct PwmControlBar<P> {
    pwm: P,
    limits: BarLimits,
    span: DutySpan,
}

impl<P: SetDutyCycle> PwmControlBar<P> {
    /// A bar spanning the whole duty range. The limits must be finite (a PWM output has a range);
    /// otherwise the channel is handed back.
    pub fn new(pwm: P, limits: BarLimits) -> Result<Self, P> {
        Self::with_span(pwm, limits, DutySpan::FULL)
    }

    /// A bar mapping `limits` onto `span`. The limits must be finite; otherwise the channel is
    /// handed back.
    pub fn with_span(pwm: P, limits: BarLimits, span: DutySpan) -> Result<Self, P> {
        if limits.is_finite() { Ok(Self { pwm, limits, span }) } else { Err(pwm) }
    }

    /// The duty cycle (`0 ..= max_duty_cycle()`) that `value` maps to: clamped to the limits,
    /// mapped linearly onto the span, rounded to the nearest step. A NaN maps to 0 (but
    /// [`ControlBar::set_command`] refuses non-finite commands before they get here).
    pub fn duty_for(&self, value: f32) -> u16 {
        let max = self.pwm.max_duty_cycle();
        let lower = self.limits.lower();
        let fraction = (self.limits.clamp(value) - lower) / (self.limits.upper() - lower);
        let duty = self.span.at_lower + fraction * (self.span.at_upper - self.span.at_lower);
        // `as` saturates (and maps NaN to 0); the `min` guards against rounding above the top.
        ((duty * f32::from(max) + 0.5) as u16).min(max)
    }

    /// The duty span.
    pub fn span(&self) -> DutySpan {
        self.span
    }

    /// The PWM channel.
    pub fn pwm(&self) -> &P {
        &self.pwm
    }

    /// Gives the PWM channel back.
    pub fn release(self) -> P {
        self.pwm
    }
}

impl<P: SetDutyCycle> ErrorType for PwmControlBar<P> {
    type Error = PwmBarError<P::Error>;
}

impl<P: SetDutyCycle> ControlBar for PwmControlBar<P> {
    fn limits(&self) -> BarLimits {
        self.limits
    }

    fn set_command(&mut self, value: f32) -> Result<f32, Self::Error> {
        if !value.is_finite() {
            return Err(PwmBarError::NonFinite);
        }
        let duty = self.duty_for(value);
        self.pwm.set_duty_cycle(duty).map_err(PwmBarError::Pwm)?;
        Ok(self.limits.clamp(value))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::actuator::Error as _;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    struct Broken;

    impl embedded_hal::pwm::Error for Broken {
        fn kind(&self) -> embedded_hal::pwm::ErrorKind {
            embedded_hal::pwm::ErrorKind::Other
        }
    }

    /// A PWM channel that records every duty cycle written.
    #[derive(Debug)]
    struct Mock {
        max: u16,
        writes: Vec<u16>,
        fail: bool,
    }

    impl Mock {
        fn new(max: u16) -> Self {
            Self { max, writes: Vec::new(), fail: false }
        }
    }

    impl embedded_hal::pwm::ErrorType for Mock {
        type Error = Broken;
    }

    impl SetDutyCycle for Mock {
        fn max_duty_cycle(&self) -> u16 {
            self.max
        }

        fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Broken> {
            assert!(duty <= self.max, "duty {duty} above max {}", self.max);
            if self.fail {
                return Err(Broken);
            }
            self.writes.push(duty);
            Ok(())
        }
    }

    fn limits(lower: f32, upper: f32) -> BarLimits {
        BarLimits::new(lower, upper).unwrap()
    }

    #[test]
    fn maps_limits_to_the_ends_and_the_middle_to_half() {
        for max in [1, 255, 1000, 4095, u16::MAX] {
            let bar = PwmControlBar::new(Mock::new(max), limits(-3.0, 5.0)).unwrap();
            assert_eq!(bar.duty_for(-3.0), 0);
            assert_eq!(bar.duty_for(5.0), max);
            let half = bar.duty_for(1.0);
            assert!(half.abs_diff(max / 2) <= 1, "max {max}: half -> {half}");
        }
    }

    #[test]
    fn clamps_out_of_range_commands_and_reports_the_applied_value() {
        let mut bar = PwmControlBar::new(Mock::new(1000), limits(-1.0, 1.0)).unwrap();
        assert_eq!(bar.set_command(7.0), Ok(1.0));
        assert_eq!(bar.set_command(-1e30), Ok(-1.0));
        assert_eq!(bar.set_command(0.5), Ok(0.5));
        assert_eq!(bar.pwm().writes, [1000, 0, 750]);
    }

    #[test]
    fn duty_is_monotonic_and_within_range() {
        let bar = PwmControlBar::new(Mock::new(999), limits(-0.7, 0.3)).unwrap();
        let mut last = 0;
        for i in 0..=2000 {
            let v = -1.0 + i as f32 * 1e-3;
            let d = bar.duty_for(v);
            assert!(d >= last && d <= 999, "v {v}: {d} after {last}");
            last = d;
        }
        assert_eq!(last, 999);
    }

    #[test]
    fn rounds_to_the_nearest_step() {
        let bar = PwmControlBar::new(Mock::new(10), limits(0.0, 1.0)).unwrap();
        assert_eq!(bar.duty_for(0.34), 3);
        assert_eq!(bar.duty_for(0.36), 4);
    }

    #[test]
    fn servo_span_and_reversed_span() {
        let servo = PwmControlBar::with_span(
            Mock::new(20_000),
            limits(-1.0, 1.0),
            DutySpan::new(0.05, 0.10).unwrap(),
        )
        .unwrap();
        assert_eq!((servo.duty_for(-1.0), servo.duty_for(0.0), servo.duty_for(1.0)), (1000, 1500, 2000));
        let reversed =
            PwmControlBar::with_span(Mock::new(100), limits(0.0, 1.0), DutySpan::new(1.0, 0.0).unwrap())
                .unwrap();
        assert_eq!((reversed.duty_for(0.0), reversed.duty_for(1.0)), (100, 0));
        assert!(DutySpan::new(0.2, 0.2).is_none());
        assert!(DutySpan::new(-0.1, 0.5).is_none());
        assert!(DutySpan::new(0.1, f32::NAN).is_none());
    }

    #[test]
    fn refuses_non_finite_commands_without_touching_the_output() {
        let mut bar = PwmControlBar::new(Mock::new(100), limits(0.0, 1.0)).unwrap();
        bar.set_command(0.5).unwrap();
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let err = bar.set_command(bad).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::NonFinite);
        }
        assert_eq!(bar.pwm().writes, [50]);
    }

    #[test]
    fn channel_errors_map_to_hardware() {
        let mut mock = Mock::new(100);
        mock.fail = true;
        let mut bar = PwmControlBar::new(mock, limits(0.0, 1.0)).unwrap();
        let err = bar.set_command(0.5).unwrap_err();
        assert_eq!(err, PwmBarError::Pwm(Broken));
        assert_eq!(err.kind(), ErrorKind::Hardware);
    }

    #[test]
    fn unlimited_limits_are_refused_and_the_channel_handed_back() {
        let back = PwmControlBar::new(Mock::new(42), BarLimits::UNLIMITED).unwrap_err();
        assert_eq!(back.max, 42);
    }
}
