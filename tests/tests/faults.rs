//! host-sim's fault scenarios: every learned mode stays bounded through each fault and recovers.
//!
//! Thresholds: the run stays bounded; the tracking error is back within 1 deg (and stays there)
//! no later than 1.5 s after the last corrupted or saturated sample; the RMS error after the faults
//! (from 0.5 s after the last one) is at most 1 deg (the fault-free last-5 s RMS is 0.13 to 0.2 deg).
//! NaN bursts and out-of-range spikes must all be flagged as faults. A frozen (stuck) sensor is
//! not detectable by range checks: it is not flagged, and the test only asks for recovery.

use host_sim::faults::FaultKind;
use host_sim::metrics::summarize;
use host_sim::scenario::{ModeName, ScenarioName};
use host_sim::sim::{Record, RunSpec, simulate};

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
            let recovery = f.recovery_s.unwrap_or(f64::INFINITY);
            assert!(recovery <= 1.5, "{what}: recovered after {recovery} s");
            assert!(f.rms_after_deg <= 1.0, "{what}: RMS after {} deg", f.rms_after_deg);
            if matches!(fault, FaultKind::Dropout | FaultKind::Spike) {
                assert_eq!(f.ticks_in_fault, f.injected_ticks, "{what}: not every bad sample was flagged");
            }
        }
    }
}
