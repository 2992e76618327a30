//! Closed loops on the paper's wing with sparse wild sensor values, shared by the float and the
//! fixed-point property tests: the controller (or the Q-learning LQT learner) runs with the
//! shipped configuration (presets, `SafetyConfig::finite_only`: huge finite values are accepted
//! and reach the learning arithmetic) plus actuator limits, the wing from `flexwing` steps between
//! ticks, and a few short events replace one sensor entry or the reference with a wild value.
//!
//! Every tick is checked: the command is finite and within the actuator limits; every learned
//! weight and gain is finite and within its configured limit; a tick whose update was rejected
//! (or skipped) leaves what it rejected exactly as it was. Every tick's status is counted into a
//! [`Coverage`].

use adaptrack::qlqt::PolicyGain;
use adaptrack::safety::{CommandRange, LimitedLearning};
use adaptrack::{Algorithm, Mode, Scalar, Status};
use flexwing::learner::WingLearner;
use flexwing::presets::{self, WingController};
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

use crate::coverage::{Coverage, Path};

/// One wild event: from tick `start`, for `len` ticks, entry `which` of the measurement (0 to 4)
/// or the reference (5) reads `value`.
#[derive(Clone, Copy, Debug)]
pub struct Event {
    /// First tick.
    pub start: usize,
    /// Ticks.
    pub len: usize,
    /// The entry replaced.
    pub which: usize,
    /// What it reads.
    pub value: f64,
}

/// A value a broken sensor could deliver: non-finite (a fault), huge but finite (accepted by
/// `finite_only`, so it reaches the arithmetic: squares overflow, updates leave their limits),
/// moderately off, tiny or subnormal, plausible but wrong, or any bit pattern.
pub fn wild_value() -> impl Strategy<Value = f64> {
    let signed = |v: f64, neg: bool| if neg { -v } else { v };
    prop_oneof![
        2 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
        2 => (prop_oneof![Just(f64::MAX), Just(1e300), Just(3.4e38), Just(1e20)], any::<bool>())
            .prop_map(move |(v, n)| signed(v, n)),
        2 => (3.0f64..12.0, any::<bool>()).prop_map(move |(e, n)| signed(10f64.powf(e), n)),
        1 => prop_oneof![Just(0.0), Just(f64::MIN_POSITIVE / 8.0), Just(-1e-310), Just(1e-45)],
        1 => -10.0f64..10.0,
        1 => any::<f64>(),
    ]
}

