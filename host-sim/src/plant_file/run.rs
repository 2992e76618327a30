//! Running a plant file: the closed loop, its metrics (in the plant's units), the baselines it
//! is compared with (the model-based LQT over the learner's augmented state, and a PID tuned by
//! the documented search), and the learner's report.

use std::sync::Mutex;

use anyhow::{Result, bail};
use rayon::prelude::*;
use serde::Serialize;

use crate::metrics::{QlqtSummary, rms};
use crate::qlqt::{converged_time, relative_error};
use crate::scenario::{ModeName, Precision};

use super::control::{LinearPolicy, PlantController, PlantPid, learner};
use super::defaults::{LearnerSetup, setup};
use super::model::SampledPlant;
use super::spec::PlantSpec;
use crate::baselines::augmented::Augmented;

/// A run counts as unbounded when a state leaves 1000 times its scale, or the command 1000 times
/// the command scale.
pub const BOUND_FACTOR: f64 = 1e3;

/// A plant file with its learner's settings: everything a run needs.
#[derive(Clone, Debug)]
pub struct PlantRun {
    /// The plant file.
    pub spec: PlantSpec,
    /// The learner's settings ([`super::defaults`]).
    pub setup: LearnerSetup,
    /// The learner's scalar type (the baselines run in f64).
    pub precision: Precision,
}

impl PlantRun {
    /// The run of `spec` with the learner in f64, with an initial gain from the command line (if
    /// any).
    pub fn new(spec: PlantSpec, initial_gain: Option<&[f64]>) -> Result<Self> {
        if spec.ticks() < 2 {
            return Err(super::PlantFileError(format!(
                "`duration` = {} s is shorter than two samples of `ts` = {} s",
                spec.duration, spec.ts
            ))
            .into());
        }
        let setup = setup(&spec, initial_gain)?;
        Ok(Self { spec, setup, precision: Precision::F64 })
    }
}

/// One run, sample by sample (plant units).
#[derive(Clone, Debug, Default)]
pub struct PlantTrace {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Reference.
    pub reference: Vec<f64>,
    /// Tracked output.
    pub output: Vec<f64>,
    /// Tracking error `r - y`.
    pub error: Vec<f64>,
    /// Command applied.
    pub command: Vec<f64>,
    /// States, one row per sample.
    pub states: Vec<Vec<f64>>,
    /// The controller's gain after each sample (when recorded).
    pub gains: Vec<Vec<f64>>,
    /// Status bits of each sample.
    pub status: Vec<u32>,
    /// Time of the first sample out of bounds (None: bounded).
    pub first_unbounded_s: Option<f64>,
}

/// Runs `controller` on the plant of `run` (recording the gains with `record_gains`).
pub fn simulate(run: &PlantRun, controller: &mut dyn PlantController, record_gains: bool) -> PlantTrace {
    let spec = &run.spec;
    let mut plant = SampledPlant::of(spec);
    let ticks = spec.ticks();
    let mut trace = PlantTrace::default();
    let bound_u = BOUND_FACTOR * run.setup.command_scale;
    for k in 0..ticks {
        let t = k as f64 * spec.ts;
        let r = spec.reference.at(t);
        let x = plant.state().to_vec();
        let (u, status) = controller.tick(&x, r);
        let y = x[spec.tracked];
        let within =
            x.iter().zip(&run.setup.state_scales).all(|(v, s)| v.is_finite() && v.abs() <= BOUND_FACTOR * s)
                && u.is_finite()
                && u.abs() <= bound_u;
        trace.t.push(t);
        trace.reference.push(r);
        trace.output.push(y);
        trace.error.push(r - y);
        trace.command.push(u);
        trace.status.push(status);
        if record_gains {
            trace.gains.push(controller.gain());
        }
        trace.states.push(x);
        if !within {
            trace.first_unbounded_s = Some(t);
            break;
        }
        let applied = match spec.command_limits {
            Some((lo, hi)) => u.clamp(lo, hi),
            None => u,
        };
        plant.step(applied);
    }
    if !record_gains {
        trace.gains.push(controller.gain());
    }
    trace
}

/// `jtrk = mean_k 1/2 (S e_k^2 + M u_k^2)` (plant units); +inf for an unbounded run.
pub fn jtrk(run: &PlantRun, trace: &PlantTrace) -> f64 {
    if trace.first_unbounded_s.is_some() || trace.t.is_empty() {
        return f64::INFINITY;
    }
    let (s, m) = (run.spec.tracking_weight, run.setup.command_weight);
    let total: f64 = trace.error.iter().zip(&trace.command).map(|(e, u)| 0.5 * (s * e * e + m * u * u)).sum();
    total / trace.t.len() as f64
}

