//! The Q-learning LQT learner of `adaptrack::qlqt` on the wing: its configuration for the
//! paper's plant, the model-based LQT gain over the same augmented state (for comparison only),
//! the frozen final policy, and what its report ([`crate::qlqt_report`]) measures with (gain error,
//! convergence time).
//!
//! The learner's augmented state is `[x; w]`, `w = [phi_d, (phi_d,k - phi_d,k-1) / (omega Ts)]`
//! (rad), the 8 x 8 critic of the wing; its stage cost is the tracker cost jtrk's
//! (`3 S e_deg^2 + M u^2`), discounted with the LQT baseline's `gamma = 1 - Ts / 10 s`.

use anyhow::{Context, Result, bail};
use nalgebra::{DMatrix, SVector};

use adaptrack::qlqt::{LearnerConfig, PolicyGain, reference::ReferenceMemory};
use adaptrack::{RateScale, Scalar, SnapshotScalar};
pub use flexwing::learner::WingLearner;
use flexwing::presets::{self, WingController};

use crate::baselines::lqt::components;
use crate::linalg::{dare, lqr_gain};
use crate::metrics::{JTRK_M, JTRK_S};
use crate::plant::{ContinuousWing, State};
use crate::policy::{Output, Policy};
use crate::scenario::Reference;

/// Reference states of the wing's learner (a level and a rate: one sinusoid).
pub const NR: usize = 2;
/// Entries of the learner's policy gain, `[K_x (5); K_w (2)]`.
pub const GAIN_LEN: usize = 5 + NR;

/// The angular frequency that scales the reference's rate: the fastest component of the
/// reference, or 2 pi / 10 s (the nominal reference's) when it has none.
pub fn reference_frequency(reference: &Reference) -> f64 {
    let fastest = components(reference).iter().map(|c| c.omega).fold(0.0, f64::max);
    if fastest > 0.0 { fastest } else { 2.0 * std::f64::consts::PI / 10.0 }
}

/// The learner's configuration on the wing at `ts` ([`flexwing::learner::config`], 1 s
/// evaluation windows), with an optional initial gain `[K_x; K_w]` (physical units).
pub fn wing_config<T: Scalar>(
    ts: f64,
    reference: &Reference,
    initial_gain: Option<&[f64]>,
) -> Result<LearnerConfig<T, 5, NR, 0>> {
    let initial: Option<[f64; GAIN_LEN]> = match initial_gain {
        Some(k) => {
            let k: [f64; GAIN_LEN] = k.try_into().map_err(|_| {
                anyhow::anyhow!(
                    "--initial-gain takes {GAIN_LEN} numbers ([K_x (5); K_w (2)]), got {}",
                    k.len()
                )
            })?;
            if k.iter().any(|v| !v.is_finite()) {
                bail!("--initial-gain takes finite numbers");
            }
            Some(k)
        }
        None => None,
    };
    flexwing::learner::config::<T>(ts, reference_frequency(reference), 1.0, initial.as_ref())
        .map_err(|e| anyhow::anyhow!("invalid learner configuration: {e}"))
}

/// The gain `[K_x; K_w]` as a vector of f64.
pub fn gain_vec<T: Scalar>(g: &PolicyGain<T, 5, NR, 0>) -> Vec<f64> {
    g.state.iter().chain(g.reference.iter()).map(|v| v.to_f64()).collect()
}

/// The learner alone, or (`with_tracker`) behind the paper's tracker (STA2, robust preset) until
/// its first gain is adopted.
pub struct QlqtPolicy<T: Scalar> {
    learner: WingLearner<T>,
    tracker: Option<WingController<T>>,
}

impl<T: Scalar + nalgebra::RealField + SnapshotScalar> QlqtPolicy<T> {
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
                learner: WingLearner::<T>::try_new_behind_fallback(config).map_err(invalid)?,
                tracker: Some(tracker),
            })
        } else {
            Ok(Self { learner: WingLearner::<T>::try_new(config).map_err(invalid)?, tracker: None })
        }
    }
}

