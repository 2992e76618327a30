//! Fault scenarios: what goes wrong with the sensors or the actuator, injected into a run.
//!
//! All faults are on the roll-angle sensor (the tracked state), seeded from [`Stream::Faults`]:
//! - `dropout`: 4 bursts of 50 ms of NaN readings, starting at random times in [1 s, 8 s];
//! - `stuck`: the reading frozen at its last value for 0.5 s, from a random time in [2 s, 7 s];
//! - `spike`: 10 single-sample outliers of +-10 rad (far outside any roll angle), at random times
//!   in [1 s, 9 s];
//! - `saturation`: the actuator clipped to +-5 (the nominal transient asks for about 30) for the
//!   whole run, for every controller (the learned ones are told the limit, so their critics see the
//!   applied command).
//!
//! Fault runs also give the learned controllers plausible input ranges (|v_l| <= 200 m/s,
//! |p|, |r| <= 20 rad/s, |phi| <= pi, |psi| <= 4 pi, |reference| <= 1.5 rad), so that an outlier
//! is recognised as a fault.

use clap::ValueEnum;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::plant::State;
use crate::rng::{Stream, rng};

/// Which fault to inject.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// NaN bursts on the roll sensor.
    Dropout,
    /// The roll sensor frozen.
    Stuck,
    /// Outliers on the roll sensor.
    Spike,
    /// A tight actuator limit.
    Saturation,
}

impl FaultKind {
    /// The name used on the command line and in files.
    pub fn label(self) -> &'static str {
        match self {
            FaultKind::Dropout => "dropout",
            FaultKind::Stuck => "stuck",
            FaultKind::Spike => "spike",
            FaultKind::Saturation => "saturation",
        }
    }
}

/// The actuator limit of the `saturation` fault.
pub const SATURATION_LIMIT: f64 = 5.0;

/// Plausible lower bounds of the wing's states in fault runs (the upper bounds are their negatives).
pub const PLAUSIBLE_LOWER: [f64; 5] =
    [-200.0, -20.0, -20.0, -std::f64::consts::PI, -4.0 * std::f64::consts::PI];

/// Plausible bound of the roll reference (rad) in fault runs.
pub const PLAUSIBLE_REFERENCE: f64 = 1.5;

/// When and how a fault is injected in one run.
#[derive(Clone, Debug)]
pub struct FaultPlan {
    /// The fault.
    pub kind: FaultKind,
    /// Sample windows `[start, end)` in which the sensor is corrupted (empty for saturation).
    pub windows: Vec<(usize, usize)>,
    /// Signs of the spikes, one per window.
    signs: Vec<f64>,
    frozen: Option<f64>,
}

impl FaultPlan {
    /// The plan of `kind` for a run of `steps` samples at `ts`, drawn from `seed`.
    pub fn new(kind: FaultKind, seed: u64, ts: f64, steps: usize) -> Self {
        let mut r = rng(seed, Stream::Faults);
        let at = |s: f64| (s / ts).round() as usize;
        let mut windows = Vec::new();
        let mut signs = Vec::new();
        match kind {
            FaultKind::Dropout => {
                // Four bursts in four equal slices of [1 s, 8 s], so they never overlap.
                for i in 0..4 {
                    let slice = 1.0 + 1.75 * i as f64;
                    let start = at(slice + r.random_range(0.0..1.7));
                    windows.push((start, start + at(0.05).max(1)));
                }
            }
            FaultKind::Stuck => {
                let start = at(r.random_range(2.0..7.0));
                windows.push((start, start + at(0.5).max(1)));
            }
            FaultKind::Spike => {
                for i in 0..10 {
                    let start = at(1.0 + 0.8 * i as f64 + r.random_range(0.0..0.79));
                    windows.push((start, start + 1));
                    signs.push(if r.random_bool(0.5) { 1.0 } else { -1.0 });
                }
            }
            FaultKind::Saturation => {}
        }
        windows.retain(|(s, _)| *s <= steps);
        Self { kind, windows, signs, frozen: None }
    }

    /// True if sample k is inside an injection window.
    pub fn injected(&self, k: usize) -> bool {
        self.windows.iter().any(|(s, e)| k >= *s && k < *e)
    }

    /// Corrupts the measurement of sample k (the plant's true state is untouched).
    pub fn corrupt(&mut self, k: usize, x: &mut State) {
        let window = self.windows.iter().position(|(s, e)| k >= *s && k < *e);
        match (self.kind, window) {
            (FaultKind::Dropout, Some(_)) => x[3] = f64::NAN,
            (FaultKind::Stuck, Some(_)) => x[3] = *self.frozen.get_or_insert(x[3]),
            (FaultKind::Spike, Some(i)) => x[3] = 10.0 * self.signs.get(i).copied().unwrap_or(1.0),
            _ => {}
        }
    }

    /// The command the plant receives (clipped for the saturation fault).
    pub fn actuate(&self, u: f64) -> f64 {
        match self.kind {
            FaultKind::Saturation if u.is_finite() => u.clamp(-SATURATION_LIMIT, SATURATION_LIMIT),
            _ => u,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_are_seeded_and_inside_the_run() {
        for kind in [FaultKind::Dropout, FaultKind::Stuck, FaultKind::Spike] {
            let a = FaultPlan::new(kind, 7, 1e-3, 10_000);
            let b = FaultPlan::new(kind, 7, 1e-3, 10_000);
            assert_eq!(a.windows, b.windows);
            assert!(!a.windows.is_empty());
            assert!(a.windows.iter().all(|(s, e)| s < e && *e <= 10_000));
        }
        assert_ne!(
            FaultPlan::new(FaultKind::Spike, 1, 1e-3, 10_000).windows,
            FaultPlan::new(FaultKind::Spike, 2, 1e-3, 10_000).windows
        );
    }

    #[test]
    fn stuck_freezes_the_first_value() {
        let mut p = FaultPlan::new(FaultKind::Stuck, 0, 1e-3, 10_000);
        let (s, _) = p.windows[0];
        let mut x = State::zeros();
        x[3] = 0.3;
        p.corrupt(s, &mut x);
        let mut y = State::zeros();
        y[3] = 0.5;
        p.corrupt(s + 1, &mut y);
        assert_eq!(y[3], 0.3);
    }
}
