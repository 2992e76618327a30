//! Fuzz target: the controller's tick on arbitrary inputs. Every 56 bytes are one tick: five f64
//! measurements, the f64 reference and two f32 learning-rate scales, taken bit for bit (so NaN,
//! infinities, subnormals and huge values all occur). Invariants checked after every tick: the
//! command is finite and within the actuator limits, and every learned weight is finite.
#![no_main]

use adaptrack::safety::CommandRange;
use adaptrack::{Algorithm, Mode, RateScale};
use flexwing::presets::{self, WingController};
use libfuzzer_sys::fuzz_target;
use nalgebra::SVector;

fuzz_target!(|data: &[u8]| {
    let (mode, algorithm) = match data.first().copied().unwrap_or(0) % 4 {
        0 => (Mode::TrackerOnly, Algorithm::Direct),
        1 => (Mode::TrackerOnly, Algorithm::Modified),
        2 => (Mode::TrackerAndOptimizer, Algorithm::Direct),
        _ => (Mode::TrackerAndOptimizer, Algorithm::Modified),
    };
    let mut config = presets::wing_robust::<f64>(mode, algorithm);
    config.actuator.limits =
        Some(CommandRange { lower: SVector::<f64, 1>::new(-20.0), upper: SVector::<f64, 1>::new(20.0) });
    let Ok(mut controller) = WingController::<f64>::try_new(config) else { return };
    for chunk in data.get(1..).unwrap_or(&[]).chunks_exact(56) {
        let f = |i: usize| f64::from_le_bytes(chunk[8 * i..8 * i + 8].try_into().unwrap_or([0; 8]));
        let g = |i: usize| f32::from_le_bytes(chunk[48 + 4 * i..52 + 4 * i].try_into().unwrap_or([0; 4]));
        let x = SVector::<f64, 5>::from_fn(|i, _| f(i));
        let rates = RateScale { critic: f64::from(g(0)), actor: f64::from(g(1)) };
        let report = controller.tick_scaled(&x, f(5), rates);
        let u = report.command[0];
        assert!(u.is_finite() && u.abs() <= 20.0, "command {u}");
        assert!(controller.tracker().critic_matrix().iter().all(|v| v.is_finite()));
        assert!(controller.tracker_gain().iter().all(|v| v.is_finite()));
        assert!(controller.optimizer().critic_matrix().iter().all(|v| v.is_finite()));
        assert!(controller.optimizer_gain().iter().all(|v| v.is_finite()));
    }
});
