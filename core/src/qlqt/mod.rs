//! Beyond the paper: a learner that converges to the optimal tracking law, by Q-learning of the
//! discounted linear-quadratic tracker (LQT) on an augmented state, with no model of the plant or
//! of the reference.
//!
//! # The problem it solves
//! Plant `x_{k+1} = A x_k + B u_k` (unknown), tracked output `y_k = x_k[i]`, reference `r_k`.
//! The learner forms, from measurements alone, the augmented state
//! `s_k = [x_k; w_k; xi_k]`: the measured state, a reference state `w_k` of NR entries (the level
//! of the reference and its scaled differences, [`mod@reference`]) and, with NI = 1, the integral of
//! the error `xi_{k+1} = xi_k + Ts (r_k - y_k)` for zero steady-state error on steps. If the
//! reference comes from a linear generator of order NR, `s` evolves linearly,
//! `s_{k+1} = T s_k + B_1 u_k`, and the discounted cost
//! `sum_k gamma^k (S e_k^2 + M u_k^2 + S_i xi_k^2)`, `gamma = 1 - Ts / tau`, has a quadratic
//! Q-function `Q(s, u) = z^T H z` over `z = [s; u]` (NZ = N + NR + NI + 1; 8 x 8 for the paper's
//! 5-state example with NR = 2). The optimal policy is `u = K s` with `K = -H_uu^{-1} H_us`: feedback on
//! the state plus feedforward of the reference (the LQT gain).
//!
//! # How it learns (policy iteration, evaluated by least squares)
//! - **Evaluate** the policy in force, `K_j`, over a window of ticks (as long as the annealed
//!   horizon in force, growing with it to the configured window): every transition gives one
//!   row of the Bellman equation `w . (basis(z_k) - gamma basis(z'_{k+1})) = c_k`, linear in the
//!   P = NZ (NZ + 1) / 2 entries `w` of H. `z_k` holds the command as applied (with probing),
//!   `z'_{k+1} = [s_{k+1}; K_j s_{k+1}]` the policy's: this is Q-learning, so the probing excites
//!   the regressor without biasing the estimate. The rows are solved in square-root form
//!   ([`evaluator`]): well conditioned enough for `f32` at a 1 ms sample time.
//! - **Improve** at the end of each window: the candidate `K_{j+1} = -H_uu^{-1} H_us` is adopted
//!   only when the command's weights (`H_us`, `H_uu`) are finite, `H_uu` positive, the gain
//!   bounded, the window excited enough and fitted by a quadratic; a running cost reverts a gain
//!   that does worse than the last good one ([`supervisor`]).
//! - **Probe** with a seeded signal in the command ([`probing`]: half noise, half sinusoids), whose
//!   amplitude halves each time the gain has converged (down to a floor), doubles when a window
//!   is not excited enough, and returns to the configured amplitude after a revert.
//! - **Settle** once successive gains agree ([`supervisor`]): the gain is held and the probing
//!   decays below the floor (to zero by default), so the converged law tracks as the LQT does;
//!   a window whose cost rises past a factor of the settled cost (the plant changed) releases it,
//!   and learning resumes with the probing back at the floor.
//!
//! The states, the reference state, the integral and the command are divided by configured
//! scales, so the learner works in well-conditioned units; gains are reported in physical units.
//!
//! # The tick
//! One call per sample, in named phases: [`QLearner::tick`] runs *sanitize* (input checks),
//! *observe* (error, reference state, augmented state), *learn* (end of window, Bellman row),
//! *act* (policy plus probing, or a fallback controller's command before the first adopted gain),
//! *protect* (safe command on faults, saturation, rate limit) and *remember* (the applied `z_k`,
//! its cost, the integral). Every tick does the same work: the least-squares solve and the
//! candidate gain are computed on every tick and used only at a window's end.
//!
//! ```
//! use adaptrack::qlqt::LearnerConfig;
//! use nalgebra::SVector;
//!
//! // A first-order lag x' = -x + u sampled at 10 ms; the reference steps between -1 and 1
//! // every 5 s (NR = 1: a level), no integral state.
//! let config = LearnerConfig::<f64, 1, 1, 0>::builder(0.01, 0).weights(1.0, 0.01).build()?;
//! let mut learner = <adaptrack::learner_type!(f64, 1, 1, 0)>::try_new(config)?;
//! let (a, b) = ((-0.01f64).exp(), 1.0 - (-0.01f64).exp());
//! let mut x = 0.0;
//! let mut reference = 1.0;
//! for k in 0..6000 {
//!     reference = if (k / 500) % 2 == 0 { 1.0 } else { -1.0 };
//!     let report = learner.tick(&SVector::<f64, 1>::new(x), reference);
//!     x = a * x + b * report.command;
//! }
//! assert!(learner.engaged()); // it adopted a gain of its own
//! assert!((x - reference).abs() < 0.05, "x = {x}");
//! # Ok::<(), adaptrack::ConfigError>(())
//! ```

