//! Any plant: the learner on its defaults, closed loop, on every shipped plant file and on
//! seeded plants that no setting was chosen for; the plant-file parser's and the command line's
//! errors.

use std::path::PathBuf;

use host_sim::plant_file::suite::canonical_plant;
use host_sim::plant_file::{PlantRun, PlantSpec, run_mode};
use host_sim::scenario::ModeName;

fn shipped(name: &str) -> PlantRun {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/plants").join(format!("{name}.toml"));
    PlantRun::new(PlantSpec::from_file(&path).unwrap(), None).unwrap()
}

/// What a learner run must show: bounded, its final policy frozen costing `frozen` times the LQT's
/// cost, converged (gain within 5 % of the LQT's) by `converged_s`, and, on steps, a last
/// segment's steady-state error within `steady` of the reference scale.
fn check_learner(run: &PlantRun, frozen: std::ops::RangeInclusive<f64>, converged_s: f64, steady: f64) {
    let (_, s) = run_mode(run, ModeName::Qlqt, 0).unwrap();
    let q = s.qlqt.as_ref().unwrap();
    let ratio = q.frozen_jtrk_ratio.unwrap();
    let last = s.steady_state_errors.last().copied().unwrap_or(0.0).abs() / run.setup.reference_scale;
    println!(
        "{}: frozen/lqt - 1 = {:.2e}, converged {:?} s, last steady-state error {:.2e} of the reference scale, adopted {}",
        run.spec.name,
        ratio - 1.0,
        q.converged_s,
        last,
        q.adopted
    );
    assert!(s.bounded, "{}: unbounded at {:?}", run.spec.name, s.first_unbounded_s);
    assert!(
        frozen.contains(&ratio),
        "{}: frozen final policy {ratio} x the LQT, not in {frozen:?}",
        run.spec.name
    );
    let converged = q.converged_s.unwrap_or(f64::INFINITY);
    assert!(converged <= converged_s, "{}: converged at {converged} s", run.spec.name);
    assert!(last <= steady, "{}: steady-state error {last} of the reference scale", run.spec.name);
}

#[test]
fn the_learner_on_its_defaults_converges_on_every_shipped_plant() {
    for name in ["dc-motor-speed", "mass-spring-damper", "aircraft-pitch", "wing"] {
        // Measured: frozen / LQT - 1 from -3.3e-14 to 5.1e-8 (the wing: its gain settled and
        // held from then on, a little off the discounted optimum), converged by 5.8 to 9.5 s
        // (8 to 12 s before the window grew with the annealed horizon), last steady-state errors
        // 0 to 1.9e-3 of the reference scale; held to about twice that.
        check_learner(&shipped(name), 1.0 - 1e-13..=1.0 + 1.1e-7, 19.0, 0.004);
    }
}

#[test]
fn the_learner_on_its_defaults_converges_on_plants_it_was_not_tuned_for() {
    for (seed, sine) in (0..12).map(|s| (s, false)).chain((0..8).map(|s| (s, true))) {
        let text = canonical_plant(seed, sine);
        let spec = PlantSpec::parse(&text, "random").unwrap_or_else(|e| panic!("{e}\n{text}"));
        // Measured: frozen / LQT - 1 from -1.6e-6 (random-7-sine: the gain settled after two
        // converged windows and held, not refined further; a frozen law a little off the
        // discounted optimum can do better on the undiscounted jtrk) to 7.0e-10, converged by
        // 3.5 to 12.5 s, last steady-state errors 6.8e-6 to 7.7e-4 of the reference scale; held
        // to about twice that. Before the window grew with the annealed horizon: -7.4e-7 to
        // 4.1e-4, converged by 6 to 16 s.
        check_learner(&PlantRun::new(spec, None).unwrap(), 1.0 - 3.2e-6..=1.0 + 1.4e-9, 25.0, 0.0016);
    }
}

