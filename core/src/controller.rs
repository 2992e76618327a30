//! The controller: both learning loops behind one `tick` per sample.
//!
//! Each tick, in the order of docs/DESIGN.md, one phase each:
//! 1. sanitize: check the inputs (finite, within the configured ranges) and the rate scales; a bad
//!    sample is replaced by the last good one and gets a fault status, and nothing is learned from
//!    it or from the transition after it;
//! 2. observe: form the tracking error `e_k = scale (T_k - X_k[i])`, the error memory `E_k`
//!    (`E_0 = [e_0, e_0, e_0]`, and the same after a fault) and the tracker state `s_k`;
//! 3. learn from the transition k-1 -> k: each loop's critic step and then its actor step
//!    ([`crate::learner`]);
//! 4. act: `C_k = Omega_a s_k`, `U_k = Upsilon_a X_k` (zero for a loop the mode leaves out), with
//!    probing noise while it lasts;
//! 5. protect: on a fault the safe command (the last good parts held, then the neutral command:
//!    the latch of [`crate::safety`]), then `U_T = sat(ratelimit(U_k + allocation C_k))`, split
//!    back into each loop's applied share;
//! 6. remember each loop's `z_k` (with its share as applied) and its cost, the error memory and the
//!    latch for the next tick, and report.
//!
//! The tick does the same work whatever the data: every candidate is computed and then kept or
//! dropped by selection, and no path can panic.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ConfigError, ControllerConfig, Mode};
use crate::critic::{CriticUpdate, Gradient};
use crate::learner::{LearnOutcome, LoopFlags};
use crate::linalg::{NarSweep, all_finite, el, pick, pick_by_ref};
use crate::optimizer::{CriticAction, Optimizer};
use crate::safety::{
    Held, Latched, LimitedLearning, SafeCommand, applied_ratio, check_inputs, shape_command,
};
use crate::status::Status;
use crate::tracker::Tracker;

/// Multipliers of the configured critic and actor learning rates for one tick (1 and 1
/// nominally; the paper's uncertain scenario draws both from U(0, 2) every tick). A non-finite or
/// negative scale disables learning for that tick and raises [`Status::RATE_FAULT`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RateScale<T> {
    /// Multiplier of both critic rates.
    pub critic: T,
    /// Multiplier of both actor rates.
    pub actor: T,
}

impl<T: Scalar> RateScale<T> {
    /// Both multipliers 1.
    pub fn nominal() -> Self {
        Self { critic: T::one(), actor: T::one() }
    }
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport<T, const M: usize> {
    /// The command applied to the actuator, `U_T = U + allocation C` after rate limit and
    /// saturation.
    pub command: SVector<T, M>,
    /// The optimizer's share U of the applied command (zero in tracker-only mode).
    pub optimizer_command: SVector<T, M>,
    /// The tracker's share C of the applied command.
    pub tracker_command: T,
    /// The tracking error `e_k` in scaled units ([`crate::tracker::TrackerConfig::error_scale`]); on a
    /// faulty sample, the error of the last good sample.
    pub tracking_error: T,
    /// The tracker critic's temporal-difference error (zero when it did not learn).
    pub tracker_td_error: T,
    /// The state critic's temporal-difference error (zero when it did not learn).
    pub optimizer_td_error: T,
    /// What happened (faults, safe command, guards, rejections, saturation).
    pub status: Status,
}

#[cfg(feature = "defmt")]
impl<T: Scalar + Into<f64>, const M: usize> defmt::Format for TickReport<T, M> {
    fn format(&self, f: defmt::Formatter<'_>) {
        let u_t: f64 = el(&self.command, 0).into();
        let c: f64 = self.tracker_command.into();
        let e: f64 = self.tracking_error.into();
        defmt::write!(f, "TickReport {{ U_T[0]: {}, C: {}, e: {}, status: {} }}", u_t, c, e, self.status);
    }
}

const TRACKER_FLAGS: LoopFlags = LoopFlags {
    guard: Status::TRACKER_GUARD,
    critic_rejected: Status::TRACKER_CRITIC_REJECTED,
    actor_rejected: Status::TRACKER_ACTOR_REJECTED,
    covariance_reset: Status::TRACKER_COVARIANCE_RESET,
};

const OPTIMIZER_FLAGS: LoopFlags = LoopFlags {
    guard: Status::OPTIMIZER_GUARD,
    critic_rejected: Status::OPTIMIZER_CRITIC_REJECTED,
    actor_rejected: Status::OPTIMIZER_ACTOR_REJECTED,
    covariance_reset: Status::OPTIMIZER_COVARIANCE_RESET,
};

/// The controller's type for N states, M controls, NE error samples and NC past tracker commands,
/// with the derived sizes computed: `controller_type!(f32, 5, 1, 3, 0)` is the paper's wing (a
/// 6 x 6 state critic, a 4 x 4 tracker critic), `controller_type!(f32, 5, 1, 2, 1, rls)` a
/// controller whose two critics learn by recursive least squares (covariances over their
/// D (D + 1) / 2 weights). The arguments must be constants (literals or const items); code generic
/// over the sizes writes [`Controller`]'s parameters instead.
///
/// ```
/// use adaptrack::presets::PlantSpec;
/// use adaptrack::{Algorithm, Mode};
/// type TwoStates = adaptrack::controller_type!(f32, 2, 1, 3, 0);
/// let config: adaptrack::controller_config_type!(f32, 2, 1, 3, 0) =
///     PlantSpec::unit(0).robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// assert!(TwoStates::try_new(config).is_ok());
/// ```
#[macro_export]
macro_rules! controller_type {
    ($t:ty, $n:expr, $m:expr, $ne:expr, $nc:expr, rls) => {
        $crate::__sized_type!(
            Controller,
            $t,
            $n,
            $m,
            $ne,
            $nc,
            $crate::critic::Rls<{ ($n + $m) * ($n + $m + 1) / 2 }>,
            $crate::critic::Rls<{ ($ne + $nc + 1) * ($ne + $nc + 2) / 2 }>
        )
    };
    ($t:ty, $n:expr, $m:expr, $ne:expr, $nc:expr) => {
        $crate::__sized_type!(Controller, $t, $n, $m, $ne, $nc)
    };
}

/// The configuration's type of [`controller_type!`](crate::controller_type) for the same sizes:
/// `controller_config_type!(f32, 5, 1, 3, 0)` configures `controller_type!(f32, 5, 1, 3, 0)`,
/// `controller_config_type!(f32, 5, 1, 2, 1, rls)` (both loops'
/// [`RlsSettings`](crate::critic::RlsSettings)) `controller_type!(f32, 5, 1, 2, 1, rls)`.
#[macro_export]
macro_rules! controller_config_type {
    ($t:ty, $n:expr, $m:expr, $ne:expr, $nc:expr, rls) => {
        $crate::__sized_type!(
            ControllerConfig,
            $t,
            $n,
            $m,
            $ne,
            $nc,
            $crate::critic::RlsSettings<$t>,
            $crate::critic::RlsSettings<$t>
        )
    };
    ($t:ty, $n:expr, $m:expr, $ne:expr, $nc:expr) => {
        $crate::__sized_type!(ControllerConfig, $t, $n, $m, $ne, $nc)
    };
}

/// The sizes' expansion shared by [`controller_type!`](crate::controller_type) and
/// [`controller_config_type!`](crate::controller_config_type): the crate's type `$name` for N, M,
/// NE, NC with D = N + M, NS = NE + NC, DE = NS + 1, then the update types or settings given.
#[doc(hidden)]
#[macro_export]
macro_rules! __sized_type {
    ($name:ident, $t:ty, $n:expr, $m:expr, $ne:expr, $nc:expr $(, $update:ty)*) => {
        $crate::$name<
            $t,
            { $n },
            { $m },
            { $n + $m },
            { $ne },
            { $nc },
            { $ne + $nc },
            { $ne + $nc + 1 }
            $(, $update)*
        >
    };
}

/// The adaptive tracking controller (see the [module docs](self) for the tick). Name its type with
/// [`controller_type!`](crate::controller_type), which computes the derived sizes.
///
/// Const generics: N states, M controls, D = N + M (state critic), NE error samples, NC past
/// tracker commands, NS = NE + NC (tracker inputs), DE = NS + 1 (tracker critic); UX and UE are
/// how the state and tracker critics learn ([`Gradient`], the default, or
/// [`Rls`](crate::critic::Rls), which owns its covariance), and the configuration holds their
/// settings. The relations are checked at compile time.
#[derive(Clone, Debug)]
pub struct Controller<
    T: Scalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    UX: CriticUpdate = Gradient,
    UE: CriticUpdate = Gradient,
> {
    pub(crate) config: ControllerConfig<T, N, M, D, NE, NC, NS, DE, UX::Settings<T>, UE::Settings<T>>,
    pub(crate) tracker: Tracker<T, NE, NC, NS, DE, UE>,
    pub(crate) optimizer: Optimizer<T, N, M, D, UX>,
    pub(crate) run: RunState<T, N, M>,
    ticks: u64,
}

/// What the controller remembers between ticks besides the loops' weights and memories.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RunState<T, const N: usize, const M: usize> {
    /// The safe-command latch: the command applied on the previous tick (the rate limit's
    /// reference), the loops' shares of the last command applied on a good tick (what a fault
    /// holds) and the consecutive faulty ticks so far.
    pub safe: SafeCommand<CommandParts<T, M>, SVector<T, M>>,
    /// The last good inputs, used in place of bad ones so that arithmetic stays finite.
    pub last_measurement: SVector<T, N>,
    pub last_reference: T,
    /// The error memory holds an unbroken history up to the previous tick.
    pub memory_valid: bool,
    /// The previous tick was good, so the transition from it may be learned from.
    pub transition_valid: bool,
}

