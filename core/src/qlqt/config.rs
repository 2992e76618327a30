//! The learner's configuration, in physical units, and the builder that fills in every setting a
//! user need not choose from the few they must.
//!
//! Times are in seconds, not ticks (the sample time converts them), so the same settings work at
//! 1 ms and at 20 ms. Scales are typical magnitudes (a state's range, the command's authority):
//! the learner divides by them so that its regressor is well conditioned whatever the units.

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::ConfigError;
use crate::linalg::{all_finite, c, el};
use crate::safety::{ActuatorConfig, CommandRange, SafetyConfig};

/// A linear policy `u = K_x x + K_w w + K_i xi` over the measured state, the reference state and
/// the integral of the tracking error, in physical units (see [`crate::qlqt`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyGain<T, const N: usize, const NR: usize, const NI: usize> {
    /// Feedback on the measured state, `K_x` (1 x N).
    pub state: SMatrix<T, 1, N>,
    /// Feedforward on the reference state, `K_w` (1 x NR).
    pub reference: SMatrix<T, 1, NR>,
    /// Integral action, `K_i` (1 x NI; NI is 0 or 1).
    pub integral: SMatrix<T, 1, NI>,
}

impl<T: Scalar, const N: usize, const NR: usize, const NI: usize> PolicyGain<T, N, NR, NI> {
    /// The zero policy (for a stable plant).
    pub fn zero() -> Self {
        Self { state: SMatrix::zeros(), reference: SMatrix::zeros(), integral: SMatrix::zeros() }
    }

    /// True if every entry is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.state) & all_finite(&self.reference) & all_finite(&self.integral)
    }
}

/// The probing (exploration) signal added to the command while the learner evaluates a policy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbingSchedule<T> {
    /// Amplitude at start and after a revert (command units; behind a fallback controller the
    /// start is [`Self::behind_fallback`]): half of it seeded noise, half the mean of four
    /// sinusoids ([`crate::qlqt::probing`]).
    pub amplitude: T,
    /// While learning the amplitude never decays below this (command units); zero lets it die
    /// out, which also stops learning (the excitation test then fails).
    pub floor: T,
    /// Once the gain is settled ([`SupervisorConfig::settle_windows`]) the amplitude keeps
    /// decaying, down to this (command units, at most the floor; zero: no probing at all while
    /// settled). Leaving the settled state restores at least the floor.
    pub settled_floor: T,
    /// Amplitude at start behind a fallback controller (command units, at most
    /// [`Self::amplitude`]): the fallback's own motion excites the plant, so less probing than
    /// the floor may do; a window that is not excited doubles it (up to [`Self::amplitude`]; from
    /// zero it stays zero: then only the fallback's motion excites the windows).
    pub behind_fallback: T,
    /// Factor applied to the amplitude after each window whose new gain differs from the one in
    /// force by less than [`SupervisorConfig::convergence_tolerance`]; in (0, 1].
    pub decay: T,
    /// Seed of the generator (any value; 0 is mapped to 1).
    pub seed: u32,
    /// Angular frequency of the lowest of the probing sinusoids (rad/s); see
    /// [`crate::qlqt::probing`]. Choose it within the plant's bandwidth.
    pub frequency: T,
}

/// When the supervisor adopts, keeps or reverts a gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorConfig<T> {
    /// A gain on trial is reverted when its window's mean stage cost exceeds the last good gain's
    /// by this factor (> 1).
    pub revert_factor: T,
    /// A new gain whose relative change is below this counts as converged (probing decays).
    pub convergence_tolerance: T,
    /// After this many consecutive windows whose adopted gain counted as converged, the gain is
    /// settled: held, no candidate adopted, probing decaying toward
    /// [`ProbingSchedule::settled_floor`] (see [`crate::qlqt::supervisor`]); at least 1.
    pub settle_windows: u32,
    /// A settled gain is released (learning resumes) when a window's mean stage cost exceeds the
    /// good cost (the running maximum the revert compares with) by this factor (> 1).
    pub leave_factor: T,
    /// The least excitation (smallest `(R_ii / |Phi_i|)^2` over the command's columns, see
    /// [`crate::qlqt::evaluator`]) for which a window's gain is adopted, in (0, 1).
    pub min_excitation: T,
    /// The largest misfit ([`crate::qlqt::evaluator::QrEvaluator::misfit`]: residual over target
    /// energy) of a window whose gain may be adopted, in (0, 1): a window the quadratic
    /// Q-function does not explain (the plant changed within it, the reference is not of the
    /// assumed order, heavy noise) proposes no gain.
    pub max_misfit: T,
    /// Largest entry of an adoptable gain in scaled units (command scale per state scale).
    pub gain_limit: T,
    /// `H_uu` must exceed this (scaled units) for the greedy gain to exist.
    pub curvature_guard: T,
}

