//! The metrics of docs/DESIGN.md, computed from a [`Trace`].
//!
//! - RMS tracking error in degrees over all samples k = 0..=N, and over the last 5 s
//!   (t >= duration - 5 s, i.e. t >= 5 s for the 10 s scenarios).
//! - The average accumulated squared error `(1/(k+1)) sum_{j<=k} e_j^2` (the paper's figure).
//! - NACI = `(1/(N+1)) sum_k [X_k; U_T]^T diag(V1, V2) [X_k; U_T]` with the paper's V1, V2 (the
//!   average over the samples run; the paper's N = 10,000 counts the same samples less one).
//! - Tracker cost `jtrk = (1/(N+1)) sum_k 1/2 (3 S e_deg^2 + M U_T^2)`, S = M = 1e-4 (the paper's
//!   weights; `3 S e^2` is `E^T S E` for an error that varies little over three samples).
//! - Tracker-gain settling time: the first t after which the gains stay within 5% (Euclidean) of
//!   their final value; null if they leave that band during the final 5% of the run (not
//!   demonstrably settled).
//! - Bounded: every state and command finite, and `max |X_i| <= 1e3`, `max |U_T| <= 1e3` over the
//!   run (a diverging loop passes these within a second; stable runs stay below 100).
//! - Open-loop and closed-loop continuous-time poles (see [`crate::poles`]).

use nalgebra::Complex;
use serde::Serialize;

use crate::faults::{FaultKind, SATURATION_LIMIT};
use crate::plant::{Drift, Input, State};
use crate::poles::{as_pairs, closed_loop_poles};
use crate::policy::Output;
use crate::run::RunSpec;
use crate::scenario::{ModeName, Precision, PresetName, ScenarioName};
use crate::trace::Trace;

/// The NACI state weights V1 (diagonal) and command weight V2 printed in the paper.
pub const NACI_V1: [f64; 5] = [0.0006, 0.0174, 0.0208, 1.5625, 0.0483];
/// NACI command weight.
pub const NACI_V2: f64 = 0.2268;
/// Tracker cost weights S (per squared degree) and M.
pub const JTRK_S: f64 = 1e-4;
/// Tracker cost command weight.
pub const JTRK_M: f64 = 1e-4;
/// Bound on states and command for a run to count as bounded.
pub const BOUND: f64 = 1e3;

/// The summary of one run (`summary.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// The controller.
    pub mode: String,
    /// The scenario.
    pub scenario: String,
    /// The learning preset.
    pub preset: String,
    /// The controller's precision.
    pub precision: String,
    /// The seed.
    pub seed: u64,
    /// Sample time, s.
    pub ts: f64,
    /// Samples run.
    pub ticks: usize,
    /// RMS tracking error over the run, degrees.
    pub rms_error_deg: f64,
    /// RMS tracking error over the last 5 s, degrees.
    pub rms_error_last5s_deg: f64,
    /// Largest absolute tracking error, degrees.
    pub max_abs_error_deg: f64,
    /// Normalised accumulated cost index.
    pub naci: f64,
    /// Tracker cost.
    pub jtrk: f64,
    /// Final tracker gain.
    pub tracker_gains: Vec<f64>,
    /// Final optimizer gain.
    pub optimizer_gains: Vec<f64>,
    /// Tracker-gain settling time, s (null if not settled).
    pub tracker_settle_s: Option<f64>,
    /// States and command stayed finite and bounded.
    pub bounded: bool,
    /// Time of the first sample outside the bounds (null if bounded).
    pub first_unbounded_s: Option<f64>,
    /// Continuous-time open-loop poles of the nominal model, [re, im].
    pub open_loop_poles: Vec<[f64; 2]>,
    /// Continuous-time poles of A + B K with the final optimizer gain, [re, im].
    pub closed_loop_poles: Vec<[f64; 2]>,
    /// Samples with an input or command fault.
    pub fault_ticks: usize,
    /// Samples on which a learned update was refused.
    pub rejected_update_ticks: usize,
    /// Samples on which a control-entry guard fired.
    pub guard_ticks: usize,
    /// Samples on which the command was saturated or rate limited.
    pub limited_ticks: usize,
    /// What an injected fault did (null without one).
    pub fault: Option<FaultSummary>,
    /// The Q-learning LQT modes' learning report (absent for the other modes).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub qlqt: Option<QlqtSummary>,
}

