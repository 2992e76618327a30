//! The reference state `w_k`: what the learner knows of the reference, formed from measured
//! reference samples alone (no model of the reference generator).
//!
//! With the last `NR` samples `r_k, r_{k-1}, ...`, the state is the level and its scaled backward
//! differences, `w_j = Delta^j r_k / (omega Ts)^j` for j = 0..NR: a level and a rate for NR = 2
//! (one sinusoid of angular frequency near `omega`, or a ramp), a level alone for NR = 1 (steps).
//! Any reference that a linear generator of order NR produces is then a linear function of
//! `w_{k+1} = F w_k` for some F the learner never needs to know. Differences rather than raw
//! samples keep the learner's regressor well conditioned at a short sample time: two successive
//! samples of a slow reference are nearly equal, their scaled difference is of the same order as
//! the level.
//!
//! After a restart (the first sample, or the first after a fault) the memory knows one sample;
//! a difference of order j needs j + 1 of them, so until it has them it is taken as zero (the
//! history extrapolated by the polynomial through the known samples) rather than computed from
//! the constant history the restart fills in: from that history the third difference of a
//! sinusoid would be, in the scaled coordinates, its scaled first difference times
//! `1 / (omega Ts)^2`, a kick of thousands of the reference's scale into a policy with NR = 4.

use crate::Scalar;
use nalgebra::SVector;

use crate::linalg::{el, pick};

/// The last NR reference samples, newest first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceMemory<T, const NR: usize> {
    samples: SVector<T, NR>,
    /// The sample before the oldest of `samples` (for the order-NR difference of [`Self::jump`]).
    older: T,
    /// How many of the newest samples were measured since the restart (at most NR): the
    /// differences of order `known` and above are not known yet.
    known: usize,
}

impl<T: Scalar, const NR: usize> ReferenceMemory<T, NR> {
    /// An empty memory (every sample zero).
    pub fn new() -> Self {
        Self { samples: SVector::zeros(), older: T::zero(), known: 0 }
    }

    /// The samples, newest first.
    pub fn samples(&self) -> &SVector<T, NR> {
        &self.samples
    }

    /// The memory after `reference` arrives: shifted by one, or, when `restart` holds (the first
    /// sample, or the first after a fault), filled with it (a constant history).
    pub fn after(&self, reference: T, restart: bool) -> Self {
        let samples = SVector::from_fn(|i, _| {
            let shifted = if i == 0 { reference } else { el(&self.samples, i - 1) };
            pick(restart, reference, shifted)
        });
        let older = pick(restart, reference, el(&self.samples, NR.saturating_sub(1)));
        let known = pick(restart, 1, (self.known + 1).min(NR));
        Self { samples, older, known }
    }

    /// The order-NR difference `Delta^NR r_k / (omega Ts)^NR`, with `inverse_step` as in
    /// [`Self::state`]: of the order of the reference itself for a reference that a generator of
    /// order NR and frequency near omega produces, and huge at a step. The learner treats a value
    /// beyond its threshold as a jump of the reference, which no such generator explains, and
    /// learns nothing from the transitions it touches (up to 2 NR after a step).
    ///
    /// After a restart it is computed from the filled-in constant history (not masked as
    /// [`Self::state`] is): for a moving reference it stands out on the next NR ticks, so the
    /// learner does not learn from the transitions whose state had orders still masked. The
    /// learner relies on that: a masked `w` does not evolve by the generator.
    pub fn jump(&self, inverse_step: T) -> T {
        // Binomial weights: Delta^NR r_k = sum_j (-1)^j C(NR, j) r_{k-j}, j = 0..=NR.
        let mut sum = T::zero();
        let mut binomial = T::one();
        let mut sign = T::one();
        let mut factor = T::one();
        for j in 0..=NR {
            let sample = if j < NR { el(&self.samples, j) } else { self.older };
            sum += sign * binomial * sample;
            // C(NR, j + 1) = C(NR, j) (NR - j) / (j + 1).
            binomial = binomial * T::from_f64((NR - j) as f64) / T::from_f64((j + 1) as f64);
            sign = -sign;
            if j < NR {
                factor *= inverse_step;
            }
        }
        sum * factor
    }

    /// The state `w` (module docs): `w_j = Delta^j r_k / (omega Ts)^j`, where `inverse_step` is
    /// `1 / (omega Ts)`; zero for the orders the memory has too few samples for since its restart.
    pub fn state(&self, inverse_step: T) -> SVector<T, NR> {
        // Repeated backward differences of the samples, in place: after pass j, entry j holds
        // Delta^j r_k (entries below j are final).
        let mut d = self.samples;
        let mut w = SVector::<T, NR>::zeros();
        let mut factor = T::one();
        for j in 0..NR {
            if let Some(slot) = w.get_mut(j) {
                // The first difference of a filled history is zero already (no selection needed,
                // none compiled for NR = 2).
                *slot = pick(j < 2 || j < self.known, el(&d, 0) * factor, T::zero());
            }
            for i in 0..NR.saturating_sub(j + 1) {
                let next = el(&d, i) - el(&d, i + 1);
                if let Some(slot) = d.get_mut(i) {
                    *slot = next;
                }
            }
            factor *= inverse_step;
        }
        w
    }
}