#[test]
fn a_scale_off_by_ten_costs_conditioning_and_a_command_scale_off_by_1000_adopts_nothing_in_f32() {
    use host_sim::scenario::Precision;
    // docs/TUNING.md, "What each knob does", on the DC motor in f32 (its defaults: state scales about
    // [2.4, 24], command scale 24). Measured: state scales ten times too large or too small and a
    // command scale ten times too large converge by 7.0 s with frozen / LQT - 1 below 1.0e-7 (held
    // to 14 s and 2e-7); a command scale 1000 times too large adopts no gain.
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/plants/dc-motor-speed.toml");
    let file = std::fs::read_to_string(&path).unwrap();
    let run = |learner: &str| {
        let text = format!("{file}\n[learner]\n{learner}\n");
        let spec = PlantSpec::parse(&text, "dc-motor-speed").unwrap_or_else(|e| panic!("{e}\n{text}"));
        let run = PlantRun { precision: Precision::F32, ..PlantRun::new(spec, None).unwrap() };
        let (_, s) = run_mode(&run, ModeName::Qlqt, 0).unwrap();
        assert!(s.bounded, "{learner}");
        let q = s.qlqt.unwrap();
        println!(
            "{learner}: converged {:?} s, frozen / lqt {:?}, adopted {}",
            q.converged_s, q.frozen_jtrk_ratio, q.adopted
        );
        q
    };
    for learner in ["state_scales = [24.0, 240.0]", "state_scales = [0.24, 2.4]", "command_scale = 240.0"] {
        let q = run(learner);
        assert!(q.converged_s.is_some_and(|c| c <= 14.0), "{learner}: converged {:?}", q.converged_s);
        assert!((q.frozen_jtrk_ratio.unwrap() - 1.0).abs() <= 2e-7, "{learner}: {:?}", q.frozen_jtrk_ratio);
    }
    assert_eq!(run("command_scale = 24000.0").adopted, 0);
}

#[test]
fn in_f32_the_learner_converges_where_it_can_resolve_and_adopts_nothing_where_it_cannot() {
    use host_sim::scenario::Precision;
    // Measured: the DC motor and the mass-spring-damper converge in f32 (frozen / LQT - 1 =
    // 4.9e-8 and -9.3e-8, converged by 7.0 and 15.4 s; held per plant to about twice that: bounds on
    // `(|frozen / LQT - 1|, converged_s)`); the aircraft's pitch and the wing are too poorly
    // excited for f32 to resolve (the excitation floor refuses every window): the learner keeps
    // its zero gain and stays bounded.
    let plants: [(&str, Option<(f64, f64)>); 4] = [
        ("dc-motor-speed", Some((1e-7, 14.0))),
        ("mass-spring-damper", Some((2e-7, 31.0))),
        ("aircraft-pitch", None),
        ("wing", None),
    ];
    for (name, converges) in plants {
        let run = PlantRun { precision: Precision::F32, ..shipped(name) };
        let (_, s) = run_mode(&run, ModeName::Qlqt, 0).unwrap();
        let q = s.qlqt.as_ref().unwrap();
        println!(
            "{name} (f32): frozen / lqt {:?}, converged {:?} s, adopted {}",
            q.frozen_jtrk_ratio, q.converged_s, q.adopted
        );
        assert!(s.bounded, "{name}");
        assert_eq!(s.precision, "f32");
        if let Some((excess, converged_s)) = converges {
            assert!(
                (q.frozen_jtrk_ratio.unwrap() - 1.0).abs() <= excess,
                "{name}: {:?}",
                q.frozen_jtrk_ratio
            );
            assert!(q.converged_s.unwrap() <= converged_s, "{name}: {:?}", q.converged_s);
        } else {
            assert_eq!(q.adopted, 0, "{name}");
        }
    }
}

#[test]
fn the_model_learner_converges_on_every_shipped_plant_in_f32_and_f64() {
    use host_sim::scenario::Precision;
    // `method = "model"`: the identified model's LQT gain. Measured: frozen / LQT - 1 within
    // 2.5e-6 in both precisions (the wing, settled a little off the discounted optimum; the
    // others within 2.3e-7), converged by 2.0 (the wing) to 11.4 s, last steady-state errors at
    // most 8.8e-5 of the reference scale; held to about twice that.
    for name in ["dc-motor-speed", "mass-spring-damper", "aircraft-pitch", "wing"] {
        for precision in [Precision::F64, Precision::F32] {
            let mut run = shipped(name);
            run.spec.learner.method = Some("model".into());
            let run = PlantRun::new(run.spec, None).unwrap();
            let run = PlantRun { precision, ..run };
            check_learner(&run, 1.0 - 6e-6..=1.0 + 6e-6, 16.0, 2e-4);
        }
    }
}
