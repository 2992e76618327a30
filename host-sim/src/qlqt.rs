//! The Q-learning LQT learner of `adaptrack::qlqt` on the wing: its configuration for the
//! paper's plant, the model-based LQT gain over the same augmented state (for comparison only),
//! the frozen final policy, and what its report ([`crate::qlqt_report`]) measures with (gain error,
//! convergence time).
//!
//! The learner's augmented state is `[x; w]`, `w = [phi_d, (phi_d,k - phi_d,k-1) / (omega Ts)]`
//! (rad), the 8 x 8 critic of the wing, exact for a reference of one sinusoid; with
//! `--reference-order 4` `w` has 4 entries, the level and its scaled differences up to the third,
//! exact for two sinusoids (the uncertain scenario's reference), a 10 x 10 critic. Its stage
//! cost is the tracker cost jtrk's (`3 S e_deg^2 + M u^2`), discounted with the LQT baseline's
//! `gamma = 1 - Ts / 10 s`.

use anyhow::{Context, Result, bail};
use nalgebra::{DMatrix, DVector, SVector};

use adaptrack::qlqt::{LearnerConfig, PolicyGain, QLearner, reference::ReferenceMemory};
use adaptrack::{RateScale, Scalar, SnapshotScalar};
pub use flexwing::learner::WingLearner;
use flexwing::presets::{self, WingController};

use crate::baselines::augmented::{Augmented, generator_in_differences};
use crate::baselines::lqt::components;
use crate::metrics::{JTRK_M, JTRK_S};
use crate::plant::{ContinuousWing, State};
use crate::policy::{Output, Policy};
use crate::scenario::Reference;

/// Reference states of the wing's learner on a reference of one sinusoid (or a constant): a
/// level and a rate.
pub const NR: usize = 2;
/// The reference orders the wing's learner is built for: 2 (one sinusoid, or a constant; an
/// 8 x 8 critic) and 4 (two sinusoids, the uncertain scenario's reference; a 10 x 10 critic).
pub const REFERENCE_ORDERS: [usize; 2] = [2, 4];

/// The learner's reference states for `spec`: its `reference_order`, or [`NR`].
pub fn learner_reference_order(spec: &crate::run::RunSpec) -> usize {
    spec.reference_order.unwrap_or(NR)
}

/// The angular frequency that scales the reference's rate: the fastest component of the
/// reference, or 2 pi / 10 s (the nominal reference's) when it has none.
pub fn reference_frequency(reference: &Reference) -> f64 {
    let fastest = components(reference).iter().map(|c| c.omega).fold(0.0, f64::max);
    if fastest > 0.0 { fastest } else { 2.0 * std::f64::consts::PI / 10.0 }
}

/// The learner's probing seed for a run's `--seed`: seed 0 is the builder's default (`0x5EED`),
/// and different run seeds give different probing signals.
pub fn probe_seed(seed: u64) -> u32 {
    (seed as u32).wrapping_mul(2_654_435_761).wrapping_add(0x5EED)
}

/// The learner's configuration on the wing at `ts` with `NR` reference states
/// ([`flexwing::learner::config_of_order`], 1 s evaluation windows, shorter while the discount
/// is annealed), with an optional initial
/// gain `[K_x; K_w]` (physical units), its probing seeded by the run's `seed` ([`probe_seed`]).
pub fn wing_config<T: Scalar, const NR: usize>(
    ts: f64,
    reference: &Reference,
    initial_gain: Option<&[f64]>,
    seed: u64,
) -> Result<LearnerConfig<T, 5, NR, 0>> {
    if let Some(k) = initial_gain {
        if k.len() != 5 + NR {
            bail!("--initial-gain takes {} numbers ([K_x (5); K_w ({NR})]), got {}", 5 + NR, k.len());
        }
        if k.iter().any(|v| !v.is_finite()) {
            bail!("--initial-gain takes finite numbers");
        }
    }
    let mut config =
        flexwing::learner::config_of_order::<T, NR>(ts, reference_frequency(reference), 1.0, initial_gain)
            .map_err(|e| anyhow::anyhow!("invalid learner configuration: {e}"))?;
    config.probing.seed = probe_seed(seed);
    Ok(config)
}

