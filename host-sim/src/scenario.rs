//! The experiments: modes, presets, precisions, references and the two scenarios of docs/DESIGN.md.

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use adaptrack::{Algorithm, Mode};

/// Which controller runs.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModeName {
    /// Standalone tracker, Algorithm 1.
    Sta1,
    /// Standalone tracker, Algorithm 2.
    Sta2,
    /// Tracker plus optimizer, Algorithm 1.
    Ota1,
    /// Tracker plus optimizer, Algorithm 2.
    Ota2,
    /// Beyond the paper: the optimizer alone (a learned regulator, U_T = U; the tracker is idle),
    /// Algorithm 2 (or RLS with the rls preset). Used with `--reference zero` for the regulator check.
    Regulator,
    /// Baseline: the model-based optimal linear quadratic tracker (knows A, B and the reference).
    Lqt,
    /// Baseline: a discrete PID on the roll error, tuned on the nominal scenario, then frozen.
    Pid,
    /// Baseline: the best frozen 3-tap tracker C = K [e_k, e_{k-1}, e_{k-2}], tuned likewise.
    Fixed3,
    /// Baseline: model-free policy iteration with batch least squares (the paper's comparison).
    PiLs,
    /// Beyond the paper: the Q-learning LQT learner alone (`adaptrack::qlqt`, an 8 x 8 critic
    /// over `[x; w; u]`).
    Qlqt,
    /// Beyond the paper: the paper's tracker (STA2) as the stabilising behaviour with the
    /// Q-learning LQT learner as its optimizer, which takes over once it adopts a gain.
    QlqtOta,
}

impl ModeName {
    /// The four learned modes of the paper, in table order.
    pub const LEARNED: [ModeName; 4] = [ModeName::Sta1, ModeName::Sta2, ModeName::Ota1, ModeName::Ota2];

    /// The Q-learning LQT modes.
    pub const QLQT: [ModeName; 2] = [ModeName::Qlqt, ModeName::QlqtOta];

    /// True for the Q-learning LQT modes.
    pub fn is_qlqt(self) -> bool {
        Self::QLQT.contains(&self)
    }

    /// The four baselines, in table order.
    pub const BASELINES: [ModeName; 4] = [ModeName::Lqt, ModeName::Pid, ModeName::Fixed3, ModeName::PiLs];

    /// The core's mode and algorithm of a learned mode (None for a baseline).
    pub fn learned(self) -> Option<(Mode, Algorithm)> {
        match self {
            ModeName::Sta1 => Some((Mode::TrackerOnly, Algorithm::Direct)),
            ModeName::Sta2 => Some((Mode::TrackerOnly, Algorithm::Modified)),
            ModeName::Ota1 => Some((Mode::TrackerAndOptimizer, Algorithm::Direct)),
            ModeName::Ota2 => Some((Mode::TrackerAndOptimizer, Algorithm::Modified)),
            ModeName::Regulator => Some((Mode::OptimizerOnly, Algorithm::Modified)),
            _ => None,
        }
    }

    /// The name used on the command line and in files.
    pub fn label(self) -> &'static str {
        match self {
            ModeName::Sta1 => "sta1",
            ModeName::Sta2 => "sta2",
            ModeName::Ota1 => "ota1",
            ModeName::Ota2 => "ota2",
            ModeName::Regulator => "regulator",
            ModeName::Lqt => "lqt",
            ModeName::Pid => "pid",
            ModeName::Fixed3 => "fixed3",
            ModeName::PiLs => "pi-ls",
            ModeName::Qlqt => "qlqt",
            ModeName::QlqtOta => "qlqt-ota",
        }
    }
}

/// The learning presets of docs/DESIGN.md.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// The working variant (default): normalised critic steps, difference-of-bases regressor,
    /// tracker critic initialised with greedy gain g = [1, 0, 0] per degree.
    Robust,
    /// The paper as printed: identity critics, zero actors, rate 1e-4 not normalised.
    Paper,
    /// Beyond the paper: recursive-least-squares critics, a tracker state with past commands,
    /// actors lagging toward the greedy gains, decaying probing noise (`flexwing::presets::wing_rls`).
    Rls,
}

impl PresetName {
    /// The name used on the command line and in files.
    pub fn label(self) -> &'static str {
        match self {
            PresetName::Robust => "robust",
            PresetName::Paper => "paper",
            PresetName::Rls => "rls",
        }
    }
}

