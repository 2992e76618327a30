//! The tracker loop: the error memory `E_k = [e_k, e_{k-1}, ..., e_{k-NE+1}]` (optionally with a
//! memory of past tracker commands), the tracker critic `Omega_c` / `Lambda_c` over
//! `z_E = [E_k; C_k]` and the tracker actor `C_k = Omega_a E_k` (a self-tuning discrete PID for
//! NE = 3).
//!
//! Sizes are const generics: NE errors, NC past tracker commands (0 in the paper), NS = NE + NC
//! actor inputs and DE = NS + 1 critic entries (the paper's 4 x 4 critic for NE = 3, NC = 0).
//! The stage cost is the paper's `D(E_k, C_k) = 1/2 (E_k^T S E_k + C_k M C_k)`.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ConfigError, LoopFields, cast_matrix, cast_scalar, finite_scalar, spd};
use crate::critic::{CriticUpdate, Gradient, GradientSettings, UpdateSettings};
use crate::learner::{ActorCritic, LearningSettings};
use crate::linalg::{c, el, pick};
use crate::probing::{Probe, ProbingConfig};

/// Configuration of the tracker loop (C: its critic update's settings).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: crate::config_serde::ConfigScalar, C: serde::Serialize",
            deserialize = "T: crate::config_serde::ConfigScalar, C: serde::de::DeserializeOwned"
        )
    )
)]
pub struct TrackerConfig<
    T,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    C = GradientSettings<T>,
> {
    /// Index i of the tracked entry of the measurement X.
    pub tracked_state: usize,
    /// Scale on the tracking error, `e_k = scale (T_k - X_k[i])`: the tracking-error units per
    /// unit of the measured state (docs/DESIGN.md decision 1).
    pub error_scale: T,
    /// The error weight S (NE x NE, symmetric positive definite), per squared scaled error unit.
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub error_weight: SMatrix<T, NE, NE>,
    /// The tracker command weight M (> 0).
    pub command_weight: T,
    /// How the critic and actor learn.
    pub learning: LearningSettings<T, C>,
    /// The initial critic matrix `Omega_c^0` (DE x DE, symmetric positive definite).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub initial_critic: SMatrix<T, DE, DE>,
    /// The initial actor gain `Omega_a^0` (1 x NS).
    #[cfg_attr(feature = "serde", serde(with = "crate::config_serde::matrix"))]
    pub initial_gain: SMatrix<T, 1, NS>,
    /// Probing noise added to C while learning (None: off; both paper presets).
    pub probing: Option<ProbingConfig<T>>,
}

/// The tracker's field names in configuration errors.
const TRACKER_FIELDS: LoopFields = LoopFields {
    critic_rate: "tracker.learning.critic.rate",
    actor_rate: "tracker.learning.actor_rate",
    discount: "tracker.learning.critic.discount",
    guard: "tracker.learning.control_guard",
    critic_limit: "tracker.learning.critic_limit",
    gain_limit: "tracker.learning.gain_limit",
    initial_critic: "tracker.initial_critic",
    initial_gain: "tracker.initial_gain",
    forgetting: "tracker.learning.critic.forgetting",
    initial_covariance: "tracker.learning.critic.initial_covariance",
    max_covariance_trace: "tracker.learning.critic.max_covariance_trace",
};

/// The tracker loop's learned and remembered state (U: how its critic learns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracker<
    T: Scalar,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    U: CriticUpdate = Gradient,
> {
    pub(crate) pair: ActorCritic<T, NS, 1, DE, U>,
    errors: SVector<T, NE>,
    commands: SVector<T, NC>,
    pub(crate) probe: Probe<T>,
}

impl<T: Scalar, const NE: usize, const NC: usize, const NS: usize, const DE: usize, U: CriticUpdate>
    Tracker<T, NE, NC, NS, DE, U>
{
    /// A tracker at its initial weights with empty (zero) memories.
    pub fn new(config: &TrackerConfig<T, NE, NC, NS, DE, U::Settings<T>>) -> Self {
        const {
            assert!(NE >= 1, "Tracker: at least one error sample");
            assert!(NS == NE + NC, "Tracker: NS must equal NE + NC");
            assert!(DE == NS + 1, "Tracker: DE must equal NS + 1");
        };
        Self {
            pair: ActorCritic::new(config.initial_critic, config.initial_gain, &config.learning.critic),
            errors: SVector::zeros(),
            commands: SVector::zeros(),
            probe: Probe::new(&config.probing),
        }
    }

    /// The actor–critic pair (`Omega_a`, `Omega_c`).
    pub fn actor_critic(&self) -> &ActorCritic<T, NS, 1, DE, U> {
        &self.pair
    }

    /// The current tracker gain `Omega_a` (1 x NS); public as [`crate::Controller::tracker_gain`].
    pub(crate) fn gain(&self) -> &SMatrix<T, 1, NS> {
        self.pair.actor().gain()
    }

    /// The current tracker critic matrix `Omega_c` (DE x DE).
    pub fn critic_matrix(&self) -> &SMatrix<T, DE, DE> {
        self.pair.critic().matrix()
    }

    /// The error memory `E_k`, newest first.
    pub fn errors(&self) -> &SVector<T, NE> {
        &self.errors
    }

    /// The memory of past tracker commands `[C_{k-1}, ..., C_{k-NC}]`.
    pub fn past_commands(&self) -> &SVector<T, NC> {
        &self.commands
    }

    /// The error memory after observing `e`: shifted in, or (when `reseed`) filled with `e` as at
    /// start, `E_0 = [e_0, e_0, e_0]`.
    pub(crate) fn errors_after(&self, e: T, reseed: bool) -> SVector<T, NE> {
        SVector::from_fn(|i, _| {
            let shifted = if i == 0 { e } else { el(&self.errors, i - 1) };
            pick(reseed, e, shifted)
        })
    }

    pub(crate) fn set_errors(&mut self, errors: SVector<T, NE>) {
        self.errors = errors;
    }

    pub(crate) fn set_past_commands(&mut self, commands: SVector<T, NC>) {
        self.commands = commands;
    }

    /// Shifts the applied tracker command into the command memory.
    pub(crate) fn push_command(&mut self, command: T) {
        let old = self.commands;
        self.commands = SVector::from_fn(|i, _| if i == 0 { command } else { el(&old, i - 1) });
    }

    /// The actor input `s_k = [E_k; C_{k-1}, ..., C_{k-NC}]` for the given error memory.
    pub(crate) fn state_with(&self, errors: &SVector<T, NE>) -> SVector<T, NS> {
        SVector::from_fn(|i, _| if i < NE { el(errors, i) } else { el(&self.commands, i - NE) })
    }
}

