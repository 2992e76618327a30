//! # adaptrack-timing
//!
//! The runs whose every tick the timing firmware measures (see `README.md`): board-independent,
//! `no_std`, safe, and unit-tested on the host as well as built for `thumbv7em-none-eabihf`.
//!
//! There are eight runs, one per controller shape: STA1, STA2, OTA1 and OTA2 on the paper's
//! flexible wing (robust preset: 4 x 4 tracker critic, and 6 x 6 state critic for OTA), an 8 x 8
//! state critic (7 states, 1 control) on a damped chain of integrators, and the `rls` preset on the
//! wing (recursive-least-squares critics, a tracker state of two errors and the last command),
//! tracker only and tracker plus optimizer, and the Q-learning LQT learner on the wing. Each run
//! is three segments of [`SEGMENT_TICKS`] ticks, each segment a fresh controller of the run's
//! type (so the same compiled `tick`), configured so that the segment passes through one
//! condition that could make a tick cheaper or dearer:
//! - [`Segment::Steady`]: the robust preset with limits too wide ever to act: the transient, then
//!   steady learning with both loops learning;
//! - [`Segment::Saturation`]: tight actuator limits ([`TIGHT_LIMIT`]) that clip the command in the
//!   transient and at the reference's peaks, and not in between;
//! - [`Segment::Guard`]: the control-entry guard raised, with `reject_guard_failure` off, so that
//!   learning pushes `H_cc` below it part-way through the segment (the actor step is skipped from
//!   then on) — the tracker's guard in every run, the state critic's too in every run with an
//!   optimizer.
//!
//! Every segment also gets the same bad input ([`fault_at`]): NaN, +inf and -inf in the
//! measurement, a NaN burst longer than the hold time (held, then neutral), and a NaN reference.
//!
//! Why segments: with one controller, a guard that fires part-way through also freezes the actor for
//! good, and the run then saturates on nearly every tick; separate segments keep each condition
//! next to plenty of ticks without it. The configurations differ only in numbers (limits, guards,
//! initial weights), never in which code runs: every segment has `limits: Some(..)`, no rate limit,
//! the run's mode and algorithm.
//!
//! [`drive`] runs one segment of any controller ([`RunController`]), calling the caller's `timed`
//! closure for each tick, so that the firmware can put its instruction-count markers around
//! exactly the controller's `tick`.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub use adaptrack_timing_scenario::markers;

pub mod qlqt_f64;

use adaptrack::safety::{ActuatorConfig, CommandRange};
use adaptrack::{
    Algorithm, ConfigError, Controller, ControllerConfig, CriticUpdate, Mode, Status, TickReport,
};
use flexwing::presets::{self, WingConfig, WingController, WingRlsConfig, WingRlsController};
use nalgebra::{SMatrix, SVector};

pub use adaptrack_timing_scenario::{
    Fault, GUARD_SEGMENT_WEIGHT, OPTIMIZER_GUARD, OPTIMIZER_INITIAL_GAIN, SEGMENT_TICKS, STEP_AT, Segment,
    TIGHT_LIMIT, TRACKER_GUARD, WIDE_LIMIT, WING_STEP_DEG, fault_at,
};

/// States of the 8 x 8 run's plant.
pub const CHAIN_STATES: usize = 7;

/// The state the 8 x 8 run's tracker follows: the second from the driven end of the chain.
pub const CHAIN_TRACKED: usize = 5;

/// The 8 x 8 run's reference step in the guard segment.
pub const CHAIN_STEP: f32 = 0.2;

/// The `rls` runs' initial state-critic covariance `P_0 = p0 I`, instead of the preset's 1e10 (its
/// trace bound stays 1e6 p0). In `f32` the preset's state critic does not learn: from
/// `P_0 = 1e10 I` the covariance update loses positive definiteness within a few ticks (the wing's
/// states span `v_l` ~ 40 m/s to angles ~ 0.01 rad, so the basis spans seven orders of magnitude),
/// the covariance resets and the candidate critics fail the guard, and 99 % of the ticks of the
/// nominal wing are `OPTIMIZER_CRITIC_REJECTED` (in `f64` none are). The run would then hardly ever
/// commit a learned critic; with this value it does on most ticks. Numbers only: the same code runs.
pub const RLS_STATE_COVARIANCE: f32 = 1.0;

/// The `rls` runs' state actor gain bound, instead of the preset's 0.1 per SI unit: with the critic
/// learning (see [`RLS_STATE_COVARIANCE`]), its greedy gain leaves 0.1 within the first second and
/// most actor steps would be refused (`OPTIMIZER_ACTOR_REJECTED` on 70 to 80 % of the steady segment).
pub const RLS_STATE_GAIN_LIMIT: f32 = 1.0;

