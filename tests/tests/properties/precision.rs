//! f32 and f64 instances of the same controller on the same plant agree to within f32 rounding:
//! over 100 ticks, within about twice the measured worst relative difference per algorithm.

use adaptrack::{Algorithm, Mode};
use flexwing::presets::{self, WingController};
use nalgebra::SVector;

fn run<T: nalgebra::RealField + Copy + Into<f64>>(mode: Mode, algorithm: Algorithm) -> Vec<(f64, Vec<f64>)> {
    let mut controller = WingController::<T>::try_new(presets::wing_robust(mode, algorithm)).unwrap();
    let mut wing = flexwing::Wing::nominal();
    let mut out = Vec::new();
    for k in 0..100 {
        let t = k as f64 * flexwing::TS_PAPER;
        let reference = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
        let x = SVector::<T, 5>::from_fn(|i, _| nalgebra::convert(wing.state()[i]));
        let report = controller.tick(&x, nalgebra::convert(reference));
        let u: f64 = report.command[0].into();
        let gains = controller.tracker_gain().iter().chain(controller.optimizer_gain().iter());
        out.push((u, gains.map(|g| (*g).into()).collect()));
        wing.step(u);
    }
    out
}

#[test]
fn f32_tracks_f64_to_within_f32_rounding_over_100_ticks() {
    for mode in [Mode::TrackerOnly, Mode::TrackerAndOptimizer] {
        for algorithm in [Algorithm::Direct, Algorithm::Modified] {
            let a = run::<f64>(mode, algorithm);
            let b = run::<f32>(mode, algorithm);
            let mut worst = 0.0f64;
            for ((u64_, g64), (u32_, g32)) in a.iter().zip(&b) {
                // Relative to the signal's scale: f32 has 24 bits (6e-8); 100 ticks of learning
                // accumulate a few dozen roundings.
                worst = worst.max((u64_ - u32_).abs() / (1.0 + u64_.abs()));
                for (x, y) in g64.iter().zip(g32) {
                    worst = worst.max((x - y).abs() / (1.0 + x.abs()));
                }
            }
            // Measured 3.2e-7 (Algorithm 1) and 2.0e-6 (Algorithm 2), both modes alike: about twice that.
            let bound = if matches!(algorithm, Algorithm::Direct) { 7e-7 } else { 4e-6 };
            assert!(worst < bound, "{mode:?} {algorithm:?}: worst relative difference {worst:e}");
            assert!(a.last().unwrap().1.iter().any(|g| *g != 0.0), "nothing learned: test would be vacuous");
        }
    }
}