/// For steps, the mean error over the last 10 % of each step segment (empty for a sine).
pub fn steady_state_errors(run: &PlantRun, trace: &PlantTrace) -> Vec<f64> {
    if run.spec.reference.order() != 1 {
        return Vec::new();
    }
    run.spec
        .reference
        .segments(run.spec.duration)
        .iter()
        .map(|(a, b)| {
            let from = b - 0.1 * (b - a);
            let tail: Vec<f64> = trace
                .t
                .iter()
                .zip(&trace.error)
                .filter(|(t, _)| **t >= from && **t < *b)
                .map(|(_, e)| *e)
                .collect();
            if tail.is_empty() { f64::NAN } else { tail.iter().sum::<f64>() / tail.len() as f64 }
        })
        .collect()
}

/// summary.json of a plant-file run: the wing summary's keys that apply, and the plant's.
#[derive(Clone, Debug, Serialize)]
pub struct PlantSummary {
    /// The controller.
    pub mode: String,
    /// The plant file's name.
    pub scenario: String,
    /// Always `defaults` (plus what the file's `[learner]` table overrides).
    pub preset: String,
    /// The learner's precision (the baselines run in f64).
    pub precision: String,
    /// The seed of the probing signal.
    pub seed: u64,
    /// Sample time, s.
    pub ts: f64,
    /// Samples run.
    pub ticks: usize,
    /// Tracker cost `mean 1/2 (S e^2 + M u^2)`.
    pub jtrk: f64,
    /// RMS tracking error over the run (plant units).
    pub rms_error: f64,
    /// RMS tracking error over the second half of the run.
    pub rms_error_second_half: f64,
    /// Largest absolute tracking error.
    pub max_abs_error: f64,
    /// For steps: the mean error over the last 10 % of each step segment.
    pub steady_state_errors: Vec<f64>,
    /// The largest of their magnitudes (null for a sine).
    pub max_steady_state_error: Option<f64>,
    /// States and command stayed within 1000 times their scales.
    pub bounded: bool,
    /// Time of the first sample out of bounds (null if bounded).
    pub first_unbounded_s: Option<f64>,
    /// Samples on which the command was saturated or rate limited.
    pub limited_ticks: usize,
    /// Samples with an input or command fault.
    pub fault_ticks: usize,
    /// The controller's final gain.
    pub tracker_gains: Vec<f64>,
    /// The learner's settings (qlqt only).
    pub learner: Option<LearnerSetup>,
    /// The learner's report (qlqt only).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub qlqt: Option<QlqtSummary>,
}

/// The summary of a trace.
pub fn summarize(run: &PlantRun, mode: ModeName, seed: u64, trace: &PlantTrace) -> PlantSummary {
    let half = run.spec.duration / 2.0;
    let ss = steady_state_errors(run, trace);
    let count = |flag: adaptrack::Status| trace.status.iter().filter(|s| *s & flag.bits() != 0).count();
    PlantSummary {
        mode: mode.label().into(),
        scenario: run.spec.name.clone(),
        preset: "defaults".into(),
        precision: run.precision.label().into(),
        seed,
        ts: run.spec.ts,
        ticks: trace.t.len(),
        jtrk: jtrk(run, trace),
        rms_error: rms(trace.error.iter().copied()),
        rms_error_second_half: rms(trace
            .t
            .iter()
            .zip(&trace.error)
            .filter(|(t, _)| **t >= half)
            .map(|(_, e)| *e)),
        max_abs_error: trace.error.iter().fold(0.0, |m, e| m.max(e.abs())),
        max_steady_state_error: (!ss.is_empty()).then(|| ss.iter().fold(0.0f64, |m, e| m.max(e.abs()))),
        steady_state_errors: ss,
        bounded: trace.first_unbounded_s.is_none(),
        first_unbounded_s: trace.first_unbounded_s,
        limited_ticks: count(adaptrack::Status::SATURATED | adaptrack::Status::RATE_LIMITED),
        fault_ticks: count(adaptrack::Status::FAULTS),
        tracker_gains: trace.gains.last().cloned().unwrap_or_default(),
        learner: (mode == ModeName::Qlqt).then(|| run.setup.clone()),
        qlqt: None,
    }
}

/// The learner (seeded) and the structure of its augmented state.
pub fn learner_of(run: &PlantRun, seed: u64) -> Result<(Box<dyn PlantController>, Augmented)> {
    learner(&run.spec, &run.setup, crate::qlqt::probe_seed(seed), run.precision)
}