/// The 8 x 8 run's controller: 7 states, 1 control, an 8 x 8 state critic, the wing's tracker.
pub type ChainController = adaptrack::controller_type!(f32, CHAIN_STATES, 1, 3, 0);

/// The 8 x 8 run's configuration.
pub type ChainConfig = adaptrack::controller_config_type!(f32, CHAIN_STATES, 1, 3, 0);

/// The eight measured runs, in the order the firmware runs them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Run {
    /// Standalone tracker, Algorithm 1 (4 x 4 tracker critic only).
    Sta1,
    /// Standalone tracker, Algorithm 2.
    Sta2,
    /// Tracker and optimizer, Algorithm 1 (4 x 4 and 6 x 6 critics).
    Ota1,
    /// Tracker and optimizer, Algorithm 2.
    Ota2,
    /// Tracker and optimizer, Algorithm 2, with an 8 x 8 state critic (7 states + 1 control).
    Critic8x8,
    /// The `rls` preset, tracker only: a recursive-least-squares 4 x 4 tracker critic (10 weights)
    /// over `[e_k, e_{k-1}, C_{k-1}; C_k]`.
    RlsSta,
    /// The `rls` preset, tracker and optimizer: recursive-least-squares 4 x 4 and 6 x 6 critics (10
    /// and 21 weights), the optimizer's probing noise on.
    RlsOta,
    /// The Q-learning LQT learner (`adaptrack::qlqt`) on the wing: an 8 x 8 critic over
    /// `[x; w; u]`, 36 weights evaluated by square-root least squares, 0.1 s windows (so that each
    /// segment ends ten of them: the supervisor's decisions are measured too).
    Qlqt,
    /// The same learner evaluating its policies through an identified model
    /// (`adaptrack::qlqt::model`: a 7 x 7 factor over `[x; u; 1]`, one Smith doubling of the
    /// 7 x 7 Lyapunov sum a tick), 0.1 s windows.
    QlqtModel,
}

impl Run {
    /// Every run, in order.
    pub const ALL: [Run; 9] = [
        Run::Sta1,
        Run::Sta2,
        Run::Ota1,
        Run::Ota2,
        Run::Critic8x8,
        Run::RlsSta,
        Run::RlsOta,
        Run::Qlqt,
        Run::QlqtModel,
    ];

    /// The name printed by the firmware and used by the tests.
    pub fn label(self) -> &'static str {
        match self {
            Run::Sta1 => "sta1",
            Run::Sta2 => "sta2",
            Run::Ota1 => "ota1",
            Run::Ota2 => "ota2",
            Run::Critic8x8 => "critic8x8",
            Run::RlsSta => "rls-sta",
            Run::RlsOta => "rls-ota",
            Run::Qlqt => "qlqt",
            Run::QlqtModel => "qlqt-model",
        }
    }

    /// The mode of the run.
    pub fn mode(self) -> Mode {
        match self {
            Run::Sta1 | Run::Sta2 | Run::RlsSta => Mode::TrackerOnly,
            Run::Ota1 | Run::Ota2 | Run::Critic8x8 | Run::RlsOta => Mode::TrackerAndOptimizer,
            // Not a paper controller: reported as a learner without the paper's tracker.
            Run::Qlqt | Run::QlqtModel => Mode::OptimizerOnly,
        }
    }

    /// The gradient algorithm of the run's critics (Algorithm 1 or 2); the `rls` runs' critics
    /// learn by recursive least squares, and the learner is no paper controller (Algorithm 2 for
    /// both, never used).
    pub fn algorithm(self) -> Algorithm {
        match self {
            Run::Sta1 | Run::Ota1 => Algorithm::Direct,
            Run::Sta2
            | Run::Ota2
            | Run::Critic8x8
            | Run::RlsSta
            | Run::RlsOta
            | Run::Qlqt
            | Run::QlqtModel => Algorithm::Modified,
        }
    }

    /// The actuator limit of the run's saturation segment: [`CHAIN_TIGHT_LIMIT`] for the 8 x 8 run
    /// (the chain's commands are smaller than the wing's), [`TIGHT_LIMIT`] otherwise.
    pub fn tight_limit(self) -> f32 {
        match self {
            Run::Critic8x8 => CHAIN_TIGHT_LIMIT,
            _ => TIGHT_LIMIT as f32,
        }
    }

    /// The actuator limit of one segment of the run.
    pub fn limit(self, segment: Segment) -> f32 {
        match segment {
            Segment::Saturation => self.tight_limit(),
            Segment::Steady | Segment::Guard => WIDE_LIMIT as f32,
        }
    }

    /// True if the run's state critic learns (tracker and optimizer).
    pub fn has_optimizer(self) -> bool {
        self.mode() == Mode::TrackerAndOptimizer
    }

    /// The flags one segment of this run must show on some ticks and not on others (so that the
    /// measurement is not vacuous), besides the bad-input flags every segment shows.
    pub fn condition(self, segment: Segment) -> Status {
        if matches!(self, Run::Qlqt | Run::QlqtModel) {
            // The learner has no per-tick guard; its guard segment refuses every window's gain
            // (checked by the host test through GAIN_REFUSED).
            return match segment {
                Segment::Saturation => Status::SATURATED,
                Segment::Steady | Segment::Guard => Status::NONE,
            };
        }
        match (segment, self.has_optimizer()) {
            (Segment::Steady, _) => Status::NONE,
            (Segment::Saturation, _) => Status::SATURATED,
            (Segment::Guard, false) => Status::TRACKER_GUARD,
            (Segment::Guard, true) => {
                Status::from_bits(Status::TRACKER_GUARD.bits() | Status::OPTIMIZER_GUARD.bits())
            }
        }
    }
}