impl<T: Scalar, const N: usize, const M: usize> RunState<T, N, M> {
    /// The state before the first tick (or after a restart).
    pub fn start(neutral: SVector<T, M>) -> Self {
        Self {
            safe: SafeCommand::start(
                neutral,
                CommandParts { optimizer: SVector::zeros(), tracker: T::zero() },
            ),
            last_measurement: SVector::zeros(),
            last_reference: T::zero(),
            memory_valid: false,
            transition_valid: false,
        }
    }
}

/// A command in the two loops' parts: the optimizer's `U` and the tracker's `C`, which reaches
/// the M channels through the allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CommandParts<T, const M: usize> {
    pub optimizer: SVector<T, M>,
    pub tracker: T,
}

impl<T: Scalar, const M: usize> Held for CommandParts<T, M> {
    /// Part by part, as the loops' commands were selected before they were a pair.
    #[inline(always)]
    fn select(cond: bool, a: Self, b: Self) -> Self {
        Self { optimizer: pick(cond, a.optimizer, b.optimizer), tracker: pick(cond, a.tracker, b.tracker) }
    }
}

impl<T: Scalar, const M: usize> CommandParts<T, M> {
    /// The command on the channels, `U + allocation C`.
    #[inline(always)]
    fn total(&self, allocation: &SVector<T, M>) -> SVector<T, M> {
        self.optimizer + allocation * self.tracker
    }

    /// Each loop's share of a command of which `ratio` of each channel was applied: the
    /// optimizer's channel by channel, the tracker's at the smallest ratio of the channels it
    /// reaches (so that it never exceeds what any of them applied).
    #[inline(always)]
    fn shares(&self, ratio: &SVector<T, M>, allocation: &SVector<T, M>) -> Self {
        let tracker_ratio = ratio
            .iter()
            .zip(allocation.iter())
            .fold(T::one(), |m, (r, a)| pick(*a != T::zero(), m.min(*r), m));
        Self { optimizer: self.optimizer.component_mul(ratio), tracker: self.tracker * tracker_ratio }
    }
}

/// The inputs of one tick after sanitize.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Inputs<T, const N: usize> {
    /// `X_k`, or the last good measurement on a bad sample.
    x: SVector<T, N>,
    /// `T_k`, or the last good reference.
    reference: T,
    /// The measurement and the reference are good.
    ok: bool,
    /// Both rate scales are usable.
    rates_ok: bool,
    /// The rate scales, zero when not usable.
    rates: RateScale<T>,
    /// The input and rate faults.
    status: Status,
}

/// What observe formed: `e_k`, `E_k` and the tracker's state `s_k`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Observation<T, const NE: usize, const NS: usize> {
    error: T,
    errors: SVector<T, NE>,
    s: SVector<T, NS>,
}

/// What learn reports: both temporal-difference errors and the loops' flags.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Learned<T> {
    tracker_td_error: T,
    optimizer_td_error: T,
    status: Status,
}

/// What protect decided: the command for the actuator, each loop's share of it, the latch's
/// choice (remembered afterwards) and the flags.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Protected<T, const M: usize> {
    command: SVector<T, M>,
    applied: CommandParts<T, M>,
    latched: Latched<CommandParts<T, M>>,
    /// RATE_LIMITED and SATURATED.
    shaping: Status,
    /// COMMAND_FAULT, HOLDING or NEUTRAL, and the shaping flags.
    status: Status,
}

impl<
    T: Scalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    UX: CriticUpdate,
    UE: CriticUpdate,