impl<T: Scalar, const NE: usize, const NC: usize, const NS: usize, const DE: usize, C: UpdateSettings<T>>
    TrackerConfig<T, NE, NC, NS, DE, C>
{
    /// The stage cost `D(E_k, C_k) = 1/2 (E_k^T S E_k + C_k M C_k)`.
    pub fn stage_cost(&self, errors: &SVector<T, NE>, command: T) -> T {
        let half: T = c(0.5);
        half * (errors.dot(&(self.error_weight * errors)) + command * self.command_weight * command)
    }

    /// Checks every value for a plant with `states` measured states, naming the field under
    /// `tracker.`.
    pub(crate) fn validate(&self, states: usize) -> Result<(), ConfigError> {
        if self.tracked_state >= states {
            return Err(ConfigError::OutOfRange("tracker.tracked_state"));
        }
        finite_scalar(self.error_scale, "tracker.error_scale")?;
        if self.error_scale == T::zero() {
            return Err(ConfigError::OutOfRange("tracker.error_scale"));
        }
        spd(&self.error_weight, "tracker.error_weight (S)")?;
        finite_scalar(self.command_weight, "tracker.command_weight (M)")?;
        if self.command_weight <= T::zero() {
            return Err(ConfigError::NotPositive("tracker.command_weight (M)"));
        }
        self.learning.validate(&TRACKER_FIELDS)?;
        self.learning.validate_initial_critic::<DE, NS, 1>(&self.initial_critic, &TRACKER_FIELDS)?;
        self.learning.validate_initial_gain(&self.initial_gain, &TRACKER_FIELDS)?;
        if let Some(p) = &self.probing {
            p.validate("tracker.probing")?;
        }
        Ok(())
    }

    /// The same configuration in another scalar type (each value through `f64`).
    pub fn cast<U: Scalar>(&self) -> TrackerConfig<U, NE, NC, NS, DE, C::Cast<U>> {
        TrackerConfig {
            tracked_state: self.tracked_state,
            error_scale: cast_scalar(self.error_scale),
            error_weight: cast_matrix(&self.error_weight),
            command_weight: cast_scalar(self.command_weight),
            learning: self.learning.cast(),
            initial_critic: cast_matrix(&self.initial_critic),
            initial_gain: cast_matrix(&self.initial_gain),
            probing: self.probing.as_ref().map(ProbingConfig::cast),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::robust_tracker_critic;
    use crate::test_plant::robust;
    use nalgebra::{RowVector3, Vector3};

    #[test]
    fn error_memory_shifts_and_reseeds() {
        let config = robust::<f64>(crate::Mode::TrackerOnly, crate::Algorithm::Modified).tracker;
        let mut tracker: Tracker<f64, 3, 0, 3, 4> = Tracker::new(&config);
        tracker.set_errors(Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(tracker.errors_after(9.0, false), Vector3::new(9.0, 1.0, 2.0));
        assert_eq!(tracker.errors_after(9.0, true), Vector3::new(9.0, 9.0, 9.0));
    }

    #[test]
    fn cost_by_hand() {
        // S = 1e-4 I, M = 1e-4, E = [1, 2, 3], C = 4: 1/2 (1e-4 * 14 + 1e-4 * 16) = 1.5e-3.
        let mut config = robust::<f64>(crate::Mode::TrackerOnly, crate::Algorithm::Modified).tracker;
        config.error_weight = SMatrix::identity() * 1e-4;
        config.command_weight = 1e-4;
        let cost = config.stage_cost(&Vector3::new(1.0, 2.0, 3.0), 4.0);
        assert!((cost - 1.5e-3).abs() < 1e-18);
    }

    #[test]
    fn robust_initial_critic_has_greedy_gain_g() {
        let g = RowVector3::new(1.0, 0.0, 0.0);
        let h = robust_tracker_critic::<f64, 3, 4>(&g);
        let (gain, ok) = crate::critic::QuadraticCritic::new(h).greedy_gain::<3, 1>(1e-8);
        assert!(ok);
        assert_eq!(gain, g);
        let g2 = RowVector3::new(0.7, -0.2, 0.05);
        let h2 = robust_tracker_critic::<f64, 3, 4>(&g2);
        let (gain2, _) = crate::critic::QuadraticCritic::new(h2).greedy_gain::<3, 1>(1e-8);
        assert!((gain2 - g2).abs().max() < 1e-15);
        assert!(crate::linalg::is_spd(&h2));
    }
}
