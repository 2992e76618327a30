//! Status flags of one tick: what the controller saw, what it did instead of learning, which guard
//! fired. The tick never fails; everything that went wrong during it is reported here.

use core::fmt;

/// A set of status flags, one bit each (see the associated constants).
///
/// ```
/// use adaptrack::Status;
/// let s = Status::SATURATED | Status::TRACKER_GUARD;
/// assert!(s.contains(Status::SATURATED));
/// assert!(!s.is_fault());
/// assert!((s | Status::MEASUREMENT_FAULT).is_fault());
/// ```
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Status(u32);

macro_rules! flags {
    ($( $(#[$doc:meta])* $name:ident = $bit:expr, $label:literal; )*) => {
        impl Status {
            $( $(#[$doc])* pub const $name: Status = Status(1 << $bit); )*

            /// Every flag with its short label, in bit order (used by `Display`).
            pub const ALL: &'static [(Status, &'static str)] = &[ $( (Status::$name, $label), )* ];
        }
    };
}

flags! {
    /// The measurement X_k had a non-finite entry or an entry outside its configured range.
    MEASUREMENT_FAULT = 0, "measurement-fault";
    /// The reference T_k was non-finite or outside its configured range.
    REFERENCE_FAULT = 1, "reference-fault";
    /// The learning-rate scale passed to the tick was non-finite or negative; no learning this tick.
    RATE_FAULT = 2, "rate-fault";
    /// The command computed from the actors was non-finite; the safe command was applied.
    COMMAND_FAULT = 3, "command-fault";
    /// A safe command is applied: the last good command, held.
    HOLDING = 4, "holding";
    /// A safe command is applied: the configured neutral command (the hold time ran out).
    NEUTRAL = 5, "neutral";
    /// No critic or actor was updated this tick (first tick, a fault this tick or the last).
    LEARNING_SKIPPED = 6, "learning-skipped";
    /// The tracker critic's control block failed its guard (`H_cc <= guard`): actor step skipped.
    TRACKER_GUARD = 7, "tracker-guard";
    /// The state critic's control block failed its guard (`H_cc <= guard`): actor step skipped.
    OPTIMIZER_GUARD = 8, "optimizer-guard";
    /// The tracker critic update was rejected (non-finite, beyond its limit, or its guard failed
    /// with rejection enabled); the last good critic was kept.
    TRACKER_CRITIC_REJECTED = 9, "tracker-critic-rejected";
    /// The state critic update was rejected; the last good critic was kept.
    OPTIMIZER_CRITIC_REJECTED = 10, "optimizer-critic-rejected";
    /// The tracker actor update was rejected (non-finite or beyond the gain limit); gain kept.
    TRACKER_ACTOR_REJECTED = 11, "tracker-actor-rejected";
    /// The optimizer actor update was rejected (non-finite or beyond the gain limit); gain kept.
    OPTIMIZER_ACTOR_REJECTED = 12, "optimizer-actor-rejected";
    /// The command was clipped to the actuator limits.
    SATURATED = 13, "saturated";
    /// The command change was clipped to the actuator rate limit.
    RATE_LIMITED = 14, "rate-limited";
    /// The tracker critic's RLS covariance left its bounds and was reset to `P_0`.
    TRACKER_COVARIANCE_RESET = 15, "tracker-covariance-reset";
    /// The state critic's RLS covariance left its bounds and was reset to `P_0`.
    OPTIMIZER_COVARIANCE_RESET = 16, "optimizer-covariance-reset";
    /// Fixed point only (formerly `FIXED_SATURATED`, same bit): an operation of this tick
    /// overflowed its format (or divided by zero) and gave NaR (see [`crate::fixed_point`]);
    /// every result that depended on it was refused (a critic or actor update, flagged
    /// `*_REJECTED`) or replaced (a command, `COMMAND_FAULT`). Never set for floats.
    FIXED_NAR = 17, "fixed-nar";
    /// Q-learning LQT ([`crate::qlqt`]): an evaluation window ended and its greedy gain was
    /// adopted (it is on trial for the next window).
    GAIN_ADOPTED = 18, "gain-adopted";
    /// Q-learning LQT: the gain on trial did worse than the last good gain by more than the
    /// revert factor; the last good gain was restored.
    GAIN_REVERTED = 19, "gain-reverted";
    /// Q-learning LQT: the window's greedy gain was refused (not finite, beyond the gain limit,
    /// or the evaluated Q-function's curvature `H_uu` not above its guard); the gain was kept.
    GAIN_REFUSED = 20, "gain-refused";
    /// Q-learning LQT: the window's data did not excite every direction of the Q-function enough
    /// (see [`crate::qlqt::evaluator`]); the gain was kept.
    EXCITATION_LOW = 21, "excitation-low";
    /// Q-learning LQT: at this window's end the gain is settled (successive gains agreed within
    /// the convergence tolerance for the configured windows): it is held, no candidate is
    /// adopted, and the probing decays below its floor (see [`crate::qlqt::supervisor`]).
    GAIN_SETTLED = 22, "gain-settled";
    /// Q-learning LQT: the settled state was left at this window's end (its cost rose past the
    /// leave factor times the good cost, or a revert): learning resumes, probing at least at its
    /// floor.
    SETTLE_LEFT = 23, "settle-left";
    /// Q-learning LQT: the good gain itself failed (its windows cost more than the revert factor
    /// times the good cost twice in a row, while no trial was under way): it is dropped for the
    /// configured initial gain and learning starts over (see [`crate::qlqt::supervisor`]).
    GAIN_RESET = 24, "gain-reset";
    /// Q-learning LQT: at this window's end the command had been at a limit for more than half
    /// the window while the window cost more than the one before (or, on trial, more than the
    /// good gain's): the gain in force is judged failing whatever its cost ratio (a trial gain is
    /// reverted, a good one counts a failing window; see [`crate::qlqt::supervisor`]).
    HELD_AT_LIMIT = 25, "held-at-limit";
}

impl Status {
    /// No flag set.
    pub const NONE: Status = Status(0);

    /// The flags that mean the inputs or the command were bad this tick.
    pub const FAULTS: Status = Status(
        Status::MEASUREMENT_FAULT.0
            | Status::REFERENCE_FAULT.0
            | Status::RATE_FAULT.0
            | Status::COMMAND_FAULT.0,
    );

    /// The flags that mean a learned update was refused to protect the weights.
    pub const REJECTIONS: Status = Status(
        Status::TRACKER_CRITIC_REJECTED.0
            | Status::OPTIMIZER_CRITIC_REJECTED.0
            | Status::TRACKER_ACTOR_REJECTED.0
            | Status::OPTIMIZER_ACTOR_REJECTED.0,
    );

    /// The raw bits.
    pub const fn bits(self) -> u32 {
        self.0
    }

    /// Builds a status from raw bits (unknown bits are kept).
    pub const fn from_bits(bits: u32) -> Self {
        Status(bits)
    }

    /// True if every flag of `other` is set in `self`.
    pub const fn contains(self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }

    /// True if any flag of `other` is set in `self`.
    pub const fn intersects(self, other: Status) -> bool {
        self.0 & other.0 != 0
    }

    /// True if an input or command fault was flagged (see [`Status::FAULTS`]).
    pub const fn is_fault(self) -> bool {
        self.intersects(Status::FAULTS)
    }

    /// True if no flag is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Sets the flags of `other` when `condition` holds (branch-free).
    #[inline(always)]
    pub fn set_if(&mut self, other: Status, condition: bool) {
        self.0 |= other.0 & (condition as u32).wrapping_neg();
    }
}

impl core::ops::BitOr for Status {
    type Output = Status;
    fn bitor(self, rhs: Status) -> Status {
        Status(self.0 | rhs.0)
    }
}

impl core::ops::BitOrAssign for Status {
    fn bitor_assign(&mut self, rhs: Status) {
        self.0 |= rhs.0;
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("ok");
        }
        let mut first = true;
        for (flag, label) in Status::ALL {
            if self.contains(*flag) {
                if !first {
                    f.write_str("|")?;
                }
                f.write_str(label)?;
                first = false;
            }
        }
        Ok(())
    }
}

impl fmt::Debug for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Status({self})")
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for Status {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "Status({=u32:#x})", self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_lists_labels_in_bit_order() {
        let s = Status::NEUTRAL | Status::MEASUREMENT_FAULT;
        assert_eq!(s.to_string(), "measurement-fault|neutral");
        assert_eq!(Status::NONE.to_string(), "ok");
    }

    #[test]
    fn set_if_is_conditional() {
        let mut s = Status::NONE;
        s.set_if(Status::SATURATED, false);
        assert!(s.is_empty());
        s.set_if(Status::SATURATED, true);
        assert_eq!(s, Status::SATURATED);
    }

    #[test]
    fn flags_are_distinct_bits() {
        let mut seen = 0u32;
        for (flag, _) in Status::ALL {
            assert_eq!(flag.bits().count_ones(), 1);
            assert_eq!(seen & flag.bits(), 0);
            seen |= flag.bits();
        }
    }
}
