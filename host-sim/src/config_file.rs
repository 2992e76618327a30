//! TOML overrides of a preset: any weight, rate, initial condition, initial critic or actor, and
//! limit. Unknown keys are an error that names the key.
//!
//! ```toml
//! [tracker]
//! error_weight = 1e-4            # scalar (times I), diagonal list, or full matrix
//! initial_gain = [1.0, 0.0, 0.0]
//! [tracker.learning]
//! critic_rate = 0.05
//! normalized = true
//! [optimizer]
//! state_weight = [0.0625, 25, 25, 100, 100]
//! critic_action = "applied"      # or "own"
//! [plant]
//! initial_state = [40, 1.6, 0.8, -0.8, 0.2]
//! [actuator]
//! lower = -2.0
//! upper = 2.0
//! rate_limit = 0.05
//! [safety]
//! hold_ticks = 20
//! ```

use anyhow::{Context, Result, bail};
use nalgebra::{RealField, SMatrix};
use serde::Deserialize;

use adaptrack::optimizer::CriticAction;
use adaptrack::probing::ProbingConfig;
use adaptrack::safety::{CommandRange, LimitedLearning};
use adaptrack::{ActorStep, ControllerConfig, LearningSettings, Regressor};

use crate::plant::State;

/// A matrix given as a scalar (times the identity), a list (the diagonal, or a row/column vector
/// for gains) or a list of rows.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum MatrixSpec {
    /// `s I`.
    Scalar(f64),
    /// A diagonal (square matrices) or the entries of a vector.
    List(Vec<f64>),
    /// Rows.
    Rows(Vec<Vec<f64>>),
}

impl MatrixSpec {
    fn square<T: RealField + Copy, const D: usize>(&self, key: &str) -> Result<SMatrix<T, D, D>> {
        let m = match self {
            MatrixSpec::Scalar(s) => SMatrix::<f64, D, D>::identity() * *s,
            MatrixSpec::List(d) => {
                if d.len() != D {
                    bail!("{key}: expected {D} diagonal entries, got {}", d.len());
                }
                SMatrix::<f64, D, D>::from_diagonal(&nalgebra::SVector::<f64, D>::from_column_slice(d))
            }
            MatrixSpec::Rows(rows) => {
                if rows.len() != D || rows.iter().any(|r| r.len() != D) {
                    bail!("{key}: expected a {D} x {D} matrix");
                }
                SMatrix::<f64, D, D>::from_fn(|i, j| rows[i][j])
            }
        };
        Ok(m.map(nalgebra::convert))
    }

    fn row<T: RealField + Copy, const C: usize>(&self, key: &str) -> Result<SMatrix<T, 1, C>> {
        let v: Vec<f64> = match self {
            MatrixSpec::Scalar(s) => vec![*s; C],
            MatrixSpec::List(v) => v.clone(),
            MatrixSpec::Rows(rows) if rows.len() == 1 => rows[0].clone(),
            MatrixSpec::Rows(_) => bail!("{key}: expected a list of {C} gains"),
        };
        if v.len() != C {
            bail!("{key}: expected {C} entries, got {}", v.len());
        }
        Ok(SMatrix::<T, 1, C>::from_fn(|_, j| nalgebra::convert(v[j])))
    }
}

/// The regressor names accepted in TOML.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum RegressorName {
    /// `basis(z) - basis(z')`.
    DifferenceOfBases,
    /// `basis(z - z')`.
    BasisOfDifference,
}

/// The critic-action names accepted in TOML.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum CriticActionName {
    /// The optimizer's own command.
    Own,
    /// The whole applied command U_T.
    Applied,
}

/// Overrides of one loop's learning settings.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LearningOverrides {
    /// Algorithm 2 regressor.
    pub regressor: Option<RegressorName>,
    /// Critic rate.
    pub critic_rate: Option<f64>,
    /// Normalise the critic step.
    pub normalized: Option<bool>,
    /// Discount gamma.
    pub discount: Option<f64>,
    /// Actor rate.
    pub actor_rate: Option<f64>,
    /// Guard on the critic's control entry.
    pub control_guard: Option<f64>,
    /// Refuse critic updates that fail the guard.
    pub reject_guard_failure: Option<bool>,
    /// Largest critic entry.
    pub critic_limit: Option<f64>,
    /// Largest gain entry.
    pub gain_limit: Option<f64>,
    /// `gradient` (the paper's actor step) or `toward-greedy`.
    pub actor_step: Option<ActorStepName>,
    /// RLS forgetting factor.
    pub rls_forgetting: Option<f64>,
    /// RLS initial covariance p0.
    pub rls_initial_covariance: Option<f64>,
    /// RLS covariance trace bound.
    pub rls_max_covariance_trace: Option<f64>,
}