/// The bad-input flags every segment must show on some ticks.
pub const FAULT_FLAGS: [Status; 5] = [
    Status::MEASUREMENT_FAULT,
    Status::REFERENCE_FAULT,
    Status::HOLDING,
    Status::NEUTRAL,
    Status::LEARNING_SKIPPED,
];

/// Actuator limits `[-limit, limit]`, no rate limit.
fn limits(limit: f32) -> ActuatorConfig<f32, 1> {
    ActuatorConfig {
        limits: Some(CommandRange {
            lower: SVector::<f32, 1>::new(-limit),
            upper: SVector::<f32, 1>::new(limit),
        }),
        ..ActuatorConfig::unlimited()
    }
}

/// Sets a run's configuration up for one segment: the segment's actuator limits ([`Run::limit`])
/// and, in the guard segment, raised guards in both loops: the tracker's at [`TRACKER_GUARD`]
/// (just below the control entry of both presets' initial tracker critic, 1), the state critic's
/// at [`OPTIMIZER_GUARD`] with its control entry at twice the guard, the optimizer's gain on the
/// tracked state at [`OPTIMIZER_INITIAL_GAIN`] and its weights at [`GUARD_SEGMENT_WEIGHT`];
/// critic updates that fail the guard are committed (`reject_guard_failure` off), so the guard
/// then fires. The same for every controller size (N states, NE errors, NC past commands, state
/// critic size D = N + 1) and critic, so that the segments of a run differ only in numbers.
fn for_segment<
    const N: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    CX,
    CE,
>(
    mut config: ControllerConfig<f32, N, 1, D, NE, NC, NS, DE, CX, CE>,
    run: Run,
    segment: Segment,
) -> ControllerConfig<f32, N, 1, D, NE, NC, NS, DE, CX, CE> {
    config.actuator = limits(run.limit(segment));
    if segment != Segment::Guard {
        return config;
    }
    config.tracker.learning.control_guard = TRACKER_GUARD as f32;
    config.tracker.learning.reject_guard_failure = false;
    let optimizer = &mut config.optimizer;
    optimizer.learning.control_guard = OPTIMIZER_GUARD as f32;
    optimizer.learning.reject_guard_failure = false;
    optimizer.state_weight = SMatrix::identity() * GUARD_SEGMENT_WEIGHT as f32;
    optimizer.control_weight = SMatrix::identity() * GUARD_SEGMENT_WEIGHT as f32;
    if let Some(cc) = optimizer.initial_critic.get_mut((N, N)) {
        *cc = 2.0 * OPTIMIZER_GUARD as f32;
    }
    if let Some(k) = optimizer.initial_gain.get_mut(config.tracker.tracked_state) {
        *k = OPTIMIZER_INITIAL_GAIN as f32;
    }
    config
}

/// The wing's configuration for one segment of a run (STA1 to OTA2): the robust preset, with the
/// segment's limits and, in the guard segment, the raised guards (module docs).
pub fn wing_config(run: Run, segment: Segment) -> WingConfig<f32> {
    for_segment(presets::wing_robust::<f32>(run.mode(), run.algorithm()), run, segment)
}

/// The wing's configuration for one segment of an `rls` run ([`Run::RlsSta`], [`Run::RlsOta`]):
/// the `rls` preset (`flexwing::presets::wing_rls`) in the run's mode, with the state critic's initial
/// covariance [`RLS_STATE_COVARIANCE`] and the state actor's gain bound [`RLS_STATE_GAIN_LIMIT`]
/// (so that in `f32` its state critic learns at all), and the segment's limits and guards.
pub fn rls_config(run: Run, segment: Segment) -> WingRlsConfig<f32> {
    let mut config = presets::wing_rls::<f32>(run.mode());
    let rls = &mut config.optimizer.learning.critic;
    rls.initial_covariance = RLS_STATE_COVARIANCE;
    rls.max_covariance_trace = RLS_STATE_COVARIANCE * 1e6;
    config.optimizer.learning.gain_limit = RLS_STATE_GAIN_LIMIT;
    for_segment(config, run, segment)
}

