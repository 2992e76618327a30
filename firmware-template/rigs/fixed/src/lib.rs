//! # adaptrack-fixed
//!
//! The board-independent half of the fixed-point firmware (see `README.md`): the nominal scenario
//! of the paper's wing, run closed loop on the MCU with any scalar of the core
//! ([`adaptrack::Scalar`]): I32F32 ([`adaptrack::fixed_point::Fix64`]) on FPU-less parts, `f32`
//! for the comparison.
//!
//! The loop is host-sim's, sample for sample, so that a run here and `host-sim run --precision
//! i32f32` give the same bits: at each sample k = 0..=N, the reference `phi_d(k Ts)` in degrees (f64,
//! libm) times `RAD_PER_DEG`, the wing's f64 state, both converted with [`Scalar::from_f64`]; one
//! `tick`; the true roll error (f64) into the RMS; the wing stepped with the command converted back
//! with [`Scalar::to_f64`].
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub use adaptrack_timing_scenario::markers;
pub mod stress;

use adaptrack::{Algorithm, ConfigError, Mode, Scalar, Status, TickReport};
use flexwing::presets::{self, WingConfig, WingController};
use nalgebra::SVector;

/// Ticks of the nominal scenario: 10 s at 1 kHz, samples k = 0..=10 000.
pub const NOMINAL_TICKS: u32 = 10_001;

/// What a run ended with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunResult {
    /// Ticks run.
    pub ticks: u32,
    /// Final tracker gain `Omega_a` (per degree).
    pub tracker_gain: [f64; 3],
    /// Final optimizer gain `Upsilon_a`.
    pub optimizer_gain: [f64; 5],
    /// RMS of the true roll error (f64 plant against the f64 reference), degrees.
    pub rms_error_deg: f64,
    /// Ticks whose status had [`Status::FIXED_NAR`].
    pub saturated_ticks: u32,
    /// Ticks whose status had a fault flag.
    pub fault_ticks: u32,
}

/// The robust preset for `mode` with Algorithm 2, built in f64 and converted to `T` (as host-sim
/// builds its fixed-point controllers).
pub fn config<T: Scalar>(mode: Mode) -> WingConfig<T> {
    presets::wing_robust::<f64>(mode, Algorithm::Modified).cast::<T>()
}

/// Runs `ticks` samples of the nominal scenario with a fresh controller for `mode`, calling
/// `tick` for each controller tick (the firmware puts its instruction-count markers around it).
pub fn run<T: Scalar>(
    mode: Mode,
    ticks: u32,
    mut tick: impl FnMut(&mut WingController<T>, &SVector<T, 5>, T) -> TickReport<T, 1>,
) -> Result<RunResult, ConfigError> {
    let mut controller = WingController::<T>::try_new(config::<T>(mode))?;
    let mut wing = flexwing::Wing::nominal();
    let mut rms = flexwing::RmsAccumulator::new();
    let (mut saturated_ticks, mut fault_ticks) = (0u32, 0u32);
    for k in 0..ticks {
        let t = f64::from(k) * flexwing::TS_PAPER;
        let reference_rad = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
        let state = wing.state();
        let x = SVector::<T, 5>::from_fn(|i, _| T::from_f64(state.get(i).copied().unwrap_or(0.0)));
        let report = tick(&mut controller, &x, T::from_f64(reference_rad));
        rms.push(flexwing::roll_error_deg(reference_rad, &state));
        saturated_ticks += u32::from(report.status.contains(Status::FIXED_NAR));
        fault_ticks += u32::from(report.status.is_fault());
        wing.step(report.command.get(0).copied().unwrap_or_else(T::zero).to_f64());
    }
    let mut tracker_gain = [0.0; 3];
    tracker_gain.iter_mut().zip(controller.tracker_gain().iter()).for_each(|(o, g)| *o = g.to_f64());
    let mut optimizer_gain = [0.0; 5];
    optimizer_gain.iter_mut().zip(controller.optimizer_gain().iter()).for_each(|(o, g)| *o = g.to_f64());
    Ok(RunResult {
        ticks,
        tracker_gain,
        optimizer_gain,
        rms_error_deg: rms.rms(),
        saturated_ticks,
        fault_ticks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::fixed_point::Fix64;

    #[test]
    fn fixed_point_sta2_tracks_on_the_host() {
        let r = run::<Fix64>(Mode::TrackerOnly, NOMINAL_TICKS, |c, x, r| c.tick(x, r)).unwrap();
        assert_eq!(r.saturated_ticks, 0);
        assert_eq!(r.fault_ticks, 0);
        assert!((r.rms_error_deg - 3.7683).abs() < 1e-3, "{r:?}");
    }
}
