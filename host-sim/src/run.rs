//! Running one experiment: a [`RunSpec`] (which controller, scenario, preset, precision, seed,
//! faults, plant change), its plant, and the simulation loop [`drive`], which ticks a given
//! controller and the plant together sample by sample and hands each [`Sample`] to an observer.
//! Recording a trace is [`crate::trace`]'s, choosing the controller [`crate::registry`]'s.
//!
//! The loop is the same for every controller and matches the firmware's bit for bit:
//! at each sample k = 0..=N (t = k Ts), read the reference `phi_d(t)` (degrees, converted to rad),
//! tick the controller with the plant's state, record, and step the plant with `U_T`.

use anyhow::{Result, bail};
use rand::Rng;

use adaptrack::RateScale;

use crate::config_file::Overrides;
use crate::faults::{FaultKind, FaultPlan};
use crate::plant::{
    ContinuousWing, DiscreteWing, PaperWing, Plant, State, UncertainWing, paper_initial_state,
};
use crate::policy::{Output, Policy};
use crate::rng::{Stream, rng};
use crate::scenario::{ModeName, Precision, PresetName, Reference, Scenario, ScenarioName};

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
    /// The Q-learning LQT learner's reference states (2, a level and a rate, if None).
    pub reference_order: Option<usize>,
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
            reference_order: None,
            change: None,
            restore: None,
        }
    }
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