/// The 8 x 8 run's configuration for one segment: the wing's tracker (robust preset, Algorithm 2)
/// on state [`CHAIN_TRACKED`] of the chain, identity state weight and critic, unit control weight,
/// the segment's limits and guards.
pub fn chain_config(segment: Segment) -> ChainConfig {
    let config = presets::wing_tracker_on(&wing_config(Run::Ota2, Segment::Steady), CHAIN_TRACKED);
    for_segment(config, Run::Critic8x8, segment)
}

/// The 8 x 8 run's tight limit (its commands are smaller than the wing's).
pub const CHAIN_TIGHT_LIMIT: f32 = 2.0;

/// A plant the runs can drive: its measured state, one step with the applied command, and the
/// reference at each tick.
pub trait Plant<const N: usize> {
    /// The state as the controller measures it.
    fn measure(&self) -> SVector<f32, N>;
    /// Advances one sample with the applied command.
    fn step(&mut self, command: f32);
    /// The reference for the tracked state at tick `k` (the tracked state's units).
    fn reference(&self, k: u32) -> f32;
}

/// The paper's wing (f64, Ts = 1 ms).
#[derive(Clone, Copy, Debug)]
pub struct WingPlant {
    wing: flexwing::Wing,
    step: bool,
}

impl WingPlant {
    /// From the paper's initial state, tracking the nominal reference `25 sin(2 pi t / 10)` deg.
    pub fn nominal() -> Self {
        Self { wing: flexwing::Wing::nominal(), step: false }
    }

    /// At rest (X = 0) with a zero reference until tick [`STEP_AT`], then a step of
    /// [`WING_STEP_DEG`]: exact zeros before the step, the critics move after it.
    pub fn at_rest_then_step() -> Self {
        let wing = flexwing::Wing::new(flexwing::A_PAPER, flexwing::B_PAPER, [0.0; flexwing::STATES]);
        Self { wing, step: true }
    }

    /// The plant of a segment: at rest then a step in the guard segment, nominal otherwise.
    pub fn for_segment(segment: Segment) -> Self {
        match segment {
            Segment::Guard => Self::at_rest_then_step(),
            Segment::Steady | Segment::Saturation => Self::nominal(),
        }
    }
}

impl Plant<5> for WingPlant {
    fn measure(&self) -> SVector<f32, 5> {
        let x = self.wing.state();
        SVector::from_fn(|i, _| x.get(i).copied().unwrap_or(0.0) as f32)
    }

    fn step(&mut self, command: f32) {
        self.wing.step(f64::from(command));
    }

    fn reference(&self, k: u32) -> f32 {
        let t = f64::from(k) * flexwing::TS_PAPER;
        let deg = if self.step {
            flexwing::reference::step_deg(t, f64::from(STEP_AT) * flexwing::TS_PAPER, WING_STEP_DEG)
        } else {
            flexwing::reference::nominal_deg(t)
        };
        (deg * flexwing::RAD_PER_DEG) as f32
    }
}

/// A damped chain of 7 integrators driven at its end, in f32, Ts = 1 ms:
/// `x_i += Ts (x_{i+1} - 0.5 x_i)` and `x_6 += Ts (u - 0.5 x_6)`; the reference `0.2 sin(2 t)`
/// for state [`CHAIN_TRACKED`] (or, in the guard segment, at rest then a step of [`CHAIN_STEP`] at
/// [`STEP_AT`]).
#[derive(Clone, Copy, Debug)]
pub struct ChainPlant {
    x: SVector<f32, CHAIN_STATES>,
    step: bool,
}

impl ChainPlant {
    /// The chain at `x = 0.1` in every state, tracking the sinusoid.
    pub fn new() -> Self {
        Self { x: SVector::repeat(0.1), step: false }
    }

    /// The plant of a segment: at rest then a step in the guard segment, [`ChainPlant::new`]
    /// otherwise.
    pub fn for_segment(segment: Segment) -> Self {
        match segment {
            Segment::Guard => Self { x: SVector::zeros(), step: true },
            Segment::Steady | Segment::Saturation => Self::new(),
        }
    }
}

impl Default for ChainPlant {
    fn default() -> Self {
        Self::new()
    }
}

impl Plant<CHAIN_STATES> for ChainPlant {
    fn measure(&self) -> SVector<f32, CHAIN_STATES> {
        self.x
    }

