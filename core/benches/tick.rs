//! Host benchmarks of one controller tick (criterion): STA1, STA2, OTA1 and OTA2 on the paper's
//! wing (robust preset) in `f32` and `f64`, an 8 x 8 state critic (7 states, 1 control), and the
//! `rls` preset (recursive-least-squares critics, tracker state `[e_k, e_{k-1}, C_{k-1}]`) tracker
//! only and tracker plus optimizer.
//!
//! Each benchmark replays a recorded closed-loop trajectory (the wing's first second from the
//! paper's initial state, nominal reference) through one controller, one sample per iteration, so
//! that every tick sees realistic data and learns. The tick's work does not depend on the data
//! (tests/tests/timing_mcu.rs shows it on the Cortex-M4F), so the figure is that of any tick.
//!
//! Run: `cargo bench -p adaptrack --bench tick` (about a minute); docs/BENCHMARKS.md has the
//! medians.

use std::hint::black_box;
use std::time::Duration;

use adaptrack::{Algorithm, Mode, TickReport};
use criterion::{Criterion, criterion_group, criterion_main};
use flexwing::presets::{self, WingController, WingRlsController};
use nalgebra::{RealField, SVector};

/// Samples recorded per trajectory (1 s at 1 kHz).
const SAMPLES: usize = 1_000;

/// The nominal roll reference, rad.
fn reference(k: usize) -> f64 {
    flexwing::reference::nominal_deg(k as f64 * flexwing::TS_PAPER) * flexwing::RAD_PER_DEG
}

/// The measurements and references a fresh controller, ticked by `tick`, sees in closed loop with
/// the wing.
fn wing_trajectory<T: RealField + Copy>(
    mut tick: impl FnMut(&SVector<T, 5>, T) -> TickReport<T, 1>,
) -> Vec<(SVector<T, 5>, T)> {
    let mut wing = flexwing::Wing::nominal();
    (0..SAMPLES)
        .map(|k| {
            let xs = SVector::<T, 5>::from_fn(|i, _| nalgebra::convert(wing.state()[i]));
            let r: T = nalgebra::convert(reference(k));
            let u: f64 = nalgebra::try_convert(tick(&xs, r).command[0]).unwrap_or(0.0);
            wing.step(u);
            (xs, r)
        })
        .collect()
}

/// Benchmarks one tick of a wing controller (`tick` is its `tick`): a copy of it records the
/// trajectory, the other is measured on it.
fn bench_wing<T: RealField + Copy, C: Clone>(
    c: &mut Criterion,
    name: &str,
    controller: C,
    tick: fn(&mut C, &SVector<T, 5>, T) -> TickReport<T, 1>,
) {
    let mut measured = controller.clone();
    let mut recorder = controller;
    let inputs = wing_trajectory(|x, r| tick(&mut recorder, x, r));
    bench_ticks(c, name, &inputs, |x, r| tick(&mut measured, x, r));
}

/// The 8 x 8 instance: 7 states, 1 control, the wing's tracker on state 5 of a damped chain of
/// integrators, identity weights and critic (as in the timing rig's 8 x 8 run).
type Chain<T> = adaptrack::controller_config_type!(T, 7, 1, 3, 0);

/// The 8 x 8 instance's controller.
type ChainController<T> = adaptrack::controller_type!(T, 7, 1, 3, 0);

fn chain_config<T: RealField + Copy>() -> Chain<T> {
    let base = presets::wing_robust::<T>(Mode::TrackerAndOptimizer, Algorithm::Modified);
    presets::wing_tracker_on(&base, 5)
}

fn chain_trajectory<T: RealField + Copy>() -> Vec<(SVector<T, 7>, T)> {
    let mut c = ChainController::<T>::try_new(chain_config::<T>()).expect("valid config");
    let mut x = SVector::<T, 7>::repeat(nalgebra::convert(0.1));
    let ts: T = nalgebra::convert(1e-3);
    let damping: T = nalgebra::convert(0.5);
    (0..SAMPLES)
        .map(|k| {
            let r: T = nalgebra::convert(0.2 * (k as f64 * 2e-3).sin());
            let u = c.tick(&x, r).command[0];
            let now = x;
            x = SVector::from_fn(|i, _| {
                let next = if i + 1 < 7 { now[i + 1] } else { u };
                now[i] + ts * (next - damping * now[i])
            });
            (now, r)
        })
        .collect()
}