/// The model-based discounted LQT over the learner's augmented state (same weights, discount
/// and integral state as the learner).
pub fn lqt_policy(run: &PlantRun) -> Result<(LinearPolicy, Vec<f64>)> {
    let (_, aug) = learner_of(run, 0)?;
    let plant = SampledPlant::of(&run.spec);
    let (k, residual) = aug.lqt_gain(&plant.a, &plant.b)?;
    if residual > 1e-6 {
        bail!("the LQT Riccati equation's residual is {residual:.1e}");
    }
    Ok((LinearPolicy::new(k.clone(), aug, run.spec.command_limits), k))
}

/// The PID search's result.
#[derive(Clone, Debug, Serialize)]
pub struct TunedPid {
    /// `[Kp, Ki, Kd]`.
    pub gains: [f64; 3],
    /// Its jtrk.
    pub jtrk: f64,
    /// Runs the search took.
    pub evaluations: usize,
}

/// Tunes a PID on the plant file by the documented search (`host-sim tune`'s, scaled): a grid
/// `Kp = (u_scale / r_scale) 10^(i/4)`, i = -8..=8; `Ki = Kp / T63` times {0, 0.03, 0.1, 0.3, 1,
/// 3, 10}; `Kd = Kp T63` times {0, 0.01, 0.03, 0.1, 0.3, 1}; then the compass search of
/// [`crate::baselines::tuning::compass`] from the best grid point, minimising jtrk.
pub fn tune_pid(run: &PlantRun) -> TunedPid {
    let cost = |g: [f64; 3]| jtrk(run, &simulate(run, &mut PlantPid::new(g, &run.spec), false));
    let unit = run.setup.command_scale / run.setup.reference_scale;
    let tc = run.setup.time_constant;
    let mut grid = Vec::new();
    for i in -8..=8 {
        let kp = unit * 10f64.powf(i as f64 / 4.0);
        for ki in [0.0, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0] {
            for kd in [0.0, 0.01, 0.03, 0.1, 0.3, 1.0] {
                grid.push([kp, ki * kp / tc, kd * kp * tc]);
            }
        }
    }
    let costs: Vec<f64> = grid.par_iter().map(|g| cost(*g)).collect();
    let best =
        grid.iter().zip(&costs).min_by(|a, b| a.1.total_cmp(b.1)).map_or([unit, 0.0, 0.0], |(g, _)| *g);
    let scale = [best[0].max(1e-12), best[0].max(1e-12) / tc * 0.03, best[0].max(1e-12) * tc * 0.01];
    let tuned = crate::baselines::tuning::compass(best, scale, true, &cost);
    TunedPid { gains: tuned.gains, jtrk: tuned.jtrk, evaluations: tuned.evaluations + grid.len() }
}

/// The tuned PID of each plant file, computed once per process (keyed by the file's text).
pub fn tuned_pid(run: &PlantRun) -> TunedPid {
    static CACHE: Mutex<Vec<(String, TunedPid)>> = Mutex::new(Vec::new());
    let key = format!("{:?}{:?}", run.spec, run.setup);
    if let Some((_, t)) = CACHE.lock().ok().and_then(|c| c.iter().find(|(k, _)| *k == key).cloned()) {
        return t;
    }
    let tuned = tune_pid(run);
    if let Ok(mut c) = CACHE.lock() {
        c.push((key, tuned.clone()));
    }
    tuned
}

/// Runs one mode (`qlqt`, `lqt` or `pid`) and summarises it; for `qlqt`, with the learner's
/// report (its gain against the LQT's, convergence, and its final policy frozen and rerun).
pub fn run_mode(run: &PlantRun, mode: ModeName, seed: u64) -> Result<(PlantTrace, PlantSummary)> {
    match mode {
        ModeName::Qlqt => {
            let (mut controller, aug) = learner_of(run, seed)?;
            let trace = simulate(run, controller.as_mut(), true);
            let mut summary = summarize(run, mode, seed, &trace);
            let (mut lqt, k) = lqt_policy(run)?;
            let lqt_cost = jtrk(run, &simulate(run, &mut lqt, false));
            let final_gain = trace.gains.last().cloned().unwrap_or_default();
            let mut frozen = LinearPolicy::new(final_gain.clone(), aug, run.spec.command_limits);
            let frozen_cost = jtrk(run, &simulate(run, &mut frozen, false));
            let count =
                |flag: adaptrack::Status| trace.status.iter().filter(|s| *s & flag.bits() != 0).count();
            summary.qlqt = Some(QlqtSummary {
                gain_error_rel: Some(relative_error(&final_gain, &k)),
                converged_s: converged_time(&trace.t, &trace.gains, &k, 0.05, 0.0),
                policy_gain: final_gain,
                lqt_gain: Some(k),
                frozen_jtrk_ratio: Some(frozen_cost / lqt_cost),
                reconverged_s: None,
                adopted: count(adaptrack::Status::GAIN_ADOPTED),
                reverted: count(adaptrack::Status::GAIN_REVERTED),
            });
            Ok((trace, summary))
        }
        ModeName::Lqt => {
            let (mut lqt, _) = lqt_policy(run)?;
            let trace = simulate(run, &mut lqt, false);
            let summary = summarize(run, mode, seed, &trace);
            Ok((trace, summary))
        }
        ModeName::Pid => {
            let tuned = tuned_pid(run);
            let trace = simulate(run, &mut PlantPid::new(tuned.gains, &run.spec), false);
            let summary = summarize(run, mode, seed, &trace);
            Ok((trace, summary))
        }
        other => bail!(
            "--mode {} is the paper's wing controller; with --plant use qlqt, lqt or pid",
            other.label()
        ),
    }
}

