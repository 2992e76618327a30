//! Probing (exploration) noise: a seeded, decaying excitation added to a loop's command while it
//! learns, so that its critic sees commands that are not exactly `K s` (without it, the basis terms
//! of the command are linear combinations of the others and the cross terms cannot be identified).
//!
//! The noise is uniform in `[-a_k, a_k]` with `a_k = a_0 d^k` over the first `duration_ticks`
//! ticks with good inputs, and zero afterwards or on a faulty tick. It enters the applied command,
//! hence `z_k`, but not `z'_k` (docs/DESIGN.md). The generator is a 32-bit xorshift, advanced every tick
//! whether or not the noise is used, so the tick's work does not depend on the data.

use crate::Scalar;
use nalgebra::SVector;

use crate::config::{ConfigError, cast_scalar, finite_scalar};
use crate::linalg::{c, pick_branch_free};

/// Configuration of a loop's probing noise.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct ProbingConfig<T> {
    /// Initial amplitude `a_0` (command units), >= 0.
    pub amplitude: T,
    /// Per-tick decay factor d in (0, 1].
    pub decay: T,
    /// Number of (good) ticks with noise.
    pub duration_ticks: u32,
    /// Seed of the generator (non-zero).
    pub seed: u32,
}

impl<T: Scalar> ProbingConfig<T> {
    /// Checks the amplitude (finite, not negative), the decay (in (0, 1]) and the seed (not zero),
    /// reporting any problem as `field`.
    pub(crate) fn validate(&self, field: &'static str) -> Result<(), ConfigError> {
        finite_scalar(self.amplitude, field)?;
        finite_scalar(self.decay, field)?;
        if self.amplitude < T::zero() || !(self.decay > T::zero() && self.decay <= T::one()) || self.seed == 0
        {
            return Err(ConfigError::OutOfRange(field));
        }
        Ok(())
    }

    /// The same settings in another scalar type (each value through `f64`).
    pub fn cast<U: Scalar>(&self) -> ProbingConfig<U> {
        ProbingConfig {
            amplitude: cast_scalar(self.amplitude),
            decay: cast_scalar(self.decay),
            duration_ticks: self.duration_ticks,
            seed: self.seed,
        }
    }
}

/// The generator's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe<T> {
    pub(crate) rng: u32,
    pub(crate) amplitude: T,
    pub(crate) ticks: u32,
}

impl<T: Scalar> Probe<T> {
    /// The state at start for `config` (silent if None).
    pub fn new(config: &Option<ProbingConfig<T>>) -> Self {
        match config {
            Some(p) => Self { rng: p.seed | 1, amplitude: p.amplitude, ticks: 0 },
            None => Self { rng: 1, amplitude: T::zero(), ticks: 0 },
        }
    }

    fn next_unit(&mut self) -> T {
        let mut x = self.rng;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.rng = x;
        // 24 random bits to [-1, 1).
        let u = (x >> 8) as f32 / 8_388_608.0 - 1.0;
        c(f64::from(u))
    }

    /// The noise for one tick on M channels; `active` is false on a faulty tick.
    pub(crate) fn sample<const M: usize>(
        &mut self,
        config: &Option<ProbingConfig<T>>,
        active: bool,
    ) -> SVector<T, M> {
        let unit = SVector::<T, M>::from_fn(|_, _| self.next_unit());
        let Some(cfg) = config else { return SVector::zeros() };
        let on = active & (self.ticks < cfg.duration_ticks);
        let noise = unit * self.amplitude;
        self.amplitude = pick_branch_free(on, self.amplitude * cfg.decay, self.amplitude);
        self.ticks = self.ticks.saturating_add(u32::from(on));
        pick_branch_free(on, noise, SVector::zeros())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_decays_stops_and_is_seeded() {
        let cfg = Some(ProbingConfig { amplitude: 2.0, decay: 0.5, duration_ticks: 3, seed: 42 });
        let mut p = Probe::<f64>::new(&cfg);
        let a: Vec<f64> = (0..5).map(|_| p.sample::<1>(&cfg, true)[0]).collect();
        assert!(a[0].abs() <= 2.0 && a[1].abs() <= 1.0 && a[2].abs() <= 0.5);
        assert_eq!(&a[3..], &[0.0, 0.0]);
        let mut q = Probe::<f64>::new(&cfg);
        assert_eq!(q.sample::<1>(&cfg, true)[0], a[0]);
        // A faulty tick gives no noise and does not use up the schedule.
        let mut r = Probe::<f64>::new(&cfg);
        assert_eq!(r.sample::<1>(&cfg, false)[0], 0.0);
        assert_eq!(r.ticks, 0);
        assert_eq!(Probe::<f64>::new(&None).sample::<2>(&None, true), SVector::<f64, 2>::zeros());
    }
}
