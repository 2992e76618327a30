//! What real plants have, in the plant file: measurement noise (one seeded realisation for every
//! controller of a run), quantisation, an input delay, an unmeasured disturbance, a drifting B
//! (and A); the verdict on runs held at their limits; the adoption audit; the seeded suite's
//! generator. Every random thing is seeded.

use std::path::PathBuf;

use host_sim::plant_file::control::PlantController;
use host_sim::plant_file::model::SampledPlant;
use host_sim::plant_file::run::{PlantTrace, held_at_limit, limit_share, simulate};
use host_sim::plant_file::suite::{SuiteOptions, suite_plant, suite_run};
use host_sim::plant_file::{PlantRun, PlantSpec, run_mode};
use host_sim::scenario::ModeName;

/// A first-order lag `x' = -x + u` sampled at 0.1 s for 10 s, steps of the reference.
const LAG: &str = r#"
    ts = 0.1
    a = [[-1.0]]
    b = [1.0]
    tracked = 0
    duration = 10.0
    [reference]
    kind = "steps"
    times = [0.0, 5.0]
    values = [1.0, -1.0]
"#;

/// `LAG` with `extra` lines before its `[reference]` table (and `tables` after it).
fn lag(extra: &str, tables: &str) -> PlantRun {
    let text = LAG.replace("    [reference]", &format!("{extra}\n[reference]")) + tables;
    PlantRun::new(PlantSpec::parse(&text, "lag").unwrap_or_else(|e| panic!("{e}\n{text}")), None).unwrap()
}

/// A controller playing a fixed sequence of commands (then 0), recording what it measured.
struct Script {
    commands: Vec<f64>,
    k: usize,
    seen: Vec<Vec<f64>>,
}

impl Script {
    fn new(commands: Vec<f64>) -> Self {
        Self { commands, k: 0, seen: Vec::new() }
    }
}

impl PlantController for Script {
    fn tick(&mut self, x: &[f64], _r: f64) -> (f64, u32) {
        self.seen.push(x.to_vec());
        let u = self.commands.get(self.k).copied().unwrap_or(0.0);
        self.k += 1;
        (u, 0)
    }
    fn gain(&self) -> Vec<f64> {
        Vec::new()
    }
}

fn noise_of(trace: &PlantTrace) -> Vec<f64> {
    trace.measured.iter().zip(&trace.states).map(|(m, x)| m[0] - x[0]).collect()
}

#[test]
fn every_controller_of_a_run_sees_the_same_noise_realisation() {
    let run = lag("noise = [0.05]\nnoise_seed = 7", "");
    let (lqt_a, _) = run_mode(&run, ModeName::Lqt, 0).unwrap();
    let (lqt_b, _) = run_mode(&run, ModeName::Lqt, 0).unwrap();
    assert_eq!(lqt_a.command, lqt_b.command);
    assert_eq!(lqt_a.measured, lqt_b.measured);
    let (pid, _) = run_mode(&run, ModeName::Pid, 0).unwrap();
    let (learner, _) = run_mode(&run, ModeName::Qlqt, 3).unwrap();
    let noise = noise_of(&lqt_a);
    assert_eq!(noise.len(), 100);
    assert!(noise.iter().all(|v| *v != 0.0));
    // Other controllers move the plant elsewhere, yet the noise added on each sample is the same.
    for other in [noise_of(&pid), noise_of(&learner)] {
        assert_eq!(other.len(), noise.len());
        for (a, b) in noise.iter().zip(&other) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }
    assert_ne!(lqt_a.states, pid.states);
    // Another seed, another realisation.
    let (other, _) = run_mode(&lag("noise = [0.05]\nnoise_seed = 8", ""), ModeName::Lqt, 0).unwrap();
    assert_ne!(noise_of(&other), noise);
}

