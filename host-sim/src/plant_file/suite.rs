//! Seeded plants for judging the learner on many kinds of plant, and the suite that runs the
//! learner, the model-based LQT and the tuned PID on them (`host-sim suite`).
//!
//! Two generators, each a pure function of its seed that returns a plant file's text:
//! [`canonical_plant`] (orders 1 to 4 in controllable canonical form, the test suite's plants)
//! and [`suite_plant`] (orders 1 to 6 as a cascade of physical sections: real poles, lightly to
//! well damped resonances, integrators, time constants from 0.02 s to 100 s, input delays, command
//! limits that bind). [`run_suite`] runs [`suite_plant`]'s plants in parallel (rayon) with the
//! [`SuiteOptions`]' noise, quantisation and drift applied.

use std::time::Instant;

use anyhow::Result;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::experiments::Spread;
use crate::scenario::{ModeName, Precision};

use super::defaults::LearnerMethod;
use super::run::{PlantRun, jtrk, jtrk_from, run_mode};
use super::spec::{Drift, PlantSpec};

/// Multiplies the polynomial `poly` (highest power first) by `c`.
fn poly_mul(c: &[f64], poly: &mut Vec<f64>) {
    let mut out = vec![0.0; poly.len() + c.len() - 1];
    for (i, p) in poly.iter().enumerate() {
        for (j, q) in c.iter().enumerate() {
            out[i + j] += p * q;
        }
    }
    *poly = out;
}

/// A matrix as a TOML array of rows.
fn toml_matrix(rows: &[Vec<f64>]) -> String {
    let rows: Vec<String> = rows
        .iter()
        .map(|r| format!("[{}]", r.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(", ")))
        .collect();
    format!("[{}]", rows.join(", "))
}

