//! The plant simulated on the MCU: the paper's flexible wing ([`flexwing::Wing`], state in f64)
//! behind the [`StateSensor`] and [`ControlBar`] traits, and time-based references behind
//! [`ReferenceSource`], so that the firmware's closed loop runs unchanged whether the I/O is real
//! or simulated.
//!
//! The sensor and the actuator of one simulated wing must share its state, yet the control task
//! takes them as two separate drivers (as it would two peripherals). [`SimulatedWing::split`]
//! hands out both for the duration of a borrow, sharing the state through a `Cell`.
//!
//! The arithmetic is exactly the scenario loop's (see [`crate::task`]): the sensor gives
//! `wing.state()[i] as f32`, the actuator steps `wing.step(u as f64)`, and the reference is
//! `profile(k Ts) * RAD_PER_DEG` in f64, then rounded to f32.
//!
//! ```
//! use adaptrack_firmware::hal::actuator::ControlBar;
//! use adaptrack_firmware::hal::sensor::StateSensor;
//! use adaptrack_firmware::sim::SimulatedWing;
//!
//! let mut wing = SimulatedWing::nominal();
//! let (mut sensor, mut bar) = wing.split();
//! let x = sensor.read_state().unwrap();
//! assert_eq!(x[3], -0.8); // phi_0
//! bar.set_command(0.0).unwrap();
//! assert!((sensor.read_state().unwrap()[3] - (-0.8 + 0.001 * 1.6)).abs() < 1e-6);
//! ```

use core::cell::Cell;
use core::convert::Infallible;

use nalgebra::SVector;

use crate::WING_STATES;
use crate::hal::actuator::{self, BarLimits, ControlBar};
use crate::hal::reference::{self, ReferenceSource};
use crate::hal::sensor::{self, StateSensor};

/// The simulated wing: a [`flexwing::Wing`], the last command applied, and the bar's limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimulatedWing {
    plant: Wing,
    limits: BarLimits,
}

/// The parts of [`SimulatedWing`] that the sensor and the bar share.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Wing {
    model: flexwing::Wing,
    last_command: f32,
}

impl SimulatedWing {
    /// The paper's wing at Ts = 1 ms from `X_0 = [40, 1.6, 0.8, -0.8, 0.2]`, with an unlimited bar.
    pub fn nominal() -> Self {
        Self::new(flexwing::Wing::nominal(), BarLimits::UNLIMITED)
    }

    /// A simulated wing from a model (any A, B, X_0) and the bar's limits.
    pub fn new(model: flexwing::Wing, limits: BarLimits) -> Self {
        Self { plant: Wing { model, last_command: 0.0 }, limits }
    }

    /// The true (f64) state of the plant.
    pub fn state(&self) -> [f64; WING_STATES] {
        self.plant.model.state()
    }

    /// The last command the bar applied.
    pub fn last_command(&self) -> f32 {
        self.plant.last_command
    }

    /// The wing's sensor and control bar, sharing its state for as long as they are borrowed.
    pub fn split(&mut self) -> (WingSensor<'_>, WingBar<'_>) {
        let plant = Cell::from_mut(&mut self.plant);
        (WingSensor { plant }, WingBar { plant, limits: self.limits })
    }
}

/// The simulated wing's state sensor (exact: the true state, rounded to f32).
#[derive(Debug)]
pub struct WingSensor<'a> {
    plant: &'a Cell<Wing>,
}

impl sensor::ErrorType for WingSensor<'_> {
    type Error = Infallible;
}

impl StateSensor<WING_STATES> for WingSensor<'_> {
    fn read_state(&mut self) -> Result<SVector<f32, WING_STATES>, Infallible> {
        let state = self.plant.get().model.state();
        Ok(SVector::from_fn(|i, _| state.get(i).map_or(f32::NAN, |v| *v as f32)))
    }
}

/// The simulated wing's control bar: applying a command advances the plant one sample.
#[derive(Debug)]
pub struct WingBar<'a> {
    plant: &'a Cell<Wing>,
    limits: BarLimits,
}

impl actuator::ErrorType for WingBar<'_> {
    type Error = actuator::ErrorKind;
}

