//! The wing's Q-learning LQT learner in double precision, for a Cortex-M7 whose FPU computes in
//! double precision (the `adaptrack-qlqt-f64` firmware, `src/bin/qlqt_f64.rs`).
//!
//! In `f32` the learner adopts no gain on the wing (docs/REPRODUCTION.md: the command's weights
//! are resolved from a part of the regressor far below single precision's resolution); in `f64`
//! it converges. This run is the `f64` learner as `host-sim run --mode qlqt` runs it (the nominal
//! wing from the paper's initial state, 10 s at 1 ms, the default configuration, no initial
//! gain), with the rig's fault schedule ([`fault_at`]) in its last [`SEGMENT_TICKS`] ticks, so
//! that the measured ticks include bad input, holding and the neutral command after the learner
//! has converged (they do not change the gain it learned: the unit test below).

use adaptrack::ConfigError;
use adaptrack::qlqt::LearnerReport;
use nalgebra::SVector;

use crate::{Fault, SEGMENT_TICKS, fault_at};

/// Ticks of the run: 10 s at the paper's 1 ms.
pub const TICKS: u32 = 10_000;

/// The first tick of the fault schedule: the run's last [`SEGMENT_TICKS`] ticks get the
/// schedule of every segment of the other runs.
pub const FAULTS_FROM: u32 = TICKS - SEGMENT_TICKS;

/// The learner of the run.
pub type Learner = flexwing::learner::WingLearner<f64>;

/// The learner as host-sim's `run --mode qlqt` builds it: [`flexwing::learner::config`] at the
/// paper's 1 ms for the nominal reference (`2 pi / 10 s`), 1 s windows, no initial gain.
pub fn learner() -> Result<Learner, ConfigError> {
    let omega = 2.0 * core::f64::consts::PI / 10.0;
    Learner::try_new(flexwing::learner::config::<f64>(flexwing::TS_PAPER, omega, 1.0, None)?)
}

/// The `timed` argument of [`drive`]: ticks the learner once with `(x, reference)` and returns
/// its report.
pub type Timed<'a> = &'a mut dyn FnMut(&mut Learner, &SVector<f64, 5>, f64) -> LearnerReport<f64>;

/// Runs [`TICKS`] ticks of `learner` on the paper's wing from its initial state, tracking the
/// nominal reference, with [`fault_at`] from [`FAULTS_FROM`] on: each tick `timed` ticks the
/// learner (exactly once), `record` gets the report, and the wing steps with the command.
pub fn drive(learner: &mut Learner, timed: Timed<'_>, record: &mut dyn FnMut(u32, &LearnerReport<f64>)) {
    let mut wing = flexwing::Wing::nominal();
    let tracked = learner.config().tracked_state;
    for k in 0..TICKS {
        let mut x = SVector::<f64, 5>::from(wing.state());
        let t = f64::from(k) * flexwing::TS_PAPER;
        let mut reference = flexwing::reference::nominal_deg(t) * flexwing::RAD_PER_DEG;
        let fault = if k >= FAULTS_FROM { fault_at(k - FAULTS_FROM, tracked) } else { Fault::None };
        crate::apply_fault(fault, &mut x, &mut reference);
        let report = timed(learner, &x, reference);
        record(k, &report);
        wing.step(report.command);
    }
}

/// Folds one tick's command into the run's digest (FNV-1a over the two halves of its bit
/// pattern, from [`crate::DIGEST_START`]).
pub fn digest(fold: u32, report: &LearnerReport<f64>) -> u32 {
    let bits = report.command.to_bits();
    [bits as u32, (bits >> 32) as u32].iter().fold(fold, |f, half| (f ^ half).wrapping_mul(0x0100_0193))
}

/// The learned gain `[K_x; K_w]` (physical units) as bit patterns, in the order the firmware
/// prints them.
pub fn gain_bits(learner: &Learner) -> [u64; 7] {
    let gain = learner.gain();
    let mut bits = [0u64; 7];
    for (slot, v) in bits.iter_mut().zip(gain.state.iter().chain(gain.reference.iter())) {
        *slot = v.to_bits();
    }
    bits
}

/// The run on the host (no markers): the digest of its commands and the learned gain's bits.
pub fn host_run() -> Result<(u32, [u64; 7]), ConfigError> {
    let mut learner = learner()?;
    let mut fold = crate::DIGEST_START;
    drive(&mut learner, &mut |l, x, r| l.tick(x, r), &mut |_k, report| fold = digest(fold, report));
    Ok((fold, gain_bits(&learner)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::Status;

    #[test]
    fn the_run_converges_passes_through_its_faults_and_keeps_what_it_learned() {
        let mut learner = learner().unwrap();
        let mut flags = Status::NONE;
        // The gain in force after each tick, by the tick's number (`timed` sees the learner).
        let mut ticks = 0u32;
        let mut before_faults = None;
        let mut timed = |l: &mut Learner, x: &SVector<f64, 5>, r: f64| {
            let report = l.tick(x, r);
            ticks += 1;
            if ticks == FAULTS_FROM {
                before_faults = Some(gain_bits(l));
            }
            report
        };
        drive(&mut learner, &mut timed, &mut |_k, report| flags |= report.status);
        // The faults of the last second change nothing it learned: the gain in force at their
        // start is the gain at the end, to the bit.
        assert_eq!(before_faults, Some(gain_bits(&learner)));
        for flag in [Status::MEASUREMENT_FAULT, Status::REFERENCE_FAULT, Status::HOLDING, Status::NEUTRAL] {
            assert!(flags.contains(flag), "{flag} never happened: {flags}");
        }
        // The learned gain, against the model-based LQT gain (host-sim's `lqt_gain`, to 4 digits,
        // which round it by 4e-7 at most): measured 4.05e-5 relative (host-sim's
        // `gain_error_rel`, against the unrounded gain, reads 4.03e-5).
        let gain: Vec<f64> = gain_bits(&learner).iter().map(|b| f64::from_bits(*b)).collect();
        let lqt = crate::QLQT_INITIAL_GAIN;
        let error: f64 = gain.iter().zip(lqt).map(|(g, l)| (g - l) * (g - l)).sum::<f64>().sqrt();
        let norm: f64 = lqt.iter().map(|l| l * l).sum::<f64>().sqrt();
        assert!(error / norm < 8e-5, "gain {gain:?}, relative error {}", error / norm);
        let (digest_a, gain_a) = host_run().unwrap();
        let (digest_b, gain_b) = host_run().unwrap();
        assert_eq!((digest_a, gain_a), (digest_b, gain_b), "the run is deterministic");
    }
}