#[test]
fn the_noise_has_the_requested_standard_deviation_and_the_metrics_use_the_true_state() {
    let text = LAG.replace("duration = 10.0", "duration = 5000.0");
    let text = text.replace("    [reference]", "noise = [0.2]\nnoise_seed = 1\n[reference]");
    let run = PlantRun::new(PlantSpec::parse(&text, "lag").unwrap(), None).unwrap();
    let mut zero = Script::new(Vec::new());
    let trace = simulate(&run, &mut zero, false);
    let noise = noise_of(&trace);
    let n = noise.len() as f64;
    assert_eq!(noise.len(), 50_000);
    let mean = noise.iter().sum::<f64>() / n;
    let std = (noise.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    // 50 000 samples: the sample std within 2 % (about 6 standard errors), the mean within 0.01.
    assert!((std / 0.2 - 1.0).abs() < 0.02, "std {std}");
    assert!(mean.abs() < 0.01, "mean {mean}");
    // The controller saw the noisy state, the plant stayed at rest, the error is the true one.
    assert_eq!(zero.seen.len(), trace.t.len());
    assert!(trace.states.iter().all(|x| x[0] == 0.0));
    assert!(trace.error.iter().zip(&trace.reference).all(|(e, r)| e == r));
    // --noise F: F times each state's scale.
    let scaled = lag("", "").with_noise_fraction(0.01);
    let scale = scaled.setup.state_scales[0];
    assert_eq!(scaled.spec.noise, Some(vec![0.01 * scale]));
}

#[test]
fn quantisation_rounds_the_measurement_after_the_noise() {
    // A pure integrator driven at 1 per second: the state ramps through many steps of 0.25.
    let text = LAG.replace("a = [[-1.0]]", "a = [[0.0]]");
    let text = text.replace("    [reference]", "quantisation = [0.25]\n[reference]");
    let run = PlantRun::new(PlantSpec::parse(&text, "ramp").unwrap(), None).unwrap();
    let mut ramp = Script::new(vec![1.0; 100]);
    let trace = simulate(&run, &mut ramp, false);
    for (seen, x) in ramp.seen.iter().zip(&trace.states) {
        assert_eq!(seen[0], (x[0] / 0.25).round() * 0.25, "x = {}", x[0]);
    }
    // 0.45 rounds to 0.5, 0.3 to 0.25 (the ramp passes both).
    let at = |k: usize| (trace.states[k][0], ramp.seen[k][0]);
    assert!((at(3).0 - 0.3).abs() < 1e-12 && at(3).1 == 0.25, "{:?}", at(3));
    assert!((at(4).0 - 0.4).abs() < 1e-12 && at(4).1 == 0.5, "{:?}", at(4));
    // After the noise: the controller still sees multiples of the step.
    let noisy = lag("noise = [0.3]\nquantisation = [0.5]", "");
    let (trace, _) = run_mode(&noisy, ModeName::Lqt, 0).unwrap();
    assert!(trace.measured.iter().all(|m| (m[0] / 0.5).fract() == 0.0));
    assert!(trace.measured.iter().any(|m| m[0] != 0.0));
}

#[test]
fn the_delay_delays_the_command_by_exactly_its_samples() {
    // x' = -x + u at 0.1 s: one unit pulse on sample 0 gives x = B_d = 1 - e^-0.1 one sample after
    // it enters, then decays by e^-0.1 per sample.
    let bd = 1.0 - (-0.1f64).exp();
    for (delay, d) in [("", 0usize), ("delay = 0.3", 3), ("delay = 0.52", 5), ("delay = 2.0", 20)] {
        let run = lag(delay, "");
        assert_eq!(run.spec.delay_samples(), d);
        let trace = simulate(&run, &mut Script::new(vec![1.0]), false);
        for k in 0..=d {
            assert_eq!(trace.states[k][0], 0.0, "delay {d}: sample {k}");
        }
        assert!((trace.states[d + 1][0] - bd).abs() < 1e-15, "delay {d}: {}", trace.states[d + 1][0]);
        assert!((trace.states[d + 2][0] - bd * (-0.1f64).exp()).abs() < 1e-15);
        // The command recorded is the controller's, on its own sample.
        assert_eq!(trace.command[0], 1.0);
    }
}

#[test]
fn the_disturbance_enters_at_its_time() {
    let bd = 1.0 - (-0.1f64).exp();
    let run = lag("", "\n[disturbance]\ntime = 0.5\nvalue = 2.0\n");
    let trace = simulate(&run, &mut Script::new(Vec::new()), false);
    // Sample 5 is t = 0.5: the disturbance acts over it and shows in the state of sample 6.
    for k in 0..=5 {
        assert_eq!(trace.states[k][0], 0.0, "sample {k}");
    }
    assert!((trace.states[6][0] - 2.0 * bd).abs() < 1e-15);
    // It keeps acting: x tends to 2 (the plant's DC gain is 1), unmeasured (no controller input).
    assert!((trace.states[99][0] - 2.0).abs() < 0.01, "{}", trace.states[99][0]);
    // It adds to the clipped command: a command beyond the limits is clipped, the disturbance is not.
    let run = lag("command_limits = [-1.0, 1.0]", "\n[disturbance]\ntime = 0.0\nvalue = 2.0\n");
    let trace = simulate(&run, &mut Script::new(vec![5.0]), false);
    assert!((trace.states[1][0] - 3.0 * bd).abs() < 1e-15);
    assert!(trace.at_limit[0] && !trace.at_limit[1]);
}

#[test]
fn the_drift_reaches_its_end_factor() {
    // An integrator x' = 2 u at 0.1 s for 10 s (100 samples): each sample's increment under u = 1
    // is 0.2 times the factor on B, 1 on sample 0 and 0.7 on sample 99.
    let text = LAG.replace("a = [[-1.0]]", "a = [[0.0]]").replace("b = [1.0]", "b = [2.0]");
    let text = text + "\n[drift]\nb_end_factor = 0.7\n";
    let run = PlantRun::new(PlantSpec::parse(&text, "drift").unwrap(), None).unwrap();
    let trace = simulate(&run, &mut Script::new(vec![1.0; 100]), false);
    let increment = |k: usize| trace.states[k + 1][0] - trace.states[k][0];
    assert!((increment(0) - 0.2).abs() < 1e-15);
    assert!((increment(98) - 0.2 * (1.0 - 0.3 * 98.0 / 99.0)).abs() < 1e-14, "{}", increment(98));
    let mut plant = SampledPlant::of_run(&run.spec);
    plant.at_time(9.9);
    assert!((plant.matrices()[0][1] - 0.2 * 0.7).abs() < 1e-15);
    plant.at_time(0.0);
    assert!((plant.matrices()[0][1] - 0.2).abs() < 1e-15);
    // A drifting too: exact at the knots and the end, interpolated between them (a relative
    // error of about 3e-5 here, measured: the knots are a run / 32 apart).
    let run = lag("", "\n[drift]\nb_end_factor = 0.5\na_end_factor = 3.0\n");
    let mut plant = SampledPlant::of_run(&run.spec);
    let exact = |fa: f64, fb: f64| {
        let e = (-0.1 * fa).exp();
        (e, fb * (1.0 - e) / fa)
    };
    for (t, s) in [(9.9, 1.0), (4.95, 0.5), (1.0, 1.0 / 9.9)] {
        plant.at_time(t);
        let (fa, fb) = (1.0 + 2.0 * s, 1.0 - 0.5 * s);
        let (ad, bd) = exact(fa, fb);
        let m = plant.matrices();
        assert!((m[0][0] - ad).abs() < 1e-5 && (m[0][1] - bd).abs() < 1e-5, "t {t}: {m:?} vs {ad}, {bd}");
    }
}

#[test]
fn the_new_keys_name_themselves_in_their_errors() {
    let cases = [
        ("noise = [0.1, 0.2]", "", "`noise` must have 1 entries"),
        ("noise = [-0.1]", "", "`noise` must be zero or positive"),
        ("noise = [nan]", "", "`noise` has a non-finite entry"),
        ("noise = \"loud\"", "", "`noise`"),
        ("noise_seed = -1", "", "`noise_seed`"),
        ("noise_seed = 1.5", "", "`noise_seed`"),
        ("quantisation = [-1.0]", "", "`quantisation` must be zero or positive"),
        ("quantisation = []", "", "`quantisation` must have 1 entries"),
        ("quantization = [0.1]", "", "unknown field `quantization`"),
        ("delay = -0.1", "", "`delay` must be zero or a positive"),
        ("delay = \"long\"", "", "`delay`"),
        ("", "\n[disturbance]\ntime = 1.0\n", "missing field `value`"),
        ("", "\n[disturbance]\ntime = -1.0\nvalue = 1.0\n", "`disturbance.time`"),
        ("", "\n[disturbance]\ntime = 1.0\nvalue = 1.0\nramp = 2.0\n", "unknown field `ramp`"),
        ("", "\n[disturbance]\ntime = 1.0\nvalue = \"big\"\n", "`disturbance.value`"),
        ("", "\n[drift]\nb_end_factor = 0.0\n", "`drift.b_end_factor` must be a positive"),
        ("", "\n[drift]\nb_end_factor = 0.7\na_end_factor = -1.0\n", "`drift.a_end_factor`"),
        ("", "\n[drift]\na_end_factor = 0.7\n", "missing field `b_end_factor`"),
        ("", "\n[drift]\nb_end_factor = 0.7\nc_end_factor = 1.0\n", "unknown field `c_end_factor`"),
    ];
    for (extra, tables, want) in cases {
        let text = LAG.replace("    [reference]", &format!("{extra}\n[reference]")) + tables;
        let got = PlantSpec::parse(&text, "lag").unwrap_err().0;
        assert!(got.contains(want), "{extra}{tables}: want '{want}', got '{got}'");
        assert_eq!(got.lines().count(), 1, "one line: {got}");
    }
}

#[test]
fn held_at_limit_needs_a_fifth_of_the_run_at_a_limit_and_a_growing_error() {
    let trace = |at: usize, error: &dyn Fn(usize) -> f64| PlantTrace {
        error: (0..90).map(error).collect(),
        reference: vec![1.0; 90],
        at_limit: (0..90).map(|k| k < at).collect(),
        ..PlantTrace::default()
    };
    let growing = |k: usize| 0.1 + 0.01 * k as f64;
    let shrinking = |k: usize| 1.0 / (1.0 + k as f64);
    assert!((limit_share(&trace(45, &growing)) - 0.5).abs() < 1e-15);
    assert!(held_at_limit(&trace(45, &growing)));
    assert!(held_at_limit(&trace(19, &growing)));
    assert!(!held_at_limit(&trace(18, &growing)), "20 % exactly is not more than 20 %");
    assert!(!held_at_limit(&trace(90, &shrinking)));
    // Relative to the reference: an error growing with the reference's level is not growth.
    let mut larger_steps = trace(90, &growing);
    larger_steps.reference = (0..90).map(|k| 1.0 + 0.1 * k as f64).collect();
    assert!(!held_at_limit(&larger_steps));
    // A pure integrator whose command limit is far too small for its reference: held.
    let text = LAG
        .replace("a = [[-1.0]]", "a = [[0.0]]")
        .replace("values = [1.0, -1.0]", "values = [1.0, 20.0]")
        .replace("    [reference]", "command_limits = [-0.5, 0.5]\n[reference]");
    let run = PlantRun::new(PlantSpec::parse(&text, "weak").unwrap(), None).unwrap();
    let (_, s) = run_mode(&run, ModeName::Lqt, 0).unwrap();
    assert!(s.bounded && s.held_at_limit && s.limit_share > 0.5, "{} {}", s.limit_share, s.held_at_limit);
    let (_, s) =
        run_mode(&lag("command_limits = [-50.0, 50.0]\ncommand_weight = 1.0", ""), ModeName::Lqt, 0).unwrap();
    assert!(!s.held_at_limit && s.limit_share == 0.0);
}

#[test]
fn the_adoption_audit_replays_every_gain_change_frozen() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/plants/dc-motor-speed.toml");
    let run = PlantRun::new(PlantSpec::from_file(&path).unwrap(), None).unwrap();
    let (trace, s) = run_mode(&run, ModeName::Qlqt, 0).unwrap();
    let audit = s.adoption_audit.unwrap();
    let changes = trace.gains.windows(2).filter(|w| w[0] != w[1]).count()
        + usize::from(trace.gains[0] != run.setup.initial_gain);
    assert_eq!(audit.adoptions, changes);
    assert!(audit.adoptions >= 2, "{}", audit.adoptions);
    assert_eq!(audit.entries.len(), audit.adoptions);
    assert_eq!(audit.unbounded, audit.entries.iter().filter(|e| !e.bounded).count());
    // Each adoption replaces the one before; the last is the final gain.
    for w in audit.entries.windows(2) {
        assert_eq!(w[1].replaced_jtrk.to_bits(), w[0].jtrk.to_bits());
    }
    assert_eq!(audit.entries.last().unwrap().gain, *trace.gains.last().unwrap());
    println!(
        "dc motor: {} adoptions, {} unbounded, {} costly",
        audit.adoptions, audit.unbounded, audit.costly
    );
}