pub mod config;
pub mod evaluation;
pub mod evaluator;
pub mod model;
pub mod probing;
pub mod reference;
pub mod snapshot;
pub mod supervisor;

pub use config::{LearnerBuilder, LearnerConfig, PolicyGain, ProbingSchedule, SupervisorConfig};

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::ConfigError;
use crate::linalg::{c, el, pick, pick_branch_free, pick_by_ref};
use crate::safety::{SafeCommand, check_inputs, shape_command};
use crate::status::Status;
use evaluation::{Evaluation, Transition};
use evaluator::QrEvaluator;
use model::ModelSetup;
use reference::ReferenceMemory;
use supervisor::Supervisor;

/// The learner's type for N measured states, NR reference states and NI integral states, with
/// the derived sizes computed: `learner_type!(f32, 5, 2, 0)` is 5 states and 2 reference states, an
/// 8 x 8 critic. The arguments must be constants (literals or const items).
#[macro_export]
macro_rules! learner_type {
    ($t:ty, $n:expr, $nr:expr, $ni:expr) => {
        $crate::qlqt::QLearner<
            $t,
            { $n },
            { $nr },
            { $ni },
            { $n + $nr + $ni },
            { $n + $nr + $ni + 1 },
            { ($n + $nr + $ni + 1) * ($n + $nr + $ni + 2) / 2 },
        >
    };
}

/// The learner that evaluates its policies through an identified model
/// ([`model::ModelEvaluator`]: for noisy measurements and `f32`), for N measured states, NR
/// reference states and NI integral states: `model_learner_type!(f32, 5, 2, 0)`. The arguments
/// must be constants.
#[macro_export]
macro_rules! model_learner_type {
    ($t:ty, $n:expr, $nr:expr, $ni:expr) => {
        $crate::qlqt::QLearner<
            $t,
            { $n },
            { $nr },
            { $ni },
            { $n + $nr + $ni },
            { $n + $nr + $ni + 1 },
            { ($n + $nr + $ni + 1) * ($n + $nr + $ni + 2) / 2 },
            $crate::qlqt::model::ModelEvaluator<$t, { $n }, { $nr }, { $n + $nr + $ni }, { $n + 2 }>,
        >
    };
}

/// Visits the index pairs `(i, j)`, `i <= j`, of an NZ x NZ symmetric kernel in the learner's
/// basis order: the state-state pairs first (row-major upper triangle of the first NZ - 1 rows),
/// then the state-command pairs `(i, NZ - 1)`, then the command's own `(NZ - 1, NZ - 1)`. The
/// command's NZ weights, which alone decide the greedy gain, come last, so that the least squares
/// determines them from what the state-state columns cannot explain
/// ([`evaluator::QrEvaluator::excitation`]).
pub fn for_each_pair<const NZ: usize>(mut visit: impl FnMut(usize, usize)) {
    let ns = NZ.saturating_sub(1);
    for i in 0..ns {
        for j in i..ns {
            visit(i, j);
        }
    }
    for i in 0..NZ {
        visit(i, ns);
    }
}

/// The learner's quadratic basis: `z_i^2` for the pairs `(i, i)` and `2 z_i z_j` otherwise, in
/// the order of [`for_each_pair`], so that `w . basis(z) = z^T H z`.
///
/// ```
/// use adaptrack::qlqt::basis;
/// use nalgebra::Vector3;
/// // Order: (0,0), (0,1), (1,1), (0,2), (1,2), (2,2).
/// let phi = basis::<f64, 3, 6>(&Vector3::new(1.0, 2.0, 3.0));
/// assert_eq!(phi.as_slice(), &[1.0, 4.0, 4.0, 6.0, 12.0, 9.0]);
/// ```
pub fn basis<T: Scalar, const NZ: usize, const P: usize>(z: &SVector<T, NZ>) -> SVector<T, P> {
    const { assert!(P == NZ * (NZ + 1) / 2, "basis: P must be NZ (NZ + 1) / 2") };
    let mut phi = SVector::<T, P>::zeros();
    let mut k = 0;
    for_each_pair::<NZ>(|i, j| {
        let v = el(z, i) * el(z, j);
        if let Some(slot) = phi.get_mut(k) {
            *slot = if i == j { v } else { v + v };
        }
        k += 1;
    });
    phi
}