/// A seeded stable plant of order 1 to 4 in controllable canonical form (the output the first
/// state): real poles in [-5, -0.3] rad/s or complex pairs with damping 0.2 to 0.9 and natural
/// frequency 0.5 to 5 rad/s, a DC gain of 0.2 to 5, sample time 5, 10 or 20 ms, command limits
/// on every other plant; the reference steps of random levels every 8 s, or (`sine`) a sinusoid
/// of period 4 to 12 s, with an offset on every other plant. (host-sim/tests/plant_file.rs
/// holds the learner to measured bounds on seeds 0..12 of steps and 0..8 of sines.)
pub fn canonical_plant(seed: u64, sine: bool) -> String {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n = 1 + (seed as usize % 4);
    // The characteristic polynomial from its roots.
    let mut poly = vec![1.0f64];
    let mut left = n;
    while left > 0 {
        if left >= 2 && rng.random_bool(0.5) {
            let (zeta, omega) = (rng.random_range(0.2..0.9), rng.random_range(0.5..5.0));
            poly_mul(&[1.0, 2.0 * zeta * omega, omega * omega], &mut poly);
            left -= 2;
        } else {
            poly_mul(&[1.0, rng.random_range(0.3..5.0)], &mut poly);
            left -= 1;
        }
    }
    // x' = A x + B u with x_1' = x_2, ..., x_n' = -a_0 x_1 - ... + g u; y = x_1.
    let a0 = poly[n];
    let dc = rng.random_range(0.2..5.0);
    let g = dc * a0;
    let rows: Vec<String> = (0..n)
        .map(|i| {
            let row: Vec<String> = (0..n)
                .map(|j| {
                    if i + 1 < n {
                        if j == i + 1 { "1.0".into() } else { "0.0".into() }
                    } else {
                        format!("{:e}", -poly[n - j])
                    }
                })
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    let b: Vec<String> = (0..n).map(|i| if i + 1 == n { format!("{g:e}") } else { "0.0".into() }).collect();
    let ts = [0.005, 0.01, 0.02][rng.random_range(0..3)];
    let levels: Vec<String> = (0..5).map(|_| format!("{:.3}", rng.random_range(-2.0..2.0))).collect();
    let limits = if seed.is_multiple_of(2) {
        format!("command_limits = [{:e}, {:e}]\n", -3.0 / dc, 3.0 / dc)
    } else {
        String::new()
    };
    let reference = if sine {
        let offset = if seed % 2 == 1 { rng.random_range(-1.0..1.0) } else { 0.0 };
        format!(
            "kind = \"sine\"\namplitude = {:.3}\nperiod = {:.2}\noffset = {offset:.3}",
            rng.random_range(0.5..2.0),
            rng.random_range(4.0..12.0)
        )
    } else {
        format!("kind = \"steps\"\ntimes = [0.0, 8.0, 16.0, 24.0, 32.0]\nvalues = [{}]", levels.join(", "))
    };
    format!(
        "name = \"random-{seed}{}\"\nts = {ts}\na = [{}]\nb = [{}]\ntracked = 0\nduration = 40.0\n{limits}[reference]\n{reference}\n",
        if sine { "-sine" } else { "" },
        rows.join(", "),
        b.join(", "),
    )
}

/// The most samples a [`suite_plant`] run takes (Ts grows, then the duration shrinks, to stay
/// within it).
pub const SUITE_MAX_TICKS: usize = 100_000;

/// One section of a [`suite_plant`] cascade.
#[derive(Clone, Copy, Debug)]
enum Section {
    /// `x' = (in - x) / tau`.
    Lag(f64),
    /// `p' = v, v' = omega^2 (in - p) - 2 zeta omega v`.
    Resonance { zeta: f64, omega: f64 },
    /// `x' = in / t`.
    Integrator(f64),
}

fn log_uniform(rng: &mut rand_chacha::ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi <= lo { lo } else { rng.random_range(lo.ln()..hi.ln()).exp() }
}

/// Three significant digits.
fn sig3(v: f64) -> f64 {
    format!("{v:.2e}").parse().unwrap_or(v)
}

/// A seeded stable (or integrating) plant of order 1 to 6 (order `1 + seed % 6`), a cascade
/// `u -> section 1 -> ... -> y` of physical sections whose states are each section's output (a
/// resonance's also its rate), the tracked state the last section's output:
///
/// - with probability 0.2 the first section is an integrator `x' = u / T` (a pole at 0);
/// - the rest are first-order lags (time constant tau) and, with probability 0.45 where two
///   states are left, resonances (natural frequency 1 / tau; damping 0.05 to 0.2 for half of
///   them, lightly damped, else 0.2 to 0.9);
/// - the time constants are log-uniform between the fastest `tau_f` and the slowest
///   `tau_s = tau_f * ratio` (ratio log-uniform 1 to 100, both ends taken when there are two or
///   more sections), tau_f log-uniform from 0.02 s to min(50, 100 / ratio) s, so that all lie in
///   0.02 to 100 s; below, tau_s is the slowest section's (an integrator's T is that of the
///   slowest other section, tau_f when there is none);
/// - Ts is tau_f / m, m log-uniform 20 to 500, within 1 ms to 0.1 s (three significant digits);
/// - the DC gain (for an integrating plant, the output's move in T per unit command) is
///   log-uniform 0.2 to 5, on the first section's input;
/// - duration max(40 s, 8 tau_s), within [`SUITE_MAX_TICKS`] samples (Ts grows up to tau_f / 20
///   first);
/// - the reference: steps (probability 0.7) of five levels in -2..2, one every fifth of the
///   run, or a sine of period 2 to 8 tau_s (within 20 Ts and a quarter of the run), amplitude
///   0.5 to 2, an offset on half of them;
/// - with probability 0.4 symmetric command limits of 1.1 to 3 times the steady command for
///   the reference's largest level, which bind in the transients;
/// - with probability 0.3 an input delay of 1 to 20 samples.
pub fn suite_plant(seed: u64) -> String {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_5017e);
    let n = 1 + (seed as usize % 6);
    let ratio = if n == 1 { 1.0 } else { log_uniform(&mut rng, 1.0, 100.0) };
    let tau_f = log_uniform(&mut rng, 0.02, (100.0 / ratio).min(50.0));
    let tau_s = tau_f * ratio;
    let integrating = rng.random_bool(0.2);
    let mut sections = Vec::new();
    let mut left = n;
    if integrating {
        sections.push(Section::Integrator(tau_s));
        left -= 1;
    }
    let mut taus = Vec::new();
    while left > 0 {
        let tau = log_uniform(&mut rng, tau_f, tau_s);
        if left >= 2 && rng.random_bool(0.45) {
            let zeta =
                if rng.random_bool(0.5) { rng.random_range(0.05..0.2) } else { rng.random_range(0.2..0.9) };
            sections.push(Section::Resonance { zeta, omega: 1.0 / tau });
            left -= 2;
        } else {
            sections.push(Section::Lag(tau));
            left -= 1;
        }
        taus.push(sections.len() - 1);
    }
    // The fastest and the slowest time constant are taken.
    let set = |s: &mut Section, tau: f64| match s {
        Section::Lag(t) => *t = tau,
        Section::Resonance { omega, .. } => *omega = 1.0 / tau,
        Section::Integrator(_) => {}
    };
    if let Some(first) = taus.first() {
        set(&mut sections[*first], tau_f);
    }
    if let [_, .., last] = taus[..] {
        set(&mut sections[last], tau_s);
    }
    let scale = |s: &Section| match s {
        Section::Lag(t) | Section::Integrator(t) => *t,
        Section::Resonance { omega, .. } => 1.0 / omega,
    };
    let dynamic = sections.iter().filter(|s| !matches!(s, Section::Integrator(_)));
    let slowest = dynamic.clone().map(scale).fold(0.0, f64::max).max(tau_f);
    let fastest = dynamic.map(scale).fold(f64::INFINITY, f64::min).min(slowest);
    for s in &mut sections {
        if let Section::Integrator(t) = s {
            *t = slowest;
        }
    }
    let tau_s = slowest;
    let m = log_uniform(&mut rng, 20.0, 500.0);
    let mut ts = (fastest / m).clamp(1e-3, 0.1).clamp(fastest / 500.0, fastest / 20.0);
    let mut duration = (8.0 * tau_s).max(40.0);
    if duration / ts > SUITE_MAX_TICKS as f64 {
        ts = (duration / SUITE_MAX_TICKS as f64).min((fastest / 20.0).min(0.1));
        duration = duration.min(SUITE_MAX_TICKS as f64 * ts);
    }
    let ts = sig3(ts);
    let duration = sig3(duration);
    // The realisation.
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![0.0; n];
    let dc = log_uniform(&mut rng, 0.2, 5.0);
    let mut input: Option<usize> = None; // The previous section's output state (None: u).
    let mut i = 0;
    let feed =
        |a: &mut Vec<Vec<f64>>, b: &mut Vec<f64>, row: usize, gain: f64, input: Option<usize>| match input {
            Some(j) => a[row][j] += gain,
            None => b[row] += gain * dc,
        };
    let mut kinds = Vec::new();
    for s in &sections {
        match *s {
            Section::Lag(tau) => {
                a[i][i] = -1.0 / tau;
                feed(&mut a, &mut b, i, 1.0 / tau, input);
                kinds.push(format!("lag {}", sig3(tau)));
                input = Some(i);
                i += 1;
            }
            Section::Integrator(t) => {
                feed(&mut a, &mut b, i, 1.0 / t, input);
                kinds.push(format!("integrator {}", sig3(t)));
                input = Some(i);
                i += 1;
            }
            Section::Resonance { zeta, omega } => {
                a[i][i + 1] = 1.0;
                a[i + 1][i] = -omega * omega;
                a[i + 1][i + 1] = -2.0 * zeta * omega;
                feed(&mut a, &mut b, i + 1, omega * omega, input);
                kinds.push(format!("resonance {} rad/s zeta {:.2}", sig3(omega), zeta));
                input = Some(i);
                i += 2;
            }
        }
    }
    let tracked = input.unwrap_or(0);
    let steps = rng.random_bool(0.7);
    let reference = if steps {
        let mut levels: Vec<f64> =
            (0..5).map(|_| (rng.random_range(-2.0..2.0f64) * 1e3).round() / 1e3).collect();
        if levels.iter().all(|v| *v == 0.0) {
            levels[0] = 1.0;
        }
        let times: Vec<String> = (0..5).map(|k| format!("{:e}", sig3(k as f64 * duration / 5.0))).collect();
        let values: Vec<String> = levels.iter().map(|v| format!("{v}")).collect();
        format!("kind = \"steps\"\ntimes = [{}]\nvalues = [{}]", times.join(", "), values.join(", "))
    } else {
        let period = sig3((tau_s * rng.random_range(2.0..8.0)).max(20.0 * ts).min(duration / 4.0));
        let offset = if rng.random_bool(0.5) { rng.random_range(-1.0..1.0f64) } else { 0.0 };
        format!(
            "kind = \"sine\"\namplitude = {:.3}\nperiod = {period:e}\noffset = {offset:.3}",
            rng.random_range(0.5..2.0)
        )
    };
    let magnitude: f64 = 2.0;
    let limits = if rng.random_bool(0.4) {
        let l = sig3(rng.random_range(1.1..3.0) * magnitude / dc);
        format!("command_limits = [{:e}, {l:e}]\n", -l)
    } else {
        String::new()
    };
    let delay = if rng.random_bool(0.3) {
        let d = rng.random_range(1..=20usize);
        format!("delay = {:e}  # {d} samples\n", d as f64 * ts)
    } else {
        String::new()
    };
    format!(
        "name = \"suite-{seed}\"\ndescription = \"{}\"\nts = {ts:e}\na = {}\nb = [{}]\ntracked = {tracked}\nduration = {duration:e}\n{limits}{delay}[reference]\n{reference}\n",
        kinds.join(", "),
        toml_matrix(&a),
        b.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(", "),
    )
}

/// What `host-sim suite` applies to each plant.
#[derive(Clone, Debug, Serialize)]
pub struct SuiteOptions {
    /// Plants: seeds 0 .. N-1 of [`suite_plant`].
    pub seeds: usize,
    /// Measurement noise, a fraction of each state's scale ([`PlantRun::with_noise_fraction`]).
    pub noise: Option<f64>,
    /// Quantisation step, a fraction of each state's scale
    /// ([`PlantRun::with_quantisation_fraction`]).
    pub quantisation: Option<f64>,
    /// The factor B drifts to over the run (`[drift] b_end_factor`).
    pub drift: Option<f64>,
    /// The learner's precision.
    pub precision: Precision,
    /// The learner's probing seed.
    pub probe_seed: u64,
    /// How the learner evaluates its policies (`[learner] method`).
    pub method: LearnerMethod,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        Self {
            seeds: 30,
            noise: None,
            quantisation: None,
            drift: None,
            precision: Precision::F64,
            probe_seed: 0,
            method: LearnerMethod::default(),
        }
    }
}