/// What summary.json adds for a learner run.
#[derive(Clone, Debug, Serialize, Default)]
pub struct QlqtSummary {
    /// The learned policy gain `[K_x (5); K_w (2)]` at the end (physical units).
    pub policy_gain: Vec<f64>,
    /// The model-based discounted LQT gain over the same augmented state (null when the
    /// reference is not one sinusoid); after a `--change`, the changed plant's.
    pub lqt_gain: Option<Vec<f64>>,
    /// `|K - K_lqt| / |K_lqt|` at the end.
    pub gain_error_rel: Option<f64>,
    /// First time from which the gain error stays <= 0.05, s.
    pub converged_s: Option<f64>,
    /// The final policy frozen and rerun from t = 0: its jtrk over the LQT baseline's.
    pub frozen_jtrk_ratio: Option<f64>,
    /// With a change: time after it until the gain stays within 5 % of the new LQT gain, s.
    pub reconverged_s: Option<f64>,
    /// Windows whose gain was adopted, and gains reverted by the supervisor.
    pub adopted: usize,
    /// Gains reverted by the supervisor.
    pub reverted: usize,
}

/// The effect of an injected fault.
#[derive(Clone, Debug, Serialize)]
pub struct FaultSummary {
    /// The fault.
    pub kind: String,
    /// Samples whose measurement was corrupted (for `saturation`: samples the controller found
    /// saturated).
    pub injected_ticks: usize,
    /// Samples the controller flagged as faulty (input or command fault).
    pub ticks_in_fault: usize,
    /// Time from the end of the last corrupted (or saturated) sample until the tracking error
    /// stays within [`RECOVERED_DEG`] for the rest of the run, s (null if it never does).
    pub recovery_s: Option<f64>,
    /// RMS tracking error over the corrupted samples and 0.5 s after each window, degrees.
    pub rms_during_deg: f64,
    /// RMS tracking error over the samples after the last window (+0.5 s), degrees.
    pub rms_after_deg: f64,
}

/// The error band that counts as recovered after a fault, degrees.
pub const RECOVERED_DEG: f64 = 1.0;

/// What a fault summary needs, accumulated sample by sample.
#[derive(Clone, Debug)]
struct FaultMetrics {
    kind: FaultKind,
    /// Samples of the settling window after each affected one (0.5 s).
    settle: usize,
    affected: usize,
    last_affected: Option<usize>,
    last_outside: Option<usize>,
    during: (f64, usize),
    /// The samples after the last affected one and its settling window.
    after_from: usize,
    after: (f64, usize),
}

impl FaultMetrics {
    fn new(kind: FaultKind, ts: f64) -> Self {
        Self {
            kind,
            settle: (0.5 / ts).round() as usize,
            affected: 0,
            last_affected: None,
            last_outside: None,
            during: (0.0, 0),
            after_from: 0,
            after: (0.0, 0),
        }
    }

    /// Sample k. For `saturation` a sample is affected if the controller found it saturated or its
    /// command is beyond the limit; for the other faults if its measurement was corrupted.
    fn push(&mut self, k: usize, error_deg: f64, out: &Output, injected: bool) {
        let affected = if self.kind == FaultKind::Saturation {
            out.status & adaptrack::Status::SATURATED.bits() != 0 || out.command.abs() > SATURATION_LIMIT
        } else {
            injected
        };
        if affected {
            self.affected += 1;
            self.last_affected = Some(k);
            // The samples so far are all before the new window's end: none counts as after.
            self.after_from = k + 1 + self.settle;
            self.after = (0.0, 0);
        }
        if self.last_affected.is_some_and(|j| k <= j + self.settle) {
            self.during = (self.during.0 + error_deg * error_deg, self.during.1 + 1);
        }
        if k >= self.after_from {
            self.after = (self.after.0 + error_deg * error_deg, self.after.1 + 1);
        }
        if error_deg.is_nan() || error_deg.abs() > RECOVERED_DEG {
            self.last_outside = Some(k);
        }
    }