    fn step(&mut self, command: f32) {
        let x = self.x;
        self.x = SVector::from_fn(|i, _| {
            let next = if i + 1 < CHAIN_STATES { x.get(i + 1).copied().unwrap_or(0.0) } else { command };
            let xi = x.get(i).copied().unwrap_or(0.0);
            xi + 1e-3 * (next - 0.5 * xi)
        });
    }

    fn reference(&self, k: u32) -> f32 {
        match self.step {
            true => pick(k >= STEP_AT, CHAIN_STEP, 0.0),
            false => 0.2 * libm::sinf(k as f32 * 2e-3),
        }
    }
}

fn pick(c: bool, a: f32, b: f32) -> f32 {
    if c { a } else { b }
}

/// A controller a run measures: every `Controller<f32, N, 1, ..>`, whatever its tracker's sizes
/// (NE errors, NC past commands, NS, DE) and its critics' updates (UX, UE), so that [`drive`] and
/// the firmware's timed call are written once for all runs (each monomorphised for its controller
/// type, so the compiled `tick` is the controller's own).
pub trait RunController<const N: usize> {
    /// One tick: the controller's own `Controller::tick`.
    fn tick(&mut self, measurement: &SVector<f32, N>, reference: f32) -> TickReport<f32, 1>;

    /// The state the tracker follows (where the fault schedule puts its infinity).
    fn tracked_state(&self) -> usize;

    /// How many consecutive faulty ticks hold the last good command before the neutral one (the
    /// configuration's `safety.hold_ticks`).
    fn hold_ticks(&self) -> u32;
}

impl<
    const N: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    UX: CriticUpdate,
    UE: CriticUpdate,
> RunController<N> for Controller<f32, N, 1, D, NE, NC, NS, DE, UX, UE>
{
    #[inline]
    fn tick(&mut self, measurement: &SVector<f32, N>, reference: f32) -> TickReport<f32, 1> {
        Controller::tick(self, measurement, reference)
    }

    fn tracked_state(&self) -> usize {
        self.config().tracker.tracked_state
    }

    fn hold_ticks(&self) -> u32 {
        self.config().safety.hold_ticks
    }
}

/// The `timed` argument of [`drive`]: ticks the controller once with `(x, reference)` and returns
/// its report.
pub type Timed<'a, C, const N: usize> =
    &'a mut dyn FnMut(&mut C, &SVector<f32, N>, f32) -> TickReport<f32, 1>;

/// Drives `controller` against `plant` for one segment ([`SEGMENT_TICKS`] ticks) with the fault
/// schedule: at each tick, measure, apply [`fault_at`], call `timed(controller, x, reference)`
/// (which must tick the controller exactly once and return its report), hand the report to
/// `record`, and step the plant with the applied command.
pub fn drive<const N: usize, C: RunController<N>, P: Plant<N>>(
    controller: &mut C,
    plant: &mut P,
    timed: Timed<'_, C, N>,
    record: &mut dyn FnMut(u32, &TickReport<f32, 1>),
) {
    let tracked = controller.tracked_state();
    for k in 0..SEGMENT_TICKS {
        let mut x = plant.measure();
        let mut reference = plant.reference(k);
        apply_fault(fault_at(k, tracked), &mut x, &mut reference);
        let report = timed(controller, &x, reference);
        record(k, &report);
        plant.step(report.command.get(0).copied().unwrap_or(0.0));
    }
}

/// Applies one tick's [`Fault`] to its measurement `x` and `reference` (in the controller's scalar:
/// a bad value converted from `f64`, NaN or an infinity in either precision).
pub fn apply_fault<T: nalgebra::RealField + Copy, const N: usize>(
    fault: Fault,
    x: &mut SVector<T, N>,
    reference: &mut T,
) {
    match fault {
        Fault::None => {}
        Fault::Measurement { index, value } => {
            if let Some(slot) = x.get_mut(index) {
                *slot = nalgebra::convert(value);
            }
        }
        Fault::Reference => *reference = nalgebra::convert(f64::NAN),
    }
}

/// Builds the wing controller of one segment of a run (STA1 to OTA2).
pub fn wing_controller(run: Run, segment: Segment) -> Result<WingController<f32>, ConfigError> {
    WingController::try_new(wing_config(run, segment))
}

/// Builds the 8 x 8 run's controller for one segment.
pub fn chain_controller(segment: Segment) -> Result<ChainController, ConfigError> {
    ChainController::try_new(chain_config(segment))
}

/// Builds the `rls` preset's controller for one segment of [`Run::RlsSta`] or [`Run::RlsOta`].
pub fn rls_controller(run: Run, segment: Segment) -> Result<WingRlsController<f32>, ConfigError> {
    WingRlsController::try_new(rls_config(run, segment))
}

