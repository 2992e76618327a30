//! # adaptrack-timing-scenario
//!
//! What the timing rigs share: the scenario of the per-tick timing runs and the [`markers`] that
//! bracket each measured tick. Shared by `rigs/timing/` (the Cortex-M4F, `f32`,
//! `tests/tests/timing_mcu.rs`) and `rigs/fixed/` (the FPU-less Cortex-M0 and M3 in I32F32,
//! `tests/tests/on_target/fixed_firmware.rs`), so that both measure the same conditions the same
//! way: three segments of [`SEGMENT_TICKS`] ticks, each with a fresh controller,
//! - [`Segment::Steady`]: the robust preset, limits that never act ([`WIDE_LIMIT`]);
//! - [`Segment::Saturation`]: tight actuator limits ([`TIGHT_LIMIT`] for the wing);
//! - [`Segment::Guard`]: the plant at rest, then a reference step ([`WING_STEP_DEG`] at
//!   [`STEP_AT`]), with raised guards ([`TRACKER_GUARD`], [`OPTIMIZER_GUARD`] and the state
//!   critic's set-up of [`OPTIMIZER_INITIAL_GAIN`] and [`GUARD_SEGMENT_WEIGHT`]) so that the
//!   `H_cc` guard fires in both loops;
//!
//! and in every segment the bad-input schedule of [`fault_at`]. Values are `f64`; the firmware
//! converts them to its scalar. No dependencies, `no_std`.
#![no_std]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod markers;

/// Ticks per segment (1 s at 1 kHz).
pub const SEGMENT_TICKS: u32 = 1_000;

/// The actuator limit of the steady and guard segments, `|U_T| <= WIDE_LIMIT`: above any command
/// the runs produce, so it never acts (but the saturation code runs, as in every segment).
pub const WIDE_LIMIT: f64 = 1.0e3;

/// The wing's actuator limit in the saturation segment: its commands reach about 45 in the
/// transient, so this clips most of the segment and leaves a hundred-odd ticks unclipped. (With the
/// default `LimitedLearning::Freeze` nothing is learned from a saturated transition.)
pub const TIGHT_LIMIT: f64 = 10.0;

/// The tracker critic's guard in the guard segment: its control entry starts at 1 and falls below
/// this within the first few hundred ticks of every run.
pub const TRACKER_GUARD: f64 = 0.99;

/// The state critic's guard in the guard segment, and its control entry at the start (twice the
/// guard): learning moves an entry this small below the guard within the segment.
pub const OPTIMIZER_GUARD: f64 = 1.0e-8;

/// The optimizer's initial gain on the tracked state in the guard segment (a weak roll feedback),
/// so that the state critic's control entries move at all: with a zero gain the optimizer's
/// command is zero and its critic's control row never changes.
pub const OPTIMIZER_INITIAL_GAIN: f64 = -0.2;

/// The state critic's weights Q and R (scaled identities) in the guard segment: small enough that
/// the Bellman target is dominated by the critic's own values, so that under Algorithm 1 too its
/// control entry can fall (with the paper's weights the target's cost term keeps it rising).
pub const GUARD_SEGMENT_WEIGHT: f64 = 1.0e-6;

/// The tick of the guard segment's reference step (the plant is at rest before it).
pub const STEP_AT: u32 = 200;

/// The wing's reference step in the guard segment, degrees.
pub const WING_STEP_DEG: f64 = 20.0;

// The step and the last fault fall inside a segment.
const _: () = assert!(STEP_AT < SEGMENT_TICKS && 850 < SEGMENT_TICKS);

/// The three segments of every run, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Segment {
    /// The robust preset, limits that never act: transient and steady learning.
    Steady,
    /// Tight limits: saturated ticks and unsaturated ones.
    Saturation,
    /// Raised guards: ticks before and after `H_cc` falls below the guard.
    Guard,
}

impl Segment {
    /// Every segment, in order.
    pub const ALL: [Segment; 3] = [Segment::Steady, Segment::Saturation, Segment::Guard];

    /// The name printed by the firmware and used by the tests.
    pub fn label(self) -> &'static str {
        match self {
            Segment::Steady => "steady",
            Segment::Saturation => "saturation",
            Segment::Guard => "guard",
        }
    }
}

/// What the input of a tick is made to be, on top of the plant's measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// The plant's measurement and the reference, unchanged.
    None,
    /// Entry `index` of the measurement replaced by `value` (NaN or an infinity; NaR in fixed
    /// point).
    Measurement {
        /// Which state.
        index: usize,
        /// The bad value.
        value: f64,
    },
    /// The reference replaced by NaN.
    Reference,
}

/// The fault schedule of every segment, by tick within the segment: single bad samples (NaN,
/// +inf in the tracked state, -inf), a 30-tick NaN burst (with the presets' hold time of 20 ticks,
/// 20 held and 10 neutral), and one NaN reference.
pub fn fault_at(k: u32, tracked: usize) -> Fault {
    match k {
        600 => Fault::Measurement { index: 1, value: f64::NAN },
        650 => Fault::Measurement { index: tracked, value: f64::INFINITY },
        700 => Fault::Measurement { index: 0, value: f64::NEG_INFINITY },
        750..780 => Fault::Measurement { index: 2, value: f64::NAN },
        850 => Fault::Reference,
        _ => Fault::None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_has_every_kind_of_bad_input_inside_a_segment() {
        let faults = || (0..SEGMENT_TICKS).map(|k| fault_at(k, 3));
        let measurement = faults().filter(|f| matches!(f, Fault::Measurement { .. })).count();
        assert_eq!(measurement, 33);
        assert_eq!(faults().filter(|f| *f == Fault::Reference).count(), 1);
        assert!(faults().any(|f| f == Fault::Measurement { index: 3, value: f64::INFINITY }));
        assert_eq!(Segment::ALL.map(Segment::label), ["steady", "saturation", "guard"]);
    }
}