    fn summary(&self, ticks: usize, ticks_in_fault: usize, ts: f64) -> FaultSummary {
        let recovery_s = match self.last_affected {
            None => Some(0.0),
            Some(k) => match self.last_outside {
                None => Some(0.0),
                Some(o) if o + 1 >= ticks => None,
                Some(o) => Some(((o + 1).saturating_sub(k + 1)) as f64 * ts),
            },
        };
        FaultSummary {
            kind: self.kind.label().into(),
            injected_ticks: self.affected,
            ticks_in_fault,
            recovery_s,
            rms_during_deg: root_mean(self.during),
            rms_after_deg: root_mean(self.after),
        }
    }
}

/// The root of a sum of squares over its count (0 for none).
fn root_mean((sum, n): (f64, usize)) -> f64 {
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// RMS of a slice (0 for an empty one).
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    root_mean(values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1)))
}

/// The average accumulated squared error curve.
pub fn accumulated_squared_error(error_deg: &[f64]) -> Vec<f64> {
    let mut sum = 0.0;
    error_deg
        .iter()
        .enumerate()
        .map(|(k, e)| {
            sum += e * e;
            sum / (k + 1) as f64
        })
        .collect()
}

/// One sample's term of the NACI.
fn naci_term(x: &State, command: f64) -> f64 {
    x.iter().zip(NACI_V1).map(|(xi, v)| v * xi * xi).sum::<f64>() + NACI_V2 * command * command
}

/// One sample's term of the tracker cost.
fn jtrk_term(error_deg: f64, command: f64) -> f64 {
    0.5 * (3.0 * JTRK_S * error_deg * error_deg + JTRK_M * command * command)
}

/// The NACI of a trace.
pub fn naci(trace: &Trace) -> f64 {
    let total: f64 = trace.x.iter().zip(&trace.out).map(|(x, o)| naci_term(x, o.command)).sum();
    total / trace.x.len().max(1) as f64
}

/// The tracker cost of a trace.
pub fn jtrk(trace: &Trace) -> f64 {
    let total: f64 = trace.error_deg.iter().zip(&trace.out).map(|(e, o)| jtrk_term(*e, o.command)).sum();
    total / trace.error_deg.len().max(1) as f64
}

/// The settling time of a gain history (5% band around the final value).
pub fn settle_time(t: &[f64], gains: &[Vec<f64>]) -> Option<f64> {
    settle_of(t, gains.len(), |k| &gains[k])
}

/// [`settle_time`] of the `n` gains `gain(0), ..., gain(n - 1)`.
fn settle_of<'a>(t: &[f64], n: usize, gain: impl Fn(usize) -> &'a [f64]) -> Option<f64> {
    let last = gain(n.checked_sub(1)?);
    let norm = last.iter().map(|g| g * g).sum::<f64>().sqrt();
    let band = 0.05 * norm;
    let outside = |g: &[f64]| g.iter().zip(last).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() > band;
    let last_outside = (0..n).rev().find(|k| outside(gain(*k)));
    match last_outside {
        None => t.first().copied(),
        Some(k) if k + 1 >= n || (k as f64) >= 0.95 * n as f64 => None,
        Some(k) => t.get(k + 1).copied(),
    }
}

/// The time of the first sample whose state or command is non-finite or beyond [`BOUND`].
pub fn first_unbounded(trace: &Trace) -> Option<f64> {
    let k = trace.x.iter().zip(&trace.out).position(|(x, o)| !within_bounds(x, o.command))?;
    trace.t.get(k).copied()
}

/// True if a sample's state and command are finite and within [`BOUND`].
fn within_bounds(x: &State, command: f64) -> bool {
    let inside = |v: f64| v.is_finite() && v.abs() <= BOUND;
    x.iter().all(|v| inside(*v)) && inside(command)
}

/// True if the trace stayed finite and within [`BOUND`].
pub fn bounded(trace: &Trace) -> bool {
    first_unbounded(trace).is_none()
}

