//! Monte Carlo over the uncertain scenario: with the robust preset every one of 200 seeds stays
//! bounded in all four learned modes (A_c and B_c perturbed up to +-50% every tick, learning
//! rates scaled by U(0, 2) every tick). The 1000-seed figures are in the README (`host-sim sweep`).

use host_sim::experiments::{base_spec, sweep};
use host_sim::scenario::{ModeName, Precision, PresetName, ScenarioName};

#[test]
fn every_seed_of_200_stays_bounded_with_the_robust_preset() {
    let spec = base_spec(ScenarioName::Uncertain, PresetName::Robust, Precision::F64, 0);
    let result = sweep(&spec, &ModeName::LEARNED, 200).unwrap();
    for row in &result.modes {
        assert_eq!(row.seeds, 200);
        assert_eq!(row.fraction_bounded, 1.0, "{}: {:.1}% bounded", row.mode, 100.0 * row.fraction_bounded);
        // And it tracks: the worst seed's last-5 s RMS error, measured 1.36 deg (Algorithm 1) and
        // 0.644 deg (Algorithm 2), stays within 2 deg (1.5 x) and 1.3 deg (2 x).
        let bound = if row.mode.ends_with('1') { 2.0 } else { 1.3 };
        assert!(
            row.rms_error_last5s_deg.worst < bound,
            "{}: worst last-5 s RMS {}",
            row.mode,
            row.rms_error_last5s_deg.worst
        );
    }
}