/// The run of [`suite_plant`]`(seed)` with the options' noise (seed: the plant's), quantisation
/// and drift applied.
pub fn suite_run(seed: u64, options: &SuiteOptions) -> Result<PlantRun> {
    let mut spec = PlantSpec::parse(&suite_plant(seed), "suite")?;
    spec.noise_seed = seed;
    spec.learner.method = Some(options.method.name().into());
    if let Some(b) = options.drift {
        spec.drift = Some(Drift { b_end_factor: b, a_end_factor: 1.0 });
    }
    let mut run = PlantRun { precision: options.precision, ..PlantRun::new(spec, None)? };
    if let Some(f) = options.noise {
        run = run.with_noise_fraction(f);
    }
    if let Some(q) = options.quantisation {
        run = run.with_quantisation_fraction(q);
    }
    Ok(run)
}

/// One plant of the suite.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SuiteRow {
    /// Its seed.
    pub seed: u64,
    /// State dimension.
    pub n: usize,
    /// Its sections, as [`suite_plant`] writes them in `description`.
    pub sections: String,
    /// Sample time, s.
    pub ts: f64,
    /// Samples run.
    pub ticks: usize,
    /// Input delay, samples.
    pub delay_samples: usize,
    /// It has command limits.
    pub limited: bool,
    /// `steps` or `sine`.
    pub reference: String,
    /// The learner, the LQT and the PID stayed bounded.
    pub bounded: [bool; 3],
    /// The learner, the LQT and the PID were held at their limits ([`super::run::held_at_limit`]).
    pub held_at_limit: [bool; 3],
    /// The learner's share of samples at a limit.
    pub limit_share: f64,
    /// The learner's adoptions, unbounded adoptions, adoptions costing more than 1.5 times the
    /// gain they replaced ([`super::run::audit_adoptions`]).
    pub adoptions: [usize; 3],
    /// The learner's final gain's relative error to the LQT gain.
    pub gain_error_rel: Option<f64>,
    /// The final gain frozen over the LQT's jtrk.
    pub frozen_jtrk_ratio: Option<f64>,
    /// When the gain settled within 5 % of the LQT's, s.
    pub converged_s: Option<f64>,
    /// The learner's jtrk over the last third of the run over the PID's.
    pub last_third_vs_pid: f64,
    /// The learner's whole-run jtrk over the LQT's.
    pub jtrk_vs_lqt: f64,
    /// Why the plant could not be run (the other fields are then empty).
    pub error: Option<String>,
}