/// The gain `[K_x; K_w]` as a vector of f64.
pub fn gain_vec<T: Scalar, const NR: usize>(g: &PolicyGain<T, 5, NR, 0>) -> Vec<f64> {
    g.state.iter().chain(g.reference.iter()).map(|v| v.to_f64()).collect()
}

/// The learner alone, or (`with_tracker`) behind the paper's tracker (STA2, robust preset) until
/// its first gain is adopted; `NR` reference states (the other sizes follow from it, as
/// `adaptrack::learner_type!` computes them).
pub struct QlqtPolicy<T: Scalar, const NR: usize, const NS: usize, const NZ: usize, const P: usize> {
    learner: QLearner<T, 5, NR, 0, NS, NZ, P>,
    tracker: Option<WingController<T>>,
}

impl<T, const NR: usize, const NS: usize, const NZ: usize, const P: usize> QlqtPolicy<T, NR, NS, NZ, P>
where
    T: Scalar + nalgebra::RealField + SnapshotScalar,
{
    /// Builds the policy.
    pub fn new(config: LearnerConfig<T, 5, NR, 0>, with_tracker: bool) -> Result<Self> {
        let invalid = |e: adaptrack::ConfigError| anyhow::anyhow!("invalid configuration: {e}");
        if with_tracker {
            let tracker = WingController::<T>::try_new(presets::wing_robust::<T>(
                adaptrack::Mode::TrackerOnly,
                adaptrack::Algorithm::Modified,
            ))
            .map_err(invalid)?;
            Ok(Self {
                learner: QLearner::try_new_behind_fallback(config).map_err(invalid)?,
                tracker: Some(tracker),
            })
        } else {
            Ok(Self { learner: QLearner::try_new(config).map_err(invalid)?, tracker: None })
        }
    }
}

impl<T, const NR: usize, const NS: usize, const NZ: usize, const P: usize> Policy
    for QlqtPolicy<T, NR, NS, NZ, P>
where
    T: Scalar + nalgebra::RealField + SnapshotScalar,
{
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        let xt = SVector::<T, 5>::from_fn(|i, _| <T as Scalar>::from_f64(x[i]));
        let r = <T as Scalar>::from_f64(reference_rad);
        let (fallback, tracker_status) = match self.tracker.as_mut() {
            Some(tracker) => {
                let report = tracker.tick(&xt, r);
                (report.command[0], report.status.bits())
            }
            None => (T::zero(), 0),
        };
        let engaged = self.learner.engaged();
        let report = self.learner.tick_with_fallback(&xt, r, fallback);
        let command = report.command.to_f64();
        let tracker = if engaged || self.tracker.is_none() { 0.0 } else { fallback.to_f64() };
        Output {
            command,
            optimizer: command - tracker,
            tracker,
            tracker_td: 0.0,
            optimizer_td: report.td_error.to_f64(),
            status: report.status.bits() | (tracker_status & adaptrack::Status::FAULTS.bits()),
        }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        gain_vec(&self.learner.gain())
    }
    fn optimizer_gain(&self) -> [f64; 5] {
        let g = self.learner.gain();
        [0, 1, 2, 3, 4].map(|i| g.state[i].to_f64())
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut image = vec![0u8; QLearner::<T, 5, NR, 0, NS, NZ, P>::SNAPSHOT_LEN];
        self.learner.snapshot(&mut image).ok()?;
        Some(image)
    }
    fn restore(&mut self, image: &[u8]) -> Result<()> {
        self.learner.restore(image).map_err(|e| anyhow::anyhow!("cannot restore the learner: {e}"))
    }
}

/// The wing's learner policy in `T` with `nr` reference states (one of [`REFERENCE_ORDERS`]),
/// alone or behind the tracker.
pub fn wing_policy<T>(
    nr: usize,
    ts: f64,
    reference: &Reference,
    initial_gain: Option<&[f64]>,
    with_tracker: bool,
    seed: u64,
) -> Result<Box<dyn Policy>>
where
    T: Scalar + nalgebra::RealField + SnapshotScalar,
{
    macro_rules! policy {
        ($nr:literal) => {{
            let config = wing_config::<T, $nr>(ts, reference, initial_gain, seed)?;
            Box::new(QlqtPolicy::<T, $nr, { 5 + $nr }, { 6 + $nr }, { (6 + $nr) * (7 + $nr) / 2 }>::new(
                config,
                with_tracker,
            )?)
        }};
    }
    Ok(match nr {
        2 => policy!(2),
        4 => policy!(4),
        other => bail!("the wing's learner has {REFERENCE_ORDERS:?} reference states, not {other}"),
    })
}