/// Builds the summary of a run.
pub fn summarize(
    trace: &Trace,
    mode: ModeName,
    scenario: ScenarioName,
    preset: PresetName,
    precision: Precision,
    seed: u64,
) -> Summary {
    let last_t = trace.t.last().copied().unwrap_or(0.0);
    let mut metrics =
        RunMetrics::new(trace.ts, last_t, trace.fault, trace.nominal_open_loop.clone(), trace.nominal_model);
    for k in 0..trace.t.len() {
        metrics.push(&Row {
            t: trace.t[k],
            x: &trace.x[k],
            error_deg: trace.error_deg[k],
            out: &trace.out[k],
            injected: trace.injected[k],
            tracker_gain: &trace.tracker_gain[k],
            optimizer_gain: trace.optimizer_gain[k],
        });
    }
    metrics.summary(&RunSpec { preset, precision, seed, ..RunSpec::new(mode, scenario) })
}

/// What [`RunMetrics`] reads of one sample.
#[derive(Clone, Copy, Debug)]
pub struct Row<'a> {
    /// Time, seconds.
    pub t: f64,
    /// Plant state before the command.
    pub x: &'a State,
    /// Roll tracking error, degrees.
    pub error_deg: f64,
    /// What the controller did.
    pub out: &'a Output,
    /// A fault was injected into this sample's measurement.
    pub injected: bool,
    /// Tracker gain after the tick (the same length every sample).
    pub tracker_gain: &'a [f64],
    /// Optimizer gain after the tick.
    pub optimizer_gain: [f64; 5],
}

/// The metrics of one run, accumulated sample by sample: the [`Summary`] that [`summarize`] makes
/// of a whole [`Trace`], from the same sums in the same order (so the same bits), without keeping
/// the trace. It keeps only the times and tracker gains (for the settling time). Sweeps and
/// comparisons run with it ([`crate::registry::summarize_run`]).
#[derive(Clone, Debug)]
pub struct RunMetrics {
    ts: f64,
    /// The first time counted in the last 5 s.
    last5s_from: f64,
    nominal_open_loop: Vec<Complex<f64>>,
    nominal_model: (Drift, Input),
    t: Vec<f64>,
    /// The tracker gains, one after the other.
    tracker_gains: Vec<f64>,
    gain_len: usize,
    last_optimizer_gain: [f64; 5],
    error: (f64, usize),
    error_last5s: (f64, usize),
    max_abs_error_deg: f64,
    naci: f64,
    jtrk: f64,
    first_unbounded_s: Option<f64>,
    fault_ticks: usize,
    rejected_update_ticks: usize,
    guard_ticks: usize,
    limited_ticks: usize,
    fault: Option<FaultMetrics>,
}

impl RunMetrics {
    /// Metrics for a run at `ts` whose last sample is at `last_t` seconds, with an injected
    /// `fault` or none, and the nominal model's open-loop poles and discrete matrices (for the
    /// closed-loop poles of the final gain).
    pub fn new(
        ts: f64,
        last_t: f64,
        fault: Option<FaultKind>,
        nominal_open_loop: Vec<Complex<f64>>,
        nominal_model: (Drift, Input),
    ) -> Self {
        Self {
            ts,
            last5s_from: (last_t - 5.0).max(0.0) - 1e-9,
            nominal_open_loop,
            nominal_model,
            t: Vec::new(),
            tracker_gains: Vec::new(),
            gain_len: 0,
            last_optimizer_gain: [0.0; 5],
            error: (0.0, 0),
            error_last5s: (0.0, 0),
            max_abs_error_deg: 0.0,
            naci: 0.0,
            jtrk: 0.0,
            first_unbounded_s: None,
            fault_ticks: 0,
            rejected_update_ticks: 0,
            guard_ticks: 0,
            limited_ticks: 0,
            fault: fault.map(|kind| FaultMetrics::new(kind, ts)),
        }
    }

    /// Room for `samples` samples (the tracker gains get theirs at the first sample).
    pub fn reserve(&mut self, samples: usize) {
        self.t.reserve(samples);
    }

