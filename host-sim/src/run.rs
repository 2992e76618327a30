//! Running one experiment: build the plant, the reference and the controller for a [`RunSpec`],
//! tick them together sample by sample, and record a [`Trace`].
//!
//! The loop is the same for every controller and matches the firmware's bit for bit:
//! at each sample k = 0..=N (t = k Ts), read the reference `phi_d(t)` (degrees, converted to rad),
//! tick the controller with the plant's state, record, and step the plant with `U_T`.

use anyhow::{Result, bail};
use nalgebra::{Complex, RealField};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use adaptrack::{ControllerConfig, RateScale};
use flexwing::presets::{self, WingConfig, WingController};

use crate::config_file::Overrides;
use crate::faults::{FaultKind, FaultPlan, PLAUSIBLE_LOWER, PLAUSIBLE_REFERENCE, SATURATION_LIMIT};
use crate::plant::{
    ContinuousWing, DiscreteWing, PaperWing, Plant, State, UncertainWing, paper_initial_state,
};
use crate::poles::{closed_loop_poles, discrete_to_continuous};
use crate::policy::{Output, Policy};
use crate::scenario::{ModeName, Precision, PresetName, Reference, Scenario, ScenarioName};

/// Seeded random streams, one per purpose, so that every controller sees the same plant for a
/// seed whatever it does with the other streams.
#[derive(Clone, Copy, Debug)]
pub enum Stream {
    /// Plant perturbations.
    Plant = 1,
    /// Learning-rate scales.
    Rates = 2,
    /// Probing noise.
    Probing = 3,
    /// Injected faults.
    Faults = 4,
    /// Random initial conditions.
    InitialState = 5,
}

/// The random stream `stream` of `seed`.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64);
    r
}

/// One experiment.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Which controller.
    pub mode: ModeName,
    /// Which scenario.
    pub scenario: ScenarioName,
    /// Which learning preset.
    pub preset: PresetName,
    /// The controller's scalar type.
    pub precision: Precision,
    /// Seed of the random streams.
    pub seed: u64,
    /// Duration in seconds (the scenario's if None).
    pub duration: Option<f64>,
    /// Sample time in seconds (the scenario's if None).
    pub ts: Option<f64>,
    /// Reference (the scenario's if None).
    pub reference: Option<Reference>,
    /// Initial state (the paper's, or the override file's, if None).
    pub initial_state: Option<State>,
    /// Overrides of the preset.
    pub overrides: Overrides,
    /// A fault to inject (see [`crate::faults`]).
    pub fault: Option<FaultKind>,
    /// The Q-learning LQT learner's initial gain `[K_x; K_w]` (zero if None).
    pub initial_gain: Option<Vec<f64>>,
    /// A change of the plant during the run.
    pub change: Option<PlantChange>,
    /// A learner snapshot to start from.
    pub restore: Option<Vec<u8>>,
}

/// Which continuous matrix a [`PlantChange`] scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum ChangedMatrix {
    /// The drift A_c (dynamics changing in flight).
    A,
    /// The input B_c (an actuator losing effectiveness).
    B,
}

/// At `at_s` seconds, scale the continuous A or B of the plant by `factor`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlantChange {
    /// The matrix scaled.
    pub matrix: ChangedMatrix,
    /// The factor.
    pub factor: f64,
    /// When, seconds.
    pub at_s: f64,
}

impl PlantChange {
    /// Parses `b=F@T` or `a=F@T`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let err = || format!("--change takes a=F@T or b=F@T (F a finite factor, T seconds >= 0), got '{s}'");
        let (name, rest) = s.split_once('=').ok_or_else(err)?;
        let (f, t) = rest.split_once('@').ok_or_else(err)?;
        let matrix = match name.trim() {
            "a" | "A" => ChangedMatrix::A,
            "b" | "B" => ChangedMatrix::B,
            _ => return Err(err()),
        };
        let factor: f64 = f.trim().parse().map_err(|_| err())?;
        let at_s: f64 = t.trim().parse().map_err(|_| err())?;
        if !(factor.is_finite() && at_s.is_finite() && at_s >= 0.0) {
            return Err(err());
        }
        Ok(Self { matrix, factor, at_s })
    }

    /// The model after the change.
    pub fn apply(&self, model: &ContinuousWing) -> ContinuousWing {
        match self.matrix {
            ChangedMatrix::A => ContinuousWing { a: model.a * self.factor, b: model.b },
            ChangedMatrix::B => ContinuousWing { a: model.a, b: model.b * self.factor },
        }
    }
}

