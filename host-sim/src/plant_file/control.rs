//! The controllers a plant file runs: the Q-learning LQT learner (any n = 1..6, NR = 1..3,
//! NI = 0 or 1, chosen at run time), a fixed linear policy over the learner's augmented state
//! (the model-based LQT, or the learner's final gain frozen) and a PID, all behind one trait.

use anyhow::{Result, anyhow};
use nalgebra::SVector;

use adaptrack::Scalar;
use adaptrack::qlqt::evaluation::Evaluation;
use adaptrack::qlqt::model::ModelEvaluator;
use adaptrack::qlqt::reference::ReferenceMemory;
use adaptrack::qlqt::{LearnerConfig, PolicyGain, QLearner};

use crate::scenario::Precision;

use super::defaults::{LearnerMethod, LearnerSetup};
use super::model::reference_omega;
use super::spec::PlantSpec;
use crate::baselines::augmented::Augmented;

/// One controller in a plant-file run.
pub trait PlantController: Send {
    /// The command for state `x` and reference `r`, and the tick's status bits.
    fn tick(&mut self, x: &[f64], r: f64) -> (f64, u32);
    /// The policy gain in force (the learner's over `[x; w; xi]`, the PID's `[Kp, Ki, Kd]`).
    fn gain(&self) -> Vec<f64>;
}

impl<
    T: Scalar + Send,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
    E: Evaluation<T, NS, NZ> + Send,
> PlantController for QLearner<T, N, NR, NI, NS, NZ, P, E>
{
    fn tick(&mut self, x: &[f64], r: f64) -> (f64, u32) {
        let x = SVector::<T, N>::from_fn(|i, _| T::from_f64(x.get(i).copied().unwrap_or(f64::NAN)));
        let report = QLearner::tick(self, &x, T::from_f64(r));
        (report.command.to_f64(), report.status.bits())
    }
    fn gain(&self) -> Vec<f64> {
        let g = QLearner::gain(self);
        g.state.iter().chain(g.reference.iter()).chain(g.integral.iter()).map(|k| k.to_f64()).collect()
    }
}

/// The learner's configuration for a plant file, in the scalar type `T`.
pub fn learner_config<T: Scalar, const N: usize, const NR: usize, const NI: usize>(
    spec: &PlantSpec,
    setup: &LearnerSetup,
    seed: u32,
) -> Result<LearnerConfig<T, N, NR, NI>> {
    let t = T::from_f64;
    let scales: [T; N] = std::array::from_fn(|i| t(setup.state_scales[i]));
    let k = |i: usize| t(setup.initial_gain.get(i).copied().unwrap_or(0.0));
    let u = setup.command_scale;
    let mut builder = LearnerConfig::<T, N, NR, NI>::builder(t(spec.ts), spec.tracked)
        .state_scales(scales)
        .reference_scale(t(setup.reference_scale))
        .reference_frequency(t(reference_omega(&spec.reference)))
        .command_scale(t(u))
        .weights(t(spec.tracking_weight), t(setup.command_weight))
        .horizon(t(setup.horizon))
        .window(t(setup.window))
        .probing(t(setup.probing * u), t(0.25 * setup.probing * u), seed)
        .probing_frequency(t(setup.probing_frequency))
        .initial_gain(PolicyGain {
            state: nalgebra::SMatrix::from_fn(|_, j| k(j)),
            reference: nalgebra::SMatrix::from_fn(|_, j| k(N + j)),
            integral: nalgebra::SMatrix::from_fn(|_, j| k(N + NR + j)),
        });
    if let Some((lo, hi)) = spec.command_limits {
        builder = builder.command_limits(t(lo), t(hi));
    }
    if NI == 1 {
        // The integral's typical magnitude: the reference scale held for a tenth of the horizon.
        builder = builder.integral(t(setup.integral_weight), t(setup.reference_scale * setup.horizon * 0.1));
    }
    builder.build().map_err(|e| anyhow!("invalid learner configuration: {e}"))
}

fn boxed<
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
    const NQ: usize,