/// The controller's scalar type.
#[derive(ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// 64-bit floats (default, for reproduction).
    #[default]
    F64,
    /// 32-bit floats (what the firmware runs).
    F32,
    /// Fixed point, I32F32 in 64 bits (`adaptrack::fixed_point::Fix64`): for MCUs without an FPU.
    #[value(name = "i32f32")]
    #[serde(rename = "i32f32")]
    I32F32,
    /// Fixed point, I16F16 in 32 bits (`adaptrack::fixed_point::Fix32`): too narrow for the
    /// normalised critic step; kept to show where it fails.
    #[value(name = "i16f16")]
    #[serde(rename = "i16f16")]
    I16F16,
}

impl Precision {
    /// The name used on the command line and in files.
    pub fn label(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
            Precision::I32F32 => "i32f32",
            Precision::I16F16 => "i16f16",
        }
    }
}

/// The two scenarios of the paper.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioName {
    /// Ts = 1 ms, 10 s, the paper's A and B, `phi_d = 25 sin(2 pi t / 10)` degrees.
    Nominal,
    /// Ts = 5 ms, 10 s, A_c and B_c perturbed every tick, learning rates scaled by U(0, 2) per tick,
    /// `phi_d = (25 sin(6 pi t/10) + 15 cos(16 pi t/10)) e^(-3t/10)` degrees.
    Uncertain,
}

impl ScenarioName {
    /// The name used on the command line and in files.
    pub fn label(self) -> &'static str {
        match self {
            ScenarioName::Nominal => "nominal",
            ScenarioName::Uncertain => "uncertain",
        }
    }
}

/// The references selectable on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceName {
    /// `25 sin(2 pi t / 10)` degrees.
    Nominal,
    /// `(25 sin(6 pi t/10) + 15 cos(16 pi t/10)) e^(-3t/10)` degrees.
    Uncertain,
    /// A 10-degree step at t = 1 s.
    Step,
    /// Zero (a regulator run).
    Zero,
}

impl ReferenceName {
    /// The trajectory.
    pub fn reference(self) -> Reference {
        match self {
            ReferenceName::Nominal => Reference::Nominal,
            ReferenceName::Uncertain => Reference::Uncertain,
            ReferenceName::Step => Reference::Step { at_s: 1.0, amplitude_deg: 10.0 },
            ReferenceName::Zero => Reference::Zero,
        }
    }
}

/// A roll reference trajectory, in degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Reference {
    /// The nominal sinusoid.
    Nominal,
    /// The uncertain scenario's damped two-tone trajectory.
    Uncertain,
    /// A step of `amplitude_deg` at `at_s`.
    Step {
        /// Time of the step, seconds.
        at_s: f64,
        /// Height of the step, degrees.
        amplitude_deg: f64,
    },
    /// Zero (a regulator run).
    Zero,
}

impl Reference {
    /// The reference at time `t`, degrees.
    pub fn deg(&self, t: f64) -> f64 {
        match *self {
            Reference::Nominal => flexwing::reference::nominal_deg(t),
            Reference::Uncertain => flexwing::reference::uncertain_deg(t),
            Reference::Step { at_s, amplitude_deg } => flexwing::reference::step_deg(t, at_s, amplitude_deg),
            Reference::Zero => 0.0,
        }
    }
}

/// Everything fixed by a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scenario {
    /// Which scenario.
    pub name: ScenarioName,
    /// Sample time, seconds.
    pub ts: f64,
    /// Default duration, seconds.
    pub duration: f64,
    /// The reference.
    pub reference: Reference,
    /// Perturb A_c and B_c every tick.
    pub perturbed: bool,
    /// Scale the learning rates by U(0, 2) every tick.
    pub random_rates: bool,
}

impl Scenario {
    /// The scenario of a name.
    pub fn of(name: ScenarioName) -> Self {
        match name {
            ScenarioName::Nominal => Scenario {
                name,
                ts: flexwing::TS_PAPER,
                duration: 10.0,
                reference: Reference::Nominal,
                perturbed: false,
                random_rates: false,
            },
            ScenarioName::Uncertain => Scenario {
                name,
                ts: 0.005,
                duration: 10.0,
                reference: Reference::Uncertain,
                perturbed: true,
                random_rates: true,
            },
        }
    }
}