/// The Bellman regressor `basis(z) - gamma basis(z')` in the order of [`for_each_pair`], formed
/// from the difference `d = z - z'` so that nothing is lost to cancellation when `z` and `z'` are
/// nearly equal (consecutive samples at a short sample time; in `f32` the plain difference of the
/// two bases keeps only about three digits of it):
/// `z_i z_j - gamma z'_i z'_j = d_i z_j + z'_i d_j + (1 - gamma) z'_i z'_j`, doubled off the
/// diagonal. `forgetting` is `1 - gamma`.
///
/// ```
/// use adaptrack::qlqt::{basis, bellman_regressor};
/// use nalgebra::Vector2;
/// let (z, next) = (Vector2::new(1.0, 2.0), Vector2::new(0.5, -1.0));
/// let direct = basis::<f64, 2, 3>(&z) - basis::<f64, 2, 3>(&next) * 0.9;
/// let phi = bellman_regressor::<f64, 2, 3>(&z, &next, 0.1);
/// assert!((phi - direct).abs().max() < 1e-12);
/// ```
pub fn bellman_regressor<T: Scalar, const NZ: usize, const P: usize>(
    z: &SVector<T, NZ>,
    next: &SVector<T, NZ>,
    forgetting: T,
) -> SVector<T, P> {
    const { assert!(P == NZ * (NZ + 1) / 2, "bellman_regressor: P must be NZ (NZ + 1) / 2") };
    let d = z - next;
    let mut phi = SVector::<T, P>::zeros();
    let mut k = 0;
    for_each_pair::<NZ>(|i, j| {
        let (zj, ni, nj) = (el(z, j), el(next, i), el(next, j));
        let v = el(&d, i) * zj + ni * el(&d, j) + forgetting * ni * nj;
        if let Some(slot) = phi.get_mut(k) {
            *slot = if i == j { v } else { v + v };
        }
        k += 1;
    });
    phi
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnerReport<T> {
    /// The command applied to the actuator (after the safe command, rate limit and saturation).
    pub command: T,
    /// The tracking error `r_k - y_k` (the plant's units); on a faulty sample, the last good one's.
    pub tracking_error: T,
    /// The Bellman residual of this tick's row under the window's least-squares fit after it
    /// (scaled by the rotations' cosines, [`evaluator::QrEvaluator::add_row`]; zero when nothing
    /// was learned).
    pub td_error: T,
    /// The excitation of the window so far ([`evaluator::QrEvaluator::excitation`]).
    pub excitation: T,
    /// The misfit of the window so far ([`evaluator::QrEvaluator::misfit`]).
    pub misfit: T,
    /// What happened.
    pub status: Status,
}

/// Values derived once from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Derived<T, const NS: usize> {
    discount: T,
    /// `1 - gamma = Ts / tau`, computed directly (not as a difference).
    forgetting: T,
    /// `1 - gamma` at the start of the annealing, `Ts / horizon_start` (again after a reset).
    start_forgetting: T,
    inverse_step: T,
    /// Divisor of each entry of the physical augmented state.
    scale: SVector<T, NS>,
    /// Divisor of the stage cost (`S r_scale^2`).
    cost_scale: T,
    /// What the evaluation needs of the configuration.
    setup: ModelSetup<T, NS>,
    window_ticks: u32,
    /// The window at the start of the annealing: the start horizon in ticks, at least 4 P (twice
    /// the rows an adoption needs), at most the configured window.
    start_window_ticks: u32,
}

/// The Q-learning LQT controller (see the [module docs](self)).
///
/// Const generics: N measured states, NR reference states, NI integral states (0 or 1), and the
/// derived NS = N + NR + NI, NZ = NS + 1, P = NZ (NZ + 1) / 2, checked at compile time; name the
/// type with [`learner_type!`](crate::learner_type) to have them computed. `E` is how policies are
/// evaluated ([`evaluation`]): the Bellman rows by default, an identified model with
/// [`model_learner_type!`](crate::model_learner_type).
#[derive(Clone, Copy, Debug)]
pub struct QLearner<
    T,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
    E = QrEvaluator<T, P>,
> {
    config: LearnerConfig<T, N, NR, NI>,
    derived: Derived<T, NS>,
    pub(crate) evaluator: E,
    pub(crate) supervisor: Supervisor<T, NS>,
    pub(crate) references: ReferenceMemory<T, NR>,
    pub(crate) integral: T,
    pub(crate) last_z: SVector<T, NZ>,
    pub(crate) last_cost: T,
    pub(crate) last_measurement: SVector<T, N>,
    pub(crate) last_reference: T,
    pub(crate) memory_valid: bool,
    pub(crate) transition_valid: bool,
    /// The last sample was good: the plant's transition from it is data.
    pub(crate) plant_valid: bool,
    pub(crate) window_tick: u32,
    /// Length in ticks of the evaluation window in progress: from the start window it doubles
    /// each time the annealed horizon doubles, up to the configured window.
    pub(crate) window_length: u32,
    /// `1 - gamma` of the discount in force: from `Ts / horizon_start`, halved after each adopted
    /// gain down to `Ts / horizon` ([`LearnerConfig::horizon_start`]).
    pub(crate) forgetting: T,
    /// Built with [`QLearner::try_new_behind_fallback`] (a snapshot records it).
    pub(crate) behind_fallback: bool,
    /// Ticks until the transitions touched by the last reference jump have passed.
    pub(crate) jump_ticks: u32,
    pub(crate) probe: probing::ProbeSignal<T>,
    pub(crate) amplitude: T,
    pub(crate) latch: SafeCommand<T, T>,
    pub(crate) ticks: u64,
}