/// The whole configuration of a learner with N measured states, NR reference states and NI
/// (0 or 1) integral states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnerConfig<T, const N: usize, const NR: usize, const NI: usize> {
    /// Sample time Ts, seconds.
    pub sample_time: T,
    /// Index of the tracked state in the measurement (`y = x[tracked_state]`).
    pub tracked_state: usize,
    /// Typical magnitude of each measured state (its units).
    pub state_scale: SVector<T, N>,
    /// Typical magnitude of the reference (the tracked state's units).
    pub reference_scale: T,
    /// Angular frequency (rad/s) that scales the reference's differences (see
    /// [`crate::qlqt::reference`]); the reference's fastest component is a good choice.
    pub reference_frequency: T,
    /// A reference whose order-NR difference exceeds this many reference scales is a jump (see
    /// [`crate::qlqt::reference::ReferenceMemory::jump`]); the transitions it touches are not
    /// learned from (up to 2 NR of them: the difference stays large for NR ticks after a step).
    pub reference_jump: T,
    /// Typical magnitude of the integral of the error (tracked units times seconds).
    pub integral_scale: T,
    /// Typical magnitude of the command (its units).
    pub command_scale: T,
    /// Weight S of the squared tracking error in the stage cost `S e^2 + M u^2 + S_i xi^2`.
    pub tracking_weight: T,
    /// Weight M of the squared command.
    pub command_weight: T,
    /// Weight S_i of the squared integral of the error (only with NI = 1).
    pub integral_weight: T,
    /// Horizon tau of the discounted cost, seconds: the discount is `gamma = 1 - Ts / tau`.
    pub horizon: T,
    /// Horizon at start, seconds (at most [`Self::horizon`]): the learner anneals the discount,
    /// starting from `1 - Ts / horizon_start` and halving `1 - gamma` after each adopted gain
    /// until it reaches `1 - Ts / horizon`. Policy iteration from a poor policy (the zero gain)
    /// with a long horizon proposes huge gains first (the poor policy's cost-to-go is enormous
    /// along the reference and integral directions) and only halves them window by window; from
    /// a short horizon its first gains are gentle and each doubling starts near the last optimum.
    /// Equal to `horizon`: no annealing (the right choice when starting from a good gain).
    pub horizon_start: T,
    /// Length of one policy-evaluation window, seconds. While the discount is annealed the
    /// window is shorter: as long as the horizon in force (at least 4 P ticks), doubling with it,
    /// so that a poor initial policy is replaced early; behind a fallback controller it is this
    /// length from the start.
    pub window: T,
    /// Prior weight epsilon of the least-squares evaluation (tiny, at least 1e-37).
    pub prior: T,
    /// The exploration signal.
    pub probing: ProbingSchedule<T>,
    /// The supervisor's thresholds.
    pub supervisor: SupervisorConfig<T>,
    /// The policy at start (zero for a stable plant; an existing controller's gain for bumpless
    /// engagement).
    pub initial_gain: PolicyGain<T, N, NR, NI>,
    /// Input checks and the safe command.
    pub safety: SafetyConfig<T, N, 1>,
    /// Saturation and rate limit of the command.
    pub actuator: ActuatorConfig<T, 1>,
}

fn positive<T: Scalar>(x: T, field: &'static str) -> Result<(), ConfigError> {
    if !x.is_finite() {
        Err(ConfigError::NonFinite(field))
    } else if x <= T::zero() {
        Err(ConfigError::NotPositive(field))
    } else {
        Ok(())
    }
}