#[test]
fn the_suite_generator_is_seeded_and_covers_its_kinds() {
    let mut orders = [0usize; 7];
    let (mut integrating, mut light, mut delayed, mut limited, mut sines) = (0, 0, 0, 0, 0);
    for seed in 0..60 {
        let text = suite_plant(seed);
        assert_eq!(text, suite_plant(seed), "seed {seed}");
        let run =
            suite_run(seed, &SuiteOptions::default()).unwrap_or_else(|e| panic!("seed {seed}: {e}\n{text}"));
        let spec = &run.spec;
        orders[spec.n()] += 1;
        let poles = spec.a.complex_eigenvalues();
        assert!(poles.iter().all(|p| p.re <= 1e-12), "seed {seed}: unstable {poles:?}");
        integrating += usize::from(poles.iter().any(|p| p.norm() < 1e-12));
        light += usize::from(poles.iter().any(|p| p.im != 0.0 && -p.re / p.norm() < 0.2));
        delayed += usize::from(spec.delay_samples() > 0);
        assert!(spec.delay_samples() <= 20);
        limited += usize::from(spec.command_limits.is_some());
        sines += usize::from(spec.reference.order() > 1);
        // The fastest time constant is 20 to 500 samples (three significant digits of Ts).
        let fastest =
            poles.iter().filter(|p| p.norm() > 1e-12).map(|p| 1.0 / p.norm()).fold(f64::INFINITY, f64::min);
        if fastest.is_finite() {
            let m = fastest / spec.ts;
            assert!((19.8..=505.0).contains(&m), "seed {seed}: Ts = fastest / {m}");
        }
        assert!((1e-3..=0.1).contains(&spec.ts), "seed {seed}: ts {}", spec.ts);
        assert!(spec.ticks() <= 100_000, "seed {seed}: {} samples", spec.ticks());
    }
    assert!(orders[1..].iter().all(|c| *c == 10), "{orders:?}");
    for (what, count) in [
        ("integrating", integrating),
        ("lightly damped", light),
        ("delayed", delayed),
        ("limited", limited),
        ("sine", sines),
    ] {
        assert!(count >= 5, "{what}: {count} of 60");
    }
    // The options reach the plant: noise and quantisation in units of the state scales, the drift.
    let options = SuiteOptions {
        noise: Some(0.01),
        quantisation: Some(0.001),
        drift: Some(0.7),
        ..SuiteOptions::default()
    };
    let run = suite_run(4, &options).unwrap();
    let scales = &run.setup.state_scales;
    assert_eq!(run.spec.noise, Some(scales.iter().map(|s| 0.01 * s).collect()));
    assert_eq!(run.spec.quantisation, Some(scales.iter().map(|s| 0.001 * s).collect()));
    assert_eq!(run.spec.drift.map(|d| d.b_end_factor), Some(0.7));
    assert_eq!(run.spec.noise_seed, 4);
}