/// A plant that switches to a changed model at a given sample, keeping its state.
struct ChangingPlant {
    before: Box<dyn Plant>,
    after: Option<DiscreteWing>,
    changed: ContinuousWing,
    ts: f64,
    switch_at: usize,
    k: usize,
}

impl Plant for ChangingPlant {
    fn state(&self) -> State {
        match &self.after {
            Some(p) => p.state(),
            None => self.before.state(),
        }
    }
    fn step(&mut self, u: f64) {
        if self.after.is_none() && self.k >= self.switch_at {
            self.after = Some(DiscreteWing::new(&self.changed, self.ts, self.before.state()));
        }
        self.k += 1;
        match self.after.as_mut() {
            Some(p) => p.step(u),
            None => self.before.step(u),
        }
    }
    fn matrices(&self) -> (crate::plant::Drift, crate::plant::Input) {
        match &self.after {
            Some(p) => p.matrices(),
            None => self.before.matrices(),
        }
    }
}

impl RunSpec {
    /// A spec with the scenario's defaults.
    pub fn new(mode: ModeName, scenario: ScenarioName) -> Self {
        Self {
            mode,
            scenario,
            preset: PresetName::Robust,
            precision: Precision::F64,
            seed: 0,
            duration: None,
            ts: None,
            reference: None,
            initial_state: None,
            overrides: Overrides::default(),
            fault: None,
            initial_gain: None,
            change: None,
            restore: None,
        }
    }
}

/// Poles of the loop at one instant.
#[derive(Clone, Debug)]
pub struct PoleSample {
    /// Time, seconds.
    pub t: f64,
    /// Continuous-time open-loop poles of the plant model used at that tick.
    pub open: Vec<Complex<f64>>,
    /// Continuous-time closed-loop poles of `A + B K` with the optimizer gain at that tick.
    pub closed: Vec<Complex<f64>>,
}

/// Everything recorded in one run, one entry per sample.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Sample time.
    pub ts: f64,
    /// Time of each sample.
    pub t: Vec<f64>,
    /// Roll reference, degrees.
    pub reference_deg: Vec<f64>,
    /// Plant state at each sample (before the command).
    pub x: Vec<State>,
    /// Roll tracking error, degrees.
    pub error_deg: Vec<f64>,
    /// What the controller did.
    pub out: Vec<Output>,
    /// Tracker gain after each tick.
    pub tracker_gain: Vec<Vec<f64>>,
    /// Optimizer gain after each tick.
    pub optimizer_gain: Vec<[f64; 5]>,
    /// Tracker critic weights after each tick (if recorded).
    pub tracker_critic: Vec<Vec<f64>>,
    /// State critic weights after each tick (if recorded).
    pub state_critic: Vec<Vec<f64>>,
    /// State critic value at the last state-action pair after each tick (NaN if none).
    pub state_value: Vec<f64>,
    /// Poles every 100 ms.
    pub poles: Vec<PoleSample>,
    /// Whether a fault was injected into each sample's measurement.
    pub injected: Vec<bool>,
    /// The injected fault, if any.
    pub fault: Option<FaultKind>,
    /// Open-loop poles of the nominal model at this Ts.
    pub nominal_open_loop: Vec<Complex<f64>>,
    /// The nominal discrete model at this Ts (for closed-loop poles of the final gains).
    pub nominal_model: (crate::plant::Drift, crate::plant::Input),
}

/// What to record.
#[derive(Clone, Copy, Debug)]
pub struct Record {
    /// Critic weights every tick.
    pub critics: bool,
    /// Poles every this many seconds (None: never).
    pub poles_every_s: Option<f64>,
}

impl Record {
    /// Everything (for `run` and the figures).
    pub const ALL: Record = Record { critics: true, poles_every_s: Some(0.1) };
    /// Only what the metrics need (for sweeps).
    pub const METRICS: Record = Record { critics: false, poles_every_s: None };
}

