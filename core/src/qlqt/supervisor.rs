//! The supervisor: which gain is in force, which was the last good one, and the rule that adopts,
//! accepts or reverts a gain at the end of each evaluation window.
//!
//! At the end of a window (the data of one policy, the gain in force):
//! 1. if the gain in force is on trial, its window's mean stage cost is compared with the good
//!    cost, a running maximum of the last good gains' window costs that forgets by a factor
//!    `memory` per window (so that a cost that varies with the reference, such as a sinusoid's
//!    phase, is compared with its recent peaks, not with its last trough): above
//!    `revert_factor` times it, the trial gain is dropped and the last good
//!    gain (and whether the learner was engaged with it) is restored, flag
//!    [`Status::GAIN_REVERTED`]; otherwise the trial gain becomes the last good one;
//! 2. if not reverted, the gain in force (now good) folds its window's cost into the good cost,
//!    and the window's candidate (the greedy gain of the evaluated Q-function) is adopted when it
//!    is healthy and the window was excited enough ([`Status::GAIN_ADOPTED`]; it goes on trial);
//!    otherwise [`Status::GAIN_REFUSED`] or [`Status::EXCITATION_LOW`] and the gain is kept;
//! 3. after [`SupervisorConfig::settle_windows`] consecutive windows whose adopted gain was within
//!    the convergence tolerance of the one before, the gain is **settled**: it is held (no
//!    candidate is adopted, [`Status::GAIN_SETTLED`] at each window's end) and the learner lets
//!    its probing decay below the floor, so the converged law tracks without the excitation's
//!    noise (unexcited windows propose nothing anyway). The settled state is left
//!    ([`Status::SETTLE_LEFT`]; learning resumes, probing back to at least its floor) when a
//!    window's cost exceeds [`SupervisorConfig::leave_factor`] times the settled cost (the plant
//!    or the reference changed), or on a revert. The settled cost is the running maximum of the
//!    settled windows' costs, forgetting like the good cost, from the first settled window on
//!    (not the good cost, which remembers the windows that were probed at the floor);
//! 4. a window whose command sat at a limit for more than half its ticks while it cost more
//!    than the window before (a trial: more than the good cost) is a failing window whatever
//!    its cost ratio ([`Status::HELD_AT_LIMIT`]): a gain that pins the actuator while the error
//!    grows is reverted at its trial's end, and a good gain doing so twice is reset (step 5). A
//!    slow runaway held by the actuator never reaches the revert factor's cost, so the ratio
//!    alone would keep it;
//! 5. a good gain is judged too: when the gain in force was not on trial and its window cost
//!    more than `revert_factor` times the good cost, [`FAILING_WINDOWS`] times in a row, its cost
//!    is growing window after window, as a gain that destabilises the loop makes it (an accepted
//!    trial in between ends the row, a reverted one does not; a window in which the reference
//!    jumped is not judged: its transient is the reference's), and it is dropped: the
//!    configured initial gain (and whether the learner acted with it) becomes the gain in force
//!    and the good one, the good and settled costs are forgotten and learning starts over
//!    ([`Status::GAIN_RESET`] with [`Status::GAIN_REVERTED`]). A plant that changes raises the
//!    cost once, not again and again (the good cost takes the costlier window in), so it does
//!    not reset the gain; the settled state's leave factor answers that.
//!
//! Flight autotuners work the same way: a gain that makes things worse is reverted, and only gains
//! that have passed their trial are good (and may be persisted: [`Supervisor::good_gain`]).

use crate::Scalar;
use nalgebra::SMatrix;

use crate::linalg::pick;
use crate::qlqt::config::SupervisorConfig;
use crate::status::Status;

/// Consecutive failing windows of a good gain (step 5 of the [module docs](self)) that reset the
/// learner to its initial gain: one may be a plant change, the second is growth.
pub const FAILING_WINDOWS: u32 = 2;

/// What the end of a window decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowVerdict {
    /// The flags to report.
    pub status: Status,
    /// The candidate was adopted (it goes on trial).
    pub adopted: bool,
    /// A candidate was adopted that differs from the previous gain by less than the convergence
    /// tolerance.
    pub converged: bool,
    /// The trial gain was reverted.
    pub reverted: bool,
    /// The gain is settled after this window (held; probing decays below its floor).
    pub settled: bool,
    /// The settled state was left at this window's end.
    pub left: bool,
    /// The good gain failed and the initial gain was restored (step 5 of the [module docs](self)).
    pub reset: bool,
}