/// The model-based LQT gain `[K_x; K_w]` of the wing's learner (host-sim `run --mode qlqt`
/// prints it as `LQT gain`): the timing run starts there, where a learner that has converged
/// operates.
pub const QLQT_INITIAL_GAIN: [f64; 7] = [0.3901, -3.7995, -2.0580, -97.9173, -0.0184, 97.8727, 5.8641];

/// The Q-learning LQT learner of [`Run::Qlqt`] ([`flexwing::learner::config`], 0.1 s windows,
/// starting at [`QLQT_INITIAL_GAIN`]) for one segment: the segment's limits and, in the guard
/// segment, a curvature guard no window can pass (every candidate gain is refused). Its
/// excitation threshold is lowered to 1e-30 so that in `f32` the steady segment adopts a gain at
/// every window's end (the adoption path is then measured; numbers only, the same code runs), and
/// it never settles (`settle_windows` at its largest) for the same reason.
pub fn qlqt_learner(segment: Segment) -> Result<QlqtLearner, ConfigError> {
    let omega = 2.0 * core::f64::consts::PI / 10.0;
    let mut config =
        flexwing::learner::config::<f32>(flexwing::TS_PAPER, omega, 0.1, Some(&QLQT_INITIAL_GAIN))?;
    config.supervisor.min_excitation = 1e-30;
    // Never settle: every window's end keeps adopting (the costlier path is the one measured).
    config.supervisor.settle_windows = u32::MAX;
    config.actuator = limits(Run::Qlqt.limit(segment));
    if segment == Segment::Guard {
        config.supervisor.curvature_guard = 1e30;
    }
    QlqtLearner::try_new(config)
}

/// The learner of [`Run::Qlqt`].
pub type QlqtLearner = flexwing::learner::WingLearner<f32>;

/// The learner of [`Run::QlqtModel`].
pub type QlqtModelLearner = flexwing::learner::WingModelLearner<f32>;

/// The learner of [`Run::QlqtModel`] for one segment: [`qlqt_learner`]'s configuration (the
/// guard segment's curvature guard refuses every candidate here too), its lowest probing
/// frequency raised to 50 rad/s so that the identification's filter settles within 15 ticks of
/// each bad sample and the steady segment's 0.1 s windows adopt gains (the adoption path is then
/// measured; numbers only, the same code runs).
pub fn qlqt_model_learner(segment: Segment) -> Result<QlqtModelLearner, ConfigError> {
    let omega = 2.0 * core::f64::consts::PI / 10.0;
    let mut config =
        flexwing::learner::config::<f32>(flexwing::TS_PAPER, omega, 0.1, Some(&QLQT_INITIAL_GAIN))?;
    config.probing.frequency = 50.0;
    config.supervisor.settle_windows = u32::MAX;
    config.actuator = limits(Run::QlqtModel.limit(segment));
    if segment == Segment::Guard {
        config.supervisor.curvature_guard = 1e30;
    }
    QlqtModelLearner::try_new(config)
}

impl<E: adaptrack::qlqt::evaluation::Evaluation<f32, 7, 8>> RunController<5>
    for adaptrack::qlqt::QLearner<f32, 5, 2, 0, 7, 8, 36, E>
{
    #[inline]
    fn tick(&mut self, measurement: &SVector<f32, 5>, reference: f32) -> TickReport<f32, 1> {
        let r = adaptrack::qlqt::QLearner::tick(self, measurement, reference);
        TickReport {
            command: SVector::<f32, 1>::new(r.command),
            optimizer_command: SVector::<f32, 1>::new(r.command),
            tracker_command: 0.0,
            tracking_error: r.tracking_error,
            tracker_td_error: 0.0,
            optimizer_td_error: r.td_error,
            status: r.status,
        }
    }

    fn tracked_state(&self) -> usize {
        self.config().tracked_state
    }

    fn hold_ticks(&self) -> u32 {
        self.config().safety.hold_ticks
    }
}

/// What to do with one segment's controller and plant (see [`with_segment`]): a generic method,
/// so that one implementation serves every controller type.
pub trait SegmentVisitor {
    /// Called once with the segment's fresh controller and plant.
    fn visit<const N: usize, C: RunController<N>, P: Plant<N>>(&mut self, controller: C, plant: P);
}