/// One tick's sanitized inputs.
struct Inputs<T, const N: usize> {
    x: SVector<T, N>,
    reference: T,
    ok: bool,
    status: Status,
}

/// One tick's observation.
struct Observation<T, const NR: usize, const NS: usize> {
    error: T,
    /// This sample starts a reference jump.
    fresh_jump: bool,
    /// This sample is part of a reference jump (it starts one, or one is still in the memory).
    jump: bool,
    references: ReferenceMemory<T, NR>,
    s: SVector<T, NS>,
}

impl<
    T: Scalar,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
    E: Evaluation<T, NS, NZ>,
> QLearner<T, N, NR, NI, NS, NZ, P, E>
{
    const SIZES_OK: () = {
        assert!(NS == N + NR + NI, "QLearner: NS must equal N + NR + NI");
        assert!(NZ == NS + 1, "QLearner: NZ must equal NS + 1");
        assert!(P == NZ * (NZ + 1) / 2, "QLearner: P must equal NZ (NZ + 1) / 2");
    };

    /// Validates the configuration and builds a learner at its initial gain. Without a fallback
    /// controller ([`Self::tick_with_fallback`]) the initial gain acts from the first tick.
    pub fn try_new(config: LearnerConfig<T, N, NR, NI>) -> Result<Self, ConfigError> {
        let () = Self::SIZES_OK;
        config.validate()?;
        let derived = Self::derive(&config);
        let initial = Self::scaled_gain(&config, &derived, &config.initial_gain);
        Ok(Self {
            evaluator: E::start(&derived.setup, &initial),
            supervisor: Supervisor::new(initial, true),
            references: ReferenceMemory::new(),
            integral: T::zero(),
            last_z: SVector::zeros(),
            last_cost: T::zero(),
            last_measurement: SVector::zeros(),
            last_reference: T::zero(),
            memory_valid: false,
            transition_valid: false,
            plant_valid: false,
            window_tick: 0,
            window_length: derived.start_window_ticks,
            forgetting: config.sample_time / config.horizon_start,
            behind_fallback: false,
            jump_ticks: 0,
            probe: probing::ProbeSignal::new(
                config.probing.seed,
                config.probing.frequency.to_f64(),
                config.sample_time.to_f64(),
            ),
            amplitude: config.probing.amplitude,
            latch: SafeCommand::start(
                el(&config.safety.neutral_command, 0),
                el(&config.safety.neutral_command, 0),
            ),
            ticks: 0,
            derived,
            config,
        })
    }

    /// Builds a learner that applies the command of another controller given to
    /// [`Self::tick_with_fallback`] until its own gain has converged (two successive windows'
    /// gains within the convergence tolerance), evaluating its policies off-policy meanwhile:
    /// engagement behind an existing, stabilising controller. A revert to a gain from before the
    /// engagement hands the command back to the fallback.
    pub fn try_new_behind_fallback(config: LearnerConfig<T, N, NR, NI>) -> Result<Self, ConfigError> {
        let mut learner = Self::try_new(config)?;
        let initial = learner.supervisor.in_force;
        learner.supervisor = Supervisor::new(initial, false);
        learner.behind_fallback = true;
        // Behind a fallback nothing grows while the learner evaluates: full windows from the
        // start (they excite better than short ones at the low probing used there).
        learner.derived.start_window_ticks = learner.derived.window_ticks;
        learner.window_length = learner.derived.window_ticks;
        // The fallback's own motion excites the plant: probe at `behind_fallback` (half the
        // floor by default), and harder only when a window turns out not excited enough.
        learner.amplitude = learner.config.probing.behind_fallback;
        Ok(learner)
    }

    fn derive(config: &LearnerConfig<T, N, NR, NI>) -> Derived<T, NS> {
        let scale = SVector::<T, NS>::from_fn(|i, _| {
            if i < N {
                el(&config.state_scale, i)
            } else if i < N + NR {
                config.reference_scale
            } else {
                config.integral_scale
            }
        });
        let window_ticks = config.window_ticks();
        let least = u32::try_from(P.saturating_mul(4)).unwrap_or(u32::MAX);
        let cost_scale = config.tracking_weight * config.reference_scale * config.reference_scale;
        Derived {
            setup: Self::model_setup(config, &scale, cost_scale),
            start_window_ticks: config.ticks_of(config.horizon_start).max(least).min(window_ticks),
            discount: config.discount(),
            forgetting: config.sample_time / config.horizon,
            start_forgetting: config.sample_time / config.horizon_start,
            inverse_step: T::one() / (config.reference_frequency * config.sample_time),
            scale,
            cost_scale,
            window_ticks,
        }
    }

    /// The stage cost and the integral's recursion over the scaled augmented state, for the
    /// model evaluation: `e = r_scale w_0 - x_scale x_i`, cost
    /// `(S e^2 + M (u_scale u)^2 + S_i (xi_scale xi)^2) / cost_scale`, and
    /// `xi_{k+1} - xi_k = Ts e_k / xi_scale`.
    fn model_setup(
        config: &LearnerConfig<T, N, NR, NI>,
        scale: &SVector<T, NS>,
        cost_scale: T,
    ) -> ModelSetup<T, NS> {
        let tracked = config.tracked_state;
        let error = SVector::<T, NS>::from_fn(|i, _| {
            if i == tracked {
                -el(scale, i)
            } else if i == N {
                el(scale, i)
            } else {
                T::zero()
            }
        });
        let integral = SVector::<T, NS>::from_fn(|i, _| pick(NI > 0 && i == NS - 1, el(scale, i), T::zero()));
        let state_cost = (error * error.transpose() * config.tracking_weight
            + integral * integral.transpose() * config.integral_weight)
            / cost_scale;
        let xi_scale = el(scale, NS - 1);
        let integral_row = SMatrix::<T, 1, NS>::from_fn(|_, j| {
            pick(NI > 0, el(&error, j) * config.sample_time / xi_scale, T::zero())
        });
        // The identification's low-pass: FILTER_BANDWIDTH times the lowest probing frequency, at
        // most a quarter of the Nyquist frequency; settled after three of its time constants.
        let nyquist_quarter = c::<T>(core::f64::consts::FRAC_PI_4) / config.sample_time;
        let bandwidth = (config.probing.frequency * c(model::FILTER_BANDWIDTH)).min(nyquist_quarter);
        let filter = (bandwidth * config.sample_time).min(T::one());
        let settle_ticks = (c::<T>(3.0) / filter).to_f64().clamp(0.0, 1e6) as u32;
        ModelSetup {
            state_cost,
            command_cost: config.command_weight * config.command_scale * config.command_scale / cost_scale,
            integral_row,
            forgetting: config.sample_time / (config.horizon * c(model::MEMORY_HORIZONS)),
            prior: config.prior,
            filter,
            settle_ticks,
        }
    }

    /// The window of a learner whose discount's forgetting is `forgetting`: the start window
    /// doubled (up to the configured window) once for each halving of `1 - gamma` from its
    /// start, as the tick does (for a restored learner; at most 2 048 halvings are replayed).
    pub(crate) fn window_after(&self, forgetting: T) -> u32 {
        let (mut f, mut window) = (self.derived.start_forgetting, self.derived.start_window_ticks);
        let full = self.derived.window_ticks;
        for _ in 0..2048 {
            let longer = (f * c(0.5)).max(self.derived.forgetting);
            if f <= forgetting || longer >= f {
                break;
            }
            f = longer;
            window = window.saturating_mul(2).min(full);
        }
        window
    }

    /// A physical gain in the learner's scaled units: `K_s = K D / u_scale`.
    fn scaled_gain(
        config: &LearnerConfig<T, N, NR, NI>,
        derived: &Derived<T, NS>,
        gain: &PolicyGain<T, N, NR, NI>,
    ) -> SMatrix<T, 1, NS> {
        SMatrix::<T, 1, NS>::from_fn(|_, j| {
            let k = if j < N {
                gain.state.get(j).copied()
            } else if j < N + NR {
                gain.reference.get(j - N).copied()
            } else {
                gain.integral.get(j - N - NR).copied()
            };
            k.unwrap_or_else(T::zero) * el(&derived.scale, j) / config.command_scale
        })
    }

    fn physical_gain(&self, scaled: &SMatrix<T, 1, NS>) -> PolicyGain<T, N, NR, NI> {
        let k = |j: usize| {
            scaled.get(j).copied().unwrap_or_else(T::zero) * self.config.command_scale
                / el(&self.derived.scale, j)
        };
        PolicyGain {
            state: SMatrix::from_fn(|_, j| k(j)),
            reference: SMatrix::from_fn(|_, j| k(N + j)),
            integral: SMatrix::from_fn(|_, j| k(N + NR + j)),
        }
    }

    /// The validated configuration.
    pub fn config(&self) -> &LearnerConfig<T, N, NR, NI> {
        &self.config
    }

    /// The gain in force, in physical units (`u = K_x x + K_w w + K_i xi`).
    pub fn gain(&self) -> PolicyGain<T, N, NR, NI> {
        self.physical_gain(self.supervisor.gain())
    }

    /// The last gain that passed its trial, in physical units: the one to persist.
    pub fn good_gain(&self) -> PolicyGain<T, N, NR, NI> {
        self.physical_gain(self.supervisor.good_gain())
    }

    /// True once the learner's own gain acts (always, without a fallback controller).
    pub fn engaged(&self) -> bool {
        self.supervisor.engaged()
    }

    /// The probing amplitude now (command units).
    pub fn probing_amplitude(&self) -> T {
        self.amplitude
    }

    /// How the learner evaluates its policies: the Bellman rows' factorisation, or the
    /// identified model ([`evaluation`]).
    pub fn evaluation(&self) -> &E {
        &self.evaluator
    }

    /// Ticks run since construction.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The current reference state `w` (physical units: the level, then the differences scaled by
    /// `1 / (omega Ts)^j`), as the gain's feedforward part multiplies it.
    pub fn reference_state(&self) -> SVector<T, NR> {
        self.references.state(self.derived.inverse_step)
    }

    /// The integral of the tracking error (the tracked state's units times seconds).
    pub fn integral(&self) -> T {
        self.integral
    }

    /// One sample with no fallback controller: see [`Self::tick_with_fallback`].
    pub fn tick(&mut self, measurement: &SVector<T, N>, reference: T) -> LearnerReport<T> {
        self.tick_with_fallback(measurement, reference, T::zero())
    }

    /// One sample: `measurement` is `x_k`, `reference` is `r_k` (the tracked state's units), and
    /// `fallback` the command another controller would apply, used instead of the policy's until
    /// the learner is engaged (ignored by a learner built with [`Self::try_new`]). Never fails and never panics; problems are in
    /// [`LearnerReport::status`].
    pub fn tick_with_fallback(
        &mut self,
        measurement: &SVector<T, N>,
        reference: T,
        fallback: T,
    ) -> LearnerReport<T> {
        let inputs = self.sanitize(measurement, reference);
        let observation = self.observe(&inputs);
        let (td_error, excitation, misfit, learn_status) = self.learn(&observation, inputs.ok);
        let request = self.act(&observation, fallback, inputs.ok);
        let (command, protect_status, limited, fault) = self.protect(request, inputs.ok);
        self.remember(&inputs, &observation, (request, command), limited, fault);
        LearnerReport {
            command,
            tracking_error: observation.error,
            td_error,
            excitation,
            misfit,
            status: inputs.status | learn_status | protect_status,
        }
    }

    /// Sanitize: check the inputs; a bad sample is replaced by the last good one so that the
    /// arithmetic stays finite (and is then neither learned from nor integrated).
    fn sanitize(&self, measurement: &SVector<T, N>, reference: T) -> Inputs<T, N> {
        let status = check_inputs(&self.config.safety, measurement, reference);
        let ok = status.is_empty();
        Inputs {
            x: pick_by_ref(ok, measurement, &self.last_measurement),
            reference: pick(ok, reference, self.last_reference),
            ok,
            status,
        }
    }

    /// Observe: the tracking error, the reference state and the scaled augmented state.
    fn observe(&self, inputs: &Inputs<T, N>) -> Observation<T, NR, NS> {
        let error = inputs.reference - el(&inputs.x, self.config.tracked_state);
        let references = self.references.after(inputs.reference, !self.memory_valid);
        let w = references.state(self.derived.inverse_step);
        let jump_limit = self.config.reference_jump * self.config.reference_scale;
        let plausible = references.jump(self.derived.inverse_step).abs() <= jump_limit;
        let fresh_jump = !plausible;
        let jump = fresh_jump | (self.jump_ticks > 0);
        let s = SVector::<T, NS>::from_fn(|i, _| {
            let v = if i < N {
                el(&inputs.x, i)
            } else if i < N + NR {
                el(&w, i - N)
            } else {
                self.integral
            };
            v / el(&self.derived.scale, i)
        });
        Observation { error, fresh_jump, jump, references, s }
    }

    /// Learn: at a window's end let the supervisor judge the gain in force and the candidate;
    /// then rotate the Bellman row of the transition k-1 -> k (under the policy now in force)
    /// into the evaluation, starting a new window if this one ended.
    fn learn(&mut self, obs: &Observation<T, NR, NS>, inputs_ok: bool) -> (T, T, T, Status) {
        let cfg = &self.config;
        // The evaluation's proposal, every tick (the same work whether or not the window ends).
        let proposal = self.evaluator.propose(&cfg.supervisor);
        let (candidate, excitation, misfit) = (proposal.gain, proposal.excitation, proposal.misfit);
        // Used only at a window's end: made opaque so that the optimiser computes them on every
        // tick rather than sinking them into that branch (it did: window-end ticks cost 290
        // instructions more, measured on the Cortex-M4F).
        let (healthy, excited) = core::hint::black_box((proposal.healthy, proposal.excited));

        let end = self.window_tick.saturating_add(1) >= self.window_length;
        // The good cost's forgetting per window, `1 - window / horizon` for the window in
        // progress (so that it forgets over the horizon in time whatever the window's length).
        let window_ticks = T::from_f64(f64::from(self.window_length));
        let cost_memory = (T::one() - window_ticks * self.derived.forgetting).max(T::zero());
        let learn = inputs_ok & self.transition_valid & !obs.jump;
        let mut status = Status::NONE;
        status.set_if(Status::LEARNING_SKIPPED, !learn);
        if end {
            let annealed = self.forgetting <= self.derived.forgetting;
            let verdict = self.supervisor.end_window(
                &cfg.supervisor,
                cost_memory,
                &candidate,
                healthy,
                excited,
                annealed,
            );
            status |= verdict.status;
            // Each adopted gain doubles the horizon, up to the configured one.
            let longer = (self.forgetting * c(0.5)).max(self.derived.forgetting);
            let halves = verdict.adopted & (longer < self.forgetting);
            self.forgetting = pick(verdict.adopted, longer, self.forgetting);
            // A reset starts the learning over, the annealing too.
            self.forgetting = pick(verdict.reset, self.derived.start_forgetting, self.forgetting);
            // The window grows with the horizon (and starts over with it): it doubles when the
            // horizon doubles (`Self::window_after` replays this for a restored learner).
            let full = self.derived.window_ticks;
            let doubled = self.window_length.saturating_mul(2).min(full);
            self.window_length = pick_branch_free(halves, doubled, self.window_length);
            let first = self.derived.start_window_ticks;
            self.window_length = pick_branch_free(verdict.reset, first, self.window_length);
            let p = &cfg.probing;
            // Converged: decay to the floor; settled: on, down to the settled floor (a decay never
            // raises an amplitude already below them, as behind a fallback controller).
            let least = pick(verdict.settled, p.settled_floor, p.floor);
            let decayed = (self.amplitude * p.decay).max(least).min(self.amplitude);
            self.amplitude = pick(verdict.converged | verdict.settled, decayed, self.amplitude);
            // Too little excitation while learning: probe harder (from at least the amplitude
            // behind a fallback, up to the configured amplitude). A settled gain is not learning:
            // its windows need none.
            let start = p.behind_fallback.min(p.floor);
            let raised = (self.amplitude + self.amplitude).max(start).min(p.amplitude);
            self.amplitude = pick(excited | verdict.settled, self.amplitude, raised);
            // Leaving the settled state: learning resumes, with at least the floor.
            self.amplitude = pick(verdict.left, self.amplitude.max(p.floor), self.amplitude);
            self.amplitude = pick(verdict.reverted, p.amplitude, self.amplitude);
        }
        let cut_short = self.supervisor.check_trial(&cfg.supervisor, self.window_length);
        status.set_if(Status::GAIN_REVERTED, cut_short);
        self.amplitude = pick(cut_short, cfg.probing.amplitude, self.amplitude);
        // A revert cut short starts a new window too: its rows were of the dropped gain.
        let new_window = end | cut_short;
        self.window_tick = pick(new_window, 0, self.window_tick.saturating_add(1));

        // The Bellman row of k-1 -> k for the policy in force (evaluated in the new window).
        let u_next = (self.supervisor.gain() * obs.s).get(0).copied().unwrap_or_else(T::zero);
        let z_next = SVector::<T, NZ>::from_fn(|i, _| pick(i < NS, el(&obs.s, i), u_next));
        let plant_valid = inputs_ok & self.plant_valid;
        let td_error = self.evaluator.update(&Transition {
            last: &self.last_z,
            next: &z_next,
            state: &obs.s,
            cost: self.last_cost,
            learn,
            plant_valid,
            reference_valid: plant_valid & !obs.jump,
            new_window,
            forgetting: self.forgetting,
            gain: self.supervisor.gain(),
            prior: cfg.prior,
        });
        (td_error, excitation, misfit, status)
    }

    /// Act: the policy's command plus probing; behind a fallback controller, the fallback's
    /// command instead of the policy's until the learner is engaged.
    fn act(&mut self, obs: &Observation<T, NR, NS>, fallback: T, inputs_ok: bool) -> T {
        let unit = self.probe.sample();
        let noise = pick(inputs_ok, unit * self.amplitude, T::zero());
        let policy = (self.supervisor.gain() * obs.s).get(0).copied().unwrap_or_else(T::zero)
            * self.config.command_scale;
        let engaged = self.supervisor.engaged();
        pick(engaged, policy, fallback) + noise
    }

    /// Protect: a fault (bad input or a non-finite command) holds the last good command for the
    /// configured ticks, then applies the neutral command; then the rate limit and saturation.
    fn protect(&mut self, request: T, inputs_ok: bool) -> (T, Status, bool, bool) {
        let safety = &self.config.safety;
        let mut status = Status::NONE;
        let command_ok = request.is_finite();
        status.set_if(Status::COMMAND_FAULT, inputs_ok & !command_ok);
        let fault = !inputs_ok | !command_ok;
        let latched = self.latch.choose(fault, request, el(&safety.neutral_command, 0), safety.hold_ticks);
        status |= latched.status;
        let (command, shaping) = shape_command(
            &self.config.actuator,
            &SVector::<T, 1>::new(latched.parts),
            &SVector::<T, 1>::new(self.latch.last_command),
        );
        let command = el(&command, 0);
        status |= shaping;
        self.latch.update(&latched, command, command);
        let limited = shaping.intersects(Status::SATURATED | Status::RATE_LIMITED);
        (command, status, limited, fault)
    }

    /// Remember: `z_k` with the command as applied, its stage cost, the integral, and whether the
    /// next transition may be learned from. Anti-windup by conditional integration: while the
    /// command is limited the integral moves only in the direction that brings the request back
    /// within the limits (frozen outright, it could hold the command in saturation for good).
    fn remember(
        &mut self,
        inputs: &Inputs<T, N>,
        obs: &Observation<T, NR, NS>,
        (request, command): (T, T),
        limited: bool,
        fault: bool,
    ) {
        let cfg = &self.config;
        let u = command / cfg.command_scale;
        self.last_z = SVector::<T, NZ>::from_fn(|i, _| pick(i < NS, el(&obs.s, i), u));
        let xi = self.integral;
        let cost = cfg.tracking_weight * obs.error * obs.error
            + cfg.command_weight * command * command
            + pick(NI > 0, cfg.integral_weight * xi * xi, T::zero());
        self.last_cost = cost / self.derived.cost_scale;
        self.supervisor.record_cost(self.last_cost, inputs.ok, obs.jump, limited);
        let step = cfg.sample_time * obs.error;
        // The step's effect on the next request: K_i (scaled) * step / xi_scale * u_scale.
        let integral_gain = el(&self.supervisor.gain().transpose(), NS - 1) * cfg.command_scale
            / el(&self.derived.scale, NS - 1);
        let unwinds = (request - command) * integral_gain * step < T::zero();
        let integrate = (NI > 0) & inputs.ok & (!limited | unwinds);
        self.integral = pick(integrate, xi + step, xi);
        self.references = pick(inputs.ok, obs.references, self.references);
        self.memory_valid = inputs.ok;
        self.jump_ticks =
            pick_branch_free(inputs.ok & obs.fresh_jump, NR as u32, self.jump_ticks.saturating_sub(1));
        self.transition_valid = !fault & !limited;
        self.plant_valid = inputs.ok;
        self.last_measurement = inputs.x;
        self.last_reference = inputs.reference;
        self.ticks = self.ticks.wrapping_add(1);
    }

    /// Forgets the memories and the last transition (the gains are kept): the next tick starts as
    /// the first one did. Use after the plant was restarted or the weights restored.
    pub fn restart(&mut self) {
        self.references = ReferenceMemory::new();
        self.integral = T::zero();
        self.memory_valid = false;
        self.transition_valid = false;
        self.plant_valid = false;
        self.window_tick = 0;
        self.jump_ticks = 0;
        self.evaluator.restart(&self.derived.setup, self.supervisor.gain());
        self.supervisor.restart();
        let neutral = el(&self.config.safety.neutral_command, 0);
        self.latch = SafeCommand::start(neutral, neutral);
    }
}

impl<
    T: Scalar,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
> QLearner<T, N, NR, NI, NS, NZ, P, QrEvaluator<T, P>>
{
    /// The evaluated Q-function's kernel H of the window so far (scaled units; a full back
    /// substitution, not done by the tick).
    pub fn critic_matrix(&self) -> SMatrix<T, NZ, NZ> {
        let weights = self.evaluator.solve();
        let mut h = SMatrix::<T, NZ, NZ>::zeros();
        let mut k = 0;
        for_each_pair::<NZ>(|i, j| {
            let v = el(&weights, k);
            k += 1;
            if let Some(slot) = h.get_mut((i, j)) {
                *slot = v;
            }
            if let Some(slot) = h.get_mut((j, i)) {
                *slot = v;
            }
        });
        h
    }
}

#[cfg(test)]
mod tests;