fn non_negative<T: Scalar>(x: T, field: &'static str) -> Result<(), ConfigError> {
    if !x.is_finite() {
        Err(ConfigError::NonFinite(field))
    } else if x < T::zero() {
        Err(ConfigError::OutOfRange(field))
    } else {
        Ok(())
    }
}

impl<T: Scalar, const N: usize, const NR: usize, const NI: usize> LearnerConfig<T, N, NR, NI> {
    /// Starts a configuration from the sample time and the tracked state; see [`LearnerBuilder`].
    pub fn builder(sample_time: T, tracked_state: usize) -> LearnerBuilder<T, N, NR, NI> {
        LearnerBuilder::new(sample_time, tracked_state)
    }

    /// The discount `gamma = 1 - Ts / tau`.
    pub fn discount(&self) -> T {
        T::one() - self.sample_time / self.horizon
    }

    /// The evaluation window in ticks (rounded, at least 1).
    pub fn window_ticks(&self) -> u32 {
        self.ticks_of(self.window)
    }

    /// A duration in ticks of the sample time (rounded, at least 1).
    pub fn ticks_of(&self, seconds: T) -> u32 {
        let ticks = (seconds / self.sample_time).to_f64();
        if ticks.is_finite() && ticks >= 1.0 { libm::round(ticks.min(4.0e9)) as u32 } else { 1 }
    }

