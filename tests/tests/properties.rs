//! Property tests of the tick on arbitrary inputs (NaN, +-inf, huge, subnormal, any bit pattern):
//! it never panics, the command is always finite and within the actuator limits, the learned
//! weights are always finite, and once the bad inputs stop the controller tracks again.
//!
//! Case counts: 256 cases of arbitrary bit patterns for each precision, 48 cases of fault bursts
//! in closed loop with recovery (each about 4,500 ticks).

use adaptrack::safety::CommandRange;
use adaptrack::{Algorithm, Controller, Mode, Status};
use flexwing::presets::{self, WingConfig, WingController};
use nalgebra::{RealField, SVector};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

const LIMIT: f64 = 20.0;

fn config<T: RealField + Copy>(mode: Mode, algorithm: Algorithm) -> WingConfig<T> {
    let mut c = presets::wing_robust::<T>(mode, algorithm);
    c.actuator.limits = Some(CommandRange {
        lower: SVector::<T, 1>::new(nalgebra::convert(-LIMIT)),
        upper: SVector::<T, 1>::new(nalgebra::convert(LIMIT)),
    });
    c.actuator.rate_limit = Some(SVector::<T, 1>::new(nalgebra::convert(2.0)));
    // Plausible ranges of the wing's states (SI, rad) and of the roll reference.
    let lower = [-200.0, -20.0, -20.0, -std::f64::consts::PI, -4.0 * std::f64::consts::PI];
    c.safety.measurement_lower = SVector::<T, 5>::from_fn(|i, _| nalgebra::convert(lower[i]));
    c.safety.measurement_upper = SVector::<T, 5>::from_fn(|i, _| nalgebra::convert(-lower[i]));
    c.safety.reference_lower = nalgebra::convert(-1.5);
    c.safety.reference_upper = nalgebra::convert(1.5);
    c
}

fn all_weights_finite<T: RealField + Copy>(c: &WingController<T>) -> bool {
    c.tracker().critic_matrix().iter().all(|v| v.is_finite())
        && c.tracker_gain().iter().all(|v| v.is_finite())
        && c.optimizer().critic_matrix().iter().all(|v| v.is_finite())
        && c.optimizer_gain().iter().all(|v| v.is_finite())
}

fn check_tick<T: RealField + Copy + Into<f64>>(
    c: &mut WingController<T>,
    x: [f64; 5],
    r: f64,
) -> Result<Status, TestCaseError> {
    let xt = SVector::<T, 5>::from_fn(|i, _| nalgebra::convert(x[i]));
    let report = c.tick(&xt, nalgebra::convert(r));
    let u: f64 = report.command[0].into();
    prop_assert!(u.is_finite(), "non-finite command {u} for x = {x:?}, r = {r}");
    prop_assert!(u.abs() <= LIMIT, "command {u} beyond the limit");
    prop_assert!(all_weights_finite(c), "non-finite weights after x = {x:?}, r = {r}");
    Ok(report.status)
}

/// Any value a sensor could deliver: normal, zero, subnormal, huge, infinite, NaN.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0f64..3.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(3.4e38), Just(1e20)],
        1 => prop_oneof![Just(f64::MIN_POSITIVE / 8.0), Just(-1e-310), Just(1e-45)],
        1 => any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: RngSeed::Fixed(1), .. ProptestConfig::default() })]

    #[test]
    fn arbitrary_inputs_never_break_the_invariants_f64(
        inputs in proptest::collection::vec((proptest::array::uniform5(wild()), wild()), 1..120),
        mode in prop_oneof![Just(Mode::TrackerOnly), Just(Mode::TrackerAndOptimizer)],
        algorithm in prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)],
    ) {
        let mut c = Controller::try_new(config::<f64>(mode, algorithm)).unwrap();
        for (x, r) in inputs {
            check_tick(&mut c, x, r)?;
        }
    }

    #[test]
    fn arbitrary_inputs_never_break_the_invariants_f32(
        inputs in proptest::collection::vec((proptest::array::uniform5(wild()), wild()), 1..120),
        algorithm in prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)],
    ) {
        let mut c = Controller::try_new(config::<f32>(Mode::TrackerAndOptimizer, algorithm)).unwrap();
        for (x, r) in inputs {
            check_tick(&mut c, x, r)?;
        }
    }
}

/// Closed loop on the paper's wing for `ticks`, corrupting the sensor with `corrupt(k, x, r)`;
/// returns the RMS roll error (degrees, true plant error) over the last second.
fn closed_loop(
    c: &mut WingController<f64>,
    ticks: usize,
    mut corrupt: impl FnMut(usize, &mut [f64; 5], &mut f64),
) -> Result<f64, TestCaseError> {
    let mut wing = flexwing::Wing::nominal();
    let mut tail = flexwing::RmsAccumulator::new();
    for k in 0..ticks {
        let t = k as f64 * flexwing::TS_PAPER;
        let r = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
        let truth = wing.state();
        let (mut x, mut rr) = (truth, r);
        corrupt(k, &mut x, &mut rr);
        check_tick(c, x, rr)?;
        let u = c.last_command()[0];
        if k + 1000 >= ticks {
            tail.push(flexwing::roll_error_deg(r, &truth));
        }
        wing.step(u);
    }
    Ok(tail.rms())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: RngSeed::Fixed(2), .. ProptestConfig::default() })]

    /// Bursts of bad samples during the first 1.5 s, then 3 s of clean samples: the final second
    /// tracks within 0.5 deg of what the same controller does with no bad samples at all.
    #[test]
    fn tracks_again_after_the_bad_inputs_stop(
        bursts in proptest::collection::vec((200usize..1500, 1usize..80, 0usize..6, wild()), 1..8),
        algorithm in prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)],
    ) {
        let cfg = config::<f64>(Mode::TrackerAndOptimizer, algorithm);
        let mut clean = Controller::try_new(cfg).unwrap();
        let clean_rms = closed_loop(&mut clean, 4500, |_, _, _| {})?;
        let mut c = Controller::try_new(cfg).unwrap();
        let mut faults = 0usize;
        let rms = closed_loop(&mut c, 4500, |k, x, r| {
            for &(start, len, which, value) in &bursts {
                if k >= start && k < start + len {
                    // Only values the input checks must catch: non-finite or out of range.
                    let bad = if value.is_finite() && value.abs() < 1e3 { f64::NAN } else { value };
                    if which < 5 { x[which] = bad } else { *r = bad }
                    faults += 1;
                }
            }
        })?;
        prop_assert!(faults > 0);
        prop_assert!(rms <= clean_rms + 0.5, "after faults: {rms} deg vs clean {clean_rms} deg");
    }
}