/// The gains and the cost bookkeeping (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor<T, const NS: usize> {
    pub(crate) in_force: SMatrix<T, 1, NS>,
    pub(crate) engaged: bool,
    pub(crate) good: SMatrix<T, 1, NS>,
    pub(crate) good_engaged: bool,
    pub(crate) good_cost: T,
    pub(crate) on_trial: bool,
    pub(crate) cost_sum: T,
    pub(crate) cost_count: u32,
    /// The gain in force is settled (see the [module docs](self)).
    pub(crate) settled: bool,
    /// Consecutive windows whose adopted gain counted as converged.
    pub(crate) agreements: u32,
    /// The settled windows' running maximum cost (forgetting by `memory` per window), which a
    /// window must exceed by the leave factor to release the gain; the largest finite value
    /// until the first settled window has ended.
    pub(crate) settled_cost: T,
    /// The gain the learner started with (scaled units), and whether it acted from the start:
    /// what a reset restores.
    pub(crate) initial: SMatrix<T, 1, NS>,
    pub(crate) initial_engaged: bool,
    /// Consecutive failing windows of the good gain (step 5 of the [module docs](self)).
    pub(crate) failures: u32,
    /// The reference jumped in this window (see [`Self::record_cost`]).
    pub(crate) jumped: bool,
    /// Counted ticks of this window whose command was limited.
    pub(crate) limited_count: u32,
    /// The last window's mean cost (the largest finite value before the first).
    pub(crate) last_cost: T,
}

impl<T: Scalar, const NS: usize> Supervisor<T, NS> {
    /// Starts with `initial` in force and good; engaged if the learner's own gain acts from the
    /// start (no fallback controller).
    pub fn new(initial: SMatrix<T, 1, NS>, engaged: bool) -> Self {
        Self {
            in_force: initial,
            engaged,
            good: initial,
            good_engaged: engaged,
            good_cost: T::max_finite(),
            on_trial: false,
            cost_sum: T::zero(),
            cost_count: 0,
            settled: false,
            agreements: 0,
            settled_cost: T::max_finite(),
            initial,
            initial_engaged: engaged,
            failures: 0,
            jumped: false,
            limited_count: 0,
            last_cost: T::max_finite(),
        }
    }

    /// The gain in force (scaled units).
    pub fn gain(&self) -> &SMatrix<T, 1, NS> {
        &self.in_force
    }

    /// The last gain that passed its trial (scaled units).
    pub fn good_gain(&self) -> &SMatrix<T, 1, NS> {
        &self.good
    }

    /// True once the learner's own gain acts (rather than a fallback controller's command).
    pub fn engaged(&self) -> bool {
        self.engaged
    }

    /// True while the gain in force is on trial.
    pub fn on_trial(&self) -> bool {
        self.on_trial
    }

    /// True while the gain in force is settled (held, no candidate adopted).
    pub fn settled(&self) -> bool {
        self.settled
    }

    /// Adds one tick's stage cost to the window's mean (when `counted`); `jump` marks a tick of a
    /// reference jump (the window is then not judged for a failing good gain), `limited` a tick
    /// whose command was limited (step 4 of the [module docs](self)).
    pub fn record_cost(&mut self, cost: T, counted: bool, jump: bool, limited: bool) {
        self.cost_sum += pick(counted, cost, T::zero());
        self.cost_count = self.cost_count.saturating_add(u32::from(counted));
        self.limited_count = self.limited_count.saturating_add(u32::from(counted & limited));
        self.jumped |= jump;
    }

    /// Reverts a gain on trial at once, before its window ends, when the window's cost so far
    /// already exceeds what the whole window may cost (`revert_factor` times the good cost times
    /// the window's length): a destabilising gain is caught within a fraction of a window.
    /// Returns true if it reverted; the caller then starts a new window (the trial's cost and
    /// rows must not count for the good gain). Branch-free: it runs on every tick.
    pub fn check_trial(&mut self, config: &SupervisorConfig<T>, window_ticks: u32) -> bool {
        let budget = config.revert_factor * self.good_cost * T::from_f64(f64::from(window_ticks));
        let within = self.cost_sum <= budget;
        let revert = self.on_trial & !within;
        let (good, in_force) = (self.good, self.in_force);
        self.in_force = SMatrix::from_fn(|_, j| {
            pick(
                revert,
                good.get(j).copied().unwrap_or_else(T::zero),
                in_force.get(j).copied().unwrap_or_else(T::zero),
            )
        });
        self.engaged = pick(revert, self.good_engaged, self.engaged);
        self.on_trial &= !revert;
        self.settled &= !revert;
        self.agreements = pick(revert, 0, self.agreements);
        self.cost_sum = pick(revert, T::zero(), self.cost_sum);
        self.cost_count = pick(revert, 0, self.cost_count);
        self.limited_count = pick(revert, 0, self.limited_count);
        self.jumped &= !revert;
        revert
    }

