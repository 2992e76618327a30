//! The multi-run experiments: every controller side by side (`compare`), Monte Carlo over seeds
//! (`sweep`) and the paper's value-function figure (`value-function`).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rand::Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::metrics::Summary;
use crate::plant::{State, paper_initial_state};
use crate::plots::{self, Panel, Series};
use crate::registry::{simulate, summarize_run};
use crate::rng::{Stream, rng};
use crate::run::RunSpec;
use crate::scenario::{ModeName, Precision, PresetName, ScenarioName};
use crate::trace::Record;

/// One row of the comparison: a run's summary and its ratios to the LQT.
#[derive(Clone, Debug, Serialize)]
pub struct ComparisonRow {
    /// The run.
    #[serde(flatten)]
    pub summary: Summary,
    /// RMS error over lqt's.
    pub rms_ratio_to_lqt: f64,
    /// Last-5 s RMS error over lqt's.
    pub rms_last5s_ratio_to_lqt: f64,
    /// jtrk over lqt's.
    pub jtrk_ratio_to_lqt: f64,
}

/// Runs the four learned modes and the four baselines on one scenario and seed.
pub fn compare(base: &RunSpec) -> Result<Vec<ComparisonRow>> {
    let modes: Vec<ModeName> = ModeName::LEARNED.iter().chain(&ModeName::BASELINES).copied().collect();
    let summaries: Vec<Summary> = modes
        .par_iter()
        .map(|mode| {
            let spec = RunSpec { mode: *mode, ..base.clone() };
            summarize_run(&spec).with_context(|| format!("running {}", mode.label()))
        })
        .collect::<Result<_>>()?;
    let lqt = summaries.iter().find(|s| s.mode == ModeName::Lqt.label()).cloned().context("no lqt run")?;
    Ok(summaries
        .into_iter()
        .map(|s| ComparisonRow {
            rms_ratio_to_lqt: s.rms_error_deg / lqt.rms_error_deg,
            rms_last5s_ratio_to_lqt: s.rms_error_last5s_deg / lqt.rms_error_last5s_deg,
            jtrk_ratio_to_lqt: s.jtrk / lqt.jtrk,
            summary: s,
        })
        .collect())
}

/// Median, 90th percentile and worst of a metric over seeds (non-finite values count as worst).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
    /// Largest.
    pub worst: f64,
}

impl Spread {
    /// The spread of `values`.
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().map(|x| if x.is_finite() { *x } else { f64::INFINITY }).collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            if v.is_empty() {
                return f64::NAN;
            }
            let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
            v[rank - 1]
        };
        let median = if v.is_empty() {
            f64::NAN
        } else if v.len() % 2 == 1 {
            v[v.len() / 2]
        } else {
            0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
        };
        Spread { median, p90: at(0.9), worst: v.last().copied().unwrap_or(f64::NAN) }
    }
}

/// The sweep's result for one mode.
#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    /// The controller.
    pub mode: String,
    /// Seeds run.
    pub seeds: usize,
    /// Fraction of seeds whose run stayed bounded.
    pub fraction_bounded: f64,
    /// RMS error over the run, degrees.
    pub rms_error_deg: Spread,
    /// RMS error over the last 5 s, degrees.
    pub rms_error_last5s_deg: Spread,
    /// NACI.
    pub naci: Spread,
    /// jtrk.
    pub jtrk: Spread,
}

/// The whole sweep.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    /// The scenario.
    pub scenario: String,
    /// The preset.
    pub preset: String,
    /// The precision.
    pub precision: String,
    /// Seeds 0 .. seeds-1 were run.
    pub seeds: usize,
    /// Simulated time of each run, seconds.
    pub duration_s: f64,
    /// Wall-clock time of the sweep, seconds.
    pub elapsed_s: f64,
    /// One row per mode.
    pub modes: Vec<SweepRow>,
}