>(
    spec: &PlantSpec,
    setup: &LearnerSetup,
    seed: u32,
    precision: Precision,
) -> Result<(Box<dyn PlantController>, Augmented)> {
    let config = learner_config::<f64, N, NR, NI>(spec, setup, seed)?;
    let augmented = Augmented {
        n: N,
        nr: NR,
        ni: NI,
        tracked: spec.tracked,
        omega: config.reference_frequency,
        ts: spec.ts,
        weights: [config.tracking_weight, config.command_weight, config.integral_weight],
        discount: config.discount(),
    };
    let invalid = |e: adaptrack::ConfigError| anyhow!("invalid learner configuration: {e}");
    type Model<T, const N: usize, const NR: usize, const NS: usize, const NQ: usize> =
        ModelEvaluator<T, N, NR, NS, NQ>;
    let model = setup.method == LearnerMethod::Model;
    let learner: Box<dyn PlantController> = match precision {
        Precision::F64 if model => Box::new(
            QLearner::<f64, N, NR, NI, NS, NZ, P, Model<f64, N, NR, NS, NQ>>::try_new(config)
                .map_err(invalid)?,
        ),
        Precision::F64 => Box::new(QLearner::<f64, N, NR, NI, NS, NZ, P>::try_new(config).map_err(invalid)?),
        Precision::F32 => {
            let config = learner_config::<f32, N, NR, NI>(spec, setup, seed)?;
            if model {
                Box::new(
                    QLearner::<f32, N, NR, NI, NS, NZ, P, Model<f32, N, NR, NS, NQ>>::try_new(config)
                        .map_err(invalid)?,
                )
            } else {
                Box::new(QLearner::<f32, N, NR, NI, NS, NZ, P>::try_new(config).map_err(invalid)?)
            }
        }
        other => anyhow::bail!(
            "the learner on a plant file runs in f64 or f32, not {} (the fixed-point types are the paper's controller's)",
            other.label()
        ),
    };
    Ok((learner, augmented))
}

/// The learner for a plant file in `precision`, and the structure of its augmented state (for
/// the LQT it is compared with, always in f64).
pub fn learner(
    spec: &PlantSpec,
    setup: &LearnerSetup,
    seed: u32,
    precision: Precision,
) -> Result<(Box<dyn PlantController>, Augmented)> {
    macro_rules! learner {
        ($n:literal, $nr:literal, $ni:literal) => {
            boxed::<
                $n,
                $nr,
                $ni,
                { $n + $nr + $ni },
                { $n + $nr + $ni + 1 },
                { ($n + $nr + $ni + 1) * ($n + $nr + $ni + 2) / 2 },
                { $n + 2 },
            >(spec, setup, seed, precision)
        };
    }
    match (spec.n(), setup.nr, setup.ni) {
        (1, 1, 0) => learner!(1, 1, 0),
        (1, 1, 1) => learner!(1, 1, 1),
        (1, 2, 0) => learner!(1, 2, 0),
        (1, 2, 1) => learner!(1, 2, 1),
        (1, 3, 0) => learner!(1, 3, 0),
        (1, 3, 1) => learner!(1, 3, 1),
        (2, 1, 0) => learner!(2, 1, 0),
        (2, 1, 1) => learner!(2, 1, 1),
        (2, 2, 0) => learner!(2, 2, 0),
        (2, 2, 1) => learner!(2, 2, 1),
        (2, 3, 0) => learner!(2, 3, 0),
        (2, 3, 1) => learner!(2, 3, 1),
        (3, 1, 0) => learner!(3, 1, 0),
        (3, 1, 1) => learner!(3, 1, 1),
        (3, 2, 0) => learner!(3, 2, 0),
        (3, 2, 1) => learner!(3, 2, 1),
        (3, 3, 0) => learner!(3, 3, 0),
        (3, 3, 1) => learner!(3, 3, 1),
        (4, 1, 0) => learner!(4, 1, 0),
        (4, 1, 1) => learner!(4, 1, 1),
        (4, 2, 0) => learner!(4, 2, 0),
        (4, 2, 1) => learner!(4, 2, 1),
        (4, 3, 0) => learner!(4, 3, 0),
        (4, 3, 1) => learner!(4, 3, 1),
        (5, 1, 0) => learner!(5, 1, 0),
        (5, 1, 1) => learner!(5, 1, 1),
        (5, 2, 0) => learner!(5, 2, 0),
        (5, 2, 1) => learner!(5, 2, 1),
        (5, 3, 0) => learner!(5, 3, 0),
        (5, 3, 1) => learner!(5, 3, 1),
        (6, 1, 0) => learner!(6, 1, 0),
        (6, 1, 1) => learner!(6, 1, 1),
        (6, 2, 0) => learner!(6, 2, 0),
        (6, 2, 1) => learner!(6, 2, 1),
        (6, 3, 0) => learner!(6, 3, 0),
        (6, 3, 1) => learner!(6, 3, 1),
        (n, nr, ni) => {
            Err(anyhow!("no learner for n = {n}, NR = {nr}, NI = {ni} (n is 1 to 6, NR 1 to 3, NI 0 or 1)"))
        }
    }
}