fn row_of(seed: u64, options: &SuiteOptions) -> Result<SuiteRow> {
    let run = suite_run(seed, options)?;
    let modes = [ModeName::Qlqt, ModeName::Lqt, ModeName::Pid];
    let runs =
        modes.par_iter().map(|m| run_mode(&run, *m, options.probe_seed)).collect::<Result<Vec<_>>>()?;
    let last_third = 2.0 / 3.0 * run.spec.duration;
    let (learner, lqt, pid) = (&runs[0], &runs[1], &runs[2]);
    let q = learner.1.qlqt.clone().unwrap_or_default();
    let audit = learner.1.adoption_audit.clone().unwrap_or_default();
    Ok(SuiteRow {
        seed,
        n: run.spec.n(),
        sections: String::new(),
        ts: run.spec.ts,
        ticks: run.spec.ticks(),
        delay_samples: run.spec.delay_samples(),
        limited: run.spec.command_limits.is_some(),
        reference: if run.spec.reference.order() == 1 { "steps" } else { "sine" }.into(),
        bounded: [learner.1.bounded, lqt.1.bounded, pid.1.bounded],
        held_at_limit: [learner.1.held_at_limit, lqt.1.held_at_limit, pid.1.held_at_limit],
        limit_share: learner.1.limit_share,
        adoptions: [audit.adoptions, audit.unbounded, audit.costly],
        gain_error_rel: q.gain_error_rel,
        frozen_jtrk_ratio: q.frozen_jtrk_ratio,
        converged_s: q.converged_s,
        last_third_vs_pid: jtrk_from(&run, &learner.0, last_third) / jtrk_from(&run, &pid.0, last_third),
        jtrk_vs_lqt: jtrk(&run, &learner.0) / jtrk(&run, &lqt.0),
        error: None,
    })
}

