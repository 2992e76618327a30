//! Property tests of the paper's controller and of the Q-learning LQT learner on wild inputs (NaN,
//! +-inf, huge, subnormal, any bit pattern): the tick never panics, the command is always finite
//! and within the actuator limits, the learned weights and gains are always finite and within
//! their limits, a rejected update never changes what it was refused for, and once the bad inputs
//! stop the controller tracks again. Each property counts the status flags of its ticks and
//! asserts its own coverage ([`adaptrack_tests::coverage`]), so that it cannot pass on ticks that
//! never reach the arithmetic it is about.
//!
//! - Arbitrary inputs through narrowed plausibility ranges (256 cases per precision, 1 to 120
//!   ticks): the range checks; nearly every tick is a fault.
//! - Sparse wild values in closed loop with the shipped configuration (robust preset,
//!   `finite_only` safety, actuator limits +-5 or +-20; 48 cases of 2 s per precision, 4 to 20
//!   events of 1 to 4 ticks): huge finite values are accepted and reach the critic and actor
//!   arithmetic; learned, saturated, rejected and fault ticks each reach a minimum share.
//! - The Q-learning LQT learner on the wing likewise (32 cases of 8 s per precision): every window
//!   verdict (adopted, refused, reverted, excitation-low) reaches a minimum share (in f32, which
//!   refuses the wing's windows, refused and excitation-low only).
//! - Fault bursts and recovery (48 cases of 4.5 s): the last second tracks as the clean run does,
//!   within twice the measured difference.
//!
//! Every case is drawn from a fixed seed.

use adaptrack::safety::CommandRange;
use adaptrack::{Algorithm, Controller, Mode, Status};
use adaptrack_tests::coverage::{Coverage, Path, run_cases};
use adaptrack_tests::wild::{
    CONTROLLER_MINIMUM, CONTROLLER_TICKS, controller_cases, controller_loop, learner_cases, learner_loop,
};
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

/// Cases of the arbitrary-input properties: 1 to 120 ticks of arbitrary measurements and references.
fn arbitrary_ticks() -> impl Strategy<Value = Vec<([f64; 5], f64)>> {
    proptest::collection::vec((proptest::array::uniform5(wild()), wild()), 1..120)
}

/// Arbitrary inputs through the range checks: nearly every tick is a fault (the point of these
/// two: every kind of bad value is caught), measured 97.9 % (f64) and 97.8 % (f32).
#[test]
fn arbitrary_inputs_never_break_the_invariants_f64() {
    let strategy = (
        arbitrary_ticks(),
        prop_oneof![Just(Mode::TrackerOnly), Just(Mode::TrackerAndOptimizer)],
        prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)],
    );
    let coverage = run_cases(256, 1, strategy, |(inputs, mode, algorithm), coverage: &mut Coverage| {
        let mut c = Controller::try_new(config::<f64>(mode, algorithm)).unwrap();
        for (x, r) in inputs {
            coverage.record(check_tick(&mut c, x, r)?);
        }
        Ok(())
    });
    coverage.require("arbitrary f64 inputs", &[(Path::Fault, ARBITRARY_FAULTS)]);
}

#[test]
fn arbitrary_inputs_never_break_the_invariants_f32() {
    let strategy = (arbitrary_ticks(), prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)]);
    let coverage = run_cases(256, 1, strategy, |(inputs, algorithm), coverage: &mut Coverage| {
        let mut c = Controller::try_new(config::<f32>(Mode::TrackerAndOptimizer, algorithm)).unwrap();
        for (x, r) in inputs {
            coverage.record(check_tick(&mut c, x, r)?);
        }
        Ok(())
    });
    coverage.require("arbitrary f32 inputs", &[(Path::Fault, ARBITRARY_FAULTS)]);
}

/// Minimum share of fault ticks of the arbitrary-input properties.
const ARBITRARY_FAULTS: f64 = 0.5;

/// The shipped configuration in closed loop with 4 to 20 short wild events per 2 s (about 0.5 %
/// of the ticks): the arithmetic runs on almost every tick, huge accepted values reach it, and
/// every tick keeps the invariants of [`adaptrack_tests::wild`].
#[test]
fn sparse_wild_values_in_closed_loop_keep_every_invariant_f64() {
    let coverage = run_cases(48, 5, controller_cases(CONTROLLER_TICKS, 4..20), |case, coverage| {
        controller_loop::<f64>(&case, CONTROLLER_TICKS, coverage)
    });
    coverage.require("sparse wild values, f64", &CONTROLLER_MINIMUM);
}