> Controller<T, N, M, D, NE, NC, NS, DE, UX, UE>
{
    /// Validates the configuration and builds a controller at its initial weights.
    pub fn try_new(
        config: ControllerConfig<T, N, M, D, NE, NC, NS, DE, UX::Settings<T>, UE::Settings<T>>,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            tracker: Tracker::new(&config.tracker),
            optimizer: Optimizer::new(&config.optimizer),
            run: RunState::start(config.safety.neutral_command),
            ticks: 0,
            config,
        })
    }

    /// The validated configuration.
    pub fn config(&self) -> &ControllerConfig<T, N, M, D, NE, NC, NS, DE, UX::Settings<T>, UE::Settings<T>> {
        &self.config
    }

    /// The tracker loop (gain `Omega_a`, critic `Omega_c`, error memory).
    pub fn tracker(&self) -> &Tracker<T, NE, NC, NS, DE, UE> {
        &self.tracker
    }

    /// The optimizer loop (gain `Upsilon_a`, critic `Upsilon_c`).
    pub fn optimizer(&self) -> &Optimizer<T, N, M, D, UX> {
        &self.optimizer
    }

    /// The tracker gain `Omega_a` (1 x NS).
    pub fn tracker_gain(&self) -> &SMatrix<T, 1, NS> {
        self.tracker.gain()
    }

    /// The optimizer gain `Upsilon_a` (M x N).
    pub fn optimizer_gain(&self) -> &SMatrix<T, M, N> {
        self.optimizer.gain()
    }

    /// Number of ticks run since construction.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The command applied on the last tick.
    pub fn last_command(&self) -> &SVector<T, M> {
        &self.run.safe.last_command
    }

    /// One sample with the nominal learning rates: see [`Controller::tick_scaled`].
    pub fn tick(&mut self, measurement: &SVector<T, N>, reference: T) -> TickReport<T, M> {
        self.tick_scaled(measurement, reference, RateScale::nominal())
    }

    /// One sample: `measurement` is `X_k` (the plant's units), `reference` is `T_k` for the
    /// tracked state (same units), `rates` scales the learning rates for this tick only.
    /// Never fails and never panics; problems are reported in [`TickReport::status`].
    pub fn tick_scaled(
        &mut self,
        measurement: &SVector<T, N>,
        reference: T,
        rates: RateScale<T>,
    ) -> TickReport<T, M> {
        let inputs = self.sanitize(measurement, reference, rates);
        let observation = self.observe(&inputs);
        let learned = self.learn(&inputs, &observation);
        let requests = self.act(&inputs, &observation);
        let protected = self.protect(&inputs, &requests);
        let nar = self.remember(&inputs, &observation, &requests, &protected);
        TickReport {
            command: protected.command,
            optimizer_command: protected.applied.optimizer,
            tracker_command: protected.applied.tracker,
            tracking_error: observation.error,
            tracker_td_error: learned.tracker_td_error,
            optimizer_td_error: learned.optimizer_td_error,
            status: inputs.status | learned.status | protected.status | nar,
        }
    }

    /// Sanitize: check the inputs and the rate scales; a bad sample is replaced by the last good
    /// one so that the arithmetic stays finite, and a bad scale by zero.
    #[inline(always)]
    fn sanitize(&self, measurement: &SVector<T, N>, reference: T, rates: RateScale<T>) -> Inputs<T, N> {
        let mut status = check_inputs(&self.config.safety, measurement, reference);
        let ok = status.is_empty();
        let rates_ok = rates.critic.is_finite()
            & rates.actor.is_finite()
            & (rates.critic >= T::zero())
            & (rates.actor >= T::zero());
        status.set_if(Status::RATE_FAULT, !rates_ok);
        Inputs {
            x: pick_by_ref(ok, measurement, &self.run.last_measurement),
            reference: pick(ok, reference, self.run.last_reference),
            ok,
            rates_ok,
            rates: RateScale {
                critic: pick(rates_ok, rates.critic, T::zero()),
                actor: pick(rates_ok, rates.actor, T::zero()),
            },
            status,
        }
    }

    /// Observe: the tracking error, the error memory after it (reseeded after a break) and the
    /// tracker's state `s_k`.
    #[inline(always)]
    fn observe(&self, inputs: &Inputs<T, N>) -> Observation<T, NE, NS> {
        let cfg = &self.config.tracker;
        let error = cfg.error_scale * (inputs.reference - el(&inputs.x, cfg.tracked_state));
        let errors = self.tracker.errors_after(error, !self.run.memory_valid);
        Observation { error, errors, s: self.tracker.state_with(&errors) }
    }

    /// Learn: both loops' critic and actor steps from the transition k-1 -> k, committed only
    /// when this sample, its rate scales and the transition are good.
    #[inline(always)]
    fn learn(&mut self, inputs: &Inputs<T, N>, obs: &Observation<T, NE, NS>) -> Learned<T> {
        let cfg = &self.config;
        let learn = inputs.ok & inputs.rates_ok & self.run.transition_valid;
        let (critic, actor) = (inputs.rates.critic, inputs.rates.actor);
        let idle = LearnOutcome { td_error: T::zero(), status: Status::NONE };
        let tracker = if cfg.mode != Mode::OptimizerOnly {
            self.tracker.pair.learn(&cfg.tracker.learning, TRACKER_FLAGS, &obs.s, learn, critic, actor)
        } else {
            idle
        };
        let optimizer = if cfg.mode != Mode::TrackerOnly {
            self.optimizer.pair.learn(
                &cfg.optimizer.learning,
                OPTIMIZER_FLAGS,
                &inputs.x,
                learn,
                critic,
                actor,
            )
        } else {
            idle
        };
        let mut status = tracker.status | optimizer.status;
        status.set_if(Status::LEARNING_SKIPPED, !learn);
        Learned { tracker_td_error: tracker.td_error, optimizer_td_error: optimizer.td_error, status }
    }

    /// Act: each loop's request with the gains just learned, `C_k = Omega_a s_k` and
    /// `U_k = Upsilon_a X_k` (zero for a loop the mode leaves out), plus probing noise while it
    /// lasts (on good samples only).
    #[inline(always)]
    fn act(&mut self, inputs: &Inputs<T, N>, obs: &Observation<T, NE, NS>) -> CommandParts<T, M> {
        let cfg = &self.config;
        let tracker_noise = el(&self.tracker.probe.sample::<1>(&cfg.tracker.probing, inputs.ok), 0);
        let optimizer_noise = self.optimizer.probe.sample::<M>(&cfg.optimizer.probing, inputs.ok);
        let tracker = if cfg.mode != Mode::OptimizerOnly {
            el(&self.tracker.pair.act(&obs.s), 0) + tracker_noise
        } else {
            T::zero()
        };
        let optimizer = if cfg.mode != Mode::TrackerOnly {
            self.optimizer.pair.act(&inputs.x) + optimizer_noise
        } else {
            SVector::zeros()
        };
        CommandParts { optimizer, tracker }
    }

    /// Protect: a bad sample or a non-finite request is a fault, and the latch holds the last
    /// good parts for the configured ticks, then applies the neutral command; then the rate limit
    /// and the saturation, and the applied command split back into each loop's share.
    #[inline(always)]
    fn protect(&self, inputs: &Inputs<T, N>, requests: &CommandParts<T, M>) -> Protected<T, M> {
        let cfg = &self.config;
        let command_ok = all_finite(&requests.total(&cfg.tracker_allocation));
        let mut status = Status::NONE;
        status.set_if(Status::COMMAND_FAULT, inputs.ok & !command_ok);
        let neutral = CommandParts { optimizer: cfg.safety.neutral_command, tracker: T::zero() };
        let latched =
            self.run.safe.choose(!inputs.ok | !command_ok, *requests, neutral, cfg.safety.hold_ticks);
        let requested = latched.parts.total(&cfg.tracker_allocation);
        let (command, shaping) = shape_command(&cfg.actuator, &requested, &self.run.safe.last_command);
        let applied = latched.parts.shares(&applied_ratio(&requested, &command), &cfg.tracker_allocation);
        Protected { command, applied, latched, shaping, status: status | latched.status | shaping }
    }

    /// Remember: the error memory, each loop's `z_k` with its share as applied and the stage
    /// cost, the latch, and whether the next transition may be learned from. Returns
    /// [`Status::FIXED_NAR`] if this tick's error, requests, applied share or costs were a NaR
    /// (fixed point; the learners report their own).
    #[inline(always)]
    fn remember(
        &mut self,
        inputs: &Inputs<T, N>,
        obs: &Observation<T, NE, NS>,
        requests: &CommandParts<T, M>,
        protected: &Protected<T, M>,
    ) -> Status {
        let cfg = &self.config;
        let tracker_applied = protected.applied.tracker;
        self.tracker.set_errors(pick(inputs.ok, obs.errors, *self.tracker.errors()));
        let tracker_cost = cfg.tracker.stage_cost(&obs.errors, tracker_applied);
        self.tracker.pair.remember(&obs.s, &SVector::<T, 1>::new(tracker_applied), tracker_cost);
        self.tracker.push_command(tracker_applied);
        let mut nar = NarSweep::new()
            .value(obs.error)
            .value(requests.tracker)
            .value(tracker_applied)
            .value(tracker_cost);
        if cfg.mode != Mode::TrackerOnly {
            let action = match cfg.optimizer.critic_action {
                CriticAction::OwnCommand => protected.applied.optimizer,
                CriticAction::AppliedCommand => protected.command,
            };
            let optimizer_cost = cfg.optimizer.stage_cost(&inputs.x, &action);
            self.optimizer.pair.remember(&inputs.x, &action, optimizer_cost);
            nar = nar.value(optimizer_cost).matrix(&requests.optimizer);
        }
        let fault = protected.latched.fault;
        let limited = protected.shaping.intersects(Status::SATURATED | Status::RATE_LIMITED);
        let learn_limited = cfg.actuator.limited_learning == LimitedLearning::LearnApplied;
        self.run.memory_valid = inputs.ok;
        self.run.transition_valid = !fault & (learn_limited | !limited);
        self.run.safe.update(&protected.latched, protected.command, protected.applied);
        self.run.last_measurement = inputs.x;
        self.run.last_reference = inputs.reference;
        self.ticks = self.ticks.wrapping_add(1);
        let mut status = Status::NONE;
        nar.report(&mut status);
        status
    }

    /// Forgets the error and command memories and the last transition (learned weights are kept):
    /// the next tick starts as the first one did. Use after the plant was restarted.
    pub fn restart(&mut self) {
        self.tracker.set_errors(SVector::zeros());
        self.tracker.set_past_commands(SVector::zeros());
        self.run = RunState::start(self.config.safety.neutral_command);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::critic::{Algorithm, QuadraticCritic};
    use crate::safety::CommandRange;
    use crate::test_plant::{ERROR_SCALE, TestController, paper, robust, step as plant_step, x0};
    use nalgebra::SVector;

    #[test]
    fn first_tick_learns_nothing_and_reseeds_the_error_memory() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let r = c.tick(&x0(), 0.0);
        assert!(r.status.contains(Status::LEARNING_SKIPPED));
        assert_eq!(r.tracking_error, ERROR_SCALE * (0.0 - x0()[0]));
        assert_eq!(*c.tracker().errors(), SVector::<f64, 3>::repeat(r.tracking_error));
        // Zero actors: nothing is commanded yet.
        assert_eq!(r.command[0], 0.0);
    }

    #[test]
    fn tick_follows_the_design_order() {
        // Replay two ticks by hand with the public pieces: critic step from z_{k-1} to
        // z'_k = [s_k; K s_k] with the old gain, then the actor step toward the new greedy gain.
        let config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let mut c = TestController::try_new(config).unwrap();
        let r0 = c.tick(&x0(), 0.0);
        let x1 = plant_step(&x0(), r0.command[0]);
        let z_prev = *c.tracker().actor_critic().last_state_action();
        let cost_prev = c.tracker().actor_critic().last_cost();
        let gain_before = *c.tracker_gain();
        let critic_before = QuadraticCritic::new(*c.tracker().critic_matrix());
        let r1 = c.tick(&x1, 0.01);
        assert!(!r1.status.contains(Status::LEARNING_SKIPPED));

        let e1 = ERROR_SCALE * (0.01 - x1[0]);
        let s1 = SVector::<f64, 3>::new(e1, r0.tracking_error, r0.tracking_error);
        let z_next = crate::linalg::stack(&s1, &(gain_before * s1));
        let step = critic_before.step(&config.tracker.learning.critic, 1.0, &z_prev, &z_next, cost_prev);
        assert!((r1.tracker_td_error - step.td_error).abs() < 1e-12);
        assert!((c.tracker().critic_matrix() - step.matrix).abs().max() < 1e-12);
        let (g, ok) = QuadraticCritic::new(step.matrix).greedy_gain::<3, 1>(1e-8);
        assert!(ok);
        let k = crate::actor::LinearActor::new(gain_before).step(&g, &s1, 1e-4);
        assert!((c.tracker_gain() - k).abs().max() < 1e-12);
        assert!((r1.tracker_command - (k * s1)[0]).abs() < 1e-12);
        assert_eq!(r1.command[0], r1.tracker_command + r1.optimizer_command[0]);
    }

    #[test]
    fn paper_preset_learns_nothing() {
        let mut c = TestController::try_new(paper(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let mut x = x0();
        for k in 0..500 {
            let r = c.tick(&x, 0.3 * (k as f64 * 1e-3).sin());
            x = plant_step(&x, r.command[0]);
        }
        assert_eq!(*c.tracker_gain(), SMatrix::<f64, 1, 3>::zeros());
        assert_eq!(*c.optimizer_gain(), SMatrix::<f64, 1, 2>::zeros());
        let h = c.tracker().critic_matrix();
        assert_eq!(h.fixed_view::<1, 3>(3, 0).abs().max(), 0.0, "cross terms moved: {h}");
    }

    /// Both loops (robust preset) holding for `hold_ticks` faulty ticks, then `neutral`.
    fn holding(hold_ticks: u32, neutral: f64) -> TestController<f64> {
        let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.safety.hold_ticks = hold_ticks;
        config.safety.neutral_command = SVector::<f64, 1>::new(neutral);
        TestController::try_new(config).unwrap()
    }

    #[test]
    fn bad_measurement_holds_then_goes_neutral_and_never_touches_weights() {
        let mut c = holding(3, 0.05);
        let mut x = x0();
        let mut last = 0.0;
        for k in 0..50 {
            let r = c.tick(&x, 0.01 * k as f64);
            last = r.command[0];
            x = plant_step(&x, last);
        }
        let tracker_before = *c.tracker();
        let optimizer_before = *c.optimizer();
        let mut bad = x;
        bad[1] = f64::NAN;
        for k in 0..5 {
            let r = c.tick(&bad, 0.0);
            assert!(r.status.contains(Status::MEASUREMENT_FAULT | Status::LEARNING_SKIPPED));
            if k < 3 {
                assert!(r.status.contains(Status::HOLDING));
                assert_eq!(r.command[0], last);
            } else {
                assert!(r.status.contains(Status::NEUTRAL));
                assert_eq!(r.command[0], 0.05);
            }
            assert_eq!(c.tracker().critic_matrix(), tracker_before.critic_matrix());
            assert_eq!(c.tracker_gain(), tracker_before.gain());
            assert_eq!(c.optimizer().critic_matrix(), optimizer_before.critic_matrix());
            assert_eq!(c.optimizer_gain(), optimizer_before.gain());
        }
        // First good sample: no learning yet (its predecessor was bad), memory reseeded.
        let r = c.tick(&x, 0.0);
        assert!(r.status.contains(Status::LEARNING_SKIPPED) && !r.status.is_fault());
        assert_eq!(c.tracker().critic_matrix(), tracker_before.critic_matrix());
        assert_eq!(*c.tracker().errors(), SVector::<f64, 3>::repeat(r.tracking_error));
        // Second good sample learns again.
        let r = c.tick(&plant_step(&x, r.command[0]), 0.0);
        assert!(!r.status.contains(Status::LEARNING_SKIPPED));
        assert_ne!(c.tracker().critic_matrix(), tracker_before.critic_matrix());
    }

    #[test]
    fn saturation_clips_and_the_critic_sees_the_applied_command() {
        let mut config = robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        config.tracker.initial_gain = SMatrix::<f64, 1, 3>::new(1.0, 0.0, 0.0);
        config.actuator.limits =
            Some(CommandRange { lower: SVector::<f64, 1>::new(-2.0), upper: SVector::<f64, 1>::new(2.0) });
        let mut c = TestController::try_new(config).unwrap();
        let r = c.tick(&x0(), 0.0);
        // C requested = 1 * -10 error units -> clipped to -2.
        assert!(r.status.contains(Status::SATURATED));
        assert_eq!(r.command[0], -2.0);
        assert!((r.tracker_command + 2.0).abs() < 1e-12);
        assert!((c.tracker().actor_critic().last_state_action()[3] + 2.0).abs() < 1e-12);
    }

    #[test]
    fn saturated_transitions_are_not_learned_from_unless_asked() {
        for (policy, learns) in [(LimitedLearning::Freeze, false), (LimitedLearning::LearnApplied, true)] {
            let mut config = robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
            config.tracker.initial_gain = SMatrix::<f64, 1, 3>::new(1.0, 0.0, 0.0);
            config.actuator.limits = Some(CommandRange {
                lower: SVector::<f64, 1>::new(-2.0),
                upper: SVector::<f64, 1>::new(2.0),
            });
            config.actuator.limited_learning = policy;
            let mut c = TestController::try_new(config).unwrap();
            assert!(c.tick(&x0(), 0.0).status.contains(Status::SATURATED));
            let before = *c.tracker().critic_matrix();
            let r = c.tick(&plant_step(&x0(), -2.0), 0.0);
            assert_eq!(!r.status.contains(Status::LEARNING_SKIPPED), learns, "{policy:?}");
            assert_eq!(*c.tracker().critic_matrix() != before, learns, "{policy:?}");
        }
    }

    #[test]
    fn optimizer_only_mode_leaves_the_tracker_idle() {
        let mut config = robust::<f64>(Mode::OptimizerOnly, Algorithm::Modified);
        config.optimizer.initial_gain = SMatrix::<f64, 1, 2>::new(-0.1, 0.0);
        let mut c = TestController::try_new(config).unwrap();
        let before = *c.tracker();
        let mut x = x0();
        for _ in 0..20 {
            let r = c.tick(&x, 0.3);
            assert_eq!(r.tracker_command, 0.0);
            assert_eq!(r.command, r.optimizer_command);
            x = plant_step(&x, r.command[0]);
        }
        assert_eq!(c.tracker().critic_matrix(), before.critic_matrix());
        assert_ne!(c.optimizer().critic_matrix(), &SMatrix::<f64, 3, 3>::identity());
    }

    #[test]
    fn invalid_rate_scale_skips_learning_but_still_controls() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Direct)).unwrap();
        c.tick(&x0(), 0.0);
        let before = *c.tracker();
        let r = c.tick_scaled(&x0(), 0.0, RateScale { critic: f64::NAN, actor: 1.0 });
        assert!(r.status.contains(Status::RATE_FAULT | Status::LEARNING_SKIPPED));
        assert!(!r.status.contains(Status::HOLDING));
        assert_eq!(c.tracker().critic_matrix(), before.critic_matrix());
    }

    /// Algorithm 2 (difference-of-bases regressor) on an 8 x 8 critic, written out on its own
    /// from the update law (eq. `critic2`), not through critic.rs: with
    /// `phi_ij = (z_i z_j - gamma z'_i z'_j)` (doubled off the diagonal, i <= j), the TD error
    /// `delta = 1/2 sum h_ij phi_ij - cost`, and `eta = rate / (1 + |phi|^2)` when normalised,
    /// `h_ij <- h_ij - eta delta phi_ij` (both triangles).
    fn algorithm2_by_hand(
        h: &SMatrix<f64, 8, 8>,
        z: &SVector<f64, 8>,
        z_next: &SVector<f64, 8>,
        cost: f64,
        settings: &crate::critic::GradientSettings<f64>,
    ) -> SMatrix<f64, 8, 8> {
        let phi = |i: usize, j: usize| {
            let p = z[i] * z[j] - settings.discount * z_next[i] * z_next[j];
            if i == j { p } else { 2.0 * p }
        };
        let (mut delta, mut norm2) = (-cost, 0.0);
        for j in 0..8 {
            for i in 0..=j {
                delta += 0.5 * h[(i, j)] * phi(i, j);
                norm2 += phi(i, j) * phi(i, j);
            }
        }
        let eta = settings.rate / if settings.normalized { 1.0 + norm2 } else { 1.0 };
        SMatrix::from_fn(|i, j| h[(i, j)] - eta * delta * phi(i.min(j), i.max(j)))
    }

    fn eight_by_eight<const N: usize, const M: usize>() {
        // A generic chain of integrators with M inputs, both loops learning.
        type Cfg<const N: usize, const M: usize> = ControllerConfig<f64, N, M, 8, 3, 0, 3, 4>;
        let base = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let config: Cfg<N, M> = ControllerConfig {
            mode: Mode::TrackerAndOptimizer,
            tracker: TrackerConfig { tracked_state: 0, ..base.tracker },
            optimizer: crate::optimizer::OptimizerConfig {
                state_weight: SMatrix::identity(),
                control_weight: SMatrix::identity(),
                learning: base.optimizer.learning,
                // The whole applied command (the tracker's), so that the command's rows and
                // columns of the 8 x 8 critic are not zero.
                critic_action: CriticAction::AppliedCommand,
                initial_critic: SMatrix::identity(),
                initial_gain: SMatrix::zeros(),
                probing: None,
            },
            tracker_allocation: SVector::repeat(1.0),
            actuator: crate::safety::ActuatorConfig::unlimited(),
            safety: crate::safety::SafetyConfig::finite_only(),
        };
        let settings = config.optimizer.learning.critic;
        assert_eq!(settings.regressor, crate::critic::Regressor::DifferenceOfBases);
        let mut c: Controller<f64, N, M, 8, 3, 0, 3, 4> = Controller::try_new(config).unwrap();
        let mut x = SVector::<f64, N>::from_fn(|i, _| 1.0 - 0.2 * i as f64);
        let mut checked = 0;
        let mut largest_step = 0.0_f64;
        for k in 0..100 {
            // What the state critic learns from at this tick: the transition remembered last tick,
            // and the next state with the actor's action as the gain stands before the tick.
            let pair = &c.optimizer().pair;
            let (h, z, cost) = (*pair.critic().matrix(), *pair.last_state_action(), pair.last_cost());
            let z_next: SVector<f64, 8> =
                SVector::from_fn(|i, _| if i < N { x[i] } else { (c.optimizer_gain() * x)[i - N] });
            let r = c.tick(&x, (k as f64 * 0.05).sin());
            assert!(r.command.iter().all(|v| v.is_finite()));
            assert!(!r.status.intersects(Status::FAULTS), "tick {k}: {:?}", r.status);
            let learned = *c.optimizer().critic_matrix();
            if k > 0 {
                // From the second tick on every transition is learned from (no fault, no limit).
                let expected = algorithm2_by_hand(&h, &z, &z_next, cost, &settings);
                let error = (learned - expected).abs().max();
                assert!(error <= 1e-12 * h.abs().max().max(1.0), "tick {k}: critic off the law by {error}");
                largest_step = largest_step.max((learned - h).abs().max());
                checked += 1;
            } else {
                assert_eq!(learned, h, "the first tick learns nothing");
            }
            // What it remembers for the next tick: [x_k; the command] and its stage cost.
            let action: SVector<f64, M> = match c.config().optimizer.critic_action {
                CriticAction::OwnCommand => r.optimizer_command,
                CriticAction::AppliedCommand => r.command,
            };
            let remembered = c.optimizer().pair.last_state_action();
            assert!((0..8).all(|i| remembered[i] == if i < N { x[i] } else { action[i - N] }));
            let stage = 0.5 * (x.norm_squared() + action.norm_squared());
            assert!((c.optimizer().pair.last_cost() - stage).abs() <= 1e-15 * stage.max(1.0));
            x = SVector::from_fn(|i, _| {
                let next = if i + 1 < N { x[i + 1] } else { 0.0 };
                x[i] + 0.05 * next + if i >= N - M { 0.05 * r.command[i + M - N] } else { 0.0 }
            });
        }
        assert_eq!((c.ticks(), checked), (100, 99));
        // The law moved the critic (a check of a frozen critic against itself would pass too).
        // Measured: 0.20 (one control) and 0.16 (two), against the 1e-12 tolerance above.
        assert!(largest_step > 0.08, "the critic hardly moved: {largest_step}");
    }

    use crate::tracker::TrackerConfig;

    /// A good sample of `x` and `reference` at the nominal rates, as sanitize passes it on.
    fn good(x: SVector<f64, 2>, reference: f64) -> Inputs<f64, 2> {
        Inputs { x, reference, ok: true, rates_ok: true, rates: RateScale::nominal(), status: Status::NONE }
    }

    fn parts(optimizer: f64, tracker: f64) -> CommandParts<f64, 1> {
        CommandParts { optimizer: SVector::<f64, 1>::new(optimizer), tracker }
    }

    fn limited(lower: f64, upper: f64) -> Option<CommandRange<f64, 1>> {
        Some(CommandRange { lower: SVector::<f64, 1>::new(lower), upper: SVector::<f64, 1>::new(upper) })
    }

    #[test]
    fn sanitize_replaces_a_bad_sample_by_the_last_good_one_and_a_bad_rate_scale_by_zero() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let rates = RateScale { critic: 0.5, actor: 2.0 };
        let expected = Inputs { rates, ..good(x0(), 0.25) };
        assert_eq!(c.sanitize(&x0(), 0.25, rates), expected);
        c.run.last_measurement = SVector::from([0.25, -0.5]);
        c.run.last_reference = 0.125;
        let bad = c.sanitize(
            &SVector::from([f64::NAN, 0.0]),
            f64::INFINITY,
            RateScale { critic: -1.0, actor: 1.0 },
        );
        let faults = Status::MEASUREMENT_FAULT | Status::REFERENCE_FAULT | Status::RATE_FAULT;
        let zero = RateScale { critic: 0.0, actor: 0.0 };
        let expected = Inputs {
            ok: false,
            rates_ok: false,
            rates: zero,
            status: faults,
            ..good(SVector::from([0.25, -0.5]), 0.125)
        };
        assert_eq!(bad, expected);
        // A bad rate scale alone: the sample is still used.
        let r = c.sanitize(&x0(), 0.25, RateScale { critic: 1.0, actor: f64::INFINITY });
        assert_eq!((r.ok, r.rates_ok, r.rates, r.status), (true, false, zero, Status::RATE_FAULT));
    }

    #[test]
    fn observe_scales_the_error_and_reseeds_the_memory_after_a_break() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        // x = [1, 0.5], T = 0.25: e = 10 (0.25 - 1) = -7.5; no history yet, so E = [e, e, e].
        let first = c.observe(&good(x0(), 0.25));
        let reseeded = SVector::<f64, 3>::repeat(-7.5);
        assert_eq!(first, Observation { error: -7.5, errors: reseeded, s: reseeded });
        // An unbroken history shifts the new error in (s = E with no past commands).
        c.run.memory_valid = true;
        c.tracker.set_errors(SVector::from([1.0, 2.0, 3.0]));
        let next = c.observe(&good(x0(), 0.25));
        let shifted = SVector::<f64, 3>::new(-7.5, 1.0, 2.0);
        assert_eq!(next, Observation { error: -7.5, errors: shifted, s: shifted });
    }

    #[test]
    fn learn_steps_both_loops_only_on_a_good_transition() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let r = c.tick(&x0(), 0.0);
        let inputs = good(plant_step(&x0(), r.command[0]), 0.0);
        let obs = c.observe(&inputs);
        // Each loop's own step, taken on copies.
        let (mut tracker, mut optimizer) = (c.tracker.pair, c.optimizer.pair);
        let t = tracker.learn(&c.config.tracker.learning, TRACKER_FLAGS, &obs.s, true, 1.0, 1.0);
        let o = optimizer.learn(&c.config.optimizer.learning, OPTIMIZER_FLAGS, &inputs.x, true, 1.0, 1.0);
        // A broken transition, a bad sample or a bad rate scale: nothing is committed.
        let skipped =
            Learned { tracker_td_error: 0.0, optimizer_td_error: 0.0, status: Status::LEARNING_SKIPPED };
        for (transition, ok, rates_ok) in [(false, true, true), (true, false, true), (true, true, false)] {
            let mut idle = c.clone();
            idle.run.transition_valid = transition;
            assert_eq!(idle.learn(&Inputs { ok, rates_ok, ..inputs }, &obs), skipped);
            assert_eq!((idle.tracker.pair, idle.optimizer.pair), (c.tracker.pair, c.optimizer.pair));
        }
        let learned = c.learn(&inputs, &obs);
        assert_eq!(
            learned,
            Learned { tracker_td_error: t.td_error, optimizer_td_error: o.td_error, status: Status::NONE }
        );
        assert_eq!((c.tracker.pair, c.optimizer.pair), (tracker, optimizer));
        assert_ne!(*c.tracker.critic_matrix(), c.config.tracker.initial_critic);
    }

    #[test]
    fn learn_reports_the_guard_of_each_loop_that_fails_it() {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let r = c.tick(&x0(), 0.0);
        let inputs = good(plant_step(&x0(), r.command[0]), 0.0);
        let obs = c.observe(&inputs);
        // A control entry of zero fails the guard (H_cc > 1e-8): that loop's greedy gain is
        // undefined, and its flag is raised whatever the other loop does.
        let tracker_blind = |c: &mut TestController<f64>| {
            let mut h = *c.tracker.pair.critic().matrix();
            h[(3, 3)] = 0.0;
            c.tracker.pair.set_weights(h, *c.tracker.pair.actor().gain());
        };
        let optimizer_blind = |c: &mut TestController<f64>| {
            let mut h = *c.optimizer.pair.critic().matrix();
            h[(2, 2)] = 0.0;
            c.optimizer.pair.set_weights(h, *c.optimizer.pair.actor().gain());
        };
        let (tracker, optimizer) = (Status::TRACKER_GUARD, Status::OPTIMIZER_GUARD);
        for (blind_tracker, blind_optimizer) in [(true, false), (false, true), (true, true), (false, false)] {
            let mut c = c.clone();
            if blind_tracker {
                tracker_blind(&mut c);
            }
            if blind_optimizer {
                optimizer_blind(&mut c);
            }
            let status = c.learn(&inputs, &obs).status;
            let guards = Status::from_bits(status.bits() & (tracker | optimizer).bits());
            let mut expected = Status::NONE;
            expected.set_if(tracker, blind_tracker);
            expected.set_if(optimizer, blind_optimizer);
            assert_eq!(guards, expected, "tracker {blind_tracker}, optimizer {blind_optimizer}: {status:?}");
        }
    }

    #[test]
    fn learn_reports_a_nar_of_either_loop_or_of_both() {
        use crate::fixed_point::Fix64;
        let fix = Fix64::from_f64;
        let mut c =
            TestController::<Fix64>::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        let x = x0().map(fix);
        let r = c.tick(&x, fix(0.0));
        let inputs = Inputs {
            x: plant_step(&x0(), r.command[0].to_f64()).map(fix),
            reference: fix(0.0),
            ok: true,
            rates_ok: true,
            rates: RateScale::nominal(),
            status: Status::NONE,
        };
        let obs = c.observe(&inputs);
        assert!(!c.clone().learn(&inputs, &obs).status.contains(Status::FIXED_NAR));
        // A NaR weight makes that loop's step a NaR (refused, and reported): by one loop, the
        // other or both, the tick reports it.
        for (tracker_nar, optimizer_nar) in [(true, false), (false, true), (true, true)] {
            let mut c = c.clone();
            if tracker_nar {
                let mut h = *c.tracker.pair.critic().matrix();
                h[(0, 0)] = Fix64::NAR;
                c.tracker.pair.set_weights(h, *c.tracker.pair.actor().gain());
            }
            if optimizer_nar {
                let mut h = *c.optimizer.pair.critic().matrix();
                h[(0, 0)] = Fix64::NAR;
                c.optimizer.pair.set_weights(h, *c.optimizer.pair.actor().gain());
            }
            let status = c.learn(&inputs, &obs).status;
            assert!(
                status.contains(Status::FIXED_NAR),
                "tracker {tracker_nar}, optimizer {optimizer_nar}: {status:?}"
            );
        }
    }

    #[test]
    fn act_requests_each_loops_law_and_nothing_from_a_loop_left_out() {
        let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.tracker.initial_gain = SMatrix::<f64, 1, 3>::new(0.5, 0.25, 0.0);
        config.optimizer.initial_gain = SMatrix::<f64, 1, 2>::new(-0.5, 0.25);
        let s = SVector::<f64, 3>::new(2.0, 4.0, 8.0);
        let obs = Observation { error: 2.0, errors: s, s };
        // C = 0.5 * 2 + 0.25 * 4 = 2; U = -0.5 * 1 + 0.25 * 0.5 = -0.375 (no probing).
        for (mode, expected) in [
            (Mode::TrackerAndOptimizer, parts(-0.375, 2.0)),
            (Mode::TrackerOnly, parts(0.0, 2.0)),
            (Mode::OptimizerOnly, parts(-0.375, 0.0)),
        ] {
            let mut c = TestController::try_new(ControllerConfig { mode, ..config }).unwrap();
            assert_eq!(c.act(&good(x0(), 0.0), &obs), expected, "{mode:?}");
        }
    }

    #[test]
    fn protect_holds_the_good_parts_for_hold_ticks_then_goes_neutral() {
        let mut c = holding(2, 0.0625);
        c.run.safe.held = parts(0.25, 0.5);
        let request = parts(1.0, 1.0);
        // A good sample applies its request: U + C = 2.
        let p = c.protect(&good(x0(), 0.0), &request);
        assert_eq!((p.command[0], p.applied, p.status, p.latched.fault), (2.0, request, Status::NONE, false));
        // Faulty ticks 1 and 2 hold U = 0.25, C = 0.5 (0.75 in all); from the 3rd, neutral.
        let bad = Inputs { ok: false, ..good(x0(), 0.0) };
        let (hold, neutral) =
            ((0.75, parts(0.25, 0.5), Status::HOLDING), (0.0625, parts(0.0625, 0.0), Status::NEUTRAL));
        for (before, (command, applied, status)) in [(0, hold), (1, hold), (2, neutral), (9, neutral)] {
            c.run.safe.fault_ticks = before;
            let p = c.protect(&bad, &request);
            assert_eq!(
                (p.command[0], p.applied, p.status, p.latched.fault),
                (command, applied, status, true)
            );
        }
        // A non-finite request on a good sample is a command fault, held the same way.
        c.run.safe.fault_ticks = 0;
        let p = c.protect(&good(x0(), 0.0), &parts(f64::NAN, 1.0));
        assert_eq!((p.command[0], p.status), (0.75, Status::COMMAND_FAULT | Status::HOLDING));
    }

    #[test]
    fn a_bad_sample_with_a_non_finite_request_is_one_fault_held_like_any_other() {
        let mut c = holding(2, 0.0625);
        c.run.safe.held = parts(0.25, 0.5);
        let bad = Inputs { ok: false, ..good(x0(), 0.0) };
        for request in [parts(f64::NAN, 1.0), parts(1.0, f64::INFINITY)] {
            let p = c.protect(&bad, &request);
            // The input fault is the sample's (sanitize reports it); the command is held.
            assert_eq!((p.command[0], p.status, p.latched.fault), (0.75, Status::HOLDING, true));
        }
    }

    #[test]
    fn the_next_transition_is_learned_from_after_a_good_tick_unless_it_was_limited_under_freeze() {
        // Limits of +-2: a request of U + C = 1.5 passes, 4 saturates.
        for (policy, request, saturates, learnable) in [
            (LimitedLearning::Freeze, parts(0.5, 1.0), false, true),
            (LimitedLearning::Freeze, parts(1.0, 3.0), true, false),
            (LimitedLearning::LearnApplied, parts(0.5, 1.0), false, true),
            (LimitedLearning::LearnApplied, parts(1.0, 3.0), true, true),
        ] {
            let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
            config.actuator.limits = limited(-2.0, 2.0);
            config.actuator.limited_learning = policy;
            let mut c = TestController::try_new(config).unwrap();
            let what = format!("{policy:?}, saturated {saturates}");
            let inputs = good(x0(), 0.25);
            let obs = c.observe(&inputs);
            let p = c.protect(&inputs, &request);
            assert_eq!(p.shaping.contains(Status::SATURATED), saturates, "{what}");
            c.remember(&inputs, &obs, &request, &p);
            assert_eq!((c.run.memory_valid, c.run.transition_valid), (true, learnable), "{what}");
            // After a faulty tick, never.
            let bad = Inputs { ok: false, ..inputs };
            let p = c.protect(&bad, &request);
            c.remember(&bad, &obs, &request, &p);
            assert_eq!((c.run.memory_valid, c.run.transition_valid), (false, false), "{what}");
        }
    }

    #[test]
    fn protect_splits_a_limited_command_into_each_loops_share() {
        let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.actuator.limits = limited(-2.0, 2.0);
        let c = TestController::try_new(config).unwrap();
        // U = 1, C = 3: 4 requested, saturated at 2, so half of each applied.
        let p = c.protect(&good(x0(), 0.0), &parts(1.0, 3.0));
        assert_eq!((p.command[0], p.applied), (2.0, parts(0.5, 1.5)));
        assert_eq!((p.status, p.shaping), (Status::SATURATED, Status::SATURATED));
        // Rate limit 0.5 from the last command 1: 4 requested, 1.5 applied, 3/8 of each.
        config.actuator.rate_limit = Some(SVector::<f64, 1>::new(0.5));
        let mut c = TestController::try_new(config).unwrap();
        c.run.safe.last_command = SVector::<f64, 1>::new(1.0);
        let p = c.protect(&good(x0(), 0.0), &parts(1.0, 3.0));
        assert_eq!((p.command[0], p.applied, p.status), (1.5, parts(0.375, 1.125), Status::RATE_LIMITED));
    }

    #[test]
    fn the_tracker_share_is_its_smallest_applied_ratio_over_the_channels_it_reaches() {
        let request = CommandParts { optimizer: SVector::<f64, 2>::new(2.0, 4.0), tracker: 8.0 };
        let ratio = SVector::<f64, 2>::new(0.5, 0.25);
        // Allocated to the first channel only: C at its ratio 1/2; U channel by channel.
        let first = request.shares(&ratio, &nalgebra::Vector2::new(1.0, 0.0));
        assert_eq!(first, CommandParts { optimizer: nalgebra::Vector2::new(1.0, 1.0), tracker: 4.0 });
        // To both: at the smaller ratio 1/4, so that no channel gets more of it than was applied.
        assert_eq!(request.shares(&ratio, &nalgebra::Vector2::new(1.0, 0.5)).tracker, 2.0);
        assert_eq!(request.total(&nalgebra::Vector2::new(1.0, 0.5)), nalgebra::Vector2::new(10.0, 8.0));
    }

    #[test]
    fn remember_stores_the_applied_shares_costs_and_latch() {
        let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.actuator.limits = limited(-2.0, 2.0);
        let mut c = TestController::try_new(config).unwrap();
        let inputs = good(x0(), 0.25);
        let obs = c.observe(&inputs);
        let request = parts(1.0, 3.0);
        let p = c.protect(&inputs, &request);
        assert_eq!(c.remember(&inputs, &obs, &request, &p), Status::NONE);
        // The tracker: z = [E; C applied] = [-7.5, -7.5, -7.5, 1.5], cost
        // 1/2 (1e-2 * 3 * 7.5^2 + 1e-2 * 1.5^2) = 0.855.
        let pair = c.tracker.actor_critic();
        assert_eq!(*pair.last_state_action(), SMatrix::<f64, 4, 1>::new(-7.5, -7.5, -7.5, 1.5));
        assert!((pair.last_cost() - 0.855).abs() < 1e-15, "{}", pair.last_cost());
        assert_eq!(*c.tracker.errors(), SVector::<f64, 3>::repeat(-7.5));
        // The optimizer (its own command): z = [1, 0.5, 0.5], cost 1/2 (1 + 0.1 * 0.25 + 0.25) = 0.6375.
        let pair = c.optimizer.actor_critic();
        assert_eq!(*pair.last_state_action(), SMatrix::<f64, 3, 1>::new(1.0, 0.5, 0.5));
        assert!((pair.last_cost() - 0.6375).abs() < 1e-15, "{}", pair.last_cost());
        // The latch holds the shares applied; a saturated start is not learned from (Freeze).
        assert_eq!(
            (c.run.safe.held, c.run.safe.last_command[0], c.run.safe.fault_ticks),
            (parts(0.5, 1.5), 2.0, 0)
        );
        assert_eq!((c.run.memory_valid, c.run.transition_valid, c.ticks()), (true, false, 1));
        assert_eq!((c.run.last_measurement, c.run.last_reference), (x0(), 0.25));
        // A faulty tick: the memories and what is held stay, the next transition is not learned.
        let bad = Inputs { ok: false, ..good(x0(), 0.25) };
        let p = c.protect(&bad, &request);
        let obs = c.observe(&bad);
        assert_eq!(c.remember(&bad, &obs, &request, &p), Status::NONE);
        assert_eq!((c.run.safe.held, c.run.safe.fault_ticks), (parts(0.5, 1.5), 1));
        assert_eq!((c.run.memory_valid, c.run.transition_valid), (false, false));
        assert_eq!(*c.tracker.errors(), SVector::<f64, 3>::repeat(-7.5));
    }

    #[test]
    fn an_8x8_state_critic_with_one_control_follows_algorithm_2_tick_by_tick() {
        eight_by_eight::<7, 1>();
    }

    #[test]
    fn an_8x8_state_critic_with_two_controls_follows_algorithm_2_tick_by_tick() {
        eight_by_eight::<6, 2>();
    }
}