/// Applies the spec's fault settings and overrides to a learned controller's configuration.
fn adjust<T: RealField + Copy, const NE: usize, const NC: usize, const NS: usize, const DE: usize>(
    spec: &RunSpec,
    cfg: &mut ControllerConfig<T, 5, 1, 6, NE, NC, NS, DE>,
) -> Result<()> {
    if let Some(fault) = spec.fault {
        let c = |v: f64| -> T { nalgebra::convert(v) };
        cfg.safety.measurement_lower = nalgebra::SVector::<T, 5>::from_fn(|i, _| c(PLAUSIBLE_LOWER[i]));
        cfg.safety.measurement_upper = nalgebra::SVector::<T, 5>::from_fn(|i, _| c(-PLAUSIBLE_LOWER[i]));
        cfg.safety.reference_lower = c(-PLAUSIBLE_REFERENCE);
        cfg.safety.reference_upper = c(PLAUSIBLE_REFERENCE);
        if fault == FaultKind::Saturation {
            cfg.actuator.limits = Some(adaptrack::safety::CommandRange {
                lower: nalgebra::SVector::<T, 1>::new(c(-SATURATION_LIMIT)),
                upper: nalgebra::SVector::<T, 1>::new(c(SATURATION_LIMIT)),
            });
        }
    }
    spec.overrides.apply(cfg)
}

/// The core's mode and algorithm of the spec's learned mode.
fn learned_mode(spec: &RunSpec) -> Result<(adaptrack::Mode, adaptrack::Algorithm)> {
    match spec.mode.learned() {
        Some(m) => Ok(m),
        None => bail!("{} is a baseline, not a learned mode", spec.mode.label()),
    }
}

/// The learned controller's configuration for a spec with the `robust` or `paper` preset.
pub fn learned_config<T: RealField + Copy>(spec: &RunSpec) -> Result<WingConfig<T>> {
    let (mode, algorithm) = learned_mode(spec)?;
    let mut cfg = match spec.preset {
        PresetName::Paper => presets::wing_paper::<T>(mode, algorithm),
        _ => presets::wing_robust::<T>(mode, algorithm),
    };
    adjust(spec, &mut cfg)?;
    Ok(cfg)
}

/// The learned controller's configuration for a spec with the `rls` preset (the mode's
/// algorithm number is ignored: both critics learn by recursive least squares).
pub fn rls_config<T: RealField + Copy>(spec: &RunSpec) -> Result<presets::WingRlsConfig<T>> {
    let (mode, _) = learned_mode(spec)?;
    let mut cfg = presets::wing_rls::<T>(mode);
    adjust(spec, &mut cfg)?;
    Ok(cfg)
}

fn invalid(e: adaptrack::ConfigError) -> anyhow::Error {
    anyhow::anyhow!("invalid configuration: {e}")
}

/// A learned controller in fixed point: the configuration is built (and overridden) in `f64`,
/// then converted value by value ([`adaptrack::ControllerConfig::cast`]).
fn build_fixed<T: adaptrack::Scalar>(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    Ok(match spec.preset {
        PresetName::Rls => Box::new(
            presets::WingRlsController::<T>::try_new(rls_config::<f64>(spec)?.cast::<T>())
                .map_err(invalid)?,
        ),
        _ => {
            Box::new(WingController::<T>::try_new(learned_config::<f64>(spec)?.cast::<T>()).map_err(invalid)?)
        }
    })
}

fn build_learned<T: RealField + Copy>(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    Ok(match spec.preset {
        PresetName::Rls => {
            Box::new(presets::WingRlsController::<T>::try_new(rls_config::<T>(spec)?).map_err(invalid)?)
        }
        _ => Box::new(WingController::<T>::try_new(learned_config::<T>(spec)?).map_err(invalid)?),
    })
}

fn build_qlqt<T: RealField + Copy + adaptrack::SnapshotScalar>(
    spec: &RunSpec,
    ts: f64,
    reference: &Reference,
) -> Result<Box<dyn Policy>> {
    let config = crate::qlqt::wing_config::<T>(ts, reference, spec.initial_gain.as_deref())?;
    let mut policy = crate::qlqt::QlqtPolicy::<T>::new(config, spec.mode == ModeName::QlqtOta)?;
    if let Some(image) = &spec.restore {
        policy.restore(image)?;
    }
    Ok(Box::new(policy))
}

