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

use serde::Serialize;

use crate::poles::{as_pairs, closed_loop_poles};
use crate::scenario::{ModeName, Precision, PresetName, ScenarioName};
use crate::sim::Trace;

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
    pub qlqt: Option<crate::qlqt::QlqtSummary>,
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

fn fault_summary(trace: &Trace, kind: crate::faults::FaultKind) -> FaultSummary {
    let saturated = adaptrack::Status::SATURATED.bits();
    let affected: Vec<bool> = if kind == crate::faults::FaultKind::Saturation {
        let limit = crate::faults::SATURATION_LIMIT;
        trace.out.iter().map(|o| o.status & saturated != 0 || o.command.abs() > limit).collect()
    } else {
        trace.injected.clone()
    };
    let settle = (0.5 / trace.ts).round() as usize;
    let last = affected.iter().rposition(|a| *a);
    let mut during = vec![false; affected.len()];
    for (k, a) in affected.iter().enumerate() {
        if *a {
            for d in during.iter_mut().skip(k).take(settle + 1) {
                *d = true;
            }
        }
    }
    let after_from = last.map_or(0, |k| k + 1 + settle);
    let recovery_s = match last {
        None => Some(0.0),
        Some(k) => {
            let outside = trace.error_deg.iter().rposition(|e| e.is_nan() || e.abs() > RECOVERED_DEG);
            match outside {
                None => Some(0.0),
                Some(o) if o + 1 >= trace.error_deg.len() => None,
                Some(o) => Some(((o + 1).saturating_sub(k + 1)) as f64 * trace.ts),
            }
        }
    };
    FaultSummary {
        kind: kind.label().into(),
        injected_ticks: affected.iter().filter(|a| **a).count(),
        ticks_in_fault: trace.out.iter().filter(|o| o.status & adaptrack::Status::FAULTS.bits() != 0).count(),
        recovery_s,
        rms_during_deg: rms(trace.error_deg.iter().zip(&during).filter(|(_, d)| **d).map(|(e, _)| *e)),
        rms_after_deg: rms(trace.error_deg.iter().skip(after_from).copied()),
    }
}

/// RMS of a slice (0 for an empty one).
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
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

/// The NACI of a trace.
pub fn naci(trace: &Trace) -> f64 {
    let total: f64 = trace
        .x
        .iter()
        .zip(&trace.out)
        .map(|(x, o)| {
            x.iter().zip(NACI_V1).map(|(xi, v)| v * xi * xi).sum::<f64>() + NACI_V2 * o.command * o.command
        })
        .sum();
    total / trace.x.len().max(1) as f64
}

/// The tracker cost of a trace.
pub fn jtrk(trace: &Trace) -> f64 {
    let total: f64 = trace
        .error_deg
        .iter()
        .zip(&trace.out)
        .map(|(e, o)| 0.5 * (3.0 * JTRK_S * e * e + JTRK_M * o.command * o.command))
        .sum();
    total / trace.error_deg.len().max(1) as f64
}

/// The settling time of a gain history (5% band around the final value).
pub fn settle_time(t: &[f64], gains: &[Vec<f64>]) -> Option<f64> {
    let last = gains.last()?;
    let norm = last.iter().map(|g| g * g).sum::<f64>().sqrt();
    let band = 0.05 * norm;
    let outside =
        |g: &Vec<f64>| g.iter().zip(last).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() > band;
    let last_outside = gains.iter().rposition(outside);
    let n = gains.len();
    match last_outside {
        None => t.first().copied(),
        Some(k) if k + 1 >= n || (k as f64) >= 0.95 * n as f64 => None,
        Some(k) => t.get(k + 1).copied(),
    }
}

/// The time of the first sample whose state or command is non-finite or beyond [`BOUND`].
pub fn first_unbounded(trace: &Trace) -> Option<f64> {
    let inside = |v: f64| v.is_finite() && v.abs() <= BOUND;
    let k = trace
        .x
        .iter()
        .zip(&trace.out)
        .position(|(x, o)| !(x.iter().all(|v| inside(*v)) && inside(o.command)))?;
    trace.t.get(k).copied()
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
    let duration = trace.t.last().copied().unwrap_or(0.0);
    let from = (duration - 5.0).max(0.0) - 1e-9;
    let count = |flags: u32| trace.out.iter().filter(|o| o.status & flags != 0).count();
    let optimizer_gains = trace.optimizer_gain.last().copied().unwrap_or([0.0; 5]);
    let (a, b) = &trace.nominal_model;
    Summary {
        mode: mode.label().into(),
        scenario: scenario.label().into(),
        preset: preset.label().into(),
        precision: precision.label().into(),
        seed,
        ts: trace.ts,
        ticks: trace.t.len(),
        rms_error_deg: rms(trace.error_deg.iter().copied()),
        rms_error_last5s_deg: rms(trace
            .t
            .iter()
            .zip(&trace.error_deg)
            .filter(|(t, _)| **t >= from)
            .map(|(_, e)| *e)),
        max_abs_error_deg: trace.error_deg.iter().fold(0.0, |m, e| m.max(e.abs())),
        naci: naci(trace),
        jtrk: jtrk(trace),
        tracker_gains: trace.tracker_gain.last().cloned().unwrap_or_default(),
        optimizer_gains: optimizer_gains.to_vec(),
        tracker_settle_s: settle_time(&trace.t, &trace.tracker_gain),
        bounded: bounded(trace),
        first_unbounded_s: first_unbounded(trace),
        open_loop_poles: as_pairs(&trace.nominal_open_loop),
        closed_loop_poles: as_pairs(&closed_loop_poles(a, b, &optimizer_gains, trace.ts)),
        fault_ticks: count(adaptrack::Status::FAULTS.bits()),
        rejected_update_ticks: count(adaptrack::Status::REJECTIONS.bits()),
        guard_ticks: count((adaptrack::Status::TRACKER_GUARD | adaptrack::Status::OPTIMIZER_GUARD).bits()),
        limited_ticks: count((adaptrack::Status::SATURATED | adaptrack::Status::RATE_LIMITED).bits()),
        fault: trace.fault.map(|kind| fault_summary(trace, kind)),
        qlqt: None,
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
