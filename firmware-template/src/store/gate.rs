//! [`SaveGate`]: which snapshots are worth keeping, and when to take them.
//!
//! Flash has a few thousand to a hundred thousand erase cycles and the learned weights change
//! slowly, so the weights are saved at a configurable period ([`SavePolicy::period_ticks`]), and
//! only weights the learner has **accepted as good**: a snapshot is offered only after
//! [`SavePolicy::quiet_ticks`] consecutive ticks (1 s by default) whose status has none of the
//! [`SavePolicy::BLOCKING`] flags. For the learners of this crate that means:
//!
//! | learner | a tick that blocks saving |
//! |---|---|
//! | any | an input or command fault ([`Status::FAULTS`]), a safe command applied ([`Status::HOLDING`], [`Status::NEUTRAL`]) |
//! | Algorithms 1 and 2 (value iteration; `paper`, `robust` presets) | a critic or actor update refused ([`Status::REJECTIONS`]), a critic guard failed ([`Status::TRACKER_GUARD`], [`Status::OPTIMIZER_GUARD`]: the greedy gain is undefined) |
//! | RLS critics (`rls` preset) | the above, and a covariance reset ([`Status::TRACKER_COVARIANCE_RESET`], [`Status::OPTIMIZER_COVARIANCE_RESET`]: the estimate was thrown away) |
//! | fixed point | the above, and an overflow ([`Status::FIXED_NAR`]) |
//!
//! Saturation and rate limiting (`SATURATED`, `RATE_LIMITED`) are normal operation and do not
//! block; neither does `LEARNING_SKIPPED` alone (the first tick after a start or restart; the
//! tick after a fault, which the fault itself already blocked).
//!
//! The gate costs a few integer operations per tick, so it runs in the 1 kHz task; when it says
//! so, the task takes the snapshot (a copy into a byte array) and hands it to the idle loop,
//! which writes it to flash. **Never write flash from the tick**: a page erase takes up to
//! seconds.
//!
//! ```
//! use adaptrack::Status;
//! use adaptrack_firmware::store::gate::{SaveGate, SavePolicy};
//!
//! let mut gate = SaveGate::new(SavePolicy::new(1000, 1000)); // every 1 s, after 1 s clean
//! let offers: Vec<u32> = (1..=3000)
//!     .filter(|&k| {
//!         let status = if k == 1500 { Status::TRACKER_CRITIC_REJECTED } else { Status::NONE };
//!         gate.observe(status)
//!     })
//!     .collect();
//! assert_eq!(offers, [1000, 2500]); // the rejection at 1500 delays the second save by 0.5 s
//! ```

use adaptrack::Status;

/// When the weights are worth saving (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SavePolicy {
    /// Ticks between two snapshots, at least (e.g. 600 000 for 10 minutes at 1 kHz).
    pub period_ticks: u32,
    /// Consecutive ticks without a [`SavePolicy::blocking`] flag before a snapshot is taken.
    pub quiet_ticks: u32,
    /// The status flags that mean the weights are not (yet) to be trusted.
    pub blocking: Status,
}

impl SavePolicy {
    /// The default blocking flags (see the [module docs](self)).
    pub const BLOCKING: Status = Status::from_bits(
        Status::FAULTS.bits()
            | Status::REJECTIONS.bits()
            | Status::HOLDING.bits()
            | Status::NEUTRAL.bits()
            | Status::TRACKER_GUARD.bits()
            | Status::OPTIMIZER_GUARD.bits()
            | Status::TRACKER_COVARIANCE_RESET.bits()
            | Status::OPTIMIZER_COVARIANCE_RESET.bits()
            | Status::FIXED_NAR.bits(),
    );

    /// A snapshot every `period_ticks` ticks at most, after `quiet_ticks` clean ticks, with the
    /// default [`SavePolicy::BLOCKING`] flags.
    pub const fn new(period_ticks: u32, quiet_ticks: u32) -> Self {
        Self { period_ticks, quiet_ticks, blocking: Self::BLOCKING }
    }
}

/// Fed every tick's status, says when to take a snapshot (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SaveGate {
    policy: SavePolicy,
    since_offer: u32,
    quiet: u32,
}

impl SaveGate {
    /// A gate that has seen no tick yet (the first offer comes after `period_ticks` ticks).
    pub const fn new(policy: SavePolicy) -> Self {
        Self { policy, since_offer: 0, quiet: 0 }
    }

    /// Records one tick's status; true if a snapshot should be taken now (then the period
    /// starts again).
    pub fn observe(&mut self, status: Status) -> bool {
        self.quiet = if status.intersects(self.policy.blocking) { 0 } else { self.quiet.saturating_add(1) };
        self.since_offer = self.since_offer.saturating_add(1);
        let offer = self.since_offer >= self.policy.period_ticks && self.is_quiet();
        if offer {
            self.since_offer = 0;
        }
        offer
    }

    /// True if the last `quiet_ticks` ticks were clean (e.g. to decide on a final save at
    /// shutdown).
    pub fn is_quiet(&self) -> bool {
        self.quiet >= self.policy.quiet_ticks
    }

    /// The policy.
    pub fn policy(&self) -> SavePolicy {
        self.policy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_blocking_flag_blocks_and_the_others_do_not() {
        for (flag, label) in Status::ALL {
            let mut gate = SaveGate::new(SavePolicy::new(1, 3));
            let offered = (0..3).fold(false, |any, _| gate.observe(*flag) | any);
            let blocks = SavePolicy::BLOCKING.contains(*flag);
            assert_eq!(offered, !blocks, "{label}");
        }
        for flag in [Status::SATURATED, Status::RATE_LIMITED, Status::LEARNING_SKIPPED] {
            assert!(!SavePolicy::BLOCKING.intersects(flag));
        }
    }

    #[test]
    fn the_flags_of_the_module_docs_block_a_save_and_no_other() {
        // The table of the module docs, flag by flag (not through `BLOCKING` itself).
        let documented = [
            Status::MEASUREMENT_FAULT,
            Status::REFERENCE_FAULT,
            Status::RATE_FAULT,
            Status::COMMAND_FAULT,
            Status::HOLDING,
            Status::NEUTRAL,
            Status::TRACKER_CRITIC_REJECTED,
            Status::OPTIMIZER_CRITIC_REJECTED,
            Status::TRACKER_ACTOR_REJECTED,
            Status::OPTIMIZER_ACTOR_REJECTED,
            Status::TRACKER_GUARD,
            Status::OPTIMIZER_GUARD,
            Status::TRACKER_COVARIANCE_RESET,
            Status::OPTIMIZER_COVARIANCE_RESET,
            Status::FIXED_NAR,
        ];
        for (flag, label) in Status::ALL {
            let mut gate = SaveGate::new(SavePolicy::new(1, 1));
            assert_eq!(gate.observe(*flag), !documented.contains(flag), "{label}");
        }
    }

    #[test]
    fn a_blocked_offer_comes_as_soon_as_the_quiet_time_is_over() {
        let mut gate = SaveGate::new(SavePolicy::new(10, 5));
        for k in 1..=12u32 {
            let status = if k == 8 { Status::MEASUREMENT_FAULT } else { Status::NONE };
            assert_eq!(gate.observe(status), k == 12 + 1, "tick {k}");
        }
        assert!(gate.observe(Status::NONE), "tick 13: five clean ticks after the fault at 8");
        assert!(!gate.observe(Status::NONE));
        assert!(gate.is_quiet());
    }
}