/// A frozen policy `u = K_x x + K_w w` with the learner's reference state (of the order the
/// gain's length says, `5 + NR` entries).
pub struct FrozenPolicy {
    gain: Vec<f64>,
    memory: ReferenceMemory<f64, 4>,
    inverse_step: f64,
    started: bool,
}

impl FrozenPolicy {
    /// The policy with gain `[K_x; K_w]` (5 + NR entries, NR one of [`REFERENCE_ORDERS`]) at
    /// sample time `ts` for `reference`.
    pub fn new(gain: &[f64], ts: f64, reference: &Reference) -> Result<Self> {
        if !REFERENCE_ORDERS.iter().any(|nr| gain.len() == 5 + nr) {
            bail!("a frozen wing policy has 5 + {REFERENCE_ORDERS:?} gains, not {}", gain.len());
        }
        Ok(Self {
            gain: gain.to_vec(),
            memory: ReferenceMemory::new(),
            inverse_step: 1.0 / (reference_frequency(reference) * ts),
            started: false,
        })
    }
}

impl Policy for FrozenPolicy {
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        self.memory = self.memory.after(reference_rad, !self.started);
        self.started = true;
        // The first NR entries of the order-4 state are the order-NR state.
        let w = self.memory.state(self.inverse_step);
        let feedback: f64 = (0..5).map(|i| self.gain[i] * x[i]).sum();
        let u = self.gain.iter().skip(5).zip(w.iter()).fold(feedback, |u, (k, wj)| u + k * wj);
        Output { command: u, optimizer: u, ..Output::default() }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.gain.clone()
    }
}

/// The model-based discounted LQT gain `[K_x; K_w]` over the learner's augmented state with
/// `nr` reference states, for the wing `model` at `ts` and `reference`, whose generator (a
/// product of one second-order factor per sinusoid, damped or not, and `z - rho` per level)
/// makes `w` evolve exactly linearly. None for references that `nr` states cannot represent.
pub fn lqt_gain(
    model: &ContinuousWing,
    ts: f64,
    reference: &Reference,
    nr: usize,
) -> Result<Option<Vec<f64>>> {
    let Some(c) = reference_recursion(reference, ts, nr) else {
        return Ok(None);
    };
    let (a, b) = model.discretize(ts);
    let omega = reference_frequency(reference);
    let augmented = Augmented {
        n: 5,
        nr,
        ni: 0,
        tracked: 3,
        omega,
        ts,
        weights: [3.0 * JTRK_S * flexwing::DEG_PER_RAD * flexwing::DEG_PER_RAD, JTRK_M, 0.0],
        discount: crate::baselines::lqt::discount(ts),
    };
    let a = DMatrix::from_fn(5, 5, |i, j| a[(i, j)]);
    let b = DVector::from_fn(5, |i, _| b[i]);
    let (k, _) = augmented
        .lqt_gain_for(&a, &b, &generator_in_differences(&c, omega, ts))
        .context("the augmented LQT of the wing")?;
    Ok(Some(k))
}

/// The coefficients `c` of `r_{k+1} = sum_j c_j r_{k-j}` (j < nr) that `reference` obeys at
/// `ts`: its generator's characteristic polynomial padded with poles at zero up to degree
/// `nr`. None when the reference needs more than `nr` states.
fn reference_recursion(reference: &Reference, ts: f64, nr: usize) -> Option<Vec<f64>> {
    // Monic polynomial, highest power first.
    let mut poly = vec![1.0];
    let multiply = |poly: &[f64], factor: &[f64]| {
        let mut out = vec![0.0; poly.len() + factor.len() - 1];
        for (i, p) in poly.iter().enumerate() {
            for (j, f) in factor.iter().enumerate() {
                out[i + j] += p * f;
            }
        }
        out
    };
    let comps = components(reference);
    if comps.is_empty() {
        // A zero reference: a constant.
        poly = multiply(&poly, &[1.0, -1.0]);
    }
    for c in &comps {
        let rho = (-c.decay * ts).exp();
        poly = if c.omega > 0.0 {
            multiply(&poly, &[1.0, -2.0 * rho * (c.omega * ts).cos(), rho * rho])
        } else {
            // A level (a step), decaying or not.
            multiply(&poly, &[1.0, -rho])
        };
    }
    if poly.len() > nr + 1 {
        return None;
    }
    poly.resize(nr + 1, 0.0);
    Some(poly[1..].iter().map(|p| -p).collect())
}