/// Benchmarks one call of `tick`, replaying `inputs` cyclically.
fn bench_ticks<T: Copy, const N: usize, R>(
    c: &mut Criterion,
    name: &str,
    inputs: &[(SVector<T, N>, T)],
    mut tick: impl FnMut(&SVector<T, N>, T) -> R,
) {
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            let (x, r) = &inputs[k];
            k = (k + 1) % inputs.len();
            black_box(tick(black_box(x), black_box(*r)))
        })
    });
}

const MODES: [(&str, Mode, Algorithm); 4] = [
    ("sta1", Mode::TrackerOnly, Algorithm::Direct),
    ("sta2", Mode::TrackerOnly, Algorithm::Modified),
    ("ota1", Mode::TrackerAndOptimizer, Algorithm::Direct),
    ("ota2", Mode::TrackerAndOptimizer, Algorithm::Modified),
];

fn wing_ticks(c: &mut Criterion) {
    for (name, mode, algorithm) in MODES {
        let controller =
            WingController::<f32>::try_new(presets::wing_robust(mode, algorithm)).expect("preset");
        bench_wing(c, &format!("tick/{name}/f32"), controller, WingController::<f32>::tick);
        let controller =
            WingController::<f64>::try_new(presets::wing_robust(mode, algorithm)).expect("preset");
        bench_wing(c, &format!("tick/{name}/f64"), controller, WingController::<f64>::tick);
    }
}

/// The `rls` preset (`flexwing::presets::wing_rls`, as shipped), tracker only and tracker plus optimizer.
fn rls_ticks(c: &mut Criterion) {
    for (name, mode) in [("rls-sta", Mode::TrackerOnly), ("rls-ota", Mode::TrackerAndOptimizer)] {
        let controller = WingRlsController::<f32>::try_new(presets::wing_rls(mode)).expect("preset");
        bench_wing(c, &format!("tick/{name}/f32"), controller, WingRlsController::<f32>::tick);
        let controller = WingRlsController::<f64>::try_new(presets::wing_rls(mode)).expect("preset");
        bench_wing(c, &format!("tick/{name}/f64"), controller, WingRlsController::<f64>::tick);
    }
}

fn critic8x8_ticks(c: &mut Criterion) {
    let mut controller = ChainController::<f32>::try_new(chain_config::<f32>()).expect("valid config");
    bench_ticks(c, "tick/critic8x8/f32", &chain_trajectory::<f32>(), |x, r| controller.tick(x, r));
    let mut controller = ChainController::<f64>::try_new(chain_config::<f64>()).expect("valid config");
    bench_ticks(c, "tick/critic8x8/f64", &chain_trajectory::<f64>(), |x, r| controller.tick(x, r));
}

/// The Q-learning LQT learner on the wing (an 8 x 8 critic, 36 weights; the settings of
/// `flexwing::learner::config` with 0.1 s windows, as in the timing rig's `qlqt` run), replaying
/// the OTA2 controller's trajectory.
fn qlqt_ticks(c: &mut Criterion) {
    fn config<T: adaptrack::Scalar>() -> adaptrack::qlqt::LearnerConfig<T, 5, 2, 0> {
        let t = T::from_f64;
        adaptrack::qlqt::LearnerConfig::<T, 5, 2, 0>::builder(t(1e-3), 3)
            .state_scales([t(40.0), t(2.0), t(1.0), t(0.5), t(0.5)])
            .reference_scale(t(0.4363))
            .reference_frequency(t(0.6283))
            .command_scale(t(20.0))
            .weights(t(0.985), t(1e-4))
            .window(t(0.1))
            .build()
            .expect("valid config")
    }
    fn bench<T: RealField + Copy + adaptrack::Scalar>(c: &mut Criterion, name: &str) {
        let ota2 = presets::wing_robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let mut ota2 = WingController::<T>::try_new(ota2).expect("preset");
        let inputs = wing_trajectory(|x, r| ota2.tick(x, r));
        let mut learner = <adaptrack::learner_type!(T, 5, 2, 0)>::try_new(config::<T>()).expect("valid");
        bench_ticks(c, name, &inputs, |x, r| learner.tick(x, r));
    }
    bench::<f32>(c, "tick/qlqt/f32");
    bench::<f64>(c, "tick/qlqt/f64");
}

criterion_group! {
    name = ticks;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = wing_ticks, critic8x8_ticks, rls_ticks, qlqt_ticks
}
criterion_main!(ticks);