fn clamp(u: f64, limits: Option<(f64, f64)>) -> (f64, bool) {
    match limits {
        Some((lo, hi)) => {
            let c = u.clamp(lo, hi);
            (c, c != u)
        }
        None => (u, false),
    }
}

/// A fixed policy `u = K [x; w; xi]` in the learner's coordinates (its reference state and its
/// integral of the error, with the learner's anti-windup): the model-based LQT, or the
/// learner's final gain frozen.
#[derive(Clone, Debug)]
pub struct LinearPolicy {
    gain: Vec<f64>,
    aug: Augmented,
    limits: Option<(f64, f64)>,
    memory: ReferenceMemory<f64, 3>,
    integral: f64,
    started: bool,
}

impl LinearPolicy {
    /// The policy with `gain` over the augmented state `aug`.
    pub fn new(gain: Vec<f64>, aug: Augmented, limits: Option<(f64, f64)>) -> Self {
        Self { gain, aug, limits, memory: ReferenceMemory::new(), integral: 0.0, started: false }
    }
}

impl PlantController for LinearPolicy {
    fn tick(&mut self, x: &[f64], r: f64) -> (f64, u32) {
        let a = self.aug;
        self.memory = self.memory.after(r, !self.started);
        self.started = true;
        // The first NR entries of the order-3 state are the order-NR state.
        let w = self.memory.state(1.0 / (a.omega * a.ts));
        let mut u: f64 = (0..a.n).map(|i| self.gain[i] * x[i]).sum();
        u += (0..a.nr).map(|j| self.gain[a.n + j] * w[j]).sum::<f64>();
        if a.ni == 1 {
            u += self.gain[a.n + a.nr] * self.integral;
        }
        let (applied, limited) = clamp(u, self.limits);
        // Conditional integration, as the learner's: while limited, only the unwinding direction.
        let step = a.ts * (r - x[a.tracked]);
        if a.ni == 1 && (!limited || (u - applied) * self.gain[a.n + a.nr] * step < 0.0) {
            self.integral += step;
        }
        (applied, 0)
    }
    fn gain(&self) -> Vec<f64> {
        self.gain.clone()
    }
}

/// A discrete PID on the tracking error (position form, derivative on the error, no kick on the
/// first sample), with conditional integration while the command saturates (anti-windup).
#[derive(Clone, Debug)]
pub struct PlantPid {
    /// `[Kp, Ki, Kd]`.
    pub gains: [f64; 3],
    tracked: usize,
    ts: f64,
    limits: Option<(f64, f64)>,
    integral: f64,
    previous: Option<f64>,
}

impl PlantPid {
    /// A PID with `gains` for `spec`.
    pub fn new(gains: [f64; 3], spec: &PlantSpec) -> Self {
        Self {
            gains,
            tracked: spec.tracked,
            ts: spec.ts,
            limits: spec.command_limits,
            integral: 0.0,
            previous: None,
        }
    }
}

impl PlantController for PlantPid {
    fn tick(&mut self, x: &[f64], r: f64) -> (f64, u32) {
        let e = r - x[self.tracked];
        let previous = self.previous.unwrap_or(e);
        self.previous = Some(e);
        let [kp, ki, kd] = self.gains;
        let step = e * self.ts;
        let raw = kp * e + ki * (self.integral + step) + kd * (e - previous) / self.ts;
        let (u, limited) = clamp(raw, self.limits);
        // Conditional integration: while limited, only the step that unwinds the request.
        if !limited || (raw - u) * ki * step < 0.0 {
            self.integral += step;
        }
        (u, 0)
    }
    fn gain(&self) -> Vec<f64> {
        self.gains.to_vec()
    }
}