    /// Adds the next sample.
    ///
    /// # Panics
    /// If its tracker gain is not as long as the first sample's.
    pub fn push(&mut self, row: &Row<'_>) {
        let k = self.t.len();
        if k == 0 {
            self.gain_len = row.tracker_gain.len();
            self.tracker_gains.reserve(self.t.capacity().max(1) * self.gain_len);
        }
        assert_eq!(row.tracker_gain.len(), self.gain_len, "the tracker gain changed length at sample {k}");
        self.t.push(row.t);
        self.tracker_gains.extend_from_slice(row.tracker_gain);
        self.last_optimizer_gain = row.optimizer_gain;
        let (e, o) = (row.error_deg, row.out);
        self.error = (self.error.0 + e * e, self.error.1 + 1);
        if row.t >= self.last5s_from {
            self.error_last5s = (self.error_last5s.0 + e * e, self.error_last5s.1 + 1);
        }
        self.max_abs_error_deg = self.max_abs_error_deg.max(e.abs());
        self.naci += naci_term(row.x, o.command);
        self.jtrk += jtrk_term(e, o.command);
        if self.first_unbounded_s.is_none() && !within_bounds(row.x, o.command) {
            self.first_unbounded_s = Some(row.t);
        }
        let any = |flags: adaptrack::Status| usize::from(o.status & flags.bits() != 0);
        self.fault_ticks += any(adaptrack::Status::FAULTS);
        self.rejected_update_ticks += any(adaptrack::Status::REJECTIONS);
        self.guard_ticks += any(adaptrack::Status::TRACKER_GUARD | adaptrack::Status::OPTIMIZER_GUARD);
        self.limited_ticks += any(adaptrack::Status::SATURATED | adaptrack::Status::RATE_LIMITED);
        if let Some(fault) = self.fault.as_mut() {
            fault.push(k, e, o, row.injected);
        }
    }

    /// The summary of the samples added, labelled with the spec's mode, scenario, preset,
    /// precision and seed.
    pub fn summary(&self, spec: &RunSpec) -> Summary {
        let ticks = self.t.len();
        let gain = |k: usize| &self.tracker_gains[k * self.gain_len..(k + 1) * self.gain_len];
        let optimizer_gains = self.last_optimizer_gain;
        let (a, b) = &self.nominal_model;
        Summary {
            mode: spec.mode.label().into(),
            scenario: spec.scenario.label().into(),
            preset: spec.preset.label().into(),
            precision: spec.precision.label().into(),
            seed: spec.seed,
            ts: self.ts,
            ticks,
            rms_error_deg: root_mean(self.error),
            rms_error_last5s_deg: root_mean(self.error_last5s),
            max_abs_error_deg: self.max_abs_error_deg,
            naci: self.naci / ticks.max(1) as f64,
            jtrk: self.jtrk / ticks.max(1) as f64,
            tracker_gains: ticks.checked_sub(1).map(|k| gain(k).to_vec()).unwrap_or_default(),
            optimizer_gains: optimizer_gains.to_vec(),
            tracker_settle_s: settle_of(&self.t, ticks, gain),
            bounded: self.first_unbounded_s.is_none(),
            first_unbounded_s: self.first_unbounded_s,
            open_loop_poles: as_pairs(&self.nominal_open_loop),
            closed_loop_poles: as_pairs(&closed_loop_poles(a, b, &optimizer_gains, self.ts)),
            fault_ticks: self.fault_ticks,
            rejected_update_ticks: self.rejected_update_ticks,
            guard_ticks: self.guard_ticks,
            limited_ticks: self.limited_ticks,
            fault: self.fault.as_ref().map(|f| f.summary(ticks, self.fault_ticks, self.ts)),
            qlqt: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_and_accumulated() {
        assert!((rms([3.0, 4.0].into_iter()) - 12.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(accumulated_squared_error(&[1.0, 3.0]), vec![1.0, 5.0]);
    }

    #[test]
    fn settle_time_cases() {
        let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
        // Moves until sample 20, then constant.
        let gains: Vec<Vec<f64>> = (0..100).map(|k| vec![if k < 20 { k as f64 } else { 20.0 }]).collect();
        assert_eq!(settle_time(&t, &gains), Some(t[19]));
        // Never moves.
        let flat = vec![vec![1.0]; 100];
        assert_eq!(settle_time(&t, &flat), Some(0.0));
        // Still moving in the final 5% of the run.
        let late: Vec<Vec<f64>> = (0..100).map(|k| vec![if k < 97 { 1.0 } else { 2.0 }]).collect();
        assert_eq!(settle_time(&t, &late), None);
    }
}
