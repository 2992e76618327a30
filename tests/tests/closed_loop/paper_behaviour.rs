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
        // And with no command the roll is not tracked at all: measured RMS 59.1 deg, last 5 s
        // 28.8 deg (docs/REPRODUCTION.md, generated), held within a factor of 2 either way.
        let s = summarize(&trace, mode, ScenarioName::Nominal, PresetName::Paper, Default::default(), 0);
        assert!((29.5..118.0).contains(&s.rms_error_deg), "{mode:?}: RMS {}", s.rms_error_deg);
        assert!((14.4..57.7).contains(&s.rms_error_last5s_deg), "{mode:?}: {}", s.rms_error_last5s_deg);
    }
}

#[test]
fn unnormalised_algorithm1_with_errors_in_degrees_diverges_within_milliseconds() {
    let run = |preset| {
        let trace = simulate(&spec(ModeName::Sta1, ScenarioName::Nominal, preset, 0), Record::ALL).unwrap();
        let largest = |w: &Vec<f64>| w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let first_over_1e3 = trace.tracker_critic.iter().position(|w| largest(w) > 1e3);
        (first_over_1e3, trace.tracker_critic.iter().map(largest).fold(0.0, f64::max))
    };
    // From an identity critic, entries beyond 1e3 after 7 ms (measured: from tick 7 on, at
    // Ts = 1 ms; held to twice that) and beyond 1e9 over the run.
    let (paper_first, paper_all) = run(PresetName::Paper);
    let first = paper_first.expect("paper: |Omega_c| never passes 1e3");
    println!("paper: |Omega_c| passes 1e3 at tick {first} (Ts = 1 ms)");
    assert!(first <= 14, "paper: |Omega_c| passes 1e3 at tick {first}");
    assert!(paper_all > 1e9, "paper: max |Omega_c| = {paper_all}");
    let (robust_first, robust_all) = run(PresetName::Robust);
    assert!(robust_first.is_none() && robust_all < 10.0, "robust: {robust_first:?} {robust_all}");
}

#[test]
fn the_robust_optimizer_never_leaves_its_zero_actor() {
    // The state critic's cross terms with the command (upper-triangle weights 5, 10, 14, 17, 19
    // of the 6 x 6 critic) stay exactly 0, so the greedy gain and the actor do too.
    for mode in [ModeName::Ota1, ModeName::Ota2] {
        let trace = simulate(&spec(mode, ScenarioName::Nominal, PresetName::Robust, 0), Record::ALL).unwrap();
        for w in &trace.state_critic {
            assert_eq!([w[5], w[10], w[14], w[17], w[19]], [0.0; 5], "{mode:?}: state cross terms moved");
        }
        assert!(trace.optimizer_gain.iter().all(|g| *g == [0.0; 5]), "{mode:?}: optimizer gain moved");
        // The state block does learn.
        assert_ne!(trace.state_critic.first(), trace.state_critic.last(), "{mode:?}: the state critic froze");
    }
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