impl<T: Scalar + nalgebra::RealField + SnapshotScalar> Policy for QlqtPolicy<T> {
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
        let mut image = vec![0u8; WingLearner::<T>::SNAPSHOT_LEN];
        self.learner.snapshot(&mut image).ok()?;
        Some(image)
    }
    fn restore(&mut self, image: &[u8]) -> Result<()> {
        self.learner.restore(image).map_err(|e| anyhow::anyhow!("cannot restore the learner: {e}"))
    }
}

/// A frozen policy `u = K_x x + K_w w` with the learner's reference state.
pub struct FrozenPolicy {
    gain: Vec<f64>,
    memory: ReferenceMemory<f64, NR>,
    inverse_step: f64,
    started: bool,
}

impl FrozenPolicy {
    /// The policy with gain `[K_x; K_w]` at sample time `ts` for `reference`.
    pub fn new(gain: &[f64], ts: f64, reference: &Reference) -> Self {
        Self {
            gain: gain.to_vec(),
            memory: ReferenceMemory::new(),
            inverse_step: 1.0 / (reference_frequency(reference) * ts),
            started: false,
        }
    }
}

impl Policy for FrozenPolicy {
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        self.memory = self.memory.after(reference_rad, !self.started);
        self.started = true;
        let w = self.memory.state(self.inverse_step);
        let u: f64 =
            (0..5).map(|i| self.gain[i] * x[i]).sum::<f64>() + self.gain[5] * w[0] + self.gain[6] * w[1];
        Output { command: u, optimizer: u, ..Output::default() }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.gain.clone()
    }
}

/// The model-based discounted LQT gain `[K_x; K_w]` over the learner's augmented state for the
/// wing `model` at `ts` and a reference that is one sinusoid (or a constant): the reference state
/// `w` then evolves exactly linearly. None for references that NR = 2 cannot represent exactly.
pub fn lqt_gain(model: &ContinuousWing, ts: f64, reference: &Reference) -> Result<Option<Vec<f64>>> {
    let comps = components(reference);
    if comps.len() > 1 || comps.iter().any(|c| c.decay != 0.0) {
        return Ok(None);
    }
    let (a, b) = model.discretize(ts);
    let omega = reference_frequency(reference);
    let h = omega * ts;
    let cs = h.cos();
    let n = 5 + NR;
    let mut aa = DMatrix::<f64>::zeros(n, n);
    for i in 0..5 {
        for j in 0..5 {
            aa[(i, j)] = a[(i, j)];
        }
    }
    if comps.iter().all(|c| c.omega == 0.0) {
        // A constant: w0' = w0, w1' = 0.
        aa[(5, 5)] = 1.0;
    } else {
        // r_{k+1} = 2 cos(h) r_k - r_{k-1}, r_{k-1} = w0 - h w1:
        // w0' = (2 cos h - 1) w0 + h w1, w1' = (w0' - w0) / h.
        aa[(5, 5)] = 2.0 * cs - 1.0;
        aa[(5, 6)] = h;
        aa[(6, 5)] = (2.0 * cs - 2.0) / h;
        aa[(6, 6)] = 1.0;
    }
    let mut bb = DMatrix::<f64>::zeros(n, 1);
    for i in 0..5 {
        bb[(i, 0)] = b[i];
    }
    let mut c = DMatrix::<f64>::zeros(1, n);
    c[(0, 3)] = -flexwing::DEG_PER_RAD;
    c[(0, 5)] = flexwing::DEG_PER_RAD;
    let q = c.transpose() * &c * (3.0 * JTRK_S);
    let r = DMatrix::from_element(1, 1, JTRK_M);
    let gamma = crate::baselines::lqt::discount(ts);
    let p = dare(&aa, &bb, &q, &r, gamma).context("the augmented LQT Riccati equation did not converge")?;
    let k = lqr_gain(&aa, &bb, &r, &p, gamma).context("singular augmented LQT gain")?;
    Ok(Some((0..n).map(|j| k[(0, j)]).collect()))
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
