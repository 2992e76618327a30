//! Frozen error-feedback baselines: a discrete PID on the roll error and the best frozen 3-tap
//! tracker of the paper's structure, `C = K [e_k, e_{k-1}, e_{k-2}]` (errors in degrees).
//!
//! PID (position form, derivative on the error, no filter):
//! `u_k = Kp e_k + Ki Ts sum_{j<=k} e_j + Kd (e_k - e_{k-1}) / Ts`, with `e_{-1} = e_0` (no
//! derivative kick on the first sample).

use adaptrack::RateScale;

use crate::plant::State;
use crate::policy::{Output, Policy};

/// A discrete PID on the roll error in degrees.
#[derive(Clone, Debug)]
pub struct Pid {
    /// Proportional, integral and derivative gains (per degree, per degree-second, per degree/s).
    pub gains: [f64; 3],
    ts: f64,
    integral: f64,
    previous: Option<f64>,
}

impl Pid {
    /// A PID with gains `[Kp, Ki, Kd]` at sample time `ts`.
    pub fn new(gains: [f64; 3], ts: f64) -> Self {
        Self { gains, ts, integral: 0.0, previous: None }
    }
}

fn error_deg(x: &State, reference_rad: f64) -> f64 {
    flexwing::roll_error_deg(reference_rad, &[x[0], x[1], x[2], x[3], x[4]])
}

impl Policy for Pid {
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        let e = error_deg(x, reference_rad);
        let previous = self.previous.unwrap_or(e);
        self.integral += e * self.ts;
        self.previous = Some(e);
        let [kp, ki, kd] = self.gains;
        let u = kp * e + ki * self.integral + kd * (e - previous) / self.ts;
        Output { command: u, tracker: u, ..Output::default() }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.gains.to_vec()
    }
    fn tracker_gain_into(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(&self.gains);
    }
}

/// The paper's tracker structure with frozen gains, `C_k = K E_k`, `E_0 = [e_0, e_0, e_0]`.
#[derive(Clone, Debug)]
pub struct FixedTaps {
    /// The gain K (per degree).
    pub gains: [f64; 3],
    errors: Option<[f64; 3]>,
}

impl FixedTaps {
    /// A frozen 3-tap tracker.
    pub fn new(gains: [f64; 3]) -> Self {
        Self { gains, errors: None }
    }
}

impl Policy for FixedTaps {
    fn tick(&mut self, x: &State, reference_rad: f64, _rates: RateScale<f64>) -> Output {
        let e = error_deg(x, reference_rad);
        let errors = match self.errors {
            None => [e, e, e],
            Some([e0, e1, _]) => [e, e0, e1],
        };
        self.errors = Some(errors);
        let u: f64 = self.gains.iter().zip(errors).map(|(k, e)| k * e).sum();
        Output { command: u, tracker: u, ..Output::default() }
    }
    fn tracker_gain(&self) -> Vec<f64> {
        self.gains.to_vec()
    }
    fn tracker_gain_into(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(&self.gains);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_step_by_hand() {
        let mut pid = Pid::new([2.0, 10.0, 0.001], 0.001);
        let x = State::zeros();
        let r = flexwing::RAD_PER_DEG; // 1 degree
        let u0 = pid.tick(&x, r, RateScale::nominal()).command;
        // e = 1: 2 * 1 + 10 * 0.001 * 1 + 0 = 2.01.
        assert!((u0 - 2.01).abs() < 1e-12);
        let u1 = pid.tick(&x, 2.0 * r, RateScale::nominal()).command;
        // e = 2: 4 + 10 * 0.003 + 0.001 * 1 / 0.001 = 5.03.
        assert!((u1 - 5.03).abs() < 1e-9, "{u1}");
    }

    #[test]
    fn fixed_taps_by_hand() {
        let mut f = FixedTaps::new([1.0, -0.5, 0.25]);
        let x = State::zeros();
        let r = flexwing::RAD_PER_DEG;
        assert!((f.tick(&x, 2.0 * r, RateScale::nominal()).command - 1.5).abs() < 1e-12);
        // E = [4, 2, 2]: 4 - 1 + 0.5 = 3.5.
        assert!((f.tick(&x, 4.0 * r, RateScale::nominal()).command - 3.5).abs() < 1e-12);
    }
}
