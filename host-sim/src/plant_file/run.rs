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
use super::model::{SampledPlant, Sensor};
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

    /// The run with white measurement noise of standard deviation `fraction` times each state's
    /// scale (the learner setup's `state_scales`), replacing the file's `noise` (the
    /// `--noise F` option).
    pub fn with_noise_fraction(mut self, fraction: f64) -> Self {
        self.spec.noise = Some(self.setup.state_scales.iter().map(|s| fraction * s).collect());
        self
    }

    /// The run with each state's measurement quantised to `fraction` times its scale (the
    /// suite's `--quantisation Q`), replacing the file's `quantisation`.
    pub fn with_quantisation_fraction(mut self, fraction: f64) -> Self {
        self.spec.quantisation = Some(self.setup.state_scales.iter().map(|s| fraction * s).collect());
        self
    }
}

/// A command at or beyond a limit, within a millionth of the limits' span (an f32 learner's
/// limit rounds to f32).
pub fn at_limit(u: f64, limits: Option<(f64, f64)>) -> bool {
    match limits {
        Some((lo, hi)) => {
            let tol = 1e-6 * (hi - lo);
            u <= lo + tol || u >= hi - tol
        }
        None => false,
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
    /// What the controller measured, one row per sample (only when the plant file has
    /// measurement noise or quantisation; `states` are the true states).
    pub measured: Vec<Vec<f64>>,
    /// The command sat at (or beyond: clipped) a command limit on the sample.
    pub at_limit: Vec<bool>,
}

/// Runs `controller` on the plant of `run` (recording the gains with `record_gains`).
///
/// Each sample k (t = k ts): the plant's drift moves to t; the controller gets the measurement
/// of the true state ([`Sensor`]: noise, then quantisation) and the reference; its command,
/// clipped to `command_limits`, enters the plant `round(delay / ts)` samples later (zero
/// before), plus the `[disturbance]` from its time on. The trace's output, error and states
/// are the true ones.
pub fn simulate(run: &PlantRun, controller: &mut dyn PlantController, record_gains: bool) -> PlantTrace {
    let spec = &run.spec;
    let mut plant = SampledPlant::of_run(spec);
    let mut sensor = Sensor::of(spec);
    let record_measured = spec.corrupts_measurement();
    let mut pipeline: std::collections::VecDeque<f64> =
        std::iter::repeat_n(0.0, spec.delay_samples()).collect();
    let ticks = spec.ticks();
    let mut trace = PlantTrace::default();
    let bound_u = BOUND_FACTOR * run.setup.command_scale;
    for k in 0..ticks {
        let t = k as f64 * spec.ts;
        plant.at_time(t);
        let r = spec.reference.at(t);
        let x = plant.state().to_vec();
        let measured = sensor.measure(&x);
        let (u, status) = controller.tick(&measured, r);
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
        trace.at_limit.push(at_limit(u, spec.command_limits));
        if record_gains {
            trace.gains.push(controller.gain());
        }
        trace.states.push(x);
        if record_measured {
            trace.measured.push(measured);
        }
        if !within {
            trace.first_unbounded_s = Some(t);
            break;
        }
        let clipped = match spec.command_limits {
            Some((lo, hi)) => u.clamp(lo, hi),
            None => u,
        };
        pipeline.push_back(clipped);
        let delivered = pipeline.pop_front().unwrap_or(clipped);
        let disturbance = spec.disturbance.filter(|d| t >= d.time - 1e-9 * spec.ts).map_or(0.0, |d| d.value);
        plant.step(delivered + disturbance);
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

/// `jtrk` over the samples from `from` seconds on (+inf for an unbounded run).
pub fn jtrk_from(run: &PlantRun, trace: &PlantTrace, from: f64) -> f64 {
    if trace.first_unbounded_s.is_some() || trace.t.is_empty() {
        return f64::INFINITY;
    }
    let (s, m) = (run.spec.tracking_weight, run.setup.command_weight);
    let costs: Vec<f64> = (0..trace.t.len())
        .filter(|k| trace.t[*k] >= from - 1e-9 * run.spec.ts)
        .map(|k| 0.5 * (s * trace.error[k].powi(2) + m * trace.command[k].powi(2)))
        .collect();
    if costs.is_empty() { f64::NAN } else { costs.iter().sum::<f64>() / costs.len() as f64 }
}

/// The share of the run's samples beyond which sitting at the limits can make a run
/// `held_at_limit`.
pub const HELD_LIMIT_SHARE: f64 = 0.2;

/// Share of the recorded samples whose command was at a limit (clipped).
pub fn limit_share(trace: &PlantTrace) -> f64 {
    if trace.at_limit.is_empty() {
        return 0.0;
    }
    trace.at_limit.iter().filter(|l| **l).count() as f64 / trace.at_limit.len() as f64
}

/// The verdict on a run held at its limits: `limit_share > HELD_LIMIT_SHARE` (more than 20 % of
/// the recorded samples' commands at a command limit) **and** the tracking error (true state),
/// relative to the reference, larger over the last third of the recorded samples than over their
/// first third: `rms(e_last) rms(r_first) > rms(e_first) rms(r_last)` (the error's magnitude
/// grows while the command sits at its limits; relative to the reference so that larger steps
/// later in the run do not count as growth). Such a run is not a success even when bounded.
pub fn held_at_limit(trace: &PlantTrace) -> bool {
    let len = trace.error.len().min(trace.reference.len());
    if len < 3 || limit_share(trace) <= HELD_LIMIT_SHARE {
        return false;
    }
    let third = len / 3;
    let (first, last) = (0..third, len - third..len);
    let e = |r: std::ops::Range<usize>| rms(trace.error[r].iter().copied());
    let r = |r: std::ops::Range<usize>| rms(trace.reference[r].iter().copied());
    e(last.clone()) * r(first.clone()) > e(first) * r(last)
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
    /// Samples on which the command was saturated or rate limited (the controller's status).
    pub limited_ticks: usize,
    /// Share of the samples whose command was at a command limit (clipped).
    pub limit_share: f64,
    /// Held at the limits: `limit_share` above 0.2 while the error, relative to the reference,
    /// grows (see [`held_at_limit`]): not a success even when bounded.
    pub held_at_limit: bool,
    /// Samples with an input or command fault.
    pub fault_ticks: usize,
    /// The controller's final gain.
    pub tracker_gains: Vec<f64>,
    /// The learner's settings (qlqt only).
    pub learner: Option<LearnerSetup>,
    /// The learner's report (qlqt only).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub qlqt: Option<QlqtSummary>,
    /// The audit of the learner's adopted gains (qlqt only; see [`audit_adoptions`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adoption_audit: Option<AdoptionAudit>,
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
        limit_share: limit_share(trace),
        held_at_limit: held_at_limit(trace),
        fault_ticks: count(adaptrack::Status::FAULTS),
        tracker_gains: trace.gains.last().cloned().unwrap_or_default(),
        learner: (mode == ModeName::Qlqt).then(|| run.setup.clone()),
        qlqt: None,
        adoption_audit: None,
    }
}

/// An adopted gain costing more than this times the gain it replaced counts as costly.
pub const COSTLY_ADOPTION: f64 = 1.5;

/// One adoption of the learner's run, its gain frozen and re-run from t = 0.
#[derive(Clone, Debug, Serialize)]
pub struct AuditedAdoption {
    /// The sample after which the gain changed, s.
    pub t: f64,
    /// The supervisor reverted to this gain (the status's GAIN_REVERTED on that sample).
    pub reverted: bool,
    /// The new gain over `[x; w; xi]`.
    pub gain: Vec<f64>,
    /// The new gain, frozen, stays bounded.
    pub bounded: bool,
    /// Its jtrk frozen (+inf, null in JSON, if unbounded).
    pub jtrk: f64,
    /// The replaced gain's jtrk frozen the same way.
    pub replaced_jtrk: f64,
    /// `jtrk / replaced_jtrk` (0 when only the replaced gain is unbounded, NaN, null in JSON,
    /// when both are).
    pub cost_ratio: f64,
}

/// The adoption audit of a learner run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AdoptionAudit {
    /// Gain changes in the run (adoptions, including the supervisor's reverts).
    pub adoptions: usize,
    /// Adopted gains that, frozen, leave the bounds.
    pub unbounded: usize,
    /// Adopted gains that, frozen, cost more than [`COSTLY_ADOPTION`] times the gain they
    /// replaced (both bounded, or the new one unbounded and the replaced bounded).
    pub costly: usize,
    /// Each adoption.
    pub entries: Vec<AuditedAdoption>,
}

/// The adoption audit: every sample on which the learner's recorded gain (`trace.gains`, one
/// per sample: run with `record_gains`) differs from the sample before (the first sample from
/// the setup's initial gain) is an adoption. Each adopted gain and the gain it replaced run
/// frozen ([`LinearPolicy`] over `aug`) from t = 0 on the plant without measurement noise and
/// quantisation (its disturbance, drift and delay stay), and are compared by jtrk. Each
/// distinct gain is simulated once.
pub fn audit_adoptions(run: &PlantRun, aug: Augmented, trace: &PlantTrace) -> AdoptionAudit {
    let clean = PlantRun { spec: run.spec.without_sensor_errors(), ..run.clone() };
    let mut changes: Vec<(usize, Vec<f64>, Vec<f64>)> = Vec::new();
    let mut previous = run.setup.initial_gain.clone();
    for (k, g) in trace.gains.iter().enumerate() {
        if *g != previous {
            changes.push((k, previous.clone(), g.clone()));
            previous = g.clone();
        }
    }
    let key = |g: &[f64]| g.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    let mut distinct: Vec<Vec<f64>> = Vec::new();
    for (_, old, new) in &changes {
        for g in [old, new] {
            if !distinct.iter().any(|d| key(d) == key(g)) {
                distinct.push(g.clone());
            }
        }
    }
    let costs: Vec<(Vec<u64>, f64)> = distinct
        .par_iter()
        .map(|g| {
            let mut policy = LinearPolicy::new(g.clone(), aug, clean.spec.command_limits);
            (key(g), jtrk(&clean, &simulate(&clean, &mut policy, false)))
        })
        .collect();
    let cost = |g: &[f64]| costs.iter().find(|(k, _)| *k == key(g)).map_or(f64::NAN, |c| c.1);
    let entries: Vec<AuditedAdoption> = changes
        .into_iter()
        .map(|(k, old, new)| {
            let (j, j_old) = (cost(&new), cost(&old));
            let cost_ratio = match (j.is_finite(), j_old.is_finite()) {
                (true, true) => j / j_old,
                (true, false) => 0.0,
                (false, true) => f64::INFINITY,
                (false, false) => f64::NAN,
            };
            AuditedAdoption {
                t: trace.t[k],
                reverted: trace.status[k] & adaptrack::Status::GAIN_REVERTED.bits() != 0,
                gain: new,
                bounded: j.is_finite(),
                jtrk: j,
                replaced_jtrk: j_old,
                cost_ratio,
            }
        })
        .collect();
    AdoptionAudit {
        adoptions: entries.len(),
        unbounded: entries.iter().filter(|e| !e.bounded).count(),
        costly: entries.iter().filter(|e| e.cost_ratio > COSTLY_ADOPTION).count(),
        entries,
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
            summary.adoption_audit = Some(audit_adoptions(run, aug, &trace));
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
    /// Share of the samples whose command was at a limit.
    pub limit_share: f64,
    /// Held at the limits while the error grows ([`held_at_limit`]).
    pub held_at_limit: bool,
    /// The learner's adoption audit: adoptions, unbounded ones, costly ones (qlqt only).
    pub adoptions: Option<[usize; 3]>,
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
            limit_share: s.limit_share,
            held_at_limit: s.held_at_limit,
            adoptions: s.adoption_audit.as_ref().map(|a| [a.adoptions, a.unbounded, a.costly]),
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
    /// Runs held at the limits while the error grows ([`held_at_limit`]).
    pub held_at_limit: usize,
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
                held_at_limit: runs.iter().filter(|s| s.held_at_limit).count(),
                jtrk: crate::experiments::Spread::of(&runs.iter().map(|s| s.jtrk).collect::<Vec<_>>()),
                frozen_jtrk_ratio: (!ratios.is_empty()).then(|| crate::experiments::Spread::of(&ratios)),
                max_steady_state_error: runs.iter().filter_map(|s| s.max_steady_state_error).reduce(f64::max),
            })
        })
        .collect()
}
