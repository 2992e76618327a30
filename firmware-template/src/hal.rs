//! The controller's I/O as hardware-abstraction traits, following embedded-hal 1.0's error
//! pattern: each kind of device has an `ErrorType` trait naming its driver's error type, and that
//! error implements `Error::kind()`, mapping it onto a small, shared [`actuator::ErrorKind`] (or
//! [`sensor::ErrorKind`], [`reference::ErrorKind`]) that generic code, such as the control task,
//! can act on without knowing the driver.
//!
//! A board implements:
//! - [`actuator::ControlBar`] for the control bar (the wing's single control input `U_T`);
//! - [`sensor::StateSensor`] for the measured state X (5 values for the wing, SI units, rad);
//! - [`reference::ReferenceSource`] for the roll-angle reference (rad): a trajectory generator,
//!   a pilot's stick, or a command link.
//!
//! All three are also implemented for `&mut T`, as in embedded-hal, so a task can borrow drivers.

/// The error pattern of one kind of device (embedded-hal's, see the [module docs](self)), written
/// once for the actuator, the sensor, the reference and the weight store ([`crate::store`]): from
/// the docs of `Error` and `ErrorType` and the `ErrorKind` enum with each variant's message, it
/// defines
/// - the driver's `Error` trait (`kind()`), implemented for `Infallible` (a driver that cannot
///   fail) and for `ErrorKind` itself;
/// - `ErrorKind` (`Clone`, `Copy`, `Debug`, `PartialEq`, `Eq`, `Hash`, with the `defmt` feature
///   `defmt::Format`; `#[non_exhaustive]`), whose `Display` is the variant's message;
/// - `ErrorType`, naming the driver's error type, implemented for `&mut T`.
macro_rules! device_errors {
    (
        $(#[$error_doc:meta])*
        pub trait Error;
        $(#[$error_type_doc:meta])*
        pub trait ErrorType;
        $(#[$kind_doc:meta])*
        pub enum ErrorKind {
            $($(#[$variant_doc:meta])* $variant:ident => $message:literal,)+
        }
    ) => {
        $(#[$error_doc])*
        pub trait Error: core::fmt::Debug {
            /// The generic kind of this error.
            fn kind(&self) -> ErrorKind;
        }

        impl Error for core::convert::Infallible {
            fn kind(&self) -> ErrorKind {
                match *self {}
            }
        }

        $(#[$kind_doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[non_exhaustive]
        pub enum ErrorKind {
            $($(#[$variant_doc])* $variant,)+
        }

        impl Error for ErrorKind {
            fn kind(&self) -> ErrorKind {
                *self
            }
        }

        impl core::fmt::Display for ErrorKind {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(match self {
                    $(Self::$variant => $message,)+
                })
            }
        }

        $(#[$error_type_doc])*
        pub trait ErrorType {
            /// The driver's error type.
            type Error: Error;
        }

        impl<T: ErrorType + ?Sized> ErrorType for &mut T {
            type Error = T::Error;
        }
    };
}
pub(crate) use device_errors;

/// The control-bar actuator.
pub mod actuator {
    device_errors! {
        /// An actuator driver's error, mapped onto an [`ErrorKind`].
        pub trait Error;
        /// Names the error type of an actuator driver.
        pub trait ErrorType;
        /// What went wrong while commanding the actuator.
        pub enum ErrorKind {
            /// The command was NaN or infinite; the driver kept its last output.
            NonFinite => "non-finite command (last output kept)",
            /// The driver or the hardware behind it (timer, bus, motor driver) reported a failure.
            Hardware => "actuator hardware or driver failure",
            /// Another error; the driver's own error has the details.
            Other => "other actuator error",
        }
    }

    /// The physical range of a control bar, in the controller's command units.
    ///
    /// Finite limits are what a real actuator has; [`BarLimits::UNLIMITED`] is for simulated
    /// plants that take any command (clamping to it changes no finite value).
    ///
    /// ```
    /// use adaptrack_firmware::hal::actuator::BarLimits;
    /// let limits = BarLimits::new(-2.0, 3.0).unwrap();
    /// assert_eq!(limits.clamp(5.0), 3.0);
    /// assert_eq!(limits.clamp(-7.0), -2.0);
    /// assert_eq!(BarLimits::UNLIMITED.clamp(1.0e30), 1.0e30);
    /// assert!(BarLimits::new(1.0, 1.0).is_none() && BarLimits::new(f32::NAN, 1.0).is_none());
    /// ```
    #[derive(Clone, Copy, Debug, PartialEq)]
    #[cfg_attr(feature = "defmt", derive(defmt::Format))]
    pub struct BarLimits {
        lower: f32,
        upper: f32,
    }

    impl BarLimits {
        /// No limits: `[-inf, +inf]`.
        pub const UNLIMITED: BarLimits = BarLimits { lower: f32::NEG_INFINITY, upper: f32::INFINITY };

        /// Finite limits with `lower < upper` and a finite span `upper - lower`; `None` otherwise
        /// (including NaN).
        pub fn new(lower: f32, upper: f32) -> Option<Self> {
            (lower < upper && (upper - lower).is_finite()).then_some(Self { lower, upper })
        }

        /// The lowest command the bar accepts.
        pub fn lower(&self) -> f32 {
            self.lower
        }

        /// The highest command the bar accepts.
        pub fn upper(&self) -> f32 {
            self.upper
        }

        /// True if both limits are finite (a physical actuator).
        pub fn is_finite(&self) -> bool {
            self.lower.is_finite() && self.upper.is_finite()
        }

        /// `value` clamped to `[lower, upper]` (NaN stays NaN).
        pub fn clamp(&self, value: f32) -> f32 {
            value.clamp(self.lower, self.upper)
        }
    }

    /// A control bar (or any single actuator) commanded with a physical value.
    pub trait ControlBar: ErrorType {
        /// The range of commands the bar can follow.
        fn limits(&self) -> BarLimits;

        /// Commands the bar with `value` (controller units), clamped to [`ControlBar::limits`].
        /// Returns the value actually applied. A non-finite `value` must not reach the hardware:
        /// the implementation keeps its last output and returns an error of kind
        /// [`ErrorKind::NonFinite`].
        fn set_command(&mut self, value: f32) -> Result<f32, Self::Error>;
    }

    impl<T: ControlBar + ?Sized> ControlBar for &mut T {
        fn limits(&self) -> BarLimits {
            T::limits(self)
        }

        fn set_command(&mut self, value: f32) -> Result<f32, Self::Error> {
            T::set_command(self, value)
        }
    }
}

/// The state sensor.
pub mod sensor {
    use nalgebra::SVector;

    device_errors! {
        /// A sensor driver's error, mapped onto an [`ErrorKind`].
        pub trait Error;
        /// Names the error type of a sensor driver.
        pub trait ErrorType;
        /// What went wrong while reading the state.
        pub enum ErrorKind {
            /// No new sample was ready in time for this tick.
            NotReady => "no new sample in time",
            /// The bus or the sensor reported a failure (NACK, CRC, timeout).
            Bus => "sensor bus failure",
            /// The sensor reported an invalid or saturated reading.
            InvalidData => "invalid sensor reading",
            /// Another error; the driver's own error has the details.
            Other => "other sensor error",
        }
    }

    /// Measures the plant's state X (N values, in the units the controller was configured for).
    ///
    /// For the wing, N = [`crate::WING_STATES`] = 5 and X = `[v_l, p, r, phi, psi]`: lateral
    /// velocity (m/s), roll and yaw rates (rad/s), roll and yaw angles (rad). Called once per
    /// tick, at the start of the tick; it should return the latest sample without blocking (start
    /// conversions from the previous tick, or read a DMA buffer).
    pub trait StateSensor<const N: usize>: ErrorType {
        /// The latest measurement of X.
        fn read_state(&mut self) -> Result<SVector<f32, N>, Self::Error>;
    }

    impl<T: StateSensor<N> + ?Sized, const N: usize> StateSensor<N> for &mut T {
        fn read_state(&mut self) -> Result<SVector<f32, N>, Self::Error> {
            T::read_state(self)
        }
    }
}

/// The reference source.
pub mod reference {
    device_errors! {
        /// A reference source's error, mapped onto an [`ErrorKind`].
        pub trait Error;
        /// Names the error type of a reference source.
        pub trait ErrorType;
        /// What went wrong while getting the reference.
        pub enum ErrorKind {
            /// No reference is available (link lost, trajectory not loaded).
            Unavailable => "no reference available",
            /// The trajectory has ended.
            Finished => "reference trajectory finished",
            /// Another error; the source's own error has the details.
            Other => "other reference error",
        }
    }

    /// Gives the reference `T_k` of the tracked state for each tick, in the state's units (rad
    /// for the wing's roll angle). Called exactly once per tick, so a time-based trajectory can
    /// count ticks itself.
    pub trait ReferenceSource: ErrorType {
        /// The reference for this tick.
        fn next_reference(&mut self) -> Result<f32, Self::Error>;
    }

    impl<T: ReferenceSource + ?Sized> ReferenceSource for &mut T {
        fn next_reference(&mut self) -> Result<f32, Self::Error> {
            T::next_reference(self)
        }
    }
}