    /// Checks every field; the error names the first one that is wrong.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const {
            assert!(N >= 1, "LearnerConfig: at least one measured state");
            assert!(NR >= 1, "LearnerConfig: at least one reference state");
            assert!(NI <= 1, "LearnerConfig: NI (integral states) must be 0 or 1");
        };
        positive(self.sample_time, "sample_time")?;
        if self.tracked_state >= N {
            return Err(ConfigError::OutOfRange("tracked_state"));
        }
        for s in self.state_scale.iter() {
            positive(*s, "state_scale")?;
        }
        positive(self.reference_scale, "reference_scale")?;
        positive(self.reference_frequency, "reference_frequency")?;
        positive(self.reference_jump, "reference_jump")?;
        positive(self.integral_scale, "integral_scale")?;
        positive(self.command_scale, "command_scale")?;
        positive(self.tracking_weight, "tracking_weight")?;
        positive(self.command_weight, "command_weight")?;
        non_negative(self.integral_weight, "integral_weight")?;
        positive(self.horizon, "horizon")?;
        if self.horizon <= self.sample_time {
            return Err(ConfigError::OutOfRange("horizon (must exceed sample_time)"));
        }
        positive(self.horizon_start, "horizon_start")?;
        if self.horizon_start <= self.sample_time || self.horizon_start > self.horizon {
            return Err(ConfigError::OutOfRange("horizon_start (must exceed sample_time, at most horizon)"));
        }
        positive(self.window, "window")?;
        let rows = u64::from(self.window_ticks());
        let weights = ((N + NR + NI + 1) * (N + NR + NI + 2) / 2) as u64;
        if rows < 2 * weights {
            return Err(ConfigError::OutOfRange(
                "window (needs at least twice as many ticks as critic weights)",
            ));
        }
        positive(self.prior, "prior")?;
        // The rotations' square roots are exact for normal arguments only (single precision's
        // smallest normal is 1.2e-38), and the prior is their least argument.
        if self.prior < c(1e-37) {
            return Err(ConfigError::OutOfRange("prior (at least 1e-37)"));
        }
        let p = &self.probing;
        non_negative(p.amplitude, "probing.amplitude")?;
        non_negative(p.floor, "probing.floor")?;
        if p.floor > p.amplitude {
            return Err(ConfigError::InvalidRange("probing.floor (above probing.amplitude)"));
        }
        non_negative(p.settled_floor, "probing.settled_floor")?;
        if p.settled_floor > p.floor {
            return Err(ConfigError::InvalidRange("probing.settled_floor (above probing.floor)"));
        }
        non_negative(p.behind_fallback, "probing.behind_fallback")?;
        if p.behind_fallback > p.amplitude {
            return Err(ConfigError::InvalidRange("probing.behind_fallback (above probing.amplitude)"));
        }
        positive(p.decay, "probing.decay")?;
        positive(p.frequency, "probing.frequency")?;
        if p.decay > T::one() {
            return Err(ConfigError::OutOfRange("probing.decay (must be at most 1)"));
        }
        let s = &self.supervisor;
        positive(s.revert_factor, "supervisor.revert_factor")?;
        if s.revert_factor <= T::one() {
            return Err(ConfigError::OutOfRange("supervisor.revert_factor (must exceed 1)"));
        }
        positive(s.convergence_tolerance, "supervisor.convergence_tolerance")?;
        if s.settle_windows == 0 {
            return Err(ConfigError::NotPositive("supervisor.settle_windows"));
        }
        positive(s.leave_factor, "supervisor.leave_factor")?;
        if s.leave_factor <= T::one() {
            return Err(ConfigError::OutOfRange("supervisor.leave_factor (must exceed 1)"));
        }
        positive(s.min_excitation, "supervisor.min_excitation")?;
        if s.min_excitation >= T::one() {
            return Err(ConfigError::OutOfRange("supervisor.min_excitation (must be below 1)"));
        }
        positive(s.max_misfit, "supervisor.max_misfit")?;
        if s.max_misfit >= T::one() {
            return Err(ConfigError::OutOfRange("supervisor.max_misfit (must be below 1)"));
        }
        positive(s.gain_limit, "supervisor.gain_limit")?;
        positive(s.curvature_guard, "supervisor.curvature_guard")?;
        if !self.initial_gain.is_finite() {
            return Err(ConfigError::NonFinite("initial_gain"));
        }
        let sf = &self.safety;
        if !(all_finite(&sf.neutral_command)) {
            return Err(ConfigError::NonFinite("safety.neutral_command"));
        }
        if sf.reference_lower > sf.reference_upper {
            return Err(ConfigError::InvalidRange("safety.reference_lower"));
        }
        let ordered = sf.reference_lower <= sf.reference_upper;
        if !ordered {
            return Err(ConfigError::InvalidRange("safety.reference_lower"));
        }
        for (lo, hi) in sf.measurement_lower.iter().zip(sf.measurement_upper.iter()) {
            let ordered = lo <= hi;
            if !ordered {
                return Err(ConfigError::InvalidRange("safety.measurement_lower"));
            }
        }
        if let Some(range) = &self.actuator.limits {
            if !(all_finite(&range.lower) & all_finite(&range.upper)) {
                return Err(ConfigError::NonFinite("actuator.limits"));
            }
            let (lower, upper) = (el(&range.lower, 0), el(&range.upper, 0));
            if lower >= upper {
                return Err(ConfigError::InvalidRange("actuator.limits"));
            }
            let n = el(&sf.neutral_command, 0);
            if n < lower || n > upper {
                return Err(ConfigError::NeutralOutsideLimits("safety.neutral_command"));
            }
        }
        if let Some(rate) = &self.actuator.rate_limit {
            positive(el(rate, 0), "actuator.rate_limit")?;
        }
        Ok(())
    }
}

/// Builds a [`LearnerConfig`] from the quantities a control engineer knows; every other setting
/// has a default derived from them (see each method).
///
/// ```
/// use adaptrack::qlqt::LearnerConfig;
/// // A mass on a spring: position and velocity, track the position, 10 ms sample time.
/// let config = LearnerConfig::<f64, 2, 1, 1>::builder(0.01, 0)
///     .state_scales([1.0, 2.0])
///     .command_scale(5.0)
///     .weights(1.0, 0.01)
///     .command_limits(-10.0, 10.0)
///     .build()?;
/// assert_eq!(config.window_ticks(), 200);
/// # Ok::<(), adaptrack::ConfigError>(())
/// ```
#[derive(Clone, Copy, Debug)]
pub struct LearnerBuilder<T, const N: usize, const NR: usize, const NI: usize> {
    config: LearnerConfig<T, N, NR, NI>,
    integral_scale_set: bool,
    probing_set: bool,
    probing_frequency_set: bool,
    reference_scale_set: bool,
    horizon_start_set: bool,
}

