//! The documented search that tunes the frozen baselines on the nominal scenario by minimising
//! the tracker cost jtrk (unbounded runs cost +inf). The results are frozen and used unchanged on
//! every scenario.
//!
//! PID `[Kp, Ki, Kd]`:
//! 1. a coarse grid: Kp = 0.01 * 10^(i/4), i = 0..=16 (0.01 to 100 per degree); Ki = 0 or Kp times
//!    {0.01, 0.03, 0.1, 0.3, 1, 3} (1/s); Kd = 0 or Kp times {0.001, 0.003, 0.01, 0.03, 0.1, 0.3} (s):
//!    833 runs;
//! 2. a compass search from the best grid point: each gain in turn is multiplied by (1 + d) and
//!    (1 - d) (a zero gain tries +d times its grid scale), any improvement is kept, and d halves
//!    from 0.5 when a sweep finds none, down to 1e-3.
//!
//! fixed3 `K = [k0, k1, k2]`: the same compass search (moves of +-d max|K| on each tap) from the
//! best of [1, 0, 0] (the robust preset's g), the proportional taps [a, 0, 0] for a on the Kp
//! grid, and the PD equivalent of the tuned PID, `[Kp + Kd/Ts, -Kd/Ts, 0]`.

use std::sync::OnceLock;

use rayon::prelude::*;

use crate::baselines::pid::{FixedTaps, Pid};
use crate::metrics::{BOUND, JTRK_M, JTRK_S};
use crate::policy::Policy;
use crate::run::{RunSpec, drive};
use crate::scenario::{ModeName, ScenarioName};

/// The outcome of a search.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Tuned {
    /// The gains found.
    pub gains: [f64; 3],
    /// Their jtrk on the nominal scenario.
    pub jtrk: f64,
    /// How many 10 s runs the search took.
    pub evaluations: usize,
}

/// jtrk of a policy on the nominal scenario, +inf if the run leaves the bounds.
pub fn nominal_jtrk(policy: &mut dyn Policy) -> f64 {
    let spec = RunSpec::new(ModeName::Sta2, ScenarioName::Nominal);
    let mut total = 0.0;
    let mut n = 0usize;
    let mut ok = true;
    let result = drive(&spec, policy, |s, _, _| {
        total += 0.5 * (3.0 * JTRK_S * s.error_deg * s.error_deg + JTRK_M * s.out.command * s.out.command);
        n += 1;
        ok &=
            s.out.command.is_finite() && s.out.command.abs() <= BOUND && s.x.iter().all(|v| v.abs() <= BOUND);
    });
    if result.is_err() || !ok || n == 0 { f64::INFINITY } else { total / n as f64 }
}

/// The compass search: from `start`, each gain in turn is moved by `d` (relative moves of
/// `(1 +- d)`, or `+d scale` for a zero gain, when `relative`; else `+- d max|K|`), any
/// improvement of `cost` is kept, and `d` halves from 0.5 when a sweep finds none, down to 1e-3.
pub fn compass(
    start: [f64; 3],
    scale: [f64; 3],
    relative: bool,
    cost: &(dyn Fn([f64; 3]) -> f64 + Sync),
) -> Tuned {
    let mut best = start;
    let mut best_cost = cost(best);
    let mut evaluations = 1;
    let mut d = 0.5;
    while d >= 1e-3 {
        let mut improved = false;
        for i in 0..3 {
            let span = best.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
            let with = |v: f64| {
                let mut c = best;
                c[i] = v;
                c
            };
            let candidates: Vec<[f64; 3]> = match (relative, best[i] == 0.0) {
                (true, true) => vec![with(d * scale[i])],
                (true, false) => vec![with(best[i] * (1.0 + d)), with(best[i] * (1.0 - d))],
                (false, _) => vec![with(best[i] + d * span), with(best[i] - d * span)],
            };
            for c in candidates {
                evaluations += 1;
                let v = cost(c);
                if v < best_cost {
                    best = c;
                    best_cost = v;
                    improved = true;
                }
            }
        }
        if !improved {
            d *= 0.5;
        }
    }
    Tuned { gains: best, jtrk: best_cost, evaluations }
}

fn pid_cost(g: [f64; 3]) -> f64 {
    nominal_jtrk(&mut Pid::new(g, flexwing::TS_PAPER))
}

fn taps_cost(g: [f64; 3]) -> f64 {
    nominal_jtrk(&mut FixedTaps::new(g))
}

fn kp_grid() -> Vec<f64> {
    (0..=16).map(|i| 0.01 * 10f64.powf(i as f64 / 4.0)).collect()
}

/// Runs the PID search (about a second on two cores).
pub fn tune_pid() -> Tuned {
    let mut grid = Vec::new();
    for kp in kp_grid() {
        for ki in [0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0] {
            for kd in [0.0, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3] {
                grid.push([kp, ki * kp, kd * kp]);
            }
        }
    }
    let costs: Vec<f64> = grid.par_iter().map(|g| pid_cost(*g)).collect();
    let (best, _) = grid
        .iter()
        .zip(&costs)
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(g, c)| (*g, *c))
        .unwrap_or(([1.0, 0.0, 0.0], f64::INFINITY));
    let scale = [best[0].max(0.01), best[0].max(0.01) * 0.01, best[0].max(0.01) * 0.001];
    let mut tuned = compass(best, scale, true, &pid_cost);
    tuned.evaluations += grid.len();
    tuned
}

/// Runs the fixed3 search, starting from the tuned PID among others.
pub fn tune_fixed3(pid: &Tuned) -> Tuned {
    let [kp, _, kd] = pid.gains;
    let ts = flexwing::TS_PAPER;
    let mut starts = vec![[1.0, 0.0, 0.0], [kp + kd / ts, -kd / ts, 0.0]];
    starts.extend(kp_grid().into_iter().map(|a| [a, 0.0, 0.0]));
    let costs: Vec<f64> = starts.par_iter().map(|g| taps_cost(*g)).collect();
    let best = starts
        .iter()
        .zip(&costs)
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(g, _)| *g)
        .unwrap_or([1.0, 0.0, 0.0]);
    let mut tuned = compass(best, [1.0; 3], false, &taps_cost);
    tuned.evaluations += starts.len();
    tuned
}

/// The tuned PID and fixed3 gains, computed once per process.
pub fn tuned() -> &'static (Tuned, Tuned) {
    static TUNED: OnceLock<(Tuned, Tuned)> = OnceLock::new();
    TUNED.get_or_init(|| {
        let pid = tune_pid();
        let fixed3 = tune_fixed3(&pid);
        (pid, fixed3)
    })
}
