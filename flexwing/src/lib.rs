//! The paper's flexible-wing lateral model and its reference trajectories, `no_std` and in `f64`,
//! shared by `host-sim` and the firmware template so that both simulate exactly the same plant.
//!
//! State `X = [v_l, p, r, phi, psi]`: lateral velocity (m/s), roll rate and yaw rate (rad/s), roll
//! and yaw angles (rad). One control, the bar command `U_T`. The discrete model at Ts = 1 ms is the
//! one printed in the paper, `X_{k+1} = A X_k + B U_T`.
//!
//! ```
//! let mut wing = flexwing::Wing::nominal();
//! wing.step(0.0);
//! assert!((wing.state()[3] - (-0.8 + 0.001 * 1.6)).abs() < 1e-12);
//! ```
#![no_std]
#![deny(missing_docs)]

/// Number of states.
pub const STATES: usize = 5;

/// Sample time of the printed discrete model, seconds.
pub const TS_PAPER: f64 = 0.001;

/// Index of the roll angle phi in the state vector.
pub const ROLL: usize = 3;

/// The paper's discrete drift matrix A at Ts = 1 ms (row-major).
pub const A_PAPER: [[f64; STATES]; STATES] = [
    [0.9998, -0.0002, -0.0108, 0.0097, -0.0013],
    [-0.0015, 0.9789, 0.0074, 0.0, 0.0],
    [0.0003, 0.0037, 0.9979, 0.0, 0.0],
    [0.0, 0.0010, 0.0, 1.0000, 0.0],
    [0.0, 0.0, 0.0010, 0.0, 1.0000],
];

/// The paper's discrete input matrix B at Ts = 1 ms.
pub const B_PAPER: [f64; STATES] = [0.0, 0.0036, 0.0004, 0.0, 0.0];

/// The paper's initial condition `X_0 = [40, 1.6, 0.8, -0.8, 0.2]`.
pub const X0_PAPER: [f64; STATES] = [40.0, 1.6, 0.8, -0.8, 0.2];

/// Radians per degree.
pub const RAD_PER_DEG: f64 = core::f64::consts::PI / 180.0;

/// Degrees per radian.
pub const DEG_PER_RAD: f64 = 180.0 / core::f64::consts::PI;

/// The roll tracking error in degrees, `(phi_d - phi) * 180/pi`, from a reference and a state in
/// radians: the one definition every report of tracking error uses (host and firmware alike).
pub fn roll_error_deg(reference_rad: f64, state: &[f64; STATES]) -> f64 {
    (reference_rad - state[ROLL]) * DEG_PER_RAD
}

/// Running sum of squared tracking errors: RMS over all samples pushed so far, accumulated in
/// `f64` in push order and rooted with `libm::sqrt` (bit-identical on every target).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RmsAccumulator {
    sum_sq: f64,
    count: u64,
}

impl RmsAccumulator {
    /// An empty accumulator.
    pub const fn new() -> Self {
        Self { sum_sq: 0.0, count: 0 }
    }

    /// Adds one sample.
    pub fn push(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.count += 1;
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Root mean square of the samples (0 if none).
    pub fn rms(&self) -> f64 {
        if self.count == 0 { 0.0 } else { libm::sqrt(self.sum_sq / self.count as f64) }
    }
}

/// A linear discrete lateral model `X_{k+1} = A X_k + B u`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wing {
    /// Drift matrix (row-major).
    pub a: [[f64; STATES]; STATES],
    /// Input matrix.
    pub b: [f64; STATES],
    state: [f64; STATES],
}

impl Wing {
    /// The paper's model at Ts = 1 ms from the paper's initial condition.
    pub fn nominal() -> Self {
        Self::new(A_PAPER, B_PAPER, X0_PAPER)
    }

    /// A model with the given matrices and initial state.
    pub fn new(a: [[f64; STATES]; STATES], b: [f64; STATES], x0: [f64; STATES]) -> Self {
        Self { a, b, state: x0 }
    }

    /// The current state.
    pub fn state(&self) -> [f64; STATES] {
        self.state
    }

    /// Advances one sample with bar command `u`.
    pub fn step(&mut self, u: f64) {
        self.state = step(&self.a, &self.b, &self.state, u);
    }
}

/// `A x + B u`, summed in index order (the same order on every target, for bit-identical runs).
pub fn step(a: &[[f64; STATES]; STATES], b: &[f64; STATES], x: &[f64; STATES], u: f64) -> [f64; STATES] {
    let mut next = [0.0; STATES];
    for ((out, row), bi) in next.iter_mut().zip(a.iter()).zip(b.iter()) {
        let mut acc = 0.0;
        for (aij, xj) in row.iter().zip(x.iter()) {
            acc += aij * xj;
        }
        *out = acc + bi * u;
    }
    next
}

#[cfg(feature = "learner")]
pub mod learner;

#[cfg(feature = "presets")]
pub mod presets;

/// Reference trajectories for the roll angle, in degrees (convert with [`RAD_PER_DEG`]).
pub mod reference {
    /// The nominal scenario: two opposite turns, `phi_d(t) = 25 sin(2 pi t / 10)` degrees.
    pub fn nominal_deg(t: f64) -> f64 {
        25.0 * libm::sin(2.0 * core::f64::consts::PI * t / 10.0)
    }

    /// The uncertain scenario:
    /// `phi_d(t) = (25 sin(6 pi t / 10) + 15 cos(16 pi t / 10)) e^{-3 t / 10}` degrees.
    pub fn uncertain_deg(t: f64) -> f64 {
        let pi = core::f64::consts::PI;
        (25.0 * libm::sin(6.0 * pi * t / 10.0) + 15.0 * libm::cos(16.0 * pi * t / 10.0))
            * libm::exp(-3.0 * t / 10.0)
    }

    /// A step of `amplitude_deg` degrees at `t_step` seconds.
    pub fn step_deg(t: f64, t_step: f64, amplitude_deg: f64) -> f64 {
        if t >= t_step { amplitude_deg } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_matches_a_hand_product() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let n = step(&A_PAPER, &B_PAPER, &x, 10.0);
        let row1 = -0.0015 + 0.9789 * 2.0 + 0.0074 * 3.0 + 0.036;
        assert!((n[1] - row1).abs() < 1e-15);
    }

    #[test]
    fn rms_and_error() {
        let mut acc = RmsAccumulator::new();
        acc.push(3.0);
        acc.push(-4.0);
        assert!((acc.rms() - 12.5f64.sqrt()).abs() < 1e-15);
        let x = [0.0, 0.0, 0.0, 0.1, 0.0];
        assert!((roll_error_deg(0.2, &x) - 0.1 * DEG_PER_RAD).abs() < 1e-12);
    }

    #[test]
    fn references() {
        assert!((reference::nominal_deg(2.5) - 25.0).abs() < 1e-12);
        assert!((reference::uncertain_deg(0.0) - 15.0).abs() < 1e-12);
        assert_eq!(reference::step_deg(0.5, 1.0, 10.0), 0.0);
        assert_eq!(reference::step_deg(1.0, 1.0, 10.0), 10.0);
    }
}