impl<T: Scalar, const N: usize, const NR: usize, const NI: usize> LearnerBuilder<T, N, NR, NI> {
    /// Defaults: every scale 1, weights S = 1 and M = 0.01, horizon 10 s (annealed from a
    /// quarter of the window when the initial gain is zero), evaluation windows of 2 s, reference frequency 1 rad/s, probing at 20 % of the command scale decaying to 5 %
    /// (half the floor behind a fallback controller, doubled while a window lacks
    /// excitation), the gain settled after 2
    /// converged windows (probing then decays toward zero) and released at 3 x the good cost,
    /// revert at 3 x the good cost, squared excitation at least 3.5e-24 (f64; 1e-6 in narrower types), no limits, only finiteness
    /// checked on the inputs.
    pub fn new(sample_time: T, tracked_state: usize) -> Self {
        let config = LearnerConfig {
            sample_time,
            tracked_state,
            state_scale: SVector::repeat(T::one()),
            reference_scale: T::one(),
            reference_frequency: T::one(),
            reference_jump: c(3.0),
            integral_scale: T::one(),
            command_scale: T::one(),
            tracking_weight: T::one(),
            command_weight: c(0.01),
            integral_weight: c(0.0),
            horizon: c(10.0),
            horizon_start: c(10.0),
            window: c(2.0),
            prior: c(1e-30),
            probing: ProbingSchedule {
                amplitude: c(0.2),
                floor: c(0.05),
                settled_floor: c(0.0),
                behind_fallback: c(0.025),
                decay: c(0.5),
                seed: 0x5EED,
                frequency: c(5.0),
            },
            supervisor: SupervisorConfig {
                revert_factor: c(3.0),
                convergence_tolerance: c(0.01),
                settle_windows: 2,
                leave_factor: c(3.0),
                // The same multiple of the type's squared rounding unit in f32 and f64,
                // 7e7 eps^2: in f32 the measure itself is rounding noise below about 1e-7 (a
                // window f64 measures at 1e-13 reads 1.7e-8 in f32), so 1e-6; in f64 3.5e-24
                // (1e-18 until 2026-12-22, which refused the wing's first short windows on one
                // probing seed in ten): see docs/REPRODUCTION.md.
                min_excitation: c(if T::NAME == "f64" { 3.5e-24 } else { 1e-6 }),
                max_misfit: c(1e-6),
                gain_limit: c(1e6),
                curvature_guard: c(1e-12),
            },
            initial_gain: PolicyGain::zero(),
            safety: SafetyConfig::finite_only(),
            actuator: ActuatorConfig::unlimited(),
        };
        Self {
            config,
            integral_scale_set: false,
            probing_set: false,
            probing_frequency_set: false,
            reference_scale_set: false,
            horizon_start_set: false,
        }
    }

    /// Typical magnitude of each measured state (e.g. half its range). The tracked state's scale
    /// is also the reference's unless [`Self::reference_scale`] says otherwise.
    pub fn state_scales(mut self, scales: [T; N]) -> Self {
        self.config.state_scale = SVector::from(scales);
        self
    }

    /// Typical magnitude of the reference.
    pub fn reference_scale(mut self, scale: T) -> Self {
        self.config.reference_scale = scale;
        self.reference_scale_set = true;
        self
    }

    /// Angular frequency of the reference's fastest component (rad/s); the lowest probing
    /// sinusoid defaults to 5 times it.
    pub fn reference_frequency(mut self, omega: T) -> Self {
        self.config.reference_frequency = omega;
        self
    }

    /// Angular frequency of the lowest probing sinusoid (rad/s).
    pub fn probing_frequency(mut self, omega: T) -> Self {
        self.config.probing.frequency = omega;
        self.probing_frequency_set = true;
        self
    }

    /// Typical magnitude of the command; probing defaults to 20 % of it (5 % floor).
    pub fn command_scale(mut self, scale: T) -> Self {
        self.config.command_scale = scale;
        self
    }

    /// The stage cost's weights: S on the squared tracking error, M on the squared command.
    pub fn weights(mut self, tracking: T, command: T) -> Self {
        self.config.tracking_weight = tracking;
        self.config.command_weight = command;
        self
    }

