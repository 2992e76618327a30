//! The timing stress run of the fixed-point firmware: the conditions of the Cortex-M4F timing
//! runs (`../timing/`, issue 6) for any scalar of the core, so that the instruction counts
//! of the FPU-less builds also cover saturation, the `H_cc` guard firing and bad input.
//!
//! Three segments of [`SEGMENT_TICKS`] ticks, each with a fresh controller (the robust preset,
//! Algorithm 2, built in `f64` and converted with `ControllerConfig::cast` as everywhere else):
//! - **steady**: the nominal wing and reference, limits that never act;
//! - **saturation**: actuator limits `+-`[`TIGHT_LIMIT`], which clip most of the transient;
//! - **guard**: the wing at rest, then a [`WING_STEP_DEG`] step at tick [`STEP_AT`], with raised
//!   guards (the tracker's at [`TRACKER_GUARD`], just under its initial control entry 1; the state
//!   critic's at [`OPTIMIZER_GUARD`] with its control entry at twice that, tiny weights Q and R and
//!   a weak initial roll feedback, so that its control entry falls through the guard) and critic
//!   updates that fail the guard committed, so that the guard fires.
//!
//! Every segment has the same bad-input schedule ([`fault_at`]): single non-finite samples (NaR in
//! fixed point, NaN or an infinity in `f32`), a 30-tick burst (20 held, 10 neutral) and a
//! non-finite reference. The segments, the numbers and the schedule are those of
//! `adaptrack-timing-scenario` (`../timing-scenario/`), which the timing rig uses too, so the two
//! measure the same thing.

use adaptrack::safety::{ActuatorConfig, CommandRange};
use adaptrack::{Algorithm, ConfigError, Mode, Scalar, Status, TickReport};
use flexwing::presets::{self, WingConfig, WingController};
use nalgebra::{SMatrix, SVector};

pub use adaptrack_timing_scenario::{
    Fault, GUARD_SEGMENT_WEIGHT, OPTIMIZER_GUARD, OPTIMIZER_INITIAL_GAIN, SEGMENT_TICKS, STEP_AT, Segment,
    TIGHT_LIMIT, TRACKER_GUARD, WIDE_LIMIT, WING_STEP_DEG, fault_at,
};

/// The configuration of one segment for `mode`, in `T`.
pub fn segment_config<T: Scalar>(mode: Mode, segment: Segment) -> WingConfig<T> {
    let mut config = presets::wing_robust::<f64>(mode, Algorithm::Modified);
    let limit = if segment == Segment::Saturation { TIGHT_LIMIT } else { WIDE_LIMIT };
    config.actuator = ActuatorConfig {
        limits: Some(CommandRange {
            lower: SVector::<f64, 1>::new(-limit),
            upper: SVector::<f64, 1>::new(limit),
        }),
        ..ActuatorConfig::unlimited()
    };
    if segment == Segment::Guard {
        config.tracker.learning.control_guard = TRACKER_GUARD;
        config.tracker.learning.reject_guard_failure = false;
        let optimizer = &mut config.optimizer;
        optimizer.learning.control_guard = OPTIMIZER_GUARD;
        optimizer.learning.reject_guard_failure = false;
        optimizer.state_weight = SMatrix::identity() * GUARD_SEGMENT_WEIGHT;
        optimizer.control_weight = SMatrix::identity() * GUARD_SEGMENT_WEIGHT;
        // The state critic's control entry: D = N + 1 for the wing's one control.
        if let Some(cc) = optimizer.initial_critic.get_mut((flexwing::STATES, flexwing::STATES)) {
            *cc = 2.0 * OPTIMIZER_GUARD;
        }
        if let Some(k) = optimizer.initial_gain.get_mut(config.tracker.tracked_state) {
            *k = OPTIMIZER_INITIAL_GAIN;
        }
    }
    config.cast::<T>()
}