/// The controller of a spec: a learned mode in the spec's precision, or a baseline (always f64).
pub fn build_policy(spec: &RunSpec) -> Result<Box<dyn Policy>> {
    if spec.mode.is_qlqt() {
        let (_, ts, _, _, reference) = timing(spec)?;
        return match spec.precision {
            Precision::F64 => build_qlqt::<f64>(spec, ts, &reference),
            Precision::F32 => build_qlqt::<f32>(spec, ts, &reference),
            _ => bail!("the Q-learning LQT modes run in f64 or f32"),
        };
    }
    if spec.mode.learned().is_some() {
        return match spec.precision {
            Precision::F64 => build_learned::<f64>(spec),
            Precision::F32 => build_learned::<f32>(spec),
            Precision::I32F32 => build_fixed::<adaptrack::fixed_point::Fix64>(spec),
            Precision::I16F16 => build_fixed::<adaptrack::fixed_point::Fix32>(spec),
        };
    }
    let (_, ts, _, _, reference) = timing(spec)?;
    let (pid, fixed3) = crate::baselines::tuning::tuned();
    Ok(match spec.mode {
        ModeName::Lqt => {
            let (a, b) = ContinuousWing::paper().discretize(ts);
            Box::new(crate::baselines::lqt::Lqt::design(&a, &b, ts, &reference)?)
        }
        ModeName::Pid => Box::new(crate::baselines::pid::Pid::new(pid.gains, ts)),
        ModeName::Fixed3 => Box::new(crate::baselines::pid::FixedTaps::new(fixed3.gains)),
        _ => Box::new(crate::baselines::pi_ls::PolicyIterationLs::default()),
    })
}

/// The plant of a spec.
pub fn build_plant(spec: &RunSpec, scenario: &Scenario, ts: f64, x0: State) -> Box<dyn Plant> {
    let base = base_plant(spec, scenario, ts, x0);
    match spec.change {
        Some(change) => Box::new(ChangingPlant {
            before: base,
            after: None,
            changed: change.apply(&ContinuousWing::paper()),
            ts,
            switch_at: (change.at_s / ts).round() as usize,
            k: 0,
        }),
        None => base,
    }
}

fn base_plant(spec: &RunSpec, scenario: &Scenario, ts: f64, x0: State) -> Box<dyn Plant> {
    if scenario.perturbed {
        Box::new(UncertainWing::new(ContinuousWing::paper(), ts, x0, rng(spec.seed, Stream::Plant)))
    } else if ts == flexwing::TS_PAPER {
        Box::new(PaperWing::new(x0))
    } else {
        Box::new(DiscreteWing::new(&ContinuousWing::paper(), ts, x0))
    }
}

/// Runs a spec and records its trace.
pub fn simulate(spec: &RunSpec, record: Record) -> Result<Trace> {
    let mut policy = build_policy(spec)?;
    simulate_with(spec, policy.as_mut(), record)
}

/// One sample as the loop saw it, handed to an observer.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Sample index k.
    pub k: usize,
    /// Time k Ts.
    pub t: f64,
    /// Reference, degrees.
    pub reference_deg: f64,
    /// Plant state before the command.
    pub x: State,
    /// Roll tracking error, degrees.
    pub error_deg: f64,
    /// What the controller did.
    pub out: Output,
    /// A fault was injected into this sample's measurement.
    pub injected: bool,
}

/// The sample time, number of steps, initial state and reference of a spec, checked.
pub fn timing(spec: &RunSpec) -> Result<(Scenario, f64, usize, State, Reference)> {
    let scenario = Scenario::of(spec.scenario);
    let ts = spec.ts.unwrap_or(scenario.ts);
    let duration = spec.duration.unwrap_or(scenario.duration);
    if !(ts.is_finite() && ts > 0.0) {
        bail!("sample time must be positive, got {ts}");
    }
    if !(duration.is_finite() && duration > 0.0) {
        bail!("duration must be positive, got {duration}");
    }
    let steps = (duration / ts).round() as usize;
    if steps == 0 || steps > 50_000_000 {
        bail!("duration {duration} s at Ts {ts} s gives {steps} steps (allowed: 1 to 5e7)");
    }
    let x0 = match spec.initial_state {
        Some(x) => x,
        None => spec.overrides.initial_state()?.unwrap_or_else(paper_initial_state),
    };
    Ok((scenario, ts, steps, x0, spec.reference.unwrap_or(scenario.reference)))
}