    /// Integral action (NI = 1): the weight on the squared integral of the error and its typical
    /// magnitude (default: the reference scale times the horizon over 10).
    pub fn integral(mut self, weight: T, scale: T) -> Self {
        self.config.integral_weight = weight;
        self.config.integral_scale = scale;
        self.integral_scale_set = true;
        self
    }

    /// Horizon of the discounted cost (seconds; default 10).
    pub fn horizon(mut self, seconds: T) -> Self {
        self.config.horizon = seconds;
        self
    }

    /// Horizon at start (seconds; see [`LearnerConfig::horizon_start`]). Default: a quarter of
    /// the evaluation window when the initial gain is zero (anneal from gentle policies), the
    /// horizon itself when an initial gain is given (no annealing: start from that policy's
    /// own horizon).
    pub fn horizon_start(mut self, seconds: T) -> Self {
        self.config.horizon_start = seconds;
        self.horizon_start_set = true;
        self
    }

    /// Length of a policy-evaluation window (seconds; default 2).
    pub fn window(mut self, seconds: T) -> Self {
        self.config.window = seconds;
        self
    }

    /// Probing amplitude at start and its floor (command units), and the generator's seed; the
    /// amplitude behind a fallback controller becomes half the floor (or of the amplitude
    /// if the floor is zero).
    pub fn probing(mut self, amplitude: T, floor: T, seed: u32) -> Self {
        self.config.probing.amplitude = amplitude;
        self.config.probing.floor = floor;
        let base = if floor > T::zero() { floor } else { amplitude };
        self.config.probing.behind_fallback = base * c(0.5);
        self.config.probing.seed = seed;
        self.probing_set = true;
        self
    }

    /// Saturation limits of the command; the neutral command becomes their midpoint.
    pub fn command_limits(mut self, lower: T, upper: T) -> Self {
        self.config.actuator.limits =
            Some(CommandRange { lower: SVector::<T, 1>::new(lower), upper: SVector::<T, 1>::new(upper) });
        self.config.safety.neutral_command = SVector::<T, 1>::new((lower + upper) * c(0.5));
        self
    }

    /// Plausible range of each measured state: samples outside it are faults.
    pub fn measurement_ranges(mut self, lower: [T; N], upper: [T; N]) -> Self {
        self.config.safety.measurement_lower = SVector::from(lower);
        self.config.safety.measurement_upper = SVector::from(upper);
        self
    }

    /// The policy at start.
    pub fn initial_gain(mut self, gain: PolicyGain<T, N, NR, NI>) -> Self {
        self.config.initial_gain = gain;
        self
    }

    /// The supervisor's thresholds.
    pub fn supervisor(mut self, supervisor: SupervisorConfig<T>) -> Self {
        self.config.supervisor = supervisor;
        self
    }

    /// The configuration, validated.
    pub fn build(self) -> Result<LearnerConfig<T, N, NR, NI>, ConfigError> {
        let mut config = self.config;
        if !self.reference_scale_set {
            config.reference_scale =
                config.state_scale.get(config.tracked_state).copied().unwrap_or(T::one());
        }
        if !self.probing_frequency_set {
            config.probing.frequency = config.reference_frequency * c(5.0);
        }
        if !self.probing_set {
            config.probing.amplitude = config.command_scale * c(0.2);
            config.probing.floor = config.command_scale * c(0.05);
            config.probing.behind_fallback = config.command_scale * c(0.025);
        }
        if !self.horizon_start_set {
            let g = &config.initial_gain;
            let zero =
                g.state.iter().chain(g.reference.iter()).chain(g.integral.iter()).all(|k| *k == T::zero());
            config.horizon_start =
                if zero { (config.window * c(0.25)).min(config.horizon) } else { config.horizon };
        }
        if !self.integral_scale_set && NI == 1 {
            config.integral_scale = config.reference_scale * config.horizon * c(0.1);
            config.integral_weight = config.tracking_weight / (config.horizon * config.horizon) * c(100.0);
        }
        config.validate()?;
        Ok(config)
    }
}
