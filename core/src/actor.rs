//! The linear actor: a gain `K` (M x S) acting on a state `s`, `a = K s`, and its gradient step
//! toward the critic's greedy gain (the paper's eqs. `actor1` and `actor2`).
//!
//! It is the tracker gain `Omega_a` / `Lambda_a` (`C_k = Omega_a E_k`) or the optimizer gain
//! `Upsilon_a` / `Delta_a` (`U_k = Upsilon_a X_k`). The step
//! `K <- K - alpha_a (K s - G s) s^T` is the gradient of `1/2 |K s - G s|^2`, where `G s` is the
//! critic's target action `-H_cc^{-1} H_cs s`.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

/// A linear feedback law `a = K s` with M outputs and S inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearActor<T, const M: usize, const S: usize> {
    gain: SMatrix<T, M, S>,
}

impl<T: Scalar, const M: usize, const S: usize> LinearActor<T, M, S> {
    /// An actor with the given gain.
    pub fn new(gain: SMatrix<T, M, S>) -> Self {
        Self { gain }
    }

    /// The gain `K`.
    pub fn gain(&self) -> &SMatrix<T, M, S> {
        &self.gain
    }

    /// Replaces the gain (used to commit a checked step).
    pub fn set_gain(&mut self, gain: SMatrix<T, M, S>) {
        self.gain = gain;
    }

    /// The action `K s`.
    ///
    /// ```
    /// use adaptrack::actor::LinearActor;
    /// use nalgebra::{RowVector3, Vector3};
    /// let actor = LinearActor::new(RowVector3::new(1.0, -1.0, 0.5));
    /// assert_eq!(actor.act(&Vector3::new(2.0, 1.0, 2.0))[0], 2.0);
    /// ```
    pub fn act(&self, s: &SVector<T, S>) -> SVector<T, M> {
        self.gain * s
    }

    /// The candidate gain after one step toward `target` (the greedy gain G) at state `s` with
    /// rate `rate` (already scaled): `K - rate (K - G) s s^T`. Nothing is committed.
    pub fn step(&self, target: &SMatrix<T, M, S>, s: &SVector<T, S>, rate: T) -> SMatrix<T, M, S> {
        let action_error = (self.gain - target) * s;
        self.gain - action_error * s.transpose() * rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{RowVector3, Vector3};

    #[test]
    fn actor_step_by_hand() {
        // K = [1, 0, 0], G = [2, 1, 0], s = [1, 2, 3]: K s = 1, G s = 4, error = -3.
        // K' = K - 0.01 * (-3) * [1, 2, 3] = [1.03, 0.06, 0.09].
        let actor = LinearActor::new(RowVector3::new(1.0, 0.0, 0.0));
        let k = actor.step(&RowVector3::new(2.0, 1.0, 0.0), &Vector3::new(1.0, 2.0, 3.0), 0.01);
        let expected: [f64; 3] = [1.03, 0.06, 0.09];
        for (got, want) in k.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{k}");
        }
    }

    #[test]
    fn actor_step_at_target_is_a_fixed_point() {
        let g = RowVector3::new(0.3, -0.2, 0.1);
        let actor = LinearActor::new(g);
        assert_eq!(actor.step(&g, &Vector3::new(5.0, 6.0, 7.0), 0.5), g);
    }
}