/// The simulation loop: at each sample k = 0..=N, read the reference, tick the controller with
/// the plant's state, hand the sample to `observe`, and step the plant with U_T.
pub fn drive(
    spec: &RunSpec,
    policy: &mut dyn Policy,
    mut observe: impl FnMut(&Sample, &dyn Policy, &dyn Plant),
) -> Result<()> {
    let (scenario, ts, steps, x0, reference) = timing(spec)?;
    let mut plant = build_plant(spec, &scenario, ts, x0);
    let mut rates = rng(spec.seed, Stream::Rates);
    let mut faults = spec.fault.map(|f| FaultPlan::new(f, spec.seed, ts, steps));
    for k in 0..=steps {
        let t = k as f64 * ts;
        let reference_deg = reference.deg(t);
        let reference_rad = reference_deg * flexwing::RAD_PER_DEG;
        let x = plant.state();
        let mut measured = x;
        let injected = match faults.as_mut() {
            Some(plan) => {
                plan.corrupt(k, &mut measured);
                plan.injected(k)
            }
            None => false,
        };
        let scale = if scenario.random_rates {
            RateScale { critic: rates.random_range(0.0..2.0), actor: rates.random_range(0.0..2.0) }
        } else {
            RateScale::nominal()
        };
        let out = policy.tick(&measured, reference_rad, scale);
        let error_deg = flexwing::roll_error_deg(reference_rad, &[x[0], x[1], x[2], x[3], x[4]]);
        observe(&Sample { k, t, reference_deg, x, error_deg, out, injected }, &*policy, plant.as_ref());
        plant.step(faults.as_ref().map_or(out.command, |plan| plan.actuate(out.command)));
    }
    Ok(())
}

/// The nominal model at `ts`: its continuous-time open-loop poles and its discrete matrices.
fn nominal_at(ts: f64) -> (Vec<Complex<f64>>, (crate::plant::Drift, crate::plant::Input)) {
    let model = ContinuousWing::paper().discretize(ts);
    (discrete_to_continuous(&crate::linalg::eigenvalues(&model.0), ts), model)
}

/// Runs a spec and returns only its summary: the same as [`simulate`] with [`Record::METRICS`]
/// followed by [`crate::metrics::summarize`], bit for bit, without recording the trace (what
/// sweeps and comparisons run).
pub fn summarize_run(spec: &RunSpec) -> Result<crate::metrics::Summary> {
    let mut policy = build_policy(spec)?;
    let (_, ts, steps, _, _) = timing(spec)?;
    let (open_loop, model) = nominal_at(ts);
    let mut metrics = crate::metrics::RunMetrics::new(ts, steps as f64 * ts, spec.fault, open_loop, model);
    metrics.reserve(steps + 1);
    let mut gain = Vec::new();
    drive(spec, policy.as_mut(), |s, policy, _| {
        gain.clear();
        policy.tracker_gain_into(&mut gain);
        metrics.push(&crate::metrics::Row {
            t: s.t,
            x: &s.x,
            error_deg: s.error_deg,
            out: &s.out,
            injected: s.injected,
            tracker_gain: &gain,
            optimizer_gain: policy.optimizer_gain(),
        });
    })?;
    Ok(metrics.summary(spec))
}

/// Runs a spec with a given controller and records its trace.
pub fn simulate_with(spec: &RunSpec, policy: &mut dyn Policy, record: Record) -> Result<Trace> {
    let (_, ts, steps, _, _) = timing(spec)?;
    let (nominal_open_loop, nominal_model) = nominal_at(ts);
    let pole_every = record.poles_every_s.map(|s| ((s / ts).round() as usize).max(1));
    let mut trace = Trace { ts, nominal_open_loop, nominal_model, fault: spec.fault, ..Trace::default() };
    let n = steps + 1;
    trace.t.reserve(n);
    trace.reference_deg.reserve(n);
    trace.x.reserve(n);
    trace.error_deg.reserve(n);
    trace.out.reserve(n);
    trace.injected.reserve(n);
    trace.tracker_gain.reserve(n);
    trace.optimizer_gain.reserve(n);
    trace.state_value.reserve(n);
    drive(spec, policy, |s, policy, plant| {
        trace.t.push(s.t);
        trace.reference_deg.push(s.reference_deg);
        trace.x.push(s.x);
        trace.error_deg.push(s.error_deg);
        trace.out.push(s.out);
        trace.injected.push(s.injected);
        trace.tracker_gain.push(policy.tracker_gain());
        let k_opt = policy.optimizer_gain();
        trace.optimizer_gain.push(k_opt);
        trace.state_value.push(policy.state_value().unwrap_or(f64::NAN));
        if record.critics {
            trace.tracker_critic.push(policy.tracker_critic());
            trace.state_critic.push(policy.state_critic());
        }
        if let Some(every) = pole_every
            && s.k % every == 0
        {
            let (a, b) = plant.matrices();
            trace.poles.push(PoleSample {
                t: s.t,
                open: discrete_to_continuous(&crate::linalg::eigenvalues(&a), ts),
                closed: closed_loop_poles(&a, &b, &k_opt, ts),
            });
        }
    })?;
    Ok(trace)
}