/// The actor-step names accepted in TOML.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ActorStepName {
    /// The paper's gradient step.
    Gradient,
    /// A first-order lag toward the greedy gain.
    TowardGreedy,
}

/// Probing noise of one loop.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProbingOverrides {
    /// Initial amplitude (command units); 0 switches the noise off.
    pub amplitude: f64,
    /// Per-tick decay factor.
    pub decay: f64,
    /// Ticks with noise.
    pub duration_ticks: u32,
    /// Seed (non-zero).
    pub seed: u32,
}

impl ProbingOverrides {
    fn to_config<T: RealField + Copy>(self) -> Option<ProbingConfig<T>> {
        (self.amplitude > 0.0).then(|| ProbingConfig {
            amplitude: nalgebra::convert(self.amplitude),
            decay: nalgebra::convert(self.decay),
            duration_ticks: self.duration_ticks,
            seed: self.seed,
        })
    }
}

impl LearningOverrides {
    fn apply<T: RealField + Copy>(&self, s: &mut LearningSettings<T>) {
        if let Some(r) = self.regressor {
            s.critic.regressor = match r {
                RegressorName::DifferenceOfBases => Regressor::DifferenceOfBases,
                RegressorName::BasisOfDifference => Regressor::BasisOfDifference,
            };
        }
        let set = |dst: &mut T, v: Option<f64>| {
            if let Some(v) = v {
                *dst = nalgebra::convert(v);
            }
        };
        set(&mut s.critic.rate, self.critic_rate);
        set(&mut s.critic.discount, self.discount);
        set(&mut s.actor_rate, self.actor_rate);
        set(&mut s.control_guard, self.control_guard);
        set(&mut s.critic_limit, self.critic_limit);
        set(&mut s.gain_limit, self.gain_limit);
        if let Some(n) = self.normalized {
            s.critic.normalized = n;
        }
        if let Some(r) = self.reject_guard_failure {
            s.reject_guard_failure = r;
        }
        if let Some(a) = self.actor_step {
            s.actor_step = match a {
                ActorStepName::Gradient => ActorStep::Gradient,
                ActorStepName::TowardGreedy => ActorStep::TowardGreedy,
            };
        }
        set(&mut s.critic.rls.forgetting, self.rls_forgetting);
        set(&mut s.critic.rls.initial_covariance, self.rls_initial_covariance);
        set(&mut s.critic.rls.max_covariance_trace, self.rls_max_covariance_trace);
    }
}

/// Overrides of the tracker loop.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrackerOverrides {
    /// S (3 x 3; 2 x 2 for the rls preset).
    pub error_weight: Option<MatrixSpec>,
    /// M.
    pub command_weight: Option<f64>,
    /// Error scale (degrees per radian by default).
    pub error_scale: Option<f64>,
    /// Initial critic (4 x 4, also for the rls preset).
    pub initial_critic: Option<MatrixSpec>,
    /// Initial gain (3, also for the rls preset: taps on e_k, e_{k-1}, C_{k-1}).
    pub initial_gain: Option<MatrixSpec>,
    /// Learning settings.
    pub learning: Option<LearningOverrides>,
    /// Probing noise.
    pub probing: Option<ProbingOverrides>,
}

/// Overrides of the optimizer loop.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OptimizerOverrides {
    /// Q (5 x 5).
    pub state_weight: Option<MatrixSpec>,
    /// R.
    pub control_weight: Option<f64>,
    /// What the state critic sees as its action.
    pub critic_action: Option<CriticActionName>,
    /// Initial critic (6 x 6).
    pub initial_critic: Option<MatrixSpec>,
    /// Initial gain (5).
    pub initial_gain: Option<MatrixSpec>,
    /// Learning settings.
    pub learning: Option<LearningOverrides>,
    /// Probing noise.
    pub probing: Option<ProbingOverrides>,
}