/// Builds the controller and the plant of one segment of `run` and hands them to `visitor`: the
/// one place that knows which controller type and plant each run uses.
pub fn with_segment<V: SegmentVisitor>(
    run: Run,
    segment: Segment,
    visitor: &mut V,
) -> Result<(), ConfigError> {
    match run {
        Run::Sta1 | Run::Sta2 | Run::Ota1 | Run::Ota2 => {
            visitor.visit(wing_controller(run, segment)?, WingPlant::for_segment(segment));
        }
        Run::Critic8x8 => visitor.visit(chain_controller(segment)?, ChainPlant::for_segment(segment)),
        Run::Qlqt => visitor.visit(qlqt_learner(segment)?, WingPlant::for_segment(segment)),
        Run::QlqtModel => visitor.visit(qlqt_model_learner(segment)?, WingPlant::for_segment(segment)),
        Run::RlsSta | Run::RlsOta => {
            visitor.visit(rls_controller(run, segment)?, WingPlant::for_segment(segment));
        }
    }
    Ok(())
}

/// Folds one tick's command into a segment's digest (FNV-1a over the command's bit pattern, from
/// [`DIGEST_START`]): the firmware prints the digest of each segment, and the host's digest of
/// the same segment ([`segment_digest`]) must be equal, so that the tests see the target compute
/// the commands the host computes, bit for bit, in every run.
pub fn digest(fold: u32, report: &TickReport<f32, 1>) -> u32 {
    let bits = report.command.get(0).copied().unwrap_or(f32::NAN).to_bits();
    (fold ^ bits).wrapping_mul(0x0100_0193)
}

/// The digest of no tick (FNV-1a's offset basis).
pub const DIGEST_START: u32 = 0x811c_9dc5;

/// The digest of one segment of a run, ticked without markers (on the host).
pub fn segment_digest(run: Run, segment: Segment) -> Result<u32, ConfigError> {
    struct Digesting(u32);
    impl SegmentVisitor for Digesting {
        fn visit<const N: usize, C: RunController<N>, P: Plant<N>>(&mut self, mut c: C, mut plant: P) {
            let fold = &mut self.0;
            drive(&mut c, &mut plant, &mut |c, x, r| c.tick(x, r), &mut |_k, report| {
                *fold = digest(*fold, report);
            });
        }
    }
    let mut digesting = Digesting(DIGEST_START);
    with_segment(run, segment, &mut digesting)?;
    Ok(digesting.0)
}

/// How many ticks showed each status flag, and how many were steady (no flag at all).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    /// Ticks counted.
    pub ticks: u32,
    /// Ticks with no status flag: the nominal learning tick.
    pub steady: u32,
    /// For each status bit, the ticks that had it.
    pub flags: [u32; 32],
}

impl Tally {
    /// Adds one tick's status.
    pub fn add(&mut self, status: Status) {
        self.ticks += 1;
        self.steady += u32::from(status.is_empty());
        for (bit, count) in self.flags.iter_mut().enumerate() {
            *count += u32::from(status.bits() & (1 << bit) != 0);
        }
    }

    /// Ticks that had `flag` (a single flag).
    pub fn count(&self, flag: Status) -> u32 {
        let bit = flag.bits().trailing_zeros() as usize;
        self.flags.get(bit).copied().unwrap_or(0)
    }