/// `|a - b| / |b|`.
pub fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    d / b.iter().map(|y| y * y).sum::<f64>().sqrt()
}

/// The first time from which the gain stays within `band` (relative) of `target` (None if it
/// is outside at the end), over the samples from `from_s` on.
pub fn converged_time(t: &[f64], gains: &[Vec<f64>], target: &[f64], band: f64, from_s: f64) -> Option<f64> {
    let mut since = None;
    for (ti, g) in t.iter().zip(gains) {
        if *ti < from_s {
            continue;
        }
        if relative_error(g, target) <= band {
            since.get_or_insert(*ti);
        } else {
            since = None;
        }
    }
    since
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recursion_reproduces_two_damped_sinusoids() {
        // r_{k+1} = sum_j c_j r_{k-j} with the uncertain scenario's reference at 5 ms: the
        // recursion, started from four samples, continues the samples for 10 s.
        let ts = 0.005;
        let c = reference_recursion(&Reference::Uncertain, ts, 4).expect("order 4");
        let r = |k: usize| flexwing::reference::uncertain_deg(k as f64 * ts);
        let mut worst: f64 = 0.0;
        for k in 3..2000 {
            let next: f64 = (0..4).map(|j| c[j] * r(k - j)).sum();
            worst = worst.max((next - r(k + 1)).abs());
        }
        // Degrees of a 40-degree reference, rounding only (measured 1.7e-13).
        assert!(worst < 1e-12, "{worst}");
        // Two sinusoids are not of order 2.
        assert_eq!(reference_recursion(&Reference::Uncertain, ts, 2), None);
        // One sinusoid at order 2: 2 cos(h), -1; a constant: 1, then the padding.
        let h = reference_frequency(&Reference::Nominal) * 0.001;
        assert_eq!(reference_recursion(&Reference::Nominal, 0.001, 2), Some(vec![2.0 * h.cos(), -1.0]));
        assert_eq!(reference_recursion(&Reference::Zero, 0.001, 2), Some(vec![1.0, 0.0]));
    }

    #[test]
    fn the_lqt_gain_of_one_sinusoid_is_the_same_law_at_either_order() {
        // At order 4 the extra reference states of a single sinusoid carry nothing the first two
        // do not: along the sinusoid (full history) the feedforward K_w w of both gains is the
        // same command. Measured: at most 7.1e-15 apart (one unit in the last place of its largest
        // value, 41.6).
        let (paper, ts) = (ContinuousWing::paper(), 0.005);
        let two = lqt_gain(&paper, ts, &Reference::Nominal, 2).unwrap().unwrap();
        let four = lqt_gain(&paper, ts, &Reference::Nominal, 4).unwrap().unwrap();
        assert_eq!((two.len(), four.len()), (7, 9));
        let inverse_step = 1.0 / (reference_frequency(&Reference::Nominal) * ts);
        let mut memory = ReferenceMemory::<f64, 4>::new();
        let (mut worst, mut largest) = (0.0f64, 0.0f64);
        for k in 0..4000 {
            memory = memory.after(flexwing::reference::nominal_deg(k as f64 * ts).to_radians(), k == 0);
            if k < 4 {
                continue;
            }
            let w = memory.state(inverse_step);
            let feedforward = |gain: &[f64]| gain[5..].iter().zip(w.iter()).map(|(g, w)| g * w).sum::<f64>();
            worst = worst.max((feedforward(&two) - feedforward(&four)).abs());
            largest = largest.max(feedforward(&two).abs());
        }
        assert!(worst <= 4.0 * f64::EPSILON * largest, "{worst} of {largest}");
        // The feedback part is the plain LQR's either way.
        assert!(relative_error(&four[..5], &two[..5]) < 1e-9, "{two:?} {four:?}");
    }
}