/// Overrides of the plant.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantOverrides {
    /// X_0 (5 entries, SI, rad).
    pub initial_state: Option<Vec<f64>>,
}

/// Overrides of the actuator protection.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorOverrides {
    /// Lowest command (with `upper`, enables saturation).
    pub lower: Option<f64>,
    /// Highest command.
    pub upper: Option<f64>,
    /// Largest change per tick.
    pub rate_limit: Option<f64>,
    /// `freeze` (learn nothing from limited samples, the default) or `learn-applied`.
    pub limited_learning: Option<LimitedLearningName>,
}

/// The names of [`LimitedLearning`] accepted in TOML.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LimitedLearningName {
    /// Freeze learning on limited samples.
    Freeze,
    /// Learn from the applied command.
    LearnApplied,
}

/// Overrides of the input checks and the safe command.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SafetyOverrides {
    /// Lowest plausible state values (5).
    pub measurement_lower: Option<Vec<f64>>,
    /// Highest plausible state values (5).
    pub measurement_upper: Option<Vec<f64>>,
    /// Lowest plausible reference, rad.
    pub reference_lower: Option<f64>,
    /// Highest plausible reference, rad.
    pub reference_upper: Option<f64>,
    /// Ticks to hold the last good command.
    pub hold_ticks: Option<u32>,
    /// The neutral command.
    pub neutral_command: Option<f64>,
}

/// The whole override file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// The tracker loop.
    pub tracker: Option<TrackerOverrides>,
    /// The optimizer loop.
    pub optimizer: Option<OptimizerOverrides>,
    /// The plant.
    pub plant: Option<PlantOverrides>,
    /// The actuator.
    pub actuator: Option<ActuatorOverrides>,
    /// The safety settings.
    pub safety: Option<SafetyOverrides>,
}

fn vector5(v: &[f64], key: &str) -> Result<nalgebra::SVector<f64, 5>> {
    if v.len() != 5 {
        bail!("{key}: expected 5 entries, got {}", v.len());
    }
    Ok(nalgebra::SVector::<f64, 5>::from_column_slice(v))
}