    /// Ticks that learned (did not have [`Status::LEARNING_SKIPPED`]).
    pub fn learning(&self) -> u32 {
        self.ticks - self.count(Status::LEARNING_SKIPPED)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counts the statuses of one segment, checking every command against the segment's limit.
    struct Tallying {
        limit: f32,
        tally: Tally,
    }

    impl SegmentVisitor for Tallying {
        fn visit<const N: usize, C: RunController<N>, P: Plant<N>>(&mut self, mut c: C, mut plant: P) {
            let (limit, tally) = (self.limit, &mut self.tally);
            let mut record = |_k: u32, r: &TickReport<f32, 1>| {
                assert!(r.command.iter().all(|v| v.is_finite() && v.abs() <= limit), "{}", r.command);
                tally.add(r.status);
            };
            drive(&mut c, &mut plant, &mut |c, x, r| c.tick(x, r), &mut record);
        }
    }

    fn tally_of(run: Run, segment: Segment) -> Tally {
        let mut tallying = Tallying { limit: run.limit(segment), tally: Tally::default() };
        with_segment(run, segment, &mut tallying).unwrap();
        tallying.tally
    }

    #[test]
    fn every_segment_passes_through_its_condition_and_the_faults() {
        let mut problems = Vec::new();
        for run in Run::ALL {
            for segment in Segment::ALL {
                let t = tally_of(run, segment);
                let name = format!("{}/{}", run.label(), segment.label());
                let counts: Vec<String> = Status::ALL
                    .iter()
                    .filter(|(f, _)| t.count(*f) > 0)
                    .map(|(f, l)| format!("{l} {}", t.count(*f)))
                    .collect();
                eprintln!("{name}: steady {}, {}", t.steady, counts.join(", "));
                for flag in FAULT_FLAGS {
                    if t.count(flag) == 0 {
                        problems.push(format!("{name}: no tick with {flag}"));
                    }
                }
                let condition = run.condition(segment);
                for (flag, _) in Status::ALL.iter().filter(|(f, _)| condition.contains(*f)) {
                    let n = t.count(*flag);
                    // On some ticks and not on others, by a margin (guards only fire on learning ticks).
                    let pool = if *flag == Status::SATURATED { t.ticks } else { t.learning() };
                    if n < 50 || pool - n < 50 {
                        problems.push(format!("{name}: {flag} on {n} of {pool} ticks"));
                    }
                }
                if segment == Segment::Steady && t.steady < 500 {
                    problems.push(format!("{name}: only {} steady ticks", t.steady));
                }
            }
        }
        assert!(problems.is_empty(), "{}", problems.join("\n"));
    }

    #[test]
    fn the_learner_adopts_gains_when_steady_and_refuses_them_in_the_guard_segment() {
        // The model learner identifies the wing from the steady segment's first ticks, its filter
        // restarting at each bad sample: measured, it adopts once (its candidates' evaluations on
        // the young model are refused until then); the Bellman run, its excitation floor lowered,
        // at least three times.
        for (run, least) in [(Run::Qlqt, 3), (Run::QlqtModel, 1)] {
            let adopted = tally_of(run, Segment::Steady).count(Status::GAIN_ADOPTED);
            let refused = tally_of(run, Segment::Guard).count(Status::GAIN_REFUSED);
            assert!(
                adopted >= least && refused >= 3,
                "{}: adopted {adopted}, refused {refused}",
                run.label()
            );
        }
    }

    /// The longest run of consecutive ticks with a bad measurement in the schedule of a controller
    /// tracking state `tracked`: `(first tick, length)`.
    fn longest_measurement_burst(tracked: usize) -> (u32, u32) {
        let bad = |k: u32| matches!(fault_at(k, tracked), Fault::Measurement { .. });
        let (mut best, mut run) = ((0, 0), 0);
        for k in 0..SEGMENT_TICKS {
            run = if bad(k) { run + 1 } else { 0 };
            if run > best.1 {
                best = (k + 1 - run, run);
            }
        }
        best
    }

    /// Checks that the schedule's longest burst of bad measurements outlasts the controller's
    /// hold time and that the controller goes through it held, then neutral; returns problems.
    struct BurstCheck {
        name: String,
        problems: Vec<String>,
    }

    impl SegmentVisitor for BurstCheck {
        fn visit<const N: usize, C: RunController<N>, P: Plant<N>>(&mut self, mut c: C, mut plant: P) {
            let (hold, (start, len)) = (c.hold_ticks(), longest_measurement_burst(c.tracked_state()));
            let name = &self.name;
            // A clean tick on each side (the fault count starts at 0 and is seen to end), inside
            // the segment, and longer than the hold time so that the neutral command is reached.
            if !(start > 0 && start + len < SEGMENT_TICKS) {
                self.problems.push(format!("{name}: burst {start}+{len} not inside the segment"));
                return;
            }
            if !(hold > 0 && len > hold) {
                self.problems.push(format!("{name}: burst of {len} ticks, hold time {hold}: never neutral"));
            }
            let mut statuses = [Status::NONE; SEGMENT_TICKS as usize];
            drive(&mut c, &mut plant, &mut |c, x, r| c.tick(x, r), &mut |k, r| {
                statuses[k as usize] = r.status
            });
            let at = |k: u32| statuses[k as usize];
            let (before, after) = (at(start - 1), at(start + len));
            let safe_command = [Status::MEASUREMENT_FAULT, Status::HOLDING, Status::NEUTRAL];
            if safe_command.iter().any(|f| before.contains(*f) || after.contains(*f)) {
                self.problems.push(format!("{name}: faulty next to the burst: {before} / {after}"));
            }
            for j in 0..len {
                let s = at(start + j);
                let (want, not) = if j < hold {
                    (Status::HOLDING, Status::NEUTRAL)
                } else {
                    (Status::NEUTRAL, Status::HOLDING)
                };
                if !s.contains(Status::MEASUREMENT_FAULT | want) || s.contains(not) {
                    self.problems.push(format!("{name}: burst tick {j} (hold {hold}): {s}"));
                }
            }
        }
    }

    #[test]
    fn the_nan_burst_outlasts_the_hold_time_so_every_segment_holds_then_goes_neutral() {
        let mut problems = Vec::new();
        for run in Run::ALL {
            for segment in Segment::ALL {
                let name = format!("{}/{}", run.label(), segment.label());
                let mut check = BurstCheck { name, problems: Vec::new() };
                with_segment(run, segment, &mut check).unwrap();
                problems.append(&mut check.problems);
            }
        }
        assert!(problems.is_empty(), "{}", problems.join("\n"));
    }
}
