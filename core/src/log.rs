//! Logging shim: one set of macros that forwards to `defmt` (feature `defmt`), to the `log` crate
//! (feature `log`), or to nothing.
//!
//! The core itself never logs from the tick (it reports through [`crate::TickReport`] instead);
//! these macros are for the code that embeds it, so that one firmware source logs through defmt on
//! a board and through `log` on a host or under semihosting. With neither feature the macros expand
//! to a no-op that still borrows every argument, so a variable used only in a log line does not
//! raise an "unused" warning and the build does not change shape with the feature set.
//!
//! Format strings must be understood by both back ends: use `{}` and `{:?}` placeholders and
//! arguments that implement both `core::fmt::Display`/`Debug` and `defmt::Format` (the core's report
//! and status types do when the `defmt` feature is on).
//!
//! ```
//! let ticks = 3u32;
//! adaptrack::info!("ran {} ticks", ticks);
//! adaptrack::warn!("overruns: {}", 0u32);
//! ```

#[cfg(all(feature = "defmt", feature = "log"))]
compile_error!(
    "adaptrack: the `defmt` and `log` features are mutually exclusive; enable at most one logging back end"
);

#[doc(hidden)]
pub mod private {
    #[cfg(feature = "defmt")]
    pub use defmt;
    #[cfg(feature = "log")]
    pub use log;
}

// The back end is chosen here, where the macro is defined: a `cfg` inside an exported macro's body
// would be evaluated in the crate that calls it, against that crate's features.
#[cfg(feature = "defmt")]
#[doc(hidden)]
#[macro_export]
macro_rules! __adaptrack_log {
    ($level:ident, $s:literal $(, $x:expr)* $(,)?) => {
        $crate::log::private::defmt::$level!($s $(, $x)*)
    };
}

#[cfg(all(feature = "log", not(feature = "defmt")))]
#[doc(hidden)]
#[macro_export]
macro_rules! __adaptrack_log {
    ($level:ident, $s:literal $(, $x:expr)* $(,)?) => {
        $crate::log::private::log::$level!($s $(, $x)*)
    };
}

#[cfg(not(any(feature = "defmt", feature = "log")))]
#[doc(hidden)]
#[macro_export]
macro_rules! __adaptrack_log {
    ($level:ident, $s:literal $(, $x:expr)* $(,)?) => {{
        let _ = ($(&$x,)*);
    }};
}

/// Logs at trace level through the configured back end (see the [module docs](crate::log)).
#[macro_export]
macro_rules! trace {
    ($($t:tt)*) => { $crate::__adaptrack_log!(trace, $($t)*) };
}

/// Logs at debug level through the configured back end (see the [module docs](crate::log)).
#[macro_export]
macro_rules! debug {
    ($($t:tt)*) => { $crate::__adaptrack_log!(debug, $($t)*) };
}

/// Logs at info level through the configured back end (see the [module docs](crate::log)).
#[macro_export]
macro_rules! info {
    ($($t:tt)*) => { $crate::__adaptrack_log!(info, $($t)*) };
}

/// Logs at warn level through the configured back end (see the [module docs](crate::log)).
#[macro_export]
macro_rules! warn {
    ($($t:tt)*) => { $crate::__adaptrack_log!(warn, $($t)*) };
}

/// Logs at error level through the configured back end (see the [module docs](crate::log)).
#[macro_export]
macro_rules! error {
    ($($t:tt)*) => { $crate::__adaptrack_log!(error, $($t)*) };
}