    /// Forgets the window in progress and the row of failing windows (the gains and the good
    /// cost are kept): for a learner that restarts.
    pub fn restart(&mut self) {
        self.cost_sum = T::zero();
        self.cost_count = 0;
        self.limited_count = 0;
        self.failures = 0;
        self.jumped = false;
    }

    /// The mean stage cost of the window so far (the largest finite value if it has no sample).
    pub fn window_cost(&self) -> T {
        let n = T::from_f64(f64::from(self.cost_count.max(1)));
        pick(self.cost_count > 0, self.cost_sum / n, T::max_finite())
    }

    /// Ends a window: the rule of the [module docs](self); `memory` in [0, 1) is the good cost's
    /// forgetting factor per window. `candidate` is the evaluated
    /// Q-function's greedy gain, `healthy` says it is finite, bounded and its curvature positive,
    /// `excited` that the window's excitation cleared the threshold, `annealed` that the
    /// discount has reached its target (only then can a gain count as converged).
    pub fn end_window(
        &mut self,
        config: &SupervisorConfig<T>,
        memory: T,
        candidate: &SMatrix<T, 1, NS>,
        healthy: bool,
        excited: bool,
        annealed: bool,
    ) -> WindowVerdict {
        let mut status = Status::NONE;
        let cost = self.window_cost();
        // Step 4: held at a limit for most of the window while costing more than the window
        // before (a trial: than the good gain's windows).
        let held = self.limited_count.saturating_mul(2) > self.cost_count;
        let rising = cost > pick(self.on_trial, self.good_cost, self.last_cost);
        let pinned = held & rising;
        status.set_if(Status::HELD_AT_LIMIT, pinned);
        let acceptable = (cost <= config.revert_factor * self.good_cost) & !pinned;
        let worse = !acceptable;
        let reverted = self.on_trial & worse;
        // Step 5: the good gain's own window (no trial under way, no reference jump) adds to the
        // row of failing windows or ends it; an accepted trial ends it, a reverted one does not.
        let judged_good = !self.on_trial & !self.jumped;
        let failures = pick(worse, self.failures.saturating_add(1), 0);
        self.failures = pick(judged_good, failures, self.failures);
        self.failures = pick(self.on_trial & !worse, 0, self.failures);
        let reset = self.failures >= FAILING_WINDOWS;
        // Settled for the whole window: hold the gain unless its cost rose past the leave factor.
        let holding = self.settled;
        let fresh = self.settled_cost == T::max_finite();
        let rose = !fresh & (cost > config.leave_factor * self.settled_cost);
        let left = holding & (reverted | rose);
        let remembered = pick(fresh, T::zero(), self.settled_cost * memory);
        self.settled_cost = pick(holding & !left, cost.max(remembered), T::max_finite());
        if reverted {
            self.in_force = self.good;
            self.engaged = self.good_engaged;
        } else {
            self.good = self.in_force;
            self.good_engaged = self.engaged;
            let remembered = pick(self.good_cost < T::max_finite(), self.good_cost * memory, T::zero());
            self.good_cost = cost.max(remembered);
        }
        self.on_trial = false;
        status.set_if(Status::GAIN_REVERTED, reverted);
        let learning = !reverted & !holding & !reset;
        let adopt = learning & healthy & excited;
        status.set_if(Status::GAIN_REFUSED, learning & !healthy);
        status.set_if(Status::EXCITATION_LOW, learning & healthy & !excited);
        status.set_if(Status::GAIN_ADOPTED, adopt);
        let change = T::norm_squared(&(*candidate - self.in_force));
        let size = T::norm_squared(&self.in_force);
        let tol = config.convergence_tolerance;
        let converged = adopt & annealed & (change <= tol * tol * size);
        if adopt {
            self.in_force = *candidate;
            // Behind a fallback controller, the learner takes over only once its gain has
            // converged (the evaluation is off-policy, so it can iterate while the fallback acts).
            self.engaged |= converged;
            self.on_trial = true;
        }
        // Held windows keep the count; any other window that is not a converged adoption resets it.
        let counted = pick(converged, self.agreements.saturating_add(1), 0);
        self.agreements = pick(holding & !left, self.agreements, counted);
        let settles = self.agreements >= config.settle_windows;
        self.settled = pick(holding, !left, settles);
        let left = left | (holding & reset);
        if reset {
            // Back to the start: the initial gain in force and good, every cost forgotten.
            *self = Self::new(self.initial, self.initial_engaged);
        }
        status.set_if(Status::GAIN_SETTLED, self.settled);
        status.set_if(Status::SETTLE_LEFT, left);
        status.set_if(Status::GAIN_REVERTED | Status::GAIN_RESET, reset);
        self.cost_sum = T::zero();
        self.cost_count = 0;
        self.limited_count = 0;
        self.last_cost = cost;
        self.jumped = false;
        WindowVerdict {
            status,
            adopted: adopt,
            converged,
            reverted: reverted | reset,
            settled: self.settled,
            left,
            reset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix1x2;

    fn config() -> SupervisorConfig<f64> {
        SupervisorConfig {
            revert_factor: 2.0,
            convergence_tolerance: 0.01,
            settle_windows: 2,
            leave_factor: 3.0,
            min_excitation: 1e-6,
            max_misfit: 1e-6,
            gain_limit: 1e6,
            curvature_guard: 1e-12,
        }
    }

    fn window(s: &mut Supervisor<f64, 2>, cost: f64, ticks: u32) {
        for _ in 0..ticks {
            s.record_cost(cost, true, false, false);
        }
        s.record_cost(1e9, false, false, false);
    }

    /// A window of `ticks` ticks at `cost`, the first `limited` of them with a limited command.
    fn held_window(s: &mut Supervisor<f64, 2>, cost: f64, ticks: u32, limited: u32) {
        for k in 0..ticks {
            s.record_cost(cost, true, false, k < limited);
        }
    }

    #[test]
    fn a_gain_that_pins_the_actuator_while_its_cost_rises_fails_its_window() {
        let k0 = Matrix1x2::new(0.0, 0.0);
        let k1 = Matrix1x2::new(-1.0, 0.5);
        let mut s = Supervisor::new(k0, true);
        // Good window at cost 4 (never limited); k1 adopted and on trial.
        held_window(&mut s, 4.0, 10, 0);
        assert!(s.end_window(&config(), 1.0, &k1, true, true, true).adopted);
        // The trial costs 5 (below the revert factor's 8) but 6 of its 10 ticks are limited:
        // reverted, flagged.
        held_window(&mut s, 5.0, 10, 6);
        let v = s.end_window(&config(), 1.0, &k1, false, true, true);
        assert!(v.reverted && v.status.contains(Status::HELD_AT_LIMIT | Status::GAIN_REVERTED));
        assert_eq!(*s.gain(), k0);
        // Exactly half the window limited is not held; more than half at a cost that does not
        // rise past the window before (the good one, 4) is not failing either.
        let mut held = Supervisor::new(k0, true);
        held_window(&mut held, 4.0, 10, 0);
        assert!(held.end_window(&config(), 1.0, &k1, true, true, true).adopted);
        held_window(&mut held, 5.0, 10, 5);
        let v = held.end_window(&config(), 1.0, &k1, false, true, true);
        assert!(!v.reverted && !v.status.contains(Status::HELD_AT_LIMIT));
        // k1 is good now (cost 5); a window of its own at 4.5, 9 of 10 limited: not rising.
        held_window(&mut held, 4.5, 10, 9);
        let v = held.end_window(&config(), 1.0, &k1, false, true, true);
        assert!(!v.status.contains(Status::HELD_AT_LIMIT) && held.failures == 0);
        // Two rising held windows of the good gain (4.6 then 4.7, below the revert factor's
        // 9.4): failing twice, reset to the initial gain.
        held_window(&mut held, 4.6, 10, 9);
        let v = held.end_window(&config(), 1.0, &k1, false, true, true);
        assert!(v.status.contains(Status::HELD_AT_LIMIT) && !v.reset && held.failures == 1);
        held_window(&mut held, 4.7, 10, 9);
        let v = held.end_window(&config(), 1.0, &k1, false, true, true);
        assert!(v.reset && v.status.contains(Status::GAIN_RESET | Status::HELD_AT_LIMIT));
        assert_eq!(*held.gain(), k0);
    }

    #[test]
    fn adopts_accepts_and_reverts_by_the_window_costs() {
        let k0 = Matrix1x2::new(0.0, 0.0);
        let k1 = Matrix1x2::new(-1.0, 0.5);
        let k2 = Matrix1x2::new(-3.0, 2.0);
        let mut s = Supervisor::new(k0, false);
        // Window 1 under the fallback: cost 4; candidate k1 is adopted and goes on trial.
        window(&mut s, 4.0, 10);
        let v = s.end_window(&config(), 0.0, &k1, true, true, true);
        assert_eq!(v.status, Status::GAIN_ADOPTED);
        assert!(s.on_trial() && *s.gain() == k1 && s.good_cost == 4.0);
        // Not converged yet (a large change): the fallback still acts.
        assert!(!s.engaged());
        // Window 2 with k1: cost 7 <= 2 x 4, so k1 is accepted; candidate k2 adopted.
        window(&mut s, 7.0, 10);
        let v = s.end_window(&config(), 0.0, &k2, true, true, true);
        assert_eq!(v.status, Status::GAIN_ADOPTED);
        assert_eq!(*s.good_gain(), k1);
        assert_eq!(s.good_cost, 7.0);
        // Window 3 with k2: cost 14.5 > 2 x 7: reverted to k1, candidate ignored.
        window(&mut s, 14.5, 10);
        let v = s.end_window(&config(), 0.0, &k0, true, true, true);
        assert!(v.reverted && v.status == Status::GAIN_REVERTED);
        assert_eq!(*s.gain(), k1);
        assert!(!s.on_trial() && !s.engaged());
        // A candidate within the convergence tolerance of the gain in force engages.
        window(&mut s, 7.0, 10);
        let v = s.end_window(&config(), 0.0, &Matrix1x2::new(-1.001, 0.5), true, true, true);
        assert!(v.converged && s.engaged());
    }

    #[test]
    fn a_revert_to_the_start_disengages_and_bad_candidates_are_refused() {
        let k0 = Matrix1x2::new(0.0, 0.0);
        let mut s = Supervisor::new(k0, false);
        window(&mut s, 1.0, 5);
        s.end_window(&config(), 0.0, &Matrix1x2::new(5.0, 5.0), true, true, true);
        window(&mut s, 1.0, 5);
        s.end_window(&config(), 0.0, &Matrix1x2::new(5.0, 5.01), true, true, true);
        assert!(s.engaged());
        window(&mut s, 2.5, 5);
        let v = s.end_window(&config(), 0.0, &k0, true, true, true);
        // Back to the last good gain, accepted before the learner engaged: the fallback acts.
        assert!(v.reverted && *s.gain() == Matrix1x2::new(5.0, 5.0) && !s.engaged());
        // Unhealthy, then unexcited candidates are not adopted.
        window(&mut s, 1.0, 5);
        assert_eq!(
            s.end_window(&config(), 0.0, &Matrix1x2::new(1.0, 1.0), false, true, true).status,
            Status::GAIN_REFUSED
        );
        window(&mut s, 1.0, 5);
        assert_eq!(
            s.end_window(&config(), 0.0, &Matrix1x2::new(1.0, 1.0), true, false, true).status,
            Status::EXCITATION_LOW
        );
        assert_eq!(*s.gain(), Matrix1x2::new(5.0, 5.0));
    }

    #[test]
    fn a_trial_is_cut_short_once_it_spends_the_window_budget() {
        let k0 = Matrix1x2::new(0.0, 0.0);
        let mut s = Supervisor::new(k0, true);
        window(&mut s, 1.0, 10);
        s.end_window(&config(), 0.0, &Matrix1x2::new(1.0, 0.0), true, true, true);
        // Budget: 2 x 1 x 10 ticks = 20.
        s.record_cost(15.0, true, false, false);
        assert!(!s.check_trial(&config(), 10));
        s.record_cost(6.0, true, false, false);
        assert!(s.check_trial(&config(), 10));
        assert_eq!(*s.gain(), k0);
        assert!(!s.on_trial());
        // The trial's cost does not count for the window that follows.
        assert_eq!(s.window_cost(), f64::MAX);
        assert!(!s.check_trial(&config(), 10));
    }

    #[test]
    fn a_good_gain_whose_cost_keeps_growing_is_dropped_for_the_initial_gain() {
        let k0 = Matrix1x2::new(0.5, 0.0);
        let k1 = Matrix1x2::new(-1.0, 0.5);
        let k2 = Matrix1x2::new(3.0, 3.0);
        let mut s = Supervisor::new(k0, true);
        // Window 1 (cost 4) adopts k1; window 2 (cost 5 <= 2 x 4) accepts it: good cost 5.
        window(&mut s, 4.0, 10);
        s.end_window(&config(), 0.0, &k1, true, true, true);
        window(&mut s, 5.0, 10);
        s.end_window(&config(), 0.0, &k1, false, true, true);
        assert!(!s.on_trial() && *s.good_gain() == k1 && s.good_cost == 5.0);
        // k1's own window costs 11 > 2 x 5: one failing window. The gain is kept (a plant change
        // looks the same once), the good cost becomes 11, and a candidate may still be adopted.
        window(&mut s, 11.0, 10);
        let v = s.end_window(&config(), 0.0, &k2, true, true, true);
        assert!(!v.reset && v.adopted && s.failures == 1 && s.good_cost == 11.0);
        // k2's trial costs 30 > 2 x 11: reverted to k1; a trial's window leaves the count alone.
        window(&mut s, 30.0, 10);
        let v = s.end_window(&config(), 0.0, &k2, false, true, true);
        assert!(v.reverted && !v.reset && *s.gain() == k1 && s.failures == 1);
        // k1's next window costs 23 > 2 x 11: the second failing window of the good gain. Reset
        // to the initial gain: good and settled costs forgotten, no candidate adopted, flagged.
        window(&mut s, 23.0, 10);
        let v = s.end_window(&config(), 0.0, &k2, true, true, true);
        assert!(v.reset && v.reverted && !v.adopted);
        assert_eq!(v.status, Status::GAIN_REVERTED | Status::GAIN_RESET);
        assert!(*s.gain() == k0 && *s.good_gain() == k0 && s.engaged() && !s.on_trial());
        assert!(s.good_cost == f64::MAX && s.failures == 0);
        // A failing window followed by an acceptable one starts the count again, and so does an
        // accepted trial; a window with a reference jump is not judged. Behind a fallback the
        // reset hands the command back to it.
        let mut s = Supervisor::new(k0, false);
        for cost in [1.0, 2.5, 4.0] {
            window(&mut s, cost, 10);
            s.end_window(&config(), 0.0, &k1, false, true, true);
        }
        // 2.5 > 2 x 1 fails, 4 <= 2 x 2.5 does not: no failure in a row.
        assert_eq!(s.failures, 0);
        // 9 > 2 x 4 fails, and its window adopts k2; k2's trial is accepted at 10 <= 2 x 9.
        window(&mut s, 9.0, 10);
        assert!(s.end_window(&config(), 0.0, &k2, true, true, true).adopted && s.failures == 1);
        window(&mut s, 10.0, 10);
        assert!(!s.end_window(&config(), 0.0, &k2, false, true, true).reverted);
        assert_eq!(s.failures, 0);
        // 21 > 2 x 10 fails, then 43 > 2 x 21 with a reference jump in it is not judged.
        window(&mut s, 21.0, 10);
        s.end_window(&config(), 0.0, &k2, false, true, true);
        window(&mut s, 43.0, 10);
        s.record_cost(0.0, false, true, false);
        assert!(!s.end_window(&config(), 0.0, &k2, false, true, true).reset);
        assert_eq!(s.failures, 1);
        // 87 > 2 x 43: the second failing window in a row.
        s.engaged = true;
        window(&mut s, 87.0, 10);
        assert!(s.end_window(&config(), 0.0, &k2, false, true, true).reset && !s.engaged());
    }

    #[test]
    fn convergence_is_a_small_relative_change() {
        let k = Matrix1x2::new(10.0, -10.0);
        let mut s = Supervisor::new(k, true);
        window(&mut s, 1.0, 3);
        // |dk| / |k| = 0.1 / 14.14 < 0.01.
        assert!(s.end_window(&config(), 0.0, &Matrix1x2::new(10.1, -10.0), true, true, true).converged);
        window(&mut s, 1.0, 3);
        assert!(!s.end_window(&config(), 0.0, &Matrix1x2::new(11.0, -10.0), true, true, true).converged);
        // A window without a counted sample never counts as better than the good cost.
        let v = s.end_window(&config(), 0.0, &k, true, true, true);
        assert!(v.reverted);
    }

    #[test]
    fn converged_windows_settle_the_gain_and_a_costlier_window_releases_it() {
        let k = Matrix1x2::new(10.0, -10.0);
        let close = Matrix1x2::new(10.05, -10.0);
        let mut s = Supervisor::new(k, true);
        // Window 1: a converged adoption (|dk| / |k| = 0.0035 < 0.01): one agreement, not settled.
        window(&mut s, 1.0, 1);
        let v = s.end_window(&config(), 0.9, &close, true, true, true);
        assert!(v.converged && !v.settled && !s.settled());
        // Window 2: the second in a row settles (settle_windows = 2), the gain adopted and on trial.
        window(&mut s, 1.0, 1);
        let v = s.end_window(&config(), 0.9, &k, true, true, true);
        assert!(v.converged && v.settled && s.settled());
        assert_eq!(v.status, Status::GAIN_ADOPTED | Status::GAIN_SETTLED);
        // Window 3 (the first settled one, cost 0.5): held, its candidate not adopted whatever it
        // is; it starts the settled cost at 0.5.
        window(&mut s, 0.5, 1);
        let far = Matrix1x2::new(-4.0, 7.0);
        let v = s.end_window(&config(), 0.9, &far, true, true, true);
        assert!(v.settled && !v.adopted && !v.left && *s.gain() == k);
        assert_eq!(v.status, Status::GAIN_SETTLED);
        assert_eq!(s.settled_cost, 0.5);
        // Window 4: cost 1.4 <= 3 x 0.5: still held; the settled cost becomes max(1.4, 0.9 x 0.5).
        window(&mut s, 1.4, 1);
        let v = s.end_window(&config(), 0.9, &far, true, true, true);
        assert!(v.settled && !v.left && s.settled_cost == 1.4);
        // Window 5: cost 2.7 < 3 x 1.4 = 4.2 is still held (the settled cost becomes 2.7); window
        // 6: a cost of 12 > 3 x 2.7 releases the gain (the gain stays; learning resumes). It is
        // the good gain's first failing window (12 > 2 x 2.7), not a reset.
        window(&mut s, 2.7, 1);
        assert!(!s.end_window(&config(), 0.9, &far, true, true, true).left);
        assert_eq!(s.settled_cost, 2.7);
        window(&mut s, 12.0, 1);
        let v = s.end_window(&config(), 0.9, &far, true, true, true);
        assert!(v.left && !v.settled && !s.settled() && !v.adopted && *s.gain() == k);
        assert!(!v.reset && s.failures == 1);
        assert_eq!(v.status, Status::SETTLE_LEFT);
        assert_eq!(s.settled_cost, f64::MAX);
        // Learning again: a healthy, excited candidate is adopted; two agreements settle again.
        window(&mut s, 10.0, 1);
        let v = s.end_window(&config(), 0.9, &far, true, true, true);
        assert!(v.adopted && !v.converged && !v.settled);
        assert_eq!(s.agreements, 0);
    }

    #[test]
    fn a_revert_releases_a_settled_gain_and_unconverged_windows_reset_the_count() {
        let k = Matrix1x2::new(10.0, -10.0);
        let mut s = Supervisor::new(k, true);
        window(&mut s, 1.0, 3);
        s.end_window(&config(), 0.0, &Matrix1x2::new(10.05, -10.0), true, true, true);
        // An unexcited window between two converged ones resets the count.
        window(&mut s, 1.0, 3);
        s.end_window(&config(), 0.0, &k, true, false, true);
        assert_eq!(s.agreements, 0);
        window(&mut s, 1.0, 3);
        s.end_window(&config(), 0.0, &Matrix1x2::new(10.05, -10.0), true, true, true);
        window(&mut s, 1.0, 3);
        assert!(s.end_window(&config(), 0.0, &k, true, true, true).settled);
        // The gain adopted on entering is on trial: a cost above 3 x the good cost (1.0) reverts
        // it within the window and releases the settled state.
        s.record_cost(4.0, true, false, false);
        assert!(s.check_trial(&config(), 1));
        assert!(!s.settled() && s.agreements == 0 && *s.gain() == Matrix1x2::new(10.05, -10.0));
    }
}