/// One row of `compare --plant`.
#[derive(Clone, Debug, Serialize)]
pub struct PlantComparisonRow {
    /// The controller.
    pub mode: String,
    /// jtrk.
    pub jtrk: f64,
    /// jtrk over the LQT's.
    pub jtrk_ratio: f64,
    /// RMS error.
    pub rms_error: f64,
    /// RMS error over the second half.
    pub rms_error_second_half: f64,
    /// Largest steady-state error magnitude (steps).
    pub max_steady_state_error: Option<f64>,
    /// The learner's final policy frozen, over the LQT's jtrk (qlqt only).
    pub frozen_jtrk_ratio: Option<f64>,
    /// When the learner's gain settled within 5 % of the LQT's (qlqt only).
    pub converged_s: Option<f64>,
    /// Bounded.
    pub bounded: bool,
}

/// `compare --plant`: the learner, the LQT and the tuned PID on one plant file.
pub fn compare(run: &PlantRun, seed: u64) -> Result<Vec<PlantComparisonRow>> {
    let modes = [ModeName::Qlqt, ModeName::Lqt, ModeName::Pid];
    let summaries: Vec<PlantSummary> =
        modes.par_iter().map(|m| run_mode(run, *m, seed).map(|r| r.1)).collect::<Result<_>>()?;
    let lqt = summaries.iter().find(|s| s.mode == "lqt").map_or(f64::NAN, |s| s.jtrk);
    Ok(summaries
        .iter()
        .map(|s| PlantComparisonRow {
            mode: s.mode.clone(),
            jtrk: s.jtrk,
            jtrk_ratio: s.jtrk / lqt,
            rms_error: s.rms_error,
            rms_error_second_half: s.rms_error_second_half,
            max_steady_state_error: s.max_steady_state_error,
            frozen_jtrk_ratio: s.qlqt.as_ref().and_then(|q| q.frozen_jtrk_ratio),
            converged_s: s.qlqt.as_ref().and_then(|q| q.converged_s),
            bounded: s.bounded,
        })
        .collect())
}

/// One mode's row of `sweep --plant`.
#[derive(Clone, Debug, Serialize)]
pub struct PlantSweepRow {
    /// The controller.
    pub mode: String,
    /// Seeds run.
    pub seeds: usize,
    /// Share of bounded runs.
    pub fraction_bounded: f64,
    /// jtrk over the seeds.
    pub jtrk: crate::experiments::Spread,
    /// The frozen final policy over the LQT (qlqt only).
    pub frozen_jtrk_ratio: Option<crate::experiments::Spread>,
    /// Largest steady-state error magnitude over the seeds (steps).
    pub max_steady_state_error: Option<f64>,
}

/// `sweep --plant`: seeds 0..n of each mode (the seed drives the learner's probing).
pub fn sweep(run: &PlantRun, modes: &[ModeName], seeds: usize) -> Result<Vec<PlantSweepRow>> {
    modes
        .iter()
        .map(|mode| {
            let runs: Vec<PlantSummary> = (0..seeds as u64)
                .into_par_iter()
                .map(|seed| run_mode(run, *mode, seed).map(|r| r.1))
                .collect::<Result<_>>()?;
            let ratios: Vec<f64> =
                runs.iter().filter_map(|s| s.qlqt.as_ref().and_then(|q| q.frozen_jtrk_ratio)).collect();
            Ok(PlantSweepRow {
                mode: mode.label().into(),
                seeds,
                fraction_bounded: runs.iter().filter(|s| s.bounded).count() as f64 / seeds.max(1) as f64,
                jtrk: crate::experiments::Spread::of(&runs.iter().map(|s| s.jtrk).collect::<Vec<_>>()),
                frozen_jtrk_ratio: (!ratios.is_empty()).then(|| crate::experiments::Spread::of(&ratios)),
                max_steady_state_error: runs.iter().filter_map(|s| s.max_steady_state_error).reduce(f64::max),
            })
        })
        .collect()
}
