//! The plant of a plant file sampled by zero-order hold, and the angular frequency that scales
//! its reference's differences (the LQT over the learner's augmented state is
//! [`crate::baselines::augmented`]'s).

use nalgebra::{DMatrix, DVector};

use super::spec::{Drift, PlantSpec, ReferenceSpec};

/// Knots of a drifting A: the plant is re-discretised exactly at this many equally spaced
/// times over the run (plus the end) and interpolated linearly in between.
pub const DRIFT_KNOTS: usize = 32;

/// `[A_d | B_d]` row by row: the ZOH discretisation at `ts`.
fn zoh_rows(a: &DMatrix<f64>, b: &DVector<f64>, ts: f64) -> Vec<Vec<f64>> {
    let n = a.nrows();
    let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
    m.view_mut((0, n), (n, 1)).copy_from(&(b * ts));
    let e = m.exp();
    (0..n).map(|i| (0..=n).map(|j| e[(i, j)]).collect()).collect()
}

/// How a drifting plant's discrete matrices follow the drift.
#[derive(Clone, Debug)]
enum DriftPlan {
    /// B alone drifts: `B_d = f_B(t) B_d(1)` exactly (for a fixed A, the ZOH B_d is linear in
    /// the continuous B).
    BOnly { drift: Drift, base: Vec<Vec<f64>>, end: f64 },
    /// A drifts (and B may): the exact ZOH `[A_d | B_d]` at [`DRIFT_KNOTS`] + 1 knots, linearly
    /// interpolated between them.
    Knots { knots: Vec<Vec<Vec<f64>>>, end: f64 },
}

/// A linear plant `x_{k+1} = A x_k + B u_k`, the ZOH discretisation of `x' = A_c x + B_c u`,
/// optionally drifting (the plant file's `[drift]`, applied by [`Self::at_time`]).
#[derive(Clone, Debug)]
pub struct SampledPlant {
    /// Discrete A (at t = 0).
    pub a: DMatrix<f64>,
    /// Discrete B (at t = 0).
    pub b: DVector<f64>,
    /// `[A | B]` row by row, for the fast [`Self::step`] (at the time of the last
    /// [`Self::at_time`]).
    rows: Vec<Vec<f64>>,
    state: [f64; 6],
    n: usize,
    drift: Option<DriftPlan>,
}

impl SampledPlant {
    /// Discretises `(a, b)` at `ts` (the exponential of `ts [[A_c, B_c], [0, 0]]`) from `x0`.
    pub fn new(a: &DMatrix<f64>, b: &DVector<f64>, ts: f64, x0: &DVector<f64>) -> Self {
        let n = a.nrows();
        let rows = zoh_rows(a, b, ts);
        Self {
            a: DMatrix::from_fn(n, n, |i, j| rows[i][j]),
            b: DVector::from_fn(n, |i, _| rows[i][n]),
            rows,
            state: std::array::from_fn(|i| x0.get(i).copied().unwrap_or(0.0)),
            n,
            drift: None,
        }
    }

    /// The plant of a plant file as a run sees it: with its `[drift]`, whose factors move from 1
    /// on the first sample (t = 0) to the end factors on the last sample of the run
    /// (t = (ticks - 1) ts). A drift of B alone is applied exactly every sample; a drift of A re-discretises
    /// the plant exactly at [`DRIFT_KNOTS`] + 1 equally spaced times and interpolates the discrete
    /// `[A_d | B_d]` linearly between them.
    pub fn of_run(spec: &PlantSpec) -> Self {
        let mut plant = Self::of(spec);
        let end = (spec.ticks().max(2) - 1) as f64 * spec.ts;
        plant.drift = spec.drift.map(|drift| {
            if drift.a_end_factor == 1.0 {
                DriftPlan::BOnly { drift, base: plant.rows.clone(), end }
            } else {
                let knots = (0..=DRIFT_KNOTS)
                    .map(|i| {
                        let (fa, fb) = drift.factors(end * i as f64 / DRIFT_KNOTS as f64, end);
                        zoh_rows(&(&spec.a * fa), &(&spec.b * fb), spec.ts)
                    })
                    .collect();
                DriftPlan::Knots { knots, end }
            }
        });
        plant
    }

