//! The `rls` preset (beyond the paper): the learned regulator reaches the model-based discounted
//! DARE gain, and the preset keeps every mode bounded on both scenarios.

use host_sim::experiments::{base_spec, regulator_check, sweep};
use host_sim::scenario::{ModeName, Precision, PresetName, ScenarioName};

#[test]
fn the_learned_regulator_comes_within_10_percent_of_the_discounted_dare_gain_within_10_s() {
    let spec = base_spec(ScenarioName::Nominal, PresetName::Rls, Precision::F64, 0);
    let check = regulator_check(&spec).unwrap();
    let (t_end, error_end) = *check.relative_error.last().unwrap();
    assert!((t_end - 10.0).abs() < 1e-9);
    assert!(error_end <= 0.10, "relative gain error at 10 s: {:.1}%", 100.0 * error_end);
    // Measured from 1.295 s (README.md: "within 10% from 1.3 s on"): at most twice that.
    let from = check.within_10pct_from_s.expect("never within 10%");
    assert!(from <= 2.6, "within 10% only from {from} s");
    // Not vacuous: the gain moved from its initial 0 to the DARE gain's size.
    let norm = |g: &[f64; 5]| g.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(norm(&check.learned_gain) > 0.5 * norm(&check.dare_gain));
}

#[test]
fn the_rls_preset_keeps_every_mode_bounded() {
    for scenario in [ScenarioName::Nominal, ScenarioName::Uncertain] {
        let seeds = if scenario == ScenarioName::Nominal { 1 } else { 20 };
        let spec = base_spec(scenario, PresetName::Rls, Precision::F64, 0);
        let result = sweep(&spec, &ModeName::LEARNED, seeds).unwrap();
        for row in &result.modes {
            assert_eq!(
                row.fraction_bounded,
                1.0,
                "{scenario:?} {}: {:.0}% bounded",
                row.mode,
                100.0 * row.fraction_bounded
            );
            // Worst last-5 s RMS error measured 0.195 / 0.192 deg (nominal, STA / OTA) and 0.890 /
            // 0.906 deg (20 uncertain seeds): about twice that.
            let bound = if scenario == ScenarioName::Nominal { 0.4 } else { 1.8 };
            assert!(
                row.rms_error_last5s_deg.worst < bound,
                "{scenario:?} {}: {}",
                row.mode,
                row.rms_error_last5s_deg.worst
            );
        }
    }
}
