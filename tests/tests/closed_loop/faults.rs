//! host-sim's fault scenarios: every learned mode stays bounded through each fault and recovers.
//!
//! Thresholds: the run stays bounded; the tracking error is back within 1 deg (and stays there)
//! within a recovery time after the last corrupted or saturated sample, and the RMS error after the
//! faults (from 0.5 s after the last one) is within a bound, both about twice the measured value
//! per fault and algorithm ([`bounds`]; OTA = STA). A dropout or a spike never takes the error
//! beyond 1 deg (recovery 0 s measured, 0 s required).
//! NaN bursts and out-of-range spikes must all be flagged as faults. A frozen (stuck) sensor is
//! not detectable by range checks: it is not flagged, and the test only asks for recovery.

use host_sim::faults::FaultKind;
use host_sim::metrics::summarize;
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::trace::Record;

/// (recovery time (s), RMS error after the faults (deg)) allowed, for Algorithm 1 or 2. Measured
/// (Algorithm 1 / 2): dropout 0 / 0 s, 0.089 / 0.060 deg; stuck 0.824 / 0.369 s, 0.584 / 0.260 deg;
/// spike 0 / 0 s, 0.121 / 0.081 deg; saturation 0.777 / 0.603 s, 0.521 / 0.302 deg. Algorithm 1's
/// stuck and saturation bounds keep the old 1.5 s and 1 deg (1.8 x and 1.7 to 1.9 x).
fn bounds(fault: FaultKind, algorithm1: bool) -> (f64, f64) {
    match (fault, algorithm1) {
        (FaultKind::Dropout, true) => (0.0, 0.18),
        (FaultKind::Dropout, false) => (0.0, 0.12),
        (FaultKind::Stuck, true) => (1.5, 1.0),
        (FaultKind::Stuck, false) => (0.75, 0.52),
        (FaultKind::Spike, true) => (0.0, 0.25),
        (FaultKind::Spike, false) => (0.0, 0.17),
        (FaultKind::Saturation, true) => (1.5, 1.0),
        (FaultKind::Saturation, false) => (1.2, 0.6),
    }
}

#[test]
fn every_learned_mode_survives_every_fault_and_recovers() {
    for fault in [FaultKind::Dropout, FaultKind::Stuck, FaultKind::Spike, FaultKind::Saturation] {
        for mode in ModeName::LEARNED {
            let spec = RunSpec { fault: Some(fault), ..RunSpec::new(mode, ScenarioName::Nominal) };
            let trace = simulate(&spec, Record::METRICS).unwrap();
            let s = summarize(&trace, mode, spec.scenario, spec.preset, spec.precision, spec.seed);
            let f = s.fault.as_ref().unwrap();
            let what = format!("{} under {}", mode.label(), fault.label());
            assert!(s.bounded, "{what}: unbounded");
            assert!(f.injected_ticks > 0, "{what}: nothing injected");
            let (recovery_bound, rms_bound) = bounds(fault, matches!(mode, ModeName::Sta1 | ModeName::Ota1));
            let recovery = f.recovery_s.unwrap_or(f64::INFINITY);
            assert!(
                recovery <= recovery_bound,
                "{what}: recovered after {recovery} s, bound {recovery_bound}"
            );
            assert!(
                f.rms_after_deg <= rms_bound,
                "{what}: RMS after {} deg, bound {rms_bound}",
                f.rms_after_deg
            );
            if matches!(fault, FaultKind::Dropout | FaultKind::Spike) {
                assert_eq!(f.ticks_in_fault, f.injected_ticks, "{what}: not every bad sample was flagged");
            }
        }
    }
}