    /// Moves a drifting plant's matrices to time `t` (no effect without drift).
    pub fn at_time(&mut self, t: f64) {
        let n = self.n;
        match &self.drift {
            None => {}
            Some(DriftPlan::BOnly { drift, base, end }) => {
                let (_, fb) = drift.factors(t, *end);
                for (row, b) in self.rows.iter_mut().zip(base) {
                    row[n] = b[n] * fb;
                }
            }
            Some(DriftPlan::Knots { knots, end }) => {
                let s = (t / end).clamp(0.0, 1.0) * DRIFT_KNOTS as f64;
                let i = (s.floor() as usize).min(DRIFT_KNOTS - 1);
                let w = s - i as f64;
                for (r, row) in self.rows.iter_mut().enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v = (1.0 - w) * knots[i][r][c] + w * knots[i + 1][r][c];
                    }
                }
            }
        }
    }

    /// The discrete `[A_d | B_d]` in force (row by row).
    pub fn matrices(&self) -> &[Vec<f64>] {
        &self.rows
    }

    /// The state.
    pub fn state(&self) -> &[f64] {
        &self.state[..self.n]
    }

    /// The plant of a plant file.
    pub fn of(spec: &PlantSpec) -> Self {
        Self::new(&spec.a, &spec.b, spec.ts, &spec.x0)
    }

    /// One sample with command `u`.
    pub fn step(&mut self, u: f64) {
        let n = self.n;
        let mut next = [0.0; 6];
        for (x, row) in next.iter_mut().zip(&self.rows) {
            *x = row[..n].iter().zip(&self.state).map(|(a, x)| a * x).sum::<f64>() + row[n] * u;
        }
        self.state = next;
    }

    /// The largest magnitude of the discrete poles (above 1: unstable).
    pub fn spectral_radius(&self) -> f64 {
        self.a.complex_eigenvalues().iter().fold(0.0, |m, l| m.max(l.norm()))
    }
}

/// What the controller measures: the true state plus the plant file's white Gaussian `noise`
/// (from a ChaCha8 stream seeded by `noise_seed`: one standard normal per state per sample, in
/// state order, so every controller of one run sees the same realisation), then rounded to the
/// `quantisation` step of each state (`round(x / q) q`, halves away from zero; 0: none).
#[derive(Clone, Debug)]
pub struct Sensor {
    noise: Option<(Vec<f64>, rand_chacha::ChaCha8Rng)>,
    quantisation: Option<Vec<f64>>,
}

impl Sensor {
    /// The sensor of a plant file, at the start of a run.
    pub fn of(spec: &PlantSpec) -> Self {
        use rand::SeedableRng;
        Self {
            noise: spec
                .noise
                .clone()
                .filter(|s| s.iter().any(|v| *v > 0.0))
                .map(|s| (s, rand_chacha::ChaCha8Rng::seed_from_u64(spec.noise_seed))),
            quantisation: spec.quantisation.clone().filter(|q| q.iter().any(|v| *v > 0.0)),
        }
    }

    /// The measurement of the true state `x` on this sample (advances the noise stream).
    pub fn measure(&mut self, x: &[f64]) -> Vec<f64> {
        use rand_distr::{Distribution, StandardNormal};
        let mut y = x.to_vec();
        if let Some((std, rng)) = &mut self.noise {
            for (v, s) in y.iter_mut().zip(std.iter()) {
                let z: f64 = StandardNormal.sample(rng);
                *v += s * z;
            }
        }
        if let Some(q) = &self.quantisation {
            for (v, q) in y.iter_mut().zip(q) {
                if *q > 0.0 {
                    *v = (*v / q).round() * q;
                }
            }
        }
        y
    }
}

/// The angular frequency of the reference's sinusoid, or 1 rad/s for steps (the value only
/// scales the differences, and steps have none).
pub fn reference_omega(reference: &ReferenceSpec) -> f64 {
    match reference {
        ReferenceSpec::Sine { period, .. } => 2.0 * std::f64::consts::PI / period,
        ReferenceSpec::Steps { .. } => 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::augmented::Augmented;

    #[test]
    fn zoh_of_a_first_order_lag_is_exact() {
        let (a, b) = (DMatrix::from_element(1, 1, -2.0), DVector::from_element(1, 3.0));
        let p = SampledPlant::new(&a, &b, 0.1, &DVector::zeros(1));
        let e = (-0.2f64).exp();
        assert!((p.a[(0, 0)] - e).abs() < 1e-15);
        assert!((p.b[0] - 1.5 * (1.0 - e)).abs() < 1e-15);
    }

    #[test]
    fn the_lqt_with_integral_state_solves_its_riccati_equation_and_stabilises() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -10.0]);
        let b = DVector::from_vec(vec![0.0, 20.0]);
        let plant = SampledPlant::new(&a, &b, 0.01, &DVector::zeros(2));
        let aug = Augmented {
            n: 2,
            nr: 1,
            ni: 1,
            tracked: 0,
            omega: 1.0,
            ts: 0.01,
            weights: [1.0, 0.01, 1.0],
            discount: 0.999,
        };
        let (k, residual) = aug.lqt_gain(&plant.a, &plant.b).unwrap();
        assert!(residual < 1e-9, "{residual}");
        assert_eq!(k.len(), 4);
        // Feedback on position negative, feedforward positive: u pushes x0 toward r.
        assert!(k[0] < 0.0 && k[2] > 0.0, "{k:?}");
        let closed = &plant.a + &plant.b * DMatrix::from_row_slice(1, 2, &k[..2]);
        assert!(closed.complex_eigenvalues().iter().all(|l| l.norm() < 1.0));
    }
}