/// Runs seeds 0..n for each mode in parallel, with a progress bar on a terminal.
pub fn sweep(base: &RunSpec, modes: &[ModeName], seeds: usize) -> Result<Sweep> {
    let start = Instant::now();
    let jobs: Vec<(ModeName, u64)> =
        modes.iter().flat_map(|m| (0..seeds as u64).map(move |s| (*m, s))).collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let summaries: Vec<Summary> = jobs
        .par_iter()
        .map(|(mode, seed)| {
            let spec = RunSpec { mode: *mode, seed: *seed, ..base.clone() };
            let summary =
                summarize_run(&spec).with_context(|| format!("running {} seed {seed}", mode.label()))?;
            bar.inc(1);
            Ok(summary)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let rows = modes
        .iter()
        .map(|m| {
            let runs: Vec<&Summary> = summaries.iter().filter(|s| s.mode == m.label()).collect();
            let metric = |f: fn(&Summary) -> f64| Spread::of(&runs.iter().map(|s| f(s)).collect::<Vec<_>>());
            SweepRow {
                mode: m.label().into(),
                seeds: runs.len(),
                fraction_bounded: runs.iter().filter(|s| s.bounded).count() as f64 / runs.len().max(1) as f64,
                rms_error_deg: metric(|s| s.rms_error_deg),
                rms_error_last5s_deg: metric(|s| s.rms_error_last5s_deg),
                naci: metric(|s| s.naci),
                jtrk: metric(|s| s.jtrk),
            }
        })
        .collect();
    Ok(Sweep {
        scenario: base.scenario.label().into(),
        preset: base.preset.label().into(),
        precision: base.precision.label().into(),
        seeds,
        duration_s: summaries.first().map_or(0.0, |s| s.ticks.saturating_sub(1) as f64 * s.ts),
        elapsed_s: start.elapsed().as_secs_f64(),
        modes: rows,
    })
}

/// Five (seeded) random initial conditions: each entry of the paper's X_0 scaled by U(0.5, 1.5).
pub fn random_initial_states(seed: u64, count: usize) -> Vec<State> {
    let mut r = rng(seed, Stream::InitialState);
    let x0 = paper_initial_state();
    (0..count).map(|_| State::from_fn(|i, _| x0[i] * r.random_range(0.5..1.5))).collect()
}

/// The paper's value-function figure: the state critic's value `Gamma^r(z_k)` along the run for
/// five random initial conditions, OTA1 (Algorithm 1) dashed and OTA2 (Algorithm 2) solid.
pub fn value_function(base: &RunSpec, path: &Path) -> Result<()> {
    let starts = random_initial_states(base.seed, 5);
    let mut series = Vec::new();
    for (i, x0) in starts.iter().enumerate() {
        for mode in [ModeName::Ota1, ModeName::Ota2] {
            let spec = RunSpec { mode, initial_state: Some(*x0), ..base.clone() };
            let trace = simulate(&spec, Record::METRICS)?;
            let points =
                plots::thin(trace.t.iter().copied().zip(trace.state_value.iter().copied()).collect(), 2000);
            let label = if mode == ModeName::Ota1 {
                format!("IC {} OTA1 (dashed)", i + 1)
            } else {
                format!("IC {} OTA2 (solid)", i + 1)
            };
            series.push(Series { label, points, color: plots::color(i), dashed: mode == ModeName::Ota1 });
        }
    }
    let panel = Panel {
        title: format!(
            "State critic value Gamma^r(z_k) ({} preset, Alg. 1 dashed, Alg. 2 solid)",
            base.preset.label()
        ),
        x_label: "time (s)".into(),
        y_label: "Gamma^r = 1/2 z^T H z".into(),
        series,
    };
    plots::figure_sized(path, (1100, 650), 1, 1, &[panel])
}

/// The defaults of an experiment on a scenario.
pub fn base_spec(scenario: ScenarioName, preset: PresetName, precision: Precision, seed: u64) -> RunSpec {
    RunSpec { preset, precision, seed, ..RunSpec::new(ModeName::Sta2, scenario) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_by_hand() {
        let s = Spread::of(&[5.0, 1.0, 3.0, 2.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0]);
        assert_eq!(s.median, 5.5);
        assert_eq!(s.p90, 9.0);
        assert_eq!(s.worst, 10.0);
        assert_eq!(Spread::of(&[1.0, f64::NAN]).worst, f64::INFINITY);
    }
}

/// The regulator check: the optimizer alone (tracker off, reference 0) learning online, compared
/// with the model-based discounted DARE gain for the same Q, R, discount and nominal A, B.
#[derive(Clone, Debug, Serialize)]
pub struct RegulatorCheck {
    /// The preset.
    pub preset: String,
    /// The discount gamma of the state critic (and of the DARE).
    pub discount: f64,
    /// The DARE gain K (u = K x).
    pub dare_gain: [f64; 5],
    /// The learned gain at the end.
    pub learned_gain: [f64; 5],
    /// |K_learned - K_dare| / |K_dare| at 1, 2, 5 and 10 s (or the run's end).
    pub relative_error: Vec<(f64, f64)>,
    /// The first time after which the relative error stays at or below 10%, s (null if never).
    pub within_10pct_from_s: Option<f64>,
}

/// Runs the regulator check for a spec (its mode is replaced by the regulator, its reference by 0).
pub fn regulator_check(base: &RunSpec) -> Result<RegulatorCheck> {
    let spec = RunSpec {
        mode: ModeName::Regulator,
        reference: Some(crate::scenario::Reference::Zero),
        ..base.clone()
    };
    let (q, r, discount) = match spec.preset {
        PresetName::Rls => {
            let c = crate::registry::rls_config::<f64>(&spec)?;
            (c.optimizer.state_weight, c.optimizer.control_weight, c.optimizer.learning.critic.discount)
        }
        _ => {
            let c = crate::registry::learned_config::<f64>(&spec)?;
            (c.optimizer.state_weight, c.optimizer.control_weight, c.optimizer.learning.critic.discount)
        }
    };
    let trace = simulate(&spec, Record::METRICS)?;
    let (a, b) = &trace.nominal_model;
    let dyn_m = |m: &nalgebra::DMatrix<f64>| m.clone();
    let ad = nalgebra::DMatrix::from_fn(5, 5, |i, j| a[(i, j)]);
    let bd = nalgebra::DMatrix::from_fn(5, 1, |i, _| b[i]);
    let qd = nalgebra::DMatrix::from_fn(5, 5, |i, j| q[(i, j)]);
    let rd = nalgebra::DMatrix::from_element(1, 1, r[(0, 0)]);
    let p =
        crate::linalg::dare(&ad, &bd, &qd, &rd, discount).context("the regulator's DARE did not converge")?;
    let k = crate::linalg::lqr_gain(&ad, &bd, &dyn_m(&rd), &p, discount).context("singular DARE gain")?;
    let dare_gain = [k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(0, 3)], k[(0, 4)]];
    let dare_norm = dare_gain.iter().map(|v| v * v).sum::<f64>().sqrt();
    let err = |g: &[f64; 5]| {
        g.iter().zip(&dare_gain).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt() / dare_norm
    };
    let errors: Vec<f64> = trace.optimizer_gain.iter().map(err).collect();
    let end = trace.t.last().copied().unwrap_or(0.0);
    let relative_error = [1.0f64, 2.0, 5.0, 10.0]
        .iter()
        .map(|t| t.min(end))
        .filter_map(|t| trace.t.iter().position(|x| *x >= t - 1e-9).map(|k| (trace.t[k], errors[k])))
        .collect();
    let last_bad = errors.iter().rposition(|e| e.is_nan() || *e > 0.1);
    let within_10pct_from_s = match last_bad {
        None => Some(0.0),
        Some(k) if k + 1 >= errors.len() => None,
        Some(k) => Some(trace.t[k + 1]),
    };
    Ok(RegulatorCheck {
        preset: spec.preset.label().into(),
        discount,
        dare_gain,
        learned_gain: trace.optimizer_gain.last().copied().unwrap_or([0.0; 5]),
        relative_error,
        within_10pct_from_s,
    })
}