impl ControlBar for WingBar<'_> {
    fn limits(&self) -> BarLimits {
        self.limits
    }

    /// Clamps `value`, applies it for one sample (`X_{k+1} = A X_k + B u`) and returns it. A
    /// non-finite command is refused like a real driver would: the plant still advances one
    /// sample, with the last command held.
    fn set_command(&mut self, value: f32) -> Result<f32, actuator::ErrorKind> {
        let mut plant = self.plant.get();
        let finite = value.is_finite();
        let applied = if finite { self.limits.clamp(value) } else { plant.last_command };
        plant.model.step(applied as f64);
        plant.last_command = applied;
        self.plant.set(plant);
        if finite { Ok(applied) } else { Err(actuator::ErrorKind::NonFinite) }
    }
}

/// A reference sampled from a function of time in degrees: tick k gives
/// `(profile(k Ts) * RAD_PER_DEG) as f32` radians, with `t = k as f64 * Ts` in f64.
#[derive(Clone, Copy, Debug)]
pub struct DegreesProfile {
    profile: fn(f64) -> f64,
    ts: f64,
    k: u32,
}

impl DegreesProfile {
    /// The nominal scenario's reference, `phi_d = 25 sin(2 pi t / 10)` degrees, at Ts = 1 ms.
    pub fn nominal() -> Self {
        Self::new(flexwing::reference::nominal_deg, flexwing::TS_PAPER)
    }

    /// A reference from any profile in degrees, sampled every `ts` seconds from t = 0.
    pub fn new(profile: fn(f64) -> f64, ts: f64) -> Self {
        Self { profile, ts, k: 0 }
    }

    /// The index of the next sample.
    pub fn sample(&self) -> u32 {
        self.k
    }

    /// The reference the next [`ReferenceSource::next_reference`] will give, in f64 radians before
    /// the rounding to f32: what the simulation harness measures the true tracking error against.
    pub fn peek_rad(&self) -> f64 {
        (self.profile)(self.k as f64 * self.ts) * flexwing::RAD_PER_DEG
    }
}

impl reference::ErrorType for DegreesProfile {
    type Error = Infallible;
}

impl ReferenceSource for DegreesProfile {
    fn next_reference(&mut self) -> Result<f32, Infallible> {
        let t = self.k as f64 * self.ts;
        self.k = self.k.wrapping_add(1);
        let reference = (self.profile)(t) * flexwing::RAD_PER_DEG;
        Ok(reference as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_wing_is_the_flexwing_model() {
        let mut sim = SimulatedWing::nominal();
        let mut reference = flexwing::Wing::nominal();
        for k in 0..100 {
            let u = 0.01 * k as f32 - 0.3;
            let (mut sensor, mut bar) = sim.split();
            let x = sensor.read_state().unwrap();
            let expected: SVector<f32, 5> = SVector::from_fn(|i, _| reference.state()[i] as f32);
            assert_eq!(x, expected);
            assert_eq!(bar.set_command(u), Ok(u));
            reference.step(u as f64);
        }
        assert_eq!(sim.state(), reference.state());
    }

    #[test]
    fn non_finite_commands_hold_the_last_one_and_time_still_advances() {
        let mut sim = SimulatedWing::nominal();
        let mut reference = flexwing::Wing::nominal();
        let (_, mut bar) = sim.split();
        bar.set_command(0.25).unwrap();
        assert_eq!(bar.set_command(f32::NAN), Err(actuator::ErrorKind::NonFinite));
        reference.step(0.25);
        reference.step(0.25);
        assert_eq!(sim.state(), reference.state());
        assert_eq!(sim.last_command(), 0.25);
    }

    #[test]
    fn limits_clamp_the_simulated_bar() {
        let mut sim = SimulatedWing::new(flexwing::Wing::nominal(), BarLimits::new(-0.1, 0.1).unwrap());
        let (_, mut bar) = sim.split();
        assert_eq!(bar.set_command(3.0), Ok(0.1));
        assert_eq!(sim.last_command(), 0.1);
    }

    #[test]
    fn the_reference_is_sampled_in_f64_then_rounded() {
        let mut r = DegreesProfile::nominal();
        for k in 0..=2500u32 {
            let t = k as f64 * flexwing::TS_PAPER;
            let expected = (flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG) as f32;
            assert_eq!(r.next_reference().unwrap().to_bits(), expected.to_bits());
        }
        assert_eq!(r.sample(), 2501);
    }
}
