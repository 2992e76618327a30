//! Recording a run: [`simulate_with`] drives a spec with a given controller ([`crate::run::drive`])
//! and keeps what [`Record`] asks for in a [`Trace`], one entry per sample (states, errors,
//! commands, gains, critics, poles).

use anyhow::Result;
use nalgebra::Complex;

use crate::faults::FaultKind;
use crate::plant::{ContinuousWing, State};
use crate::poles::{closed_loop_poles, discrete_to_continuous};
use crate::policy::{Output, Policy};
use crate::run::{RunSpec, drive, timing};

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

/// The nominal model at `ts`: its continuous-time open-loop poles and its discrete matrices.
pub fn nominal_at(ts: f64) -> (Vec<Complex<f64>>, (crate::plant::Drift, crate::plant::Input)) {
    let model = ContinuousWing::paper().discretize(ts);
    (discrete_to_continuous(&crate::linalg::eigenvalues(&model.0), ts), model)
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
