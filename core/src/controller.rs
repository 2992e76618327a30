//! The controller: both learning loops behind one `tick` per sample.
//!
//! Each tick, in the order of docs/DESIGN.md:
//! 1. check the inputs (finite, within the configured ranges); a bad sample gets a fault status and
//!    a safe command, and nothing is learned from it or from the transition after it;
//! 2. form the tracking error `e_k = scale (T_k - X_k[i])` and the error memory `E_k`
//!    (`E_0 = [e_0, e_0, e_0]`, and the same after a fault);
//! 3. learn from the transition k-1 -> k: each loop's critic step and then its actor step
//!    ([`crate::learner`]);
//! 4. act: `C_k = Omega_a E_k`, `U_k = Upsilon_a X_k` (zero in tracker-only mode),
//!    `U_T = sat(U_k + C_k)`;
//! 5. remember `z_k` (with the command as applied) and its cost for the next tick, and report.
//!
//! The tick does the same work whatever the data: every candidate is computed and then kept or
//! dropped by selection, and no path can panic.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ConfigError, ControllerConfig, Mode};
use crate::critic::{CriticUpdate, Gradient};
use crate::learner::{LearnOutcome, LoopFlags};
use crate::linalg::{all_finite, any_nar, el, pick};
use crate::optimizer::{CriticAction, Optimizer};
use crate::safety::{LimitedLearning, applied_ratio, check_inputs, shape_command};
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
    /// The command applied on the previous tick (the rate limit's reference).
    pub last_command: SVector<T, M>,
    /// The parts of the last command applied on a good tick (what a fault holds).
    pub held_optimizer_command: SVector<T, M>,
    pub held_tracker_command: T,
    /// The last good inputs, used in place of bad ones so that arithmetic stays finite.
    pub last_measurement: SVector<T, N>,
    pub last_reference: T,
    /// The error memory holds an unbroken history up to the previous tick.
    pub memory_valid: bool,
    /// The previous tick was good, so the transition from it may be learned from.
    pub transition_valid: bool,
    /// Consecutive faulty ticks so far.
    pub fault_ticks: u32,
}

impl<T: Scalar, const N: usize, const M: usize> RunState<T, N, M> {
    /// The state before the first tick (or after a restart).
    pub fn start(neutral: SVector<T, M>) -> Self {
        Self {
            last_command: neutral,
            held_optimizer_command: SVector::zeros(),
            held_tracker_command: T::zero(),
            last_measurement: SVector::zeros(),
            last_reference: T::zero(),
            memory_valid: false,
            transition_valid: false,
            fault_ticks: 0,
        }
    }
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
        &self.run.last_command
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
        let cfg = &self.config;

        // 1. Inputs.
        let mut status = check_inputs(&cfg.safety, measurement, reference);
        let inputs_ok = status.is_empty();
        let rates_ok = rates.critic.is_finite()
            & rates.actor.is_finite()
            & (rates.critic >= T::zero())
            & (rates.actor >= T::zero());
        status.set_if(Status::RATE_FAULT, !rates_ok);
        let x = pick(inputs_ok, *measurement, self.run.last_measurement);
        let reference = pick(inputs_ok, reference, self.run.last_reference);
        let critic_scale = pick(rates_ok, rates.critic, T::zero());
        let actor_scale = pick(rates_ok, rates.actor, T::zero());

        // 2. Error and tracker state.
        let error = cfg.tracker.error_scale * (reference - el(&x, cfg.tracker.tracked_state));
        let errors = self.tracker.errors_after(error, !self.run.memory_valid);
        let s = self.tracker.state_with(&errors);

        // 3. Learn from the transition k-1 -> k.
        let tracker_on = cfg.mode != Mode::OptimizerOnly;
        let optimizer_on = cfg.mode != Mode::TrackerOnly;
        let learn = inputs_ok & rates_ok & self.run.transition_valid;
        status.set_if(Status::LEARNING_SKIPPED, !learn);
        let idle = LearnOutcome { td_error: T::zero(), status: Status::NONE };
        let tracker_out = if tracker_on {
            self.tracker.pair.learn(
                &cfg.tracker.learning,
                TRACKER_FLAGS,
                &s,
                learn,
                critic_scale,
                actor_scale,
            )
        } else {
            idle
        };
        let optimizer_out = if optimizer_on {
            self.optimizer.pair.learn(
                &cfg.optimizer.learning,
                OPTIMIZER_FLAGS,
                &x,
                learn,
                critic_scale,
                actor_scale,
            )
        } else {
            idle
        };
        status |= tracker_out.status | optimizer_out.status;