impl<T: Scalar, const NR: usize> Default for ReferenceMemory<T, NR> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_rate_and_curvature_by_hand() {
        let m = ReferenceMemory::<f64, 3>::new().after(1.0, true).after(2.0, false).after(4.0, false);
        assert_eq!(*m.samples(), SVector::<f64, 3>::new(4.0, 2.0, 1.0));
        // Delta r = 2, Delta^2 r = (4 - 2) - (2 - 1) = 1; inverse step 10.
        let w = m.state(10.0);
        assert_eq!(w, SVector::<f64, 3>::new(4.0, 20.0, 100.0));
    }

    #[test]
    fn jumps_stand_out_of_a_generator_of_the_same_order() {
        let (omega, ts) = (0.6283, 1e-3);
        let inv = 1.0 / (omega * ts);
        let mut sine = ReferenceMemory::<f64, 2>::new();
        let mut worst: f64 = 0.0;
        for k in 0..=5000 {
            sine = sine.after(0.4 * (omega * ts * k as f64).sin(), k == 0);
            if k > 2 {
                worst = worst.max(sine.jump(inv).abs());
            }
        }
        assert!(worst < 0.41, "{worst}");
        // A 0.1 step: Delta^2 = 0.1 / (omega Ts)^2 = 2.5e5.
        let step = sine.after(0.5, true).after(0.5, false).after(0.6, false);
        assert!((step.jump(inv) - 0.1 * inv * inv).abs() < 1e-3 * 0.1 * inv * inv);
        // Order 1, by hand: (3 - 1) * 10.
        let m = ReferenceMemory::<f64, 1>::new().after(1.0, true).after(3.0, false);
        assert_eq!(m.jump(10.0), 20.0);
    }

    #[test]
    fn differences_wait_for_their_samples_after_a_restart() {
        // Samples 1, 2, 4, 8 after a restart at 1 (inverse step 10): at the second sample only the
        // first difference is known (the constant history would make the second 1 * 100 and the
        // third 1 * 1000), at the fourth all three: 8 - 4 = 4, 4 - 2 = 2, 2 - 1 = 1.
        let m = ReferenceMemory::<f64, 4>::new().after(1.0, true);
        assert_eq!(m.state(10.0), SVector::<f64, 4>::new(1.0, 0.0, 0.0, 0.0));
        let m = m.after(2.0, false);
        assert_eq!(m.state(10.0), SVector::<f64, 4>::new(2.0, 10.0, 0.0, 0.0));
        let m = m.after(4.0, false);
        assert_eq!(m.state(10.0), SVector::<f64, 4>::new(4.0, 20.0, 100.0, 0.0));
        let m = m.after(8.0, false);
        // Delta^2 = 4 - 2 = 2, Delta^3 = 2 - 1 = 1.
        assert_eq!(m.state(10.0), SVector::<f64, 4>::new(8.0, 40.0, 200.0, 1000.0));
        // Past NR samples the count stays at NR: 16 - 8 = 8, 8 - 4 = 4, 4 - 2 = 2.
        let m = m.after(16.0, false);
        assert_eq!(m.state(10.0), SVector::<f64, 4>::new(16.0, 80.0, 400.0, 2000.0));
        // A fault's restart forgets them again.
        assert_eq!(m.after(3.0, true).state(10.0), SVector::<f64, 4>::new(3.0, 0.0, 0.0, 0.0));
        // A memory that was never restarted knows no difference (the learner always restarts it
        // on its first sample).
        let fresh = ReferenceMemory::<f64, 4>::new().after(2.0, false);
        assert_eq!(fresh.state(10.0), SVector::<f64, 4>::new(2.0, 20.0, 0.0, 0.0));
    }

    #[test]
    fn restart_fills_the_history() {
        let m = ReferenceMemory::<f64, 2>::new().after(3.0, false).after(5.0, true);
        assert_eq!(*m.samples(), SVector::<f64, 2>::new(5.0, 5.0));
        assert_eq!(m.state(100.0), SVector::<f64, 2>::new(5.0, 0.0));
    }

    #[test]
    fn a_sinusoid_gives_level_and_rate_of_unit_scale() {
        // r = sin(omega t) at Ts = 1 ms: w_1 = (r_k - r_{k-1}) / (omega Ts) ~ cos(omega t).
        let (omega, ts) = (0.6283, 1e-3);
        let mut m = ReferenceMemory::<f64, 2>::new();
        for k in 0..=2500 {
            m = m.after((omega * ts * k as f64).sin(), k == 0);
        }
        let w = m.state(1.0 / (omega * ts));
        let t = 2.5;
        assert!((w[0] - (omega * t).sin()).abs() < 1e-12);
        assert!((w[1] - (omega * t).cos()).abs() < 1e-3, "{}", w[1]);
    }
}
