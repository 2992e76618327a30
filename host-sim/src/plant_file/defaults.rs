//! The learner's settings for a plant file: what the file's `[learner]` table says, and for
//! everything it leaves out a default derived from the file's physical quantities and from a
//! bump test (the open-loop step a control engineer would run on the real plant; no model is
//! read). docs/TUNING.md explains each rule.
//!
//! - Reference scale: the largest magnitude of the reference.
//! - Command scale: with a `command_weight` M, a tenth of the command that costs as much as an
//!   error of the reference scale, `0.1 r_scale sqrt(S / M)` (at most half the span of
//!   `command_limits`);
//!   without M, half the span of `command_limits`; without either, the command whose bump moves
//!   the tracked output by the reference scale within the bump time.
//! - Bump: the command scale applied from rest for the bump time, half the reference's time
//!   scale (its shortest step segment, or its period); state scales are each state's largest
//!   magnitude over it, the plant's time constant `T63` the time the output takes to reach
//!   63 % of its largest magnitude.
//! - Probing: lowest sinusoid at 5 times the reference's frequency (2 pi over its time scale),
//!   at least `1 / T63` rad/s and at most a quarter of the Nyquist frequency; amplitude 20 % of
//!   the command scale.
//! - Windows: 2 s, and at least `4 P` samples (P weights to fit).
//! - Horizon: 10 s, and at least 4 `T63`.
//! - Integral action: on for steps (zero steady-state error), off for a sine.
//! - Command weight, when the file does not give it: `M = 0.01 S (r_scale / u_scale)^2` (an
//!   error of the reference scale costs as much as ten times the command scale), the inverse of
//!   the command scale's rule.
//! - Integral weight: the core builder's default, `S_i = 100 S / horizon^2` on an integral
//!   scaled by a tenth of the horizon times the reference scale.

use nalgebra::DVector;

use super::model::SampledPlant;
use super::spec::{PlantFileError, PlantSpec, ReferenceSpec};

/// The learner's settings for one plant file (physical units, seconds).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LearnerSetup {
    /// Reference states NR.
    pub nr: usize,
    /// Integral states NI.
    pub ni: usize,
    /// Typical magnitude of each state.
    pub state_scales: Vec<f64>,
    /// Typical magnitude of the reference.
    pub reference_scale: f64,
    /// Typical magnitude of the command.
    pub command_scale: f64,
    /// Weight M of the squared command.
    pub command_weight: f64,
    /// The plant's time constant from the bump test, seconds.
    pub time_constant: f64,
    /// Lowest probing frequency, rad/s.
    pub probing_frequency: f64,
    /// Probing amplitude at start, a fraction of the command scale.
    pub probing: f64,
    /// Evaluation window, seconds.
    pub window: f64,
    /// Horizon of the discounted cost, seconds.
    pub horizon: f64,
    /// Weight S_i of the squared integral of the error (with integral action).
    pub integral_weight: f64,
    /// Initial policy gain over `[x; w; xi]`.
    pub initial_gain: Vec<f64>,
    /// How the learner evaluates its policies.
    pub method: LearnerMethod,
}

/// How the learner evaluates its policies (`method` in `[learner]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LearnerMethod {
    /// The Bellman rows of the Q-function (`adaptrack::learner_type!`).
    #[default]
    Bellman,
    /// An identified model (`adaptrack::model_learner_type!`).
    Model,
}

impl LearnerMethod {
    /// Its name in a `[learner]` table.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bellman => "bellman",
            Self::Model => "model",
        }
    }

    /// The method a `[learner]` table's `method` names.
    pub fn parse(name: &str) -> Result<Self, PlantFileError> {
        match name {
            "bellman" => Ok(Self::Bellman),
            "model" => Ok(Self::Model),
            other => Err(PlantFileError(format!(
                "`method` in [learner] is \"bellman\" or \"model\", not {other:?}"
            ))),
        }
    }
}

impl LearnerSetup {
    /// Entries of the policy gain, `n + NR + NI`.
    pub fn gain_len(&self) -> usize {
        self.state_scales.len() + self.nr + self.ni
    }
}