        // 4. Act (with probing noise while it lasts, on good samples only).
        let tracker_noise = el(&self.tracker.probe.sample::<1>(&cfg.tracker.probing, inputs_ok), 0);
        let optimizer_noise = self.optimizer.probe.sample::<M>(&cfg.optimizer.probing, inputs_ok);
        let tracker_request =
            if tracker_on { el(&self.tracker.pair.act(&s), 0) + tracker_noise } else { T::zero() };
        let optimizer_request =
            if optimizer_on { self.optimizer.pair.act(&x) + optimizer_noise } else { SVector::zeros() };
        let command_ok = all_finite(&(optimizer_request + cfg.tracker_allocation * tracker_request));
        let fault = !inputs_ok | !command_ok;
        status.set_if(Status::COMMAND_FAULT, inputs_ok & !command_ok);
        let fault_ticks = pick(fault, self.run.fault_ticks.saturating_add(1), 0);
        let holding = fault & (fault_ticks <= cfg.safety.hold_ticks);
        let neutral = fault & !holding;
        status.set_if(Status::HOLDING, holding);
        status.set_if(Status::NEUTRAL, neutral);
        let optimizer_part = pick(
            holding,
            self.run.held_optimizer_command,
            pick(neutral, cfg.safety.neutral_command, optimizer_request),
        );
        let tracker_part =
            pick(holding, self.run.held_tracker_command, pick(neutral, T::zero(), tracker_request));
        let requested = optimizer_part + cfg.tracker_allocation * tracker_part;
        let (command, shaping) = shape_command(&cfg.actuator, &requested, &self.run.last_command);
        status |= shaping;
        let ratio = applied_ratio(&requested, &command);
        let optimizer_applied = optimizer_part.component_mul(&ratio);
        let tracker_ratio = ratio
            .iter()
            .zip(cfg.tracker_allocation.iter())
            .fold(T::one(), |m, (r, a)| pick(*a != T::zero(), m.min(*r), m));
        let tracker_applied = tracker_part * tracker_ratio;

        // 5. Remember.
        self.tracker.set_errors(pick(inputs_ok, errors, *self.tracker.errors()));
        let tracker_cost = cfg.tracker.stage_cost(&errors, tracker_applied);
        self.tracker.pair.remember(&s, &SVector::<T, 1>::new(tracker_applied), tracker_cost);
        self.tracker.push_command(tracker_applied);
        let mut optimizer_nar = false;
        if optimizer_on {
            let action = match cfg.optimizer.critic_action {
                CriticAction::OwnCommand => optimizer_applied,
                CriticAction::AppliedCommand => command,
            };
            let optimizer_cost = cfg.optimizer.stage_cost(&x, &action);
            self.optimizer.pair.remember(&x, &action, optimizer_cost);
            if T::CAN_BE_NAR {
                optimizer_nar = optimizer_cost.is_nar() | any_nar(&optimizer_request);
            }
        }
        // Fixed point: a NaR in this tick's error, commands or costs (the learners report their own).
        if T::CAN_BE_NAR {
            let nar = error.is_nar()
                | tracker_request.is_nar()
                | tracker_applied.is_nar()
                | tracker_cost.is_nar()
                | optimizer_nar;
            status.set_if(Status::FIXED_NAR, nar);
        }
        self.run.memory_valid = inputs_ok;
        let limited = shaping.intersects(Status::SATURATED | Status::RATE_LIMITED);
        let learn_limited = cfg.actuator.limited_learning == LimitedLearning::LearnApplied;
        self.run.transition_valid = !fault & (learn_limited | !limited);
        self.run.fault_ticks = fault_ticks;
        self.run.last_command = command;
        self.run.held_optimizer_command = pick(fault, self.run.held_optimizer_command, optimizer_applied);
        self.run.held_tracker_command = pick(fault, self.run.held_tracker_command, tracker_applied);
        self.run.last_measurement = x;
        self.run.last_reference = reference;
        self.ticks = self.ticks.wrapping_add(1);

        TickReport {
            command,
            optimizer_command: optimizer_applied,
            tracker_command: tracker_applied,
            tracking_error: error,
            tracker_td_error: tracker_out.td_error,
            optimizer_td_error: optimizer_out.td_error,
            status,
        }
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

    #[test]
    fn bad_measurement_holds_then_goes_neutral_and_never_touches_weights() {
        let mut config = robust::<f64>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        config.safety.hold_ticks = 3;
        config.safety.neutral_command = SVector::<f64, 1>::new(0.05);
        let mut c = TestController::try_new(config).unwrap();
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

    #[test]
    fn an_8x8_state_critic_with_one_control_follows_algorithm_2_tick_by_tick() {
        eight_by_eight::<7, 1>();
    }

    #[test]
    fn an_8x8_state_critic_with_two_controls_follows_algorithm_2_tick_by_tick() {
        eight_by_eight::<6, 2>();
    }
}