impl Overrides {
    /// Reads and parses a TOML file.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_toml(&text).with_context(|| format!("in {}", path.display()))
    }

    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim().replace('\n', " ")))
    }

    /// The initial state, if overridden.
    pub fn initial_state(&self) -> Result<Option<State>> {
        match self.plant.as_ref().and_then(|p| p.initial_state.as_ref()) {
            Some(v) => Ok(Some(vector5(v, "plant.initial_state")?)),
            None => Ok(None),
        }
    }

    /// Applies the overrides to a configuration (validation happens when the controller is built).
    pub fn apply<T: RealField + Copy, const NE: usize, const NC: usize, const NS: usize, const DE: usize>(
        &self,
        cfg: &mut ControllerConfig<T, 5, 1, 6, NE, NC, NS, DE>,
    ) -> Result<()> {
        let c = |x: f64| -> T { nalgebra::convert(x) };
        if let Some(t) = &self.tracker {
            if let Some(m) = &t.error_weight {
                cfg.tracker.error_weight = m.square::<T, NE>("tracker.error_weight")?;
            }
            if let Some(v) = t.command_weight {
                cfg.tracker.command_weight = c(v);
            }
            if let Some(v) = t.error_scale {
                cfg.tracker.error_scale = c(v);
            }
            if let Some(m) = &t.initial_critic {
                cfg.tracker.initial_critic = m.square::<T, DE>("tracker.initial_critic")?;
            }
            if let Some(m) = &t.initial_gain {
                cfg.tracker.initial_gain = m.row::<T, NS>("tracker.initial_gain")?;
            }
            if let Some(l) = &t.learning {
                l.apply(&mut cfg.tracker.learning);
            }
            if let Some(p) = t.probing {
                cfg.tracker.probing = p.to_config();
            }
        }
        if let Some(o) = &self.optimizer {
            if let Some(m) = &o.state_weight {
                cfg.optimizer.state_weight = m.square::<T, 5>("optimizer.state_weight")?;
            }
            if let Some(v) = o.control_weight {
                cfg.optimizer.control_weight = SMatrix::from_element(c(v));
            }
            if let Some(a) = o.critic_action {
                cfg.optimizer.critic_action = match a {
                    CriticActionName::Own => CriticAction::OwnCommand,
                    CriticActionName::Applied => CriticAction::AppliedCommand,
                };
            }
            if let Some(m) = &o.initial_critic {
                cfg.optimizer.initial_critic = m.square::<T, 6>("optimizer.initial_critic")?;
            }
            if let Some(m) = &o.initial_gain {
                cfg.optimizer.initial_gain = m.row::<T, 5>("optimizer.initial_gain")?;
            }
            if let Some(l) = &o.learning {
                l.apply(&mut cfg.optimizer.learning);
            }
            if let Some(p) = o.probing {
                cfg.optimizer.probing = p.to_config();
            }
        }
        if let Some(a) = &self.actuator {
            match (a.lower, a.upper) {
                (Some(lo), Some(hi)) => {
                    cfg.actuator.limits = Some(CommandRange {
                        lower: nalgebra::SVector::<T, 1>::new(c(lo)),
                        upper: nalgebra::SVector::<T, 1>::new(c(hi)),
                    })
                }
                (None, None) => {}
                _ => bail!("actuator: give both `lower` and `upper` to enable saturation"),
            }
            if let Some(r) = a.rate_limit {
                cfg.actuator.rate_limit = Some(nalgebra::SVector::<T, 1>::new(c(r)));
            }
            if let Some(l) = a.limited_learning {
                cfg.actuator.limited_learning = match l {
                    LimitedLearningName::Freeze => LimitedLearning::Freeze,
                    LimitedLearningName::LearnApplied => LimitedLearning::LearnApplied,
                };
            }
        }
        if let Some(s) = &self.safety {
            if let Some(v) = &s.measurement_lower {
                cfg.safety.measurement_lower = vector5(v, "safety.measurement_lower")?.map(nalgebra::convert);
            }
            if let Some(v) = &s.measurement_upper {
                cfg.safety.measurement_upper = vector5(v, "safety.measurement_upper")?.map(nalgebra::convert);
            }
            if let Some(v) = s.reference_lower {
                cfg.safety.reference_lower = c(v);
            }
            if let Some(v) = s.reference_upper {
                cfg.safety.reference_upper = c(v);
            }
            if let Some(v) = s.hold_ticks {
                cfg.safety.hold_ticks = v;
            }
            if let Some(v) = s.neutral_command {
                cfg.safety.neutral_command = nalgebra::SVector::<T, 1>::new(c(v));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::{Algorithm, Mode};
    use flexwing::presets;

    #[test]
    fn overrides_apply() {
        let o = Overrides::from_toml(
            "[tracker]\ninitial_gain = [2, 0, 0]\n[tracker.learning]\ncritic_rate = 0.05\n\
             [optimizer]\nstate_weight = 3.0\n[actuator]\nlower = -1\nupper = 1\n",
        )
        .unwrap();
        let mut cfg = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        o.apply(&mut cfg).unwrap();
        assert_eq!(cfg.tracker.initial_gain[0], 2.0);
        let mut rls = presets::wing_rls::<f64>(Mode::TrackerOnly);
        o.apply(&mut rls).unwrap();
        let too_big = Overrides::from_toml("[tracker]\nerror_weight = [1, 2, 3]\n").unwrap();
        assert!(too_big.apply(&mut rls).is_err(), "a 3 x 3 S does not fit the rls tracker");
        assert_eq!(cfg.tracker.learning.critic.rate, 0.05);
        assert_eq!(cfg.optimizer.state_weight[(4, 4)], 3.0);
        assert!(cfg.actuator.limits.is_some());
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Overrides::from_toml("[tracker]\nbogus_key = 1\n").unwrap_err().to_string();
        assert!(err.contains("bogus_key"), "{err}");
    }

    #[test]
    fn wrong_size_is_named() {
        let o = Overrides::from_toml("[tracker]\ninitial_gain = [1, 2]\n").unwrap();
        let mut cfg = presets::wing_robust::<f64>(Mode::TrackerOnly, Algorithm::Modified);
        let err = o.apply(&mut cfg).unwrap_err().to_string();
        assert!(err.contains("tracker.initial_gain"), "{err}");
    }
}