/// `count` events within the first `ticks` ticks, 1 to 4 ticks long.
pub fn events(ticks: usize, count: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Event>> {
    proptest::collection::vec(
        (0..ticks, 1usize..5, 0usize..6, wild_value()).prop_map(|(start, len, which, value)| Event {
            start,
            len,
            which,
            value,
        }),
        count,
    )
}

/// Applies the events active at tick `k` to the measurement `x` and the reference `r`.
fn corrupt(events: &[Event], k: usize, x: &mut [f64; 5], r: &mut f64) {
    for e in events.iter().filter(|e| k >= e.start && k < e.start + e.len) {
        match x.get_mut(e.which) {
            Some(v) => *v = e.value,
            None => *r = e.value,
        }
    }
}

/// The nominal reference at tick `k` (rad).
fn reference(k: usize) -> f64 {
    flexwing::reference::nominal_deg(k as f64 * flexwing::TS_PAPER) * flexwing::RAD_PER_DEG
}

fn convert<T: Scalar>(x: &[f64; 5]) -> SVector<T, 5> {
    SVector::<T, 5>::from_fn(|i, _| T::from_f64(x[i]))
}

fn within<T: Scalar, const R: usize, const C: usize>(m: &SMatrix<T, R, C>, limit: f64) -> bool {
    m.iter().all(|v| v.is_finite() && v.to_f64().abs() <= limit)
}

/// Ticks of each closed loop of the paper's controller (2 s: the trackers converge within 0.45 s).
pub const CONTROLLER_TICKS: usize = 2000;

/// Minimum shares of the paths of [`controller_loop`] over [`controller_cases`] with 4 to 20
/// events, about half of what each precision measures (f64 / f32 / I32F32): learned 73.3 / 72.7 /
/// 72.7 %, saturated 59.5 / 63.6 / 60.0 % (half the cases saturate at +-5, where most ticks are
/// clipped), rejected 20.4 / 28.5 / 23.9 % (mostly Algorithm 1 learning from clipped samples,
/// whose critic then fails its checks on most ticks; the wild values add a few ticks each),
/// faults 0.36 / 0.61 / 0.70 %.
pub const CONTROLLER_MINIMUM: [(Path, f64); 4] =
    [(Path::Learned, 0.35), (Path::Saturated, 0.3), (Path::Rejected, 0.1), (Path::Fault, 0.0015)];

/// A case of the paper's controller: its mode and algorithm, the actuator's limit (+-), rate
/// limit and what it learns from limited samples, and the wild events.
#[derive(Clone, Debug)]
pub struct ControllerCase {
    /// Tracker only, or tracker and optimizer.
    pub mode: Mode,
    /// Algorithm 1 or 2.
    pub algorithm: Algorithm,
    /// Saturation at +-limit.
    pub limit: f64,
    /// Largest change of the command per tick, if any.
    pub rate_limit: Option<f64>,
    /// Learn from limited samples (`LearnApplied`) or not (`Freeze`).
    pub learn_limited: bool,
    /// The wild events.
    pub events: Vec<Event>,
}

/// Cases of [`controller_loop`] with `count` events over `ticks` ticks.
pub fn controller_cases(
    ticks: usize,
    count: std::ops::Range<usize>,
) -> impl Strategy<Value = ControllerCase> {
    (
        prop_oneof![Just(Mode::TrackerOnly), Just(Mode::TrackerAndOptimizer)],
        prop_oneof![Just(Algorithm::Direct), Just(Algorithm::Modified)],
        prop_oneof![Just(5.0), Just(20.0)],
        prop_oneof![Just(None), Just(Some(2.0))],
        any::<bool>(),
        events(ticks, count),
    )
        .prop_map(|(mode, algorithm, limit, rate_limit, learn_limited, events)| ControllerCase {
            mode,
            algorithm,
            limit,
            rate_limit,
            learn_limited,
            events,
        })
}

/// The weights one tick may change, as they were before it.
struct Weights<T: Scalar> {
    tracker_critic: SMatrix<T, 4, 4>,
    tracker_gain: SMatrix<T, 1, 3>,
    optimizer_critic: SMatrix<T, 6, 6>,
    optimizer_gain: SMatrix<T, 1, 5>,
}

impl<T: Scalar> Weights<T> {
    fn of(c: &WingController<T>) -> Self {
        Self {
            tracker_critic: *c.tracker().critic_matrix(),
            tracker_gain: *c.tracker_gain(),
            optimizer_critic: *c.optimizer().critic_matrix(),
            optimizer_gain: *c.optimizer_gain(),
        }
    }
}

/// Runs the paper's controller (robust preset in `T`, shipped safety, the case's actuator
/// protection) for `ticks` ticks on the nominal wing with the case's events, checking every tick
/// and counting its status into `coverage`.
pub fn controller_loop<T: Scalar>(
    case: &ControllerCase,
    ticks: usize,
    coverage: &mut Coverage,
) -> Result<(), TestCaseError> {
    let mut config = presets::wing_robust::<T>(case.mode, case.algorithm);
    let limit = T::from_f64(case.limit);
    config.actuator.limits =
        Some(CommandRange { lower: SVector::<T, 1>::new(-limit), upper: SVector::<T, 1>::new(limit) });
    config.actuator.rate_limit = case.rate_limit.map(|r| SVector::<T, 1>::new(T::from_f64(r)));
    config.actuator.limited_learning =
        if case.learn_limited { LimitedLearning::LearnApplied } else { LimitedLearning::Freeze };
    let critic_limit = config.tracker.learning.critic_limit.to_f64();
    let gain_limit = config.tracker.learning.gain_limit.to_f64();
    let mut c = WingController::<T>::try_new(config).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
    let mut wing = flexwing::Wing::nominal();
    for k in 0..ticks {
        let (mut x, mut r) = (wing.state(), reference(k));
        corrupt(&case.events, k, &mut x, &mut r);
        let before = Weights::of(&c);
        let report = c.tick(&convert::<T>(&x), T::from_f64(r));
        let s = report.status;
        let u = report.command[0];
        let at = || format!("tick {k}, x = {x:?}, r = {r}, status {s}");
        prop_assert!(u.is_finite() && u.to_f64().abs() <= case.limit, "command {} at {}", u.to_f64(), at());
        let after = Weights::of(&c);
        prop_assert!(
            within(&after.tracker_critic, critic_limit) && within(&after.optimizer_critic, critic_limit),
            "a critic left its limit at {}",
            at()
        );
        prop_assert!(
            within(&after.tracker_gain, gain_limit) && within(&after.optimizer_gain, gain_limit),
            "a gain left its limit at {}",
            at()
        );
        let skipped = s.contains(Status::LEARNING_SKIPPED);
        let kept = |flags: Status| skipped || s.intersects(flags);
        if kept(Status::TRACKER_CRITIC_REJECTED) {
            prop_assert_eq!(
                after.tracker_critic,
                before.tracker_critic,
                "rejected tracker critic changed at {}",
                at()
            );
        }
        if kept(Status::OPTIMIZER_CRITIC_REJECTED) {
            prop_assert_eq!(
                after.optimizer_critic,
                before.optimizer_critic,
                "rejected state critic changed at {}",
                at()
            );
        }
        if kept(Status::TRACKER_ACTOR_REJECTED | Status::TRACKER_GUARD) {
            prop_assert_eq!(
                after.tracker_gain,
                before.tracker_gain,
                "rejected tracker gain changed at {}",
                at()
            );
        }
        if kept(Status::OPTIMIZER_ACTOR_REJECTED | Status::OPTIMIZER_GUARD) {
            prop_assert_eq!(
                after.optimizer_gain,
                before.optimizer_gain,
                "rejected optimizer gain changed at {}",
                at()
            );
        }
        coverage.record(s);
        wing.step(u.to_f64());
    }
    Ok(())
}

/// A case of the Q-learning LQT learner: the command limit (+-) and the wild events.
#[derive(Clone, Debug)]
pub struct LearnerCase {
    /// Saturation at +-limit.
    pub limit: f64,
    /// The wild events.
    pub events: Vec<Event>,
}

/// Cases of [`learner_loop`] with `count` events over `ticks` ticks.
pub fn learner_cases(ticks: usize, count: std::ops::Range<usize>) -> impl Strategy<Value = LearnerCase> {
    (prop_oneof![Just(5.0), Just(20.0)], events(ticks, count))
        .prop_map(|(limit, events)| LearnerCase { limit, events })
}

fn gain_within<T: Scalar>(g: &PolicyGain<T, 5, 2, 0>, limit: f64) -> bool {
    within(&g.state, limit) && within(&g.reference, limit) && within(&g.integral, limit)
}

/// Runs the Q-learning LQT learner (`flexwing::learner::config` in `T`, 1 s windows, as host-sim
/// runs it; shipped safety, the case's command limit) for `ticks` ticks on the nominal wing with the
/// case's events, checking every tick: the command finite and within the limit, the gain in force
/// and the good gain finite (and, physical, within the supervisor's limit times the largest unit
/// scale), the probing amplitude finite; a window whose gain was refused or not excited enough
/// keeps the gain, a revert restores the last good gain, a reset (`GAIN_RESET`) the initial one.
pub fn learner_loop<T: Scalar>(
    case: &LearnerCase,
    ticks: usize,
    coverage: &mut Coverage,
) -> Result<(), TestCaseError> {
    let omega = 2.0 * std::f64::consts::PI / 10.0;
    let mut config = flexwing::learner::config::<T>(flexwing::TS_PAPER, omega, 1.0, None)
        .map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
    let limit = T::from_f64(case.limit);
    config.actuator.limits =
        Some(CommandRange { lower: SVector::<T, 1>::new(-limit), upper: SVector::<T, 1>::new(limit) });
    // Physical gains are the scaled ones times command scale / state scale (at most 20 / (25 deg) = 46).
    let gain_limit = config.supervisor.gain_limit.to_f64() * 50.0;
    let mut learner = WingLearner::<T>::try_new(config).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
    let mut wing = flexwing::Wing::nominal();
    let initial = learner.gain();
    for k in 0..ticks {
        let (mut x, mut r) = (wing.state(), reference(k));
        corrupt(&case.events, k, &mut x, &mut r);
        let (gain_before, good_before) = (learner.gain(), learner.good_gain());
        let report = learner.tick(&convert::<T>(&x), T::from_f64(r));
        let s = report.status;
        let u = report.command;
        let at = || format!("tick {k}, x = {x:?}, r = {r}, status {s}");
        prop_assert!(u.is_finite() && u.to_f64().abs() <= case.limit, "command {} at {}", u.to_f64(), at());
        prop_assert!(
            gain_within(&learner.gain(), gain_limit) && gain_within(&learner.good_gain(), gain_limit),
            "a gain left its limit at {}",
            at()
        );
        prop_assert!(learner.probing_amplitude().is_finite(), "probing amplitude at {}", at());
        let gain = learner.gain();
        if s.contains(Status::GAIN_RESET) {
            prop_assert!(
                gain == initial && learner.good_gain() == initial,
                "a reset did not restore the initial gain at {}",
                at()
            );
        } else if s.contains(Status::GAIN_REVERTED) {
            prop_assert!(gain == good_before, "a revert did not restore the good gain at {}", at());
        } else if s.intersects(Status::GAIN_REFUSED | Status::EXCITATION_LOW) {
            prop_assert!(gain == gain_before, "a refused gain changed the gain at {}", at());
        } else if !s.contains(Status::GAIN_ADOPTED) {
            prop_assert!(gain == gain_before, "the gain changed outside a window's end at {}", at());
        }
        coverage.record(s);
        wing.step(u.to_f64());
    }
    Ok(())
}