#[test]
fn sparse_wild_values_in_closed_loop_keep_every_invariant_f32() {
    let coverage = run_cases(48, 6, controller_cases(CONTROLLER_TICKS, 4..20), |case, coverage| {
        controller_loop::<f32>(&case, CONTROLLER_TICKS, coverage)
    });
    coverage.require("sparse wild values, f32", &CONTROLLER_MINIMUM);
}

/// Ticks of each learner run: 8 s (windows of 0.25 s to 1 s: the window grows with the annealed
/// horizon, and stays short while nothing is adopted).
const LEARNER_TICKS: usize = 8000;

/// The Q-learning LQT learner (the wing's configuration, shipped safety) in closed loop with 2 to
/// 12 short wild events per 8 s: finite, bounded gains and command on every tick, and the
/// supervisor's every verdict reached (in f64; f32 refuses the wing's windows, see
/// [`F32_VERDICTS`]).
#[test]
fn the_q_learner_keeps_every_invariant_with_sparse_wild_values_f64() {
    let coverage = run_cases(32, 7, learner_cases(LEARNER_TICKS, 2..12), |case, coverage| {
        learner_loop::<f64>(&case, LEARNER_TICKS, coverage)
    });
    coverage.require("the Q-learner with sparse wild values, f64", &learner_minimum(F64_VERDICTS));
}

#[test]
fn the_q_learner_keeps_every_invariant_with_sparse_wild_values_f32() {
    let coverage = run_cases(32, 8, learner_cases(LEARNER_TICKS, 2..12), |case, coverage| {
        learner_loop::<f32>(&case, LEARNER_TICKS, coverage)
    });
    coverage.require("the Q-learner with sparse wild values, f32", &learner_minimum(F32_VERDICTS));
}

/// Minimum shares of the learner properties: ticks that learned and were faults, about half of
/// what both precisions measure (f64 / f32: 84.2 / 99.7 %, 0.047 / 0.084 %), and per precision
/// the saturated ticks and the window verdicts (one tick in 1000).
fn learner_minimum(verdicts: [f64; 5]) -> [(Path, f64); 7] {
    let [saturated, adopted, refused, reverted, excitation_low] = verdicts;
    [
        (Path::Learned, 0.42),
        (Path::Saturated, saturated),
        (Path::Fault, 0.00015),
        (Path::Adopted, adopted),
        (Path::Refused, refused),
        (Path::Reverted, reverted),
        (Path::ExcitationLow, excitation_low),
    ]
}

/// Minimum shares of saturated ticks and of ticks with each window verdict, adopted, refused,
/// reverted and excitation-low, about half of the measured f64 shares: 18.3, 0.080, 0.021, 0.018,
/// 0.0031 % (15.7, 0.080, 0.025, 0.012, 0.010 % before a window held at a limit while its cost
/// rose failed its gain: more trials reverted, fewer windows reach the excitation test).
const F64_VERDICTS: [f64; 5] = [0.078, 0.0004, 0.0001, 0.00006, 0.000015];
/// The same for f32, whose excitation floor (1e-6: below it f32 measures rounding noise) refuses
/// the wing's windows (docs/REPRODUCTION.md): measured 0 saturated, 0 adopted, 270 refused,
/// 0 reverted and 754 excitation-low ticks of 256 000. Until the window grew with the annealed
/// horizon the zero gain let the wing roll for a full second, and a few windows' rounding noise
/// passed the floor (0.635 % saturated, 2 adopted, 1 reverted); now no case adopts, as in
/// host-sim's f32 runs on the wing, so the adoption, revert and saturation paths (the same
/// generic code) are required in f64 only.
const F32_VERDICTS: [f64; 5] = [0.0, 0.0, 0.0005, 0.0, 0.0014];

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
    /// tracks within 0.01 deg (Algorithm 2) or 0.15 deg (Algorithm 1) of what the same controller
    /// does with no bad samples at all.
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
        // Measured over the 48 cases: at most 0.0049 deg (Algorithm 2) and 0.072 deg (Algorithm 1)
        // above the clean run's 0.21 deg; the bound is about twice that.
        let slack = match algorithm { Algorithm::Modified => 0.01, _ => 0.15 };
        prop_assert!(rms <= clean_rms + slack, "after faults: {rms} deg vs clean {clean_rms} deg");
    }
}