/// How many ticks of the stress run showed each condition (each must be above zero and below the
/// tick count for the measurement to cover it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StressCounts {
    /// Ticks run.
    pub ticks: u32,
    /// Ticks with [`Status::SATURATED`].
    pub saturated: u32,
    /// Ticks with [`Status::TRACKER_GUARD`].
    pub tracker_guard: u32,
    /// Ticks with [`Status::OPTIMIZER_GUARD`].
    pub optimizer_guard: u32,
    /// Ticks with [`Status::MEASUREMENT_FAULT`].
    pub measurement_fault: u32,
    /// Ticks with [`Status::REFERENCE_FAULT`].
    pub reference_fault: u32,
    /// Ticks with [`Status::HOLDING`].
    pub holding: u32,
    /// Ticks with [`Status::NEUTRAL`].
    pub neutral: u32,
}

impl StressCounts {
    fn record(&mut self, status: Status) {
        let count = |flag: Status| u32::from(status.contains(flag));
        self.ticks += 1;
        self.saturated += count(Status::SATURATED);
        self.tracker_guard += count(Status::TRACKER_GUARD);
        self.optimizer_guard += count(Status::OPTIMIZER_GUARD);
        self.measurement_fault += count(Status::MEASUREMENT_FAULT);
        self.reference_fault += count(Status::REFERENCE_FAULT);
        self.holding += count(Status::HOLDING);
        self.neutral += count(Status::NEUTRAL);
    }
}

/// Runs the three segments for `mode`, calling `tick` for each controller tick (the firmware puts
/// its instruction-count markers around it).
pub fn run_stress<T: Scalar>(
    mode: Mode,
    mut tick: impl FnMut(&mut WingController<T>, &SVector<T, 5>, T) -> TickReport<T, 1>,
) -> Result<StressCounts, ConfigError> {
    let mut counts = StressCounts::default();
    for segment in Segment::ALL {
        let mut controller = WingController::<T>::try_new(segment_config::<T>(mode, segment))?;
        let tracked = controller.config().tracker.tracked_state;
        let mut wing = if segment == Segment::Guard {
            flexwing::Wing::new(flexwing::A_PAPER, flexwing::B_PAPER, [0.0; flexwing::STATES])
        } else {
            flexwing::Wing::nominal()
        };
        for k in 0..SEGMENT_TICKS {
            let t = f64::from(k) * flexwing::TS_PAPER;
            let reference_deg = if segment == Segment::Guard {
                flexwing::reference::step_deg(t, f64::from(STEP_AT) * flexwing::TS_PAPER, WING_STEP_DEG)
            } else {
                flexwing::reference::nominal_deg(t)
            };
            let state = wing.state();
            let mut x = SVector::<T, 5>::from_fn(|i, _| T::from_f64(state.get(i).copied().unwrap_or(0.0)));
            let mut reference = T::from_f64(reference_deg * flexwing::RAD_PER_DEG);
            match fault_at(k, tracked) {
                Fault::None => {}
                Fault::Measurement { index, value } => {
                    if let Some(slot) = x.get_mut(index) {
                        *slot = T::from_f64(value);
                    }
                }
                Fault::Reference => reference = T::from_f64(f64::NAN),
            }
            let report = tick(&mut controller, &x, reference);
            counts.record(report.status);
            wing.step(report.command.get(0).copied().unwrap_or_else(T::zero).to_f64());
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::fixed_point::Fix64;

    /// On the host, in I32F32 and f32: every condition occurs, on some ticks and not on all.
    #[test]
    fn every_condition_occurs_in_both_scalars() {
        for mode in [Mode::TrackerOnly, Mode::TrackerAndOptimizer] {
            let fixed = run_stress::<Fix64>(mode, |c, x, r| c.tick(x, r)).unwrap();
            let float = run_stress::<f32>(mode, |c, x, r| c.tick(x, r)).unwrap();
            for counts in [fixed, float] {
                assert_eq!(counts.ticks, 3 * SEGMENT_TICKS);
                let mut seen = [
                    counts.saturated,
                    counts.tracker_guard,
                    counts.measurement_fault,
                    counts.reference_fault,
                    counts.holding,
                    counts.neutral,
                ]
                .to_vec();
                if mode == Mode::TrackerAndOptimizer {
                    seen.push(counts.optimizer_guard);
                }
                assert!(seen.iter().all(|&n| n > 0 && n < counts.ticks), "{mode:?}: {counts:?}");
            }
        }
    }
}
