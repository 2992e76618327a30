//! The model-based optimal linear quadratic tracker (LQT): it knows the nominal A and B and the
//! reference's generator, and is the physical limit for linear tracking on this plant.
//!
//! The state is augmented with a generator of the reference, `w_{k+1} = F w_k`, `phi_d = c^T w`
//! (two states per damped sinusoid: `amp e^{-sigma t} [sin(omega t + phase), cos(...)]`). The
//! stage cost is the tracker cost jtrk's, `1/2 (3 S e_deg^2 + M u^2)`, S = M = 1e-4, and the
//! discounted DARE (discount `gamma = 1 - Ts / 10 s`: 0.9999 at 1 ms, 0.9995 at 5 ms, a horizon as
//! long as the run; the reference generator is not stabilisable, so gamma < 1 is needed) gives
//! `u = K_x x + K_w w`.

use anyhow::{Context, Result};
use nalgebra::DMatrix;

use adaptrack::RateScale;

use crate::linalg::{dare, dare_residual, lqr_gain};
use crate::metrics::{JTRK_M, JTRK_S};
use crate::plant::{Drift, Input, State};
use crate::policy::{Output, Policy};
use crate::scenario::Reference;

/// One damped sinusoid `amp e^{-decay t} sin(omega t + phase)` (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Component {
    /// Amplitude, rad.
    pub amp: f64,
    /// Angular frequency, rad/s.
    pub omega: f64,
    /// Phase, rad.
    pub phase: f64,
    /// Decay rate, 1/s.
    pub decay: f64,
    /// Active from this time (a step), s.
    pub from: f64,
}

impl Component {
    fn state(&self, t: f64) -> [f64; 2] {
        if t < self.from {
            return [0.0, 0.0];
        }
        let m = self.amp * (-self.decay * t).exp();
        let th = self.omega * t + self.phase;
        [m * th.sin(), m * th.cos()]
    }
}

/// The generator components of a reference.
pub fn components(reference: &Reference) -> Vec<Component> {
    let d = flexwing::RAD_PER_DEG;
    let pi = std::f64::consts::PI;
    match *reference {
        Reference::Nominal => {
            vec![Component { amp: 25.0 * d, omega: 2.0 * pi / 10.0, phase: 0.0, decay: 0.0, from: 0.0 }]
        }
        Reference::Uncertain => vec![
            Component { amp: 25.0 * d, omega: 6.0 * pi / 10.0, phase: 0.0, decay: 0.3, from: 0.0 },
            Component { amp: 15.0 * d, omega: 16.0 * pi / 10.0, phase: pi / 2.0, decay: 0.3, from: 0.0 },
        ],
        Reference::Step { at_s, amplitude_deg } => {
            vec![Component { amp: amplitude_deg * d, omega: 0.0, phase: pi / 2.0, decay: 0.0, from: at_s }]
        }
        Reference::Zero => Vec::new(),
    }
}

/// The discount the LQT uses at sample time `ts`.
pub fn discount(ts: f64) -> f64 {
    1.0 - ts / 10.0
}

/// The designed tracker.
#[derive(Clone, Debug)]
pub struct Lqt {
    kx: [f64; 5],
    kw: Vec<f64>,
    components: Vec<Component>,
    ts: f64,
    k: usize,
    /// Relative residual of the Riccati equation at the solution.
    pub residual: f64,
}

impl Lqt {
    /// Designs the LQT for the discrete model (a, b) at `ts` and the given reference.
    pub fn design(a: &Drift, b: &Input, ts: f64, reference: &Reference) -> Result<Self> {
        let components = components(reference);
        let nw = 2 * components.len();
        let n = 5 + nw;
        let mut aa = DMatrix::<f64>::zeros(n, n);
        for i in 0..5 {
            for j in 0..5 {
                aa[(i, j)] = a[(i, j)];
            }
        }
        for (c, comp) in components.iter().enumerate() {
            let th = comp.omega * ts;
            let g = (-comp.decay * ts).exp();
            let o = 5 + 2 * c;
            // [s, c] -> g [s cos + c sin, c cos - s sin]
            aa[(o, o)] = g * th.cos();
            aa[(o, o + 1)] = g * th.sin();
            aa[(o + 1, o)] = -g * th.sin();
            aa[(o + 1, o + 1)] = g * th.cos();
        }
        let mut bb = DMatrix::<f64>::zeros(n, 1);
        for i in 0..5 {
            bb[(i, 0)] = b[i];
        }
        // e_deg = DEG (sum of sin states - phi).
        let mut c = DMatrix::<f64>::zeros(1, n);
        c[(0, 3)] = -flexwing::DEG_PER_RAD;
        for k in 0..components.len() {
            c[(0, 5 + 2 * k)] = flexwing::DEG_PER_RAD;
        }
        let q = c.transpose() * &c * (3.0 * JTRK_S);
        let r = DMatrix::from_element(1, 1, JTRK_M);
        let gamma = discount(ts);
        let p = dare(&aa, &bb, &q, &r, gamma).context("the LQT Riccati equation did not converge")?;
        let residual = dare_residual(&aa, &bb, &q, &r, &p, gamma);
        let k = lqr_gain(&aa, &bb, &r, &p, gamma).context("singular LQT gain")?;
        Ok(Self {
            kx: [k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(0, 3)], k[(0, 4)]],
            kw: (5..n).map(|j| k[(0, j)]).collect(),
            components,
            ts,
            k: 0,
            residual,
        })
    }
}

impl Policy for Lqt {
    fn tick(&mut self, x: &State, _reference_rad: f64, _rates: RateScale<f64>) -> Output {
        let t = self.k as f64 * self.ts;
        self.k += 1;
        let mut u: f64 = (0..5).map(|i| self.kx[i] * x[i]).sum();
        for (c, comp) in self.components.iter().enumerate() {
            let w = comp.state(t);
            u += self.kw[2 * c] * w[0] + self.kw[2 * c + 1] * w[1];
        }
        Output { command: u, optimizer: u, ..Output::default() }
    }
    fn optimizer_gain(&self) -> [f64; 5] {
        self.kx
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::paper_matrices;

    #[test]
    fn generator_reproduces_the_references() {
        for reference in
            [Reference::Nominal, Reference::Uncertain, Reference::Step { at_s: 1.0, amplitude_deg: 10.0 }]
        {
            let comps = components(&reference);
            for k in 0..2000 {
                let t = k as f64 * 0.005;
                let from_generator: f64 = comps.iter().map(|c| c.state(t)[0]).sum();
                let want = reference.deg(t) * flexwing::RAD_PER_DEG;
                assert!((from_generator - want).abs() < 1e-12, "{reference:?} t={t}");
            }
        }
    }

    #[test]
    fn lqt_solves_its_riccati_equation_and_stabilises() {
        let (a, b) = paper_matrices();
        let lqt = Lqt::design(&a, &b, 1e-3, &Reference::Nominal).unwrap();
        assert!(lqt.residual < 1e-9, "residual {}", lqt.residual);
        let poles = crate::poles::closed_loop_poles(&a, &b, &lqt.kx, 1e-3);
        assert!(poles.iter().all(|p| p.re < 0.0), "{poles:?}");
    }
}