/// Runs the suite's plant `seed`: the learner, the LQT and the tuned PID (a plant that cannot be
/// run gives a row with its `error`).
pub fn run_suite_plant(seed: u64, options: &SuiteOptions) -> SuiteRow {
    let sections = description_of(&suite_plant(seed));
    match row_of(seed, options) {
        Ok(row) => SuiteRow { sections, ..row },
        Err(e) => SuiteRow { seed, sections, error: Some(format!("{e:#}")), ..SuiteRow::default() },
    }
}

fn description_of(text: &str) -> String {
    text.lines()
        .find_map(|l| l.strip_prefix("description = \""))
        .map(|d| d.trim_end_matches('"').to_string())
        .unwrap_or_default()
}

/// The suite's summary over its plants.
#[derive(Clone, Debug, Serialize)]
pub struct SuiteSummary {
    /// Plants run (without an error).
    pub plants: usize,
    /// Plants that could not be run.
    pub errors: usize,
    /// Share of plants on which the learner, the LQT and the PID stayed bounded.
    pub bounded: [f64; 3],
    /// Plants on which the learner, the LQT and the PID were held at their limits.
    pub held_at_limit: [usize; 3],
    /// The learner's adoptions, unbounded adoptions and adoptions costing > 1.5 x, summed.
    pub adoptions: [usize; 3],
    /// Plants with at least one unbounded adoption.
    pub plants_with_unbounded_adoption: usize,
    /// The final gain's relative error to the LQT gain.
    pub gain_error_rel: Spread,
    /// The final gain frozen over the LQT.
    pub frozen_jtrk_ratio: Spread,
    /// Plants on which the gain converged (within 5 % of the LQT's).
    pub converged: usize,
    /// When, over those plants, s.
    pub converged_s: Spread,
    /// The learner's last-third jtrk over the PID's.
    pub last_third_vs_pid: Spread,
    /// Plants on which the learner's last third costs less than the PID's.
    pub last_third_better_than_pid: usize,
    /// The learner's whole-run jtrk over the LQT's.
    pub jtrk_vs_lqt: Spread,
}

