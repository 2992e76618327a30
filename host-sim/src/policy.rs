//! What the simulator drives: anything that turns a measurement and a reference into a command
//! each tick. The learned controllers of the core and the baselines both implement [`Policy`].

use adaptrack::{Controller, CriticUpdate, RateScale, Scalar};
use nalgebra::SVector;

use crate::plant::State;

/// One tick's output, in `f64` whatever the controller's precision.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Output {
    /// The applied command U_T.
    pub command: f64,
    /// The optimizer's share U.
    pub optimizer: f64,
    /// The tracker's share C.
    pub tracker: f64,
    /// Tracker critic TD error.
    pub tracker_td: f64,
    /// State critic TD error.
    pub optimizer_td: f64,
    /// Status bits (see `adaptrack::Status`).
    pub status: u32,
}

/// A controller the simulator can run.
pub trait Policy {
    /// One sample: state (SI, rad), roll reference (rad), learning-rate scales for this tick.
    fn tick(&mut self, x: &State, reference_rad: f64, rates: RateScale<f64>) -> Output;
    /// The tracker gain (empty if the policy has none).
    fn tracker_gain(&self) -> Vec<f64> {
        Vec::new()
    }
    /// Appends the tracker gain to `out` (what [`Policy::tracker_gain`] returns, without a new
    /// vector every tick).
    fn tracker_gain_into(&self, out: &mut Vec<f64>) {
        out.extend(self.tracker_gain());
    }
    /// The state-feedback gain K of `u = K x` (zero if the policy has none); closed-loop poles are
    /// those of `A + B K`.
    fn optimizer_gain(&self) -> [f64; 5] {
        [0.0; 5]
    }
    /// The tracker critic's weights (row-major upper triangle; empty if none).
    fn tracker_critic(&self) -> Vec<f64> {
        Vec::new()
    }
    /// The state critic's weights (row-major upper triangle; empty if none).
    fn state_critic(&self) -> Vec<f64> {
        Vec::new()
    }
    /// The state critic's value `Gamma^r(z_k) = 1/2 z_k^T H z_k` at the last state-action pair.
    fn state_value(&self) -> Option<f64> {
        None
    }
    /// A snapshot of what the policy learned (None if it cannot make one).
    fn snapshot(&self) -> Option<Vec<u8>> {
        None
    }
    /// Restores a snapshot made by [`Policy::snapshot`].
    fn restore(&mut self, _image: &[u8]) -> anyhow::Result<()> {
        anyhow::bail!("this controller cannot restore a snapshot")
    }
}

fn to_f64<T: Scalar>(x: T) -> f64 {
    x.to_f64()
}

/// The weights of a critic matrix (its upper triangle, in the core's weight order).
fn upper_triangle<T: Scalar, const D: usize>(h: &nalgebra::SMatrix<T, D, D>) -> Vec<f64> {
    let mut w = Vec::with_capacity(D * (D + 1) / 2);
    adaptrack::critic::for_each_upper::<D>(|i, j| w.push(to_f64(h[(i, j)])));
    w
}

impl<T, const NE: usize, const NC: usize, const NS: usize, const DE: usize, UX, UE> Policy
    for Controller<T, 5, 1, 6, NE, NC, NS, DE, UX, UE>
where
    T: Scalar,
    UX: CriticUpdate,
    UE: CriticUpdate,
{
    fn tick(&mut self, x: &State, reference_rad: f64, rates: RateScale<f64>) -> Output {
        let xt = SVector::<T, 5>::from_fn(|i, _| T::from_f64(x[i]));
        let rates = RateScale { critic: T::from_f64(rates.critic), actor: T::from_f64(rates.actor) };
        let r = self.tick_scaled(&xt, T::from_f64(reference_rad), rates);
        Output {
            command: to_f64(r.command[0]),
            optimizer: to_f64(r.optimizer_command[0]),
            tracker: to_f64(r.tracker_command),
            tracker_td: to_f64(r.tracker_td_error),
            optimizer_td: to_f64(r.optimizer_td_error),
            status: r.status.bits(),
        }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.tracker_gain().iter().map(|g| to_f64(*g)).collect()
    }
    fn tracker_gain_into(&self, out: &mut Vec<f64>) {
        out.extend(self.tracker_gain().iter().map(|g| to_f64(*g)));
    }
    fn optimizer_gain(&self) -> [f64; 5] {
        let k = self.optimizer_gain();
        [0, 1, 2, 3, 4].map(|i| to_f64(k[i]))
    }
    fn tracker_critic(&self) -> Vec<f64> {
        upper_triangle(self.tracker().critic_matrix())
    }
    fn state_critic(&self) -> Vec<f64> {
        upper_triangle(self.optimizer().critic_matrix())
    }
    fn state_value(&self) -> Option<f64> {
        let pair = self.optimizer().actor_critic();
        Some(to_f64(pair.critic().value(pair.last_state_action())))
    }
}
