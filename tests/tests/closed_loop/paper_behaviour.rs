//! Closed-loop behaviour of the two presets on the paper's scenarios (through host-sim's runner):
//! the facts docs/DESIGN.md states about the paper as printed, and boundedness and tracking of the
//! robust preset (last-5 s RMS error within about twice the measured, per scenario and algorithm).

use host_sim::metrics::summarize;
use host_sim::registry::simulate;
use host_sim::run::RunSpec;
use host_sim::scenario::{ModeName, PresetName, ScenarioName};
use host_sim::trace::Record;

fn spec(mode: ModeName, scenario: ScenarioName, preset: PresetName, seed: u64) -> RunSpec {
    RunSpec { preset, seed, ..RunSpec::new(mode, scenario) }
}

#[test]
fn paper_preset_learns_nothing() {
    for mode in ModeName::LEARNED {
        let trace = simulate(&spec(mode, ScenarioName::Nominal, PresetName::Paper, 0), Record::ALL).unwrap();
        assert!(
            trace.tracker_gain.iter().all(|g| g.iter().all(|v| *v == 0.0)),
            "{mode:?}: tracker gain moved"
        );
        assert!(
            trace.optimizer_gain.iter().all(|g| g.iter().all(|v| *v == 0.0)),
            "{mode:?}: optimizer gain moved"
        );
        // Upper-triangle weights of the 4 x 4 tracker critic: indices 3, 6, 8 are the (i, 3) cross
        // terms with the command; of the 6 x 6 state critic: 5, 10, 14, 17, 19.
        for w in &trace.tracker_critic {
            assert_eq!([w[3], w[6], w[8]], [0.0; 3], "{mode:?}: tracker cross terms moved");
        }
        for w in &trace.state_critic {
            assert_eq!([w[5], w[10], w[14], w[17], w[19]], [0.0; 5], "{mode:?}: state cross terms moved");
        }
        // The critics' error blocks do move: the updates run, they just cannot reach the gains.
        assert_ne!(trace.tracker_critic.last().unwrap()[0], 1.0);
        // And with no command the roll is not tracked at all.
        let s = summarize(&trace, mode, ScenarioName::Nominal, PresetName::Paper, Default::default(), 0);
        assert!(s.rms_error_last5s_deg > 10.0, "{mode:?}: {}", s.rms_error_last5s_deg);
    }
}

#[test]
fn unnormalised_algorithm1_with_errors_in_degrees_diverges_within_tens_of_ms() {
    let run = |preset| {
        let trace = simulate(&spec(ModeName::Sta1, ScenarioName::Nominal, preset, 0), Record::ALL).unwrap();
        let max_within = |ticks: usize| {
            trace.tracker_critic[..ticks].iter().flat_map(|w| w.iter()).fold(0.0f64, |m, v| m.max(v.abs()))
        };
        (max_within(50), max_within(trace.t.len()))
    };
    let (paper_50ms, paper_all) = run(PresetName::Paper);
    // From an identity critic, entries beyond 1e3 within 50 ms and beyond 1e9 over the run.
    assert!(paper_50ms > 1e3, "paper: max |Omega_c| in 50 ms = {paper_50ms}");
    assert!(paper_all > 1e9, "paper: max |Omega_c| = {paper_all}");
    let (robust_50ms, robust_all) = run(PresetName::Robust);
    assert!(robust_50ms < 10.0 && robust_all < 10.0, "robust: {robust_50ms} {robust_all}");
}

/// The bound on the last-5 s RMS error (deg), about twice the worst measured per scenario and
/// algorithm (OTA = STA): nominal 0.198 (Algorithm 1) and 0.133 (Algorithm 2); uncertain, seeds 0
/// to 4, 1.23 and 0.572. Uncertain Algorithm 1 keeps the old 2 deg (1.6 x: its 200-seed worst is
/// 1.36, tests/tests/closed_loop/uncertain_sweep.rs).
fn last5s_bound(scenario: ScenarioName, mode: ModeName) -> f64 {
    let algorithm1 = matches!(mode, ModeName::Sta1 | ModeName::Ota1);
    match (scenario, algorithm1) {
        (ScenarioName::Nominal, true) => 0.4,
        (ScenarioName::Nominal, false) => 0.27,
        (_, true) => 2.0,
        (_, false) => 1.2,
    }
}

#[test]
fn robust_preset_keeps_every_mode_bounded_and_tracking() {
    for scenario in [ScenarioName::Nominal, ScenarioName::Uncertain] {
        let seeds: &[u64] = if scenario == ScenarioName::Nominal { &[0] } else { &[0, 1, 2, 3, 4] };
        for &seed in seeds {
            for mode in ModeName::LEARNED {
                let trace =
                    simulate(&spec(mode, scenario, PresetName::Robust, seed), Record::METRICS).unwrap();
                let s = summarize(&trace, mode, scenario, PresetName::Robust, Default::default(), seed);
                assert!(s.bounded, "{scenario:?} seed {seed} {mode:?} unbounded");
                // Bounded is not enough: it must also track (the paper-preset runs do not).
                let bound = last5s_bound(scenario, mode);
                assert!(
                    s.rms_error_last5s_deg < bound,
                    "{scenario:?} seed {seed} {mode:?}: {} deg, bound {bound}",
                    s.rms_error_last5s_deg
                );
            }
        }
    }
}