/// The suite's result (suite.json).
#[derive(Clone, Debug, Serialize)]
pub struct SuiteResult {
    /// The options.
    pub options: SuiteOptions,
    /// One row per plant.
    pub rows: Vec<SuiteRow>,
    /// The summary.
    pub summary: SuiteSummary,
    /// Wall time, s.
    pub elapsed_s: f64,
}

/// The summary of suite rows.
pub fn summarize_suite(rows: &[SuiteRow]) -> SuiteSummary {
    let ok: Vec<&SuiteRow> = rows.iter().filter(|r| r.error.is_none()).collect();
    let share = |i: usize| ok.iter().filter(|r| r.bounded[i]).count() as f64 / ok.len().max(1) as f64;
    let held = |i: usize| ok.iter().filter(|r| r.held_at_limit[i]).count();
    let sum = |i: usize| ok.iter().map(|r| r.adoptions[i]).sum();
    let spread = |f: &dyn Fn(&SuiteRow) -> Option<f64>| {
        Spread::of(&ok.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    let converged: Vec<f64> = ok.iter().filter_map(|r| r.converged_s).collect();
    SuiteSummary {
        plants: ok.len(),
        errors: rows.len() - ok.len(),
        bounded: [share(0), share(1), share(2)],
        held_at_limit: [held(0), held(1), held(2)],
        adoptions: [sum(0), sum(1), sum(2)],
        plants_with_unbounded_adoption: ok.iter().filter(|r| r.adoptions[1] > 0).count(),
        gain_error_rel: spread(&|r| r.gain_error_rel),
        frozen_jtrk_ratio: spread(&|r| r.frozen_jtrk_ratio),
        converged: converged.len(),
        converged_s: Spread::of(&converged),
        last_third_vs_pid: spread(&|r| Some(r.last_third_vs_pid)),
        last_third_better_than_pid: ok.iter().filter(|r| r.last_third_vs_pid < 1.0).count(),
        jtrk_vs_lqt: spread(&|r| Some(r.jtrk_vs_lqt)),
    }
}

/// `host-sim suite`: seeds 0 .. N-1 of [`suite_plant`], in parallel over plants.
pub fn run_suite(options: &SuiteOptions) -> SuiteResult {
    let start = Instant::now();
    let rows: Vec<SuiteRow> =
        (0..options.seeds as u64).into_par_iter().map(|seed| run_suite_plant(seed, options)).collect();
    let summary = summarize_suite(&rows);
    SuiteResult { options: options.clone(), rows, summary, elapsed_s: start.elapsed().as_secs_f64() }
}