/// Result of a bump test: each state's largest magnitude and the output's 63 % time.
fn bump(spec: &PlantSpec, command: f64, duration: f64) -> (Vec<f64>, f64) {
    let mut plant = SampledPlant::new(&spec.a, &spec.b, spec.ts, &DVector::zeros(spec.n()));
    let ticks = ((duration / spec.ts).round() as usize).max(1);
    let mut peaks = vec![0.0f64; spec.n()];
    let mut outputs = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        plant.step(command);
        for (p, x) in peaks.iter_mut().zip(plant.state()) {
            *p = p.max(x.abs());
        }
        outputs.push(plant.state()[spec.tracked].abs());
    }
    let peak = peaks[spec.tracked];
    let t63 = outputs.iter().position(|y| *y >= 0.63 * peak).map_or(duration, |k| (k + 1) as f64 * spec.ts);
    (peaks, t63)
}

/// The settings for `spec`, with `initial_gain` from the command line taking precedence over
/// the file's.
pub fn setup(spec: &PlantSpec, initial_gain: Option<&[f64]>) -> Result<LearnerSetup, PlantFileError> {
    let o = &spec.learner;
    let n = spec.n();
    let nr = spec.reference.order();
    let ni = usize::from(o.integral.unwrap_or(matches!(spec.reference, ReferenceSpec::Steps { .. })));
    let len = n + nr + ni;
    let initial = initial_gain.map(<[f64]>::to_vec).or_else(|| o.initial_gain.clone());
    if let Some(k) = &initial
        && k.len() != len
    {
        return Err(PlantFileError(format!(
            "the initial gain takes {len} numbers ([K_x ({n}); K_w ({nr}); K_i ({ni})]), got {}",
            k.len()
        )));
    }
    let initial_gain = initial.unwrap_or_else(|| vec![0.0; len]);
    let plant = SampledPlant::of(spec);
    let radius = plant.spectral_radius();
    if radius > 1.0 + 1e-9 && initial_gain.iter().all(|k| *k == 0.0) {
        let pole = radius.ln() / spec.ts;
        return Err(PlantFileError(format!(
            "the plant is open-loop unstable (a pole at Re s = {pole:.4} 1/s) and the learner would start from the zero gain: give a stabilising gain with --initial-gain K1,...,K{len} (or `initial_gain` in [learner])"
        )));
    }
    let reference_scale = spec.reference.magnitude();
    let bump_time = 0.5 * spec.reference.time_scale(spec.duration);
    let balanced = spec.command_weight.map(|m| 0.1 * reference_scale * (spec.tracking_weight / m).sqrt());
    let half_span = spec.command_limits.map(|(lo, hi)| 0.5 * (hi - lo));
    let command_scale = match (o.command_scale, balanced, half_span) {
        (Some(u), _, _) => u,
        (None, Some(u), Some(h)) => u.min(h),
        (None, Some(u), None) | (None, None, Some(u)) => u,
        (None, None, None) => {
            let (peaks, _) = bump(spec, 1.0, bump_time);
            let moved = peaks[spec.tracked];
            if !(moved.is_finite() && moved > 0.0) {
                return Err(PlantFileError(
                    "the tracked state does not respond to the command in a bump test: give `command_scale` in [learner]".into(),
                ));
            }
            reference_scale / moved
        }
    };
    let (peaks, time_constant) = bump(spec, command_scale, bump_time);
    let state_scales = match &o.state_scales {
        Some(s) => s.clone(),
        None => peaks
            .iter()
            .zip(spec.x0.iter())
            .map(|(p, x0)| {
                let s = p.max(x0.abs());
                if s.is_finite() && s > 0.0 { s } else { 1.0 }
            })
            .collect(),
    };
    let weights = 4 * ((len + 1) * (len + 2) / 2);
    let horizon = o.horizon.unwrap_or(10.0f64.max(4.0 * time_constant));
    let probing_frequency = (5.0 * spec.reference.frequency(spec.duration)).max(1.0 / time_constant);
    let nyquist = std::f64::consts::PI / spec.ts;
    Ok(LearnerSetup {
        nr,
        ni,
        state_scales,
        reference_scale,
        command_scale,
        command_weight: spec
            .command_weight
            .unwrap_or(0.01 * spec.tracking_weight * (reference_scale / command_scale).powi(2)),
        time_constant,
        probing_frequency: o.probing_frequency.unwrap_or(probing_frequency.min(0.25 * nyquist)),
        probing: o.probing.unwrap_or(0.2),
        window: o.window.unwrap_or(2.0f64.max(weights as f64 * spec.ts)),
        horizon,
        integral_weight: o.integral_weight.unwrap_or(100.0 * spec.tracking_weight / (horizon * horizon)),
        initial_gain,
        method: o.method.as_deref().map_or(Ok(LearnerMethod::default()), LearnerMethod::parse)?,
    })
}
