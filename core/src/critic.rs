//! The quadratic critic: a value function `1/2 z^T H z` over a state–action vector `z = [s; a]`,
//! its temporal-difference update (the paper's Algorithm 1, eq. `critic1`, and Algorithm 2,
//! eq. `critic2`) and the greedy gain it implies (eqs. `op1`/`op2`).
//!
//! The same type serves both loops: the tracker critic `Omega_c` / `Lambda_c` over
//! `z_E = [E_k; C_k]` and the state critic `Upsilon_c` / `Delta_c` over `z_X = [X_k; U_k]`.
//!
//! # The two updates in matrix form
//! With `delta` the temporal-difference error and `eta` the (possibly normalised) step:
//! - Algorithm 1 (direct value iteration, eq. `critic1`): target `D_k + gamma 1/2 z'^T H z'` from
//!   the current `H`, `delta = 1/2 z^T H z - target`, `H <- H - eta delta z z^T`.
//! - Algorithm 2 (modified value iteration, eq. `critic2`): on the weight vector `w` (row-major upper
//!   triangle of `H`), `delta = 1/2 w . phi - D_k`, `w <- w - eta delta phi`. With the quadratic basis
//!   of [`quadratic_basis`] (off-diagonal terms doubled) this is `H <- H - eta delta (2P - diag P)`
//!   where `P = z z^T - gamma z' z'^T` for [`Regressor::DifferenceOfBases`] and `P = tau tau^T`,
//!   `tau = z - sqrt(gamma) z'`, for the paper's literal [`Regressor::BasisOfDifference`].
//!
//! Normalisation divides the step by `1 + |phi|^2` (for Algorithm 1, `|phi|^2 = |z|^4`).
//!
//! # Recursive least squares (beyond the paper)
//! [`Rls`] fits the same Bellman equation as Algorithm 2 with the difference-of-bases regressor,
//! `1/2 w . phi = D_k`, `phi = basis(z) - gamma basis(z')`, by recursive least squares with
//! forgetting factor lambda over the W = D (D + 1) / 2 weights:
//! `k = P phi / (lambda + phi^T P phi)`, `w <- w + k (2 D_k - w . phi)`,
//! `P <- (P - k phi^T P) / lambda`, with P symmetrised and reset to `p0 I` whenever its trace
//! leaves `(0, max_trace]` (covariance resetting), so it can neither blow up nor collapse.
//!
//! # The update as a type
//! Each loop's update is a type parameter, [`CriticUpdate`]: [`Gradient`] (Algorithm 1 or 2, as
//! its [`GradientSettings`] say; nothing to remember between steps) or [`Rls<W>`](Rls) (its
//! [`RlsSettings`] and the W x W covariance it owns). A loop's configuration takes the settings of
//! its update type, so a loop configured for recursive least squares always has its covariance,
//! and W is checked against the critic's D when the step is compiled.

use core::fmt::Debug;

use crate::Scalar;
use nalgebra::{SMatrix, SVector};

use crate::config::{ConfigError, LoopFields, cast_scalar, finite_scalar, rate};
use crate::linalg::{at, commit_if_opaque, control_blocks, el, guarded_solve, reset_to_identity_if_opaque};
use crate::snapshot::{ImageVisitor, SnapshotScalar};

/// Which gradient form trains the critic (recursive least squares is an update type of its own,
/// [`Rls`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Algorithm {
    /// Algorithm 1, direct value iteration (eq. `val_bell1`, critic update eq. `critic1`).
    Direct,
    /// Algorithm 2, modified value iteration on `Gamma(z_k) - Gamma(z_{k+1}) = O_k`
    /// (eq. `val_bell2`, critic update eq. `critic2`).
    Modified,
}

/// The regressor of Algorithm 2 (docs/DESIGN.md decision 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Regressor {
    /// `basis(z_k) - basis(z'_{k+1})`: the gradient of the Bellman residual that Algorithm 2
    /// actually fits (the `robust()` preset).
    DifferenceOfBases,
    /// `basis(z_k - z'_{k+1})`: the paper's literal "vector transformation of tau" (the `paper()`
    /// preset). The quadratic of a difference is not the difference of quadratics, so this fits a
    /// different function; it is kept to reproduce the paper as printed.
    BasisOfDifference,
}

/// Settings of the gradient updates ([`Gradient`]): the algorithm and its step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct GradientSettings<T> {
    /// Algorithm 1 or 2.
    pub algorithm: Algorithm,
    /// The regressor used by Algorithm 2 (ignored by Algorithm 1).
    pub regressor: Regressor,
    /// The critic learning rate `alpha_c` (Algorithm 1) or `eta_c` (Algorithm 2), in (0, 1).
    pub rate: T,
    /// Divide the step by `1 + |phi|^2` (docs/DESIGN.md decision 4).
    pub normalized: bool,
    /// Discount `gamma` in (0, 1] on the next-state value of the Bellman target; 1 in the paper.
    pub discount: T,
}

impl<T: Scalar> GradientSettings<T> {
    /// The factor `eta delta` of a gradient step (module docs), computed as
    /// `rate * rate_scale * delta`, divided by `1 + norm2` when normalised (`norm2` is `|phi|^2`,
    /// or `|z|^4` for Algorithm 1), so that `eta = rate * rate_scale / (1 + norm2)`.
    ///
    /// The division comes last, so that the factor keeps its relative precision when the
    /// normalised step `eta` is tiny: computed on its own, in fixed point, `eta` would be rounded
    /// to a multiple of the format's resolution first (I32F32: 2.3e-10, against an `eta` of 4e-9
    /// after a large reference jump in the paper's example, a 3 % error in the step; `tests/tests/fixed_properties.rs`
    /// found it). For floats the two orders differ in the last bits only.
    ///
    /// With `rate * rate_scale <= 1` (every preset: rates up to 0.5, the uncertain scenario's scale
    /// below 2) the product cannot overflow where the step itself does not. Beyond that, a huge
    /// TD error can overflow the product (infinite, or NaR in fixed point) where dividing first
    /// would not: the candidate then fails its health check, is not committed and raises
    /// `*_CRITIC_REJECTED` (and `FIXED_NAR`); the weights stay as they were.
    #[inline]
    pub(crate) fn step(&self, rate_scale: T, td_error: T, norm2: T) -> T {
        let scaled = self.rate * rate_scale * td_error;
        if self.normalized { scaled / (T::one() + norm2) } else { scaled }
    }
}

/// Settings of the recursive-least-squares update ([`Rls`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, bound = "T: crate::config_serde::ConfigScalar")
)]
pub struct RlsSettings<T> {
    /// Discount `gamma` in (0, 1] on the next state's basis, `phi = basis(z) - gamma basis(z')`.
    pub discount: T,
    /// Forgetting factor lambda in (0, 1] (1: no forgetting).
    pub forgetting: T,
    /// Initial (and reset) covariance `P_0 = p0 I`, p0 > 0.
    pub initial_covariance: T,
    /// Bound on trace(P), above p0; beyond it (or when not positive or not finite) P is reset to
    /// `P_0`.
    pub max_covariance_trace: T,
}

mod sealed {
    /// Only the crate's update and settings types implement [`super::CriticUpdate`] and
    /// [`super::UpdateSettings`].
    pub trait Sealed {}
}

/// The settings of a [`CriticUpdate`] ([`GradientSettings`] or [`RlsSettings`]): what a loop's
/// configuration holds in `learning.critic`.
pub trait UpdateSettings<T: Scalar>: Copy + Debug + PartialEq + sealed::Sealed {
    /// The same settings in another scalar type.
    type Cast<U: Scalar>: UpdateSettings<U>;

    /// The same settings in another scalar type (each value through `f64`, see
    /// [`crate::ControllerConfig::cast`]).
    fn cast<U: Scalar>(&self) -> Self::Cast<U>;

    /// Checks every value, naming the field of the loop `fields` describes.
    #[doc(hidden)]
    fn validate(&self, fields: &LoopFields) -> Result<(), ConfigError>;

    /// Walks every value, as the configuration hash of a snapshot takes them.
    #[doc(hidden)]
    fn walk(&self, v: &mut impl ImageVisitor<T>)
    where
        T: SnapshotScalar;
}

/// How a loop's critic learns, as a type (see the [module docs](self)): [`Gradient`] or
/// [`Rls<W>`](Rls).
pub trait CriticUpdate: Copy + Debug + PartialEq + sealed::Sealed {
    /// The settings it takes, in the loop's `learning.critic`.
    type Settings<T: Scalar>: UpdateSettings<T>;
    /// What it remembers from one step to the next (nothing, or the covariance).
    type State<T: Scalar>: Copy + Debug + PartialEq;
    /// The number of scalars of [`Self::State`] (in a snapshot).
    const STATE_SCALARS: usize;

    /// The state before the first step.
    fn start<T: Scalar>(settings: &Self::Settings<T>) -> Self::State<T>;

    /// One step of `critic` from the transition `z -> z_next` with stage cost `cost`, the learning
    /// rate scaled by `rate_scale` (1 in the nominal case); nothing is committed.
    fn step<T: Scalar, const D: usize>(
        critic: &QuadraticCritic<T, D>,
        settings: &Self::Settings<T>,
        state: &Self::State<T>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> UpdateStep<T, D, Self::State<T>>;

    /// Overwrites `state` with `candidate` if `commit`, at the same cost either way.
    fn commit_if<T: Scalar>(commit: bool, state: &mut Self::State<T>, candidate: &Self::State<T>);

    /// The state's scalars (column-major; empty for [`Gradient`]).
    fn scalars<T: Scalar>(state: &Self::State<T>) -> &[T];

    /// A state from its scalars in the order of [`Self::scalars`], each from `next`.
    fn from_scalars<T: Scalar>(next: impl FnMut() -> T) -> Self::State<T>;

    /// True if every scalar of the state is finite (all are visited; no early exit).
    fn state_finite<T: Scalar>(state: &Self::State<T>) -> bool {
        Self::scalars(state).iter().fold(true, |ok, x| ok & x.is_finite())
    }

    /// True if any scalar of the state is a fixed-point NaR.
    fn state_nar<T: Scalar>(state: &Self::State<T>) -> bool {
        Self::scalars(state).iter().fold(false, |any, x| any | x.is_nar())
    }
}

/// The gradient updates, Algorithm 1 or 2 ([`GradientSettings`]): nothing to remember.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Gradient;

/// Recursive least squares over the critic's W = D (D + 1) / 2 weights ([`RlsSettings`]), with its
/// W x W covariance; a W that does not fit the critic's D fails to compile.
///
/// [`controller_type!`](crate::controller_type) with `rls` computes both loops' W; spelled out,
/// with only the state critic (3 x 3, 6 weights) learning by recursive least squares:
///
/// ```
/// use adaptrack::critic::{Gradient, Rls};
/// use adaptrack::presets::{PlantSpec, rls_learning};
/// use adaptrack::{Algorithm, Controller, Mode};
/// let robust: adaptrack::controller_config_type!(f64, 2, 1, 3, 0) =
///     PlantSpec::unit(0).robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// let config = robust.with_learning(robust.tracker.learning, rls_learning(0.99, 1.0, 0.9, 0.1));
/// let mut c = Controller::<f64, 2, 1, 3, 3, 0, 3, 4, Rls<6>, Gradient>::try_new(config).unwrap();
/// c.tick(&nalgebra::SVector::from([0.5, 0.0]), 0.0);
/// ```
///
/// The same with a covariance of another size does not compile,
///
/// ```compile_fail
/// # use adaptrack::critic::{Gradient, Rls};
/// # use adaptrack::presets::{PlantSpec, rls_learning};
/// # use adaptrack::{Algorithm, Controller, Mode};
/// # let robust: adaptrack::controller_config_type!(f64, 2, 1, 3, 0) =
/// #     PlantSpec::unit(0).robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// # let config = robust.with_learning(robust.tracker.learning, rls_learning(0.99, 1.0, 0.9, 0.1));
/// let mut c = Controller::<f64, 2, 1, 3, 3, 0, 3, 4, Rls<5>, Gradient>::try_new(config).unwrap();
/// c.tick(&nalgebra::SVector::from([0.5, 0.0]), 0.0);
/// ```
///
/// nor does a controller without the covariance for a loop configured for recursive least
/// squares:
///
/// ```compile_fail
/// # use adaptrack::critic::{Gradient, Rls};
/// # use adaptrack::presets::{PlantSpec, rls_learning};
/// # use adaptrack::{Algorithm, Controller, Mode};
/// # let robust: adaptrack::controller_config_type!(f64, 2, 1, 3, 0) =
/// #     PlantSpec::unit(0).robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
/// # let config = robust.with_learning(robust.tracker.learning, rls_learning(0.99, 1.0, 0.9, 0.1));
/// let c = Controller::<f64, 2, 1, 3, 3, 0, 3, 4>::try_new(config);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Rls<const W: usize>;

impl sealed::Sealed for Gradient {}
impl<const W: usize> sealed::Sealed for Rls<W> {}
impl<T> sealed::Sealed for GradientSettings<T> {}
impl<T> sealed::Sealed for RlsSettings<T> {}

impl CriticUpdate for Gradient {
    type Settings<T: Scalar> = GradientSettings<T>;
    type State<T: Scalar> = ();
    const STATE_SCALARS: usize = 0;

    fn start<T: Scalar>(_settings: &GradientSettings<T>) {}

    #[inline]
    fn step<T: Scalar, const D: usize>(
        critic: &QuadraticCritic<T, D>,
        settings: &GradientSettings<T>,
        _state: &(),
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> UpdateStep<T, D, ()> {
        UpdateStep { critic: critic.step(settings, rate_scale, z, z_next, cost), state: (), reset: false }
    }

    #[inline]
    fn commit_if<T: Scalar>(_commit: bool, _state: &mut (), _candidate: &()) {}

    fn scalars<T: Scalar>(_state: &()) -> &[T] {
        &[]
    }

    fn from_scalars<T: Scalar>(_next: impl FnMut() -> T) {}
}

impl<const W: usize> CriticUpdate for Rls<W> {
    type Settings<T: Scalar> = RlsSettings<T>;
    type State<T: Scalar> = SMatrix<T, W, W>;
    const STATE_SCALARS: usize = W * W;

    fn start<T: Scalar>(settings: &RlsSettings<T>) -> SMatrix<T, W, W> {
        SMatrix::identity() * settings.initial_covariance
    }

    #[inline]
    fn step<T: Scalar, const D: usize>(
        critic: &QuadraticCritic<T, D>,
        settings: &RlsSettings<T>,
        covariance: &SMatrix<T, W, W>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> UpdateStep<T, D, SMatrix<T, W, W>> {
        critic.rls_step(settings, rate_scale, covariance, z, z_next, cost)
    }

    #[inline]
    fn commit_if<T: Scalar>(commit: bool, state: &mut SMatrix<T, W, W>, candidate: &SMatrix<T, W, W>) {
        commit_if_opaque(commit, state, candidate);
    }

    fn scalars<T: Scalar>(state: &SMatrix<T, W, W>) -> &[T] {
        state.as_slice()
    }

    fn from_scalars<T: Scalar>(mut next: impl FnMut() -> T) -> SMatrix<T, W, W> {
        let mut covariance = SMatrix::<T, W, W>::zeros();
        for v in covariance.iter_mut() {
            *v = next();
        }
        covariance
    }
}

/// The result of one step of a [`CriticUpdate`], not yet committed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStep<T, const D: usize, S> {
    /// The updated critic matrix and the TD error (before the update).
    pub critic: CriticStep<T, D>,
    /// The update's new state (the covariance of [`Rls`]).
    pub state: S,
    /// The covariance was reset to `P_0` (never for [`Gradient`]).
    pub reset: bool,
}

/// The result of one critic step, not yet committed: the caller checks it before keeping it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CriticStep<T, const D: usize> {
    /// The updated critic matrix.
    pub matrix: SMatrix<T, D, D>,
    /// The temporal-difference error `delta` of this step (before the update).
    pub td_error: T,
}

/// A quadratic critic `1/2 z^T H z` of dimension D (state entries first, control entries last).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadraticCritic<T, const D: usize> {
    matrix: SMatrix<T, D, D>,
}

impl<T: Scalar, const D: usize> QuadraticCritic<T, D> {
    /// A critic with the given (symmetric) matrix `H`.
    pub fn new(matrix: SMatrix<T, D, D>) -> Self {
        Self { matrix }
    }

    /// The critic matrix `H`.
    pub fn matrix(&self) -> &SMatrix<T, D, D> {
        &self.matrix
    }

    /// Replaces the critic matrix (used to commit a checked [`CriticStep`]).
    pub fn set_matrix(&mut self, matrix: SMatrix<T, D, D>) {
        self.matrix = matrix;
    }

    /// The value `1/2 z^T H z`.
    ///
    /// ```
    /// use adaptrack::critic::QuadraticCritic;
    /// use nalgebra::{Matrix2, Vector2};
    /// let critic = QuadraticCritic::new(Matrix2::new(2.0, 0.0, 0.0, 4.0));
    /// assert_eq!(critic.value(&Vector2::new(1.0, 1.0)), 3.0);
    /// ```
    pub fn value(&self, z: &SVector<T, D>) -> T {
        half::<T>() * z.dot(&(self.matrix * z))
    }

    /// One temporal-difference step of Algorithm 1 or 2 (the [`Gradient`] update) from the
    /// transition `z -> z_next` with stage cost `cost`, the learning rate scaled by `rate_scale`
    /// (1 in the nominal case).
    ///
    /// `z` is what was applied at k-1 and `z_next` is `[s_k; K s_k]` built with the actor gains as
    /// they were. Returns the candidate matrix and the TD error; nothing is committed.
    pub fn step(
        &self,
        settings: &GradientSettings<T>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> CriticStep<T, D> {
        match (settings.algorithm, settings.regressor) {
            (Algorithm::Direct, _) => self.step_direct(settings, rate_scale, z, z_next, cost),
            (Algorithm::Modified, Regressor::DifferenceOfBases) => {
                self.step_difference_of_bases(settings, rate_scale, z, z_next, cost)
            }
            (Algorithm::Modified, Regressor::BasisOfDifference) => {
                self.step_basis_of_difference(settings, rate_scale, z, z_next, cost)
            }
        }
    }

    /// `1/2 z^T H z` from the upper triangle of the (symmetric) H.
    fn value_upper(&self, z: &SVector<T, D>) -> T {
        let zs = &z.data.0[0];
        let mut acc = T::zero();
        for (j, (col, zj)) in self.matrix.data.0.iter().zip(zs).enumerate() {
            for (i, (hij, zi)) in col.iter().zip(zs).enumerate().take(j + 1) {
                let p = *zi * *zj;
                acc += *hij * if i == j { p } else { p + p };
            }
        }
        half::<T>() * acc
    }

    /// `H - step * G` for the symmetric direction `G_ij = g(i, j)`, computed on the upper triangle
    /// and mirrored.
    fn minus_symmetric(&self, step: T, g: impl Fn(usize, usize) -> T) -> SMatrix<T, D, D> {
        let mut matrix = self.matrix;
        for j in 0..D {
            for i in 0..=j {
                let v = at(&self.matrix, i, j) - g(i, j) * step;
                if let Some(slot) = matrix.get_mut((i, j)) {
                    *slot = v;
                }
                if let Some(slot) = matrix.get_mut((j, i)) {
                    *slot = v;
                }
            }
        }
        matrix
    }

    /// Algorithm 1: `H <- H - eta delta z z^T`, target from the current H.
    fn step_direct(
        &self,
        settings: &GradientSettings<T>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> CriticStep<T, D> {
        let target = cost + settings.discount * self.value_upper(z_next);
        let td_error = self.value_upper(z) - target;
        let zz = z.dot(z);
        let step = settings.step(rate_scale, td_error, zz * zz);
        let matrix = self.minus_symmetric(step, |i, j| el(z, i) * el(z, j));
        CriticStep { matrix, td_error }
    }

    /// Algorithm 2 with the difference-of-bases regressor, on the upper triangle in two passes
    /// (TD error and `|phi|^2`, then the update) with no temporary matrix.
    fn step_difference_of_bases(
        &self,
        settings: &GradientSettings<T>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> CriticStep<T, D> {
        let g = settings.discount;
        let zs = &z.data.0[0];
        let ns = &z_next.data.0[0];
        let mut weighted = T::zero();
        let mut norm2 = T::zero();
        for (j, (col, (zj, nj))) in self.matrix.data.0.iter().zip(zs.iter().zip(ns)).enumerate() {
            for (i, (hij, (zi, ni))) in col.iter().zip(zs.iter().zip(ns)).enumerate().take(j + 1) {
                let p = *zi * *zj - *ni * *nj * g;
                let phi = if i == j { p } else { p + p };
                weighted += *hij * phi;
                norm2 += phi * phi;
            }
        }
        let td_error = half::<T>() * weighted - cost;
        let step = settings.step(rate_scale, td_error, norm2);
        let matrix = self.minus_symmetric(step, |i, j| {
            let p = el(z, i) * el(z, j) - el(z_next, i) * el(z_next, j) * g;
            if i == j { p } else { p + p }
        });
        CriticStep { matrix, td_error }
    }

    /// Algorithm 2 with the paper's literal regressor `basis(z - sqrt(gamma) z')`.
    fn step_basis_of_difference(
        &self,
        settings: &GradientSettings<T>,
        rate_scale: T,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> CriticStep<T, D> {
        let half = half::<T>();
        let tau = z - z_next * settings.discount.sqrt();
        let p = tau * tau.transpose();
        let td_error = half * self.matrix.component_mul(&p).sum() - cost;
        // phi in matrix form: diagonal P_ii, off-diagonal 2 P_ij.
        let diag = SMatrix::<T, D, D>::from_diagonal(&p.diagonal());
        let direction = p * two::<T>() - diag;
        // |phi|^2 over the upper triangle = (|G|_F^2 + sum G_ii^2) / 2.
        let norm2 = (T::norm_squared(&direction) + T::norm_squared(&diag)) * half;
        let step = settings.step(rate_scale, td_error, norm2);
        CriticStep { matrix: self.matrix - direction * step, td_error }
    }

    /// One recursive-least-squares step (see the [module docs](self)) with covariance `p` over the
    /// W weights. `rate_scale` in [0, 1] blends between no update (0) and the full one (1); larger
    /// values count as 1. W must be D (D + 1) / 2 (checked at compile time); nothing is committed.
    pub fn rls_step<const W: usize>(
        &self,
        settings: &RlsSettings<T>,
        rate_scale: T,
        p: &SMatrix<T, W, W>,
        z: &SVector<T, D>,
        z_next: &SVector<T, D>,
        cost: T,
    ) -> UpdateStep<T, D, SMatrix<T, W, W>> {
        let half = half::<T>();
        let phi = quadratic_basis::<T, D, W>(z) - quadratic_basis::<T, D, W>(z_next) * settings.discount;
        let w = weights::<T, D, W>(&self.matrix);
        let predicted = w.dot(&phi);
        let td_error = half * predicted - cost;
        let p_phi = p * phi;
        let denominator = settings.forgetting + phi.dot(&p_phi);
        let safe = denominator > T::zero();
        let gain = p_phi / crate::linalg::pick(safe, denominator, T::one());
        let s = crate::linalg::clamp(rate_scale, T::zero(), T::one());
        let w_next = w + gain * ((cost + cost - predicted) * s);
        let inflate = T::one() + s * (T::one() / settings.forgetting - T::one());
        let updated = (p - gain * p_phi.transpose() * s) * inflate;
        let symmetric = (updated + updated.transpose()) * half;
        let trace = symmetric.trace();
        let in_bounds = (trace > T::zero()) & (trace <= settings.max_covariance_trace);
        let reset = !in_bounds | !safe;
        let mut covariance = symmetric;
        reset_to_identity_if_opaque(reset, &mut covariance, settings.initial_covariance);
        UpdateStep {
            critic: CriticStep { matrix: from_weights::<T, D, W>(&w_next), td_error },
            state: covariance,
            reset,
        }
    }

    /// The greedy gain of the control block, `G = -H_cc^{-1} H_cs` (eqs. `op1`/`op2`), for S state
    /// entries and M control entries (S + M = D). Returns `(G, ok)`, `ok` false when the control
    /// block fails its guard (for M = 1: `H_cc <= guard`); G is then finite but meaningless.
    ///
    /// ```
    /// use adaptrack::critic::QuadraticCritic;
    /// use nalgebra::Matrix3;
    /// let critic = QuadraticCritic::new(Matrix3::new(
    ///     1.0, 0.0, 2.0,
    ///     0.0, 1.0, -4.0,
    ///     2.0, -4.0, 2.0,
    /// ));
    /// let (gain, ok) = critic.greedy_gain::<2, 1>(1e-8);
    /// assert!(ok);
    /// assert_eq!((gain[(0, 0)], gain[(0, 1)]), (-1.0, 2.0));
    /// ```
    pub fn greedy_gain<const S: usize, const M: usize>(&self, guard: T) -> (SMatrix<T, M, S>, bool) {
        if M == 1 {
            // One control: G = -H_cs / H_cc, the same arithmetic as the solve below, without it.
            let cc = at(&self.matrix, S, S);
            let ok = cc > guard;
            let d = if ok { cc } else { T::one() };
            return (SMatrix::from_fn(|_, j| -(at(&self.matrix, S, j) / d)), ok);
        }
        let (cc, cs) = control_blocks::<T, S, M, D>(&self.matrix);
        let (x, ok) = guarded_solve(&cc, &cs, guard);
        (-x, ok)
    }

    /// The control block's guard test alone (for M = 1, `H_cc > guard`).
    pub fn control_block_ok<const S: usize, const M: usize>(&self, guard: T) -> bool {
        self.greedy_gain::<S, M>(guard).1
    }
}

/// The quadratic basis of dimension W = D (D + 1) / 2: `z_i^2` on the diagonal and `2 z_i z_j`
/// (i < j) off it, in row-major upper-triangle order, so that `1/2 w . basis(z) = 1/2 z^T H z`
/// for `w = `[`weights`]`(H)`.
///
/// ```
/// use adaptrack::critic::{quadratic_basis, weights};
/// use nalgebra::{Matrix2, Vector2};
/// let h = Matrix2::new(2.0, 1.0, 1.0, 3.0);
/// let z = Vector2::new(1.0, -1.0);
/// let w = weights::<f64, 2, 3>(&h);
/// let phi = quadratic_basis::<f64, 2, 3>(&z);
/// assert_eq!(w.dot(&phi), (z.transpose() * h * z)[(0, 0)]);
/// ```
pub fn quadratic_basis<T: Scalar, const D: usize, const W: usize>(z: &SVector<T, D>) -> SVector<T, W> {
    assert_weight_count::<D, W>();
    let outer = z * z.transpose();
    let mut phi = SVector::<T, W>::zeros();
    let mut entries = phi.iter_mut();
    for_each_upper::<D>(|i, j| {
        if let Some(slot) = entries.next() {
            let v = at(&outer, i, j);
            *slot = if i == j { v } else { v + v };
        }
    });
    phi
}

/// Visits the index pairs `(i, j)`, `i <= j`, of a D x D symmetric matrix's upper triangle in
/// row-major order: the order of the weights of [`weights`] and the basis of [`quadratic_basis`],
/// D (D + 1) / 2 pairs.
///
/// ```
/// let mut pairs = Vec::new();
/// adaptrack::critic::for_each_upper::<3>(|i, j| pairs.push((i, j)));
/// assert_eq!(pairs, [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]);
/// ```
#[inline(always)]
pub fn for_each_upper<const D: usize>(mut visit: impl FnMut(usize, usize)) {
    for i in 0..D {
        for j in i..D {
            visit(i, j);
        }
    }
}

/// The compile-time check that W = D (D + 1) / 2 counts the upper triangle of a D x D matrix.
#[inline(always)]
fn assert_weight_count<const D: usize, const W: usize>() {
    const { assert!(W == D * (D + 1) / 2, "the weight count W must be D (D + 1) / 2") };
}

/// The weight vector of a symmetric matrix: its upper triangle, row-major (length D (D + 1) / 2).
pub fn weights<T: Scalar, const D: usize, const W: usize>(h: &SMatrix<T, D, D>) -> SVector<T, W> {
    assert_weight_count::<D, W>();
    let mut w = SVector::<T, W>::zeros();
    let mut entries = w.iter_mut();
    for_each_upper::<D>(|i, j| {
        if let Some(slot) = entries.next() {
            *slot = at(h, i, j);
        }
    });
    w
}

/// The symmetric matrix whose row-major upper triangle is `w` (the inverse of [`weights`]).
pub fn from_weights<T: Scalar, const D: usize, const W: usize>(w: &SVector<T, W>) -> SMatrix<T, D, D> {
    assert_weight_count::<D, W>();
    let mut h = SMatrix::<T, D, D>::zeros();
    let mut entries = w.iter();
    for_each_upper::<D>(|i, j| {
        let v = entries.next().copied().unwrap_or_else(T::zero);
        if let Some(slot) = h.get_mut((i, j)) {
            *slot = v;
        }
        if let Some(slot) = h.get_mut((j, i)) {
            *slot = v;
        }
    });
    h
}

#[inline(always)]
fn half<T: Scalar>() -> T {
    crate::linalg::c(0.5)
}

#[inline(always)]
fn two<T: Scalar>() -> T {
    crate::linalg::c(2.0)
}

/// The discount `gamma` of either update: finite, in (0, 1].
fn discount<T: Scalar>(gamma: T, f: &LoopFields) -> Result<(), ConfigError> {
    finite_scalar(gamma, f.discount)?;
    if gamma > T::zero() && gamma <= T::one() { Ok(()) } else { Err(ConfigError::OutOfRange(f.discount)) }
}

impl<T: Scalar> UpdateSettings<T> for GradientSettings<T> {
    type Cast<U: Scalar> = GradientSettings<U>;

    fn cast<U: Scalar>(&self) -> GradientSettings<U> {
        GradientSettings {
            algorithm: self.algorithm,
            regressor: self.regressor,
            rate: cast_scalar(self.rate),
            normalized: self.normalized,
            discount: cast_scalar(self.discount),
        }
    }

    fn validate(&self, f: &LoopFields) -> Result<(), ConfigError> {
        rate(self.rate, f.critic_rate)?;
        discount(self.discount, f)
    }

    fn walk(&self, v: &mut impl ImageVisitor<T>)
    where
        T: SnapshotScalar,
    {
        crate::snapshot::walk_gradient(self, v);
    }
}

impl<T: Scalar> UpdateSettings<T> for RlsSettings<T> {
    type Cast<U: Scalar> = RlsSettings<U>;

    fn cast<U: Scalar>(&self) -> RlsSettings<U> {
        RlsSettings {
            discount: cast_scalar(self.discount),
            forgetting: cast_scalar(self.forgetting),
            initial_covariance: cast_scalar(self.initial_covariance),
            max_covariance_trace: cast_scalar(self.max_covariance_trace),
        }
    }

    fn validate(&self, f: &LoopFields) -> Result<(), ConfigError> {
        discount(self.discount, f)?;
        finite_scalar(self.forgetting, f.forgetting)?;
        if !(self.forgetting > T::zero() && self.forgetting <= T::one()) {
            return Err(ConfigError::OutOfRange(f.forgetting));
        }
        finite_scalar(self.initial_covariance, f.initial_covariance)?;
        if self.initial_covariance <= T::zero() {
            return Err(ConfigError::NotPositive(f.initial_covariance));
        }
        finite_scalar(self.max_covariance_trace, f.max_covariance_trace)?;
        if self.max_covariance_trace <= self.initial_covariance {
            return Err(ConfigError::OutOfRange(f.max_covariance_trace));
        }
        Ok(())
    }

    fn walk(&self, v: &mut impl ImageVisitor<T>)
    where
        T: SnapshotScalar,
    {
        crate::snapshot::walk_rls(self, v);
    }
}

#[cfg(test)]
mod tests {
    //! Single-step checks against numbers worked out by hand (in the comments) or computed here
    //! with plain arrays, independently of the matrix code under test.
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    fn settings(algorithm: Algorithm, regressor: Regressor, normalized: bool) -> GradientSettings<f64> {
        GradientSettings { algorithm, regressor, rate: 0.1, normalized, discount: 1.0 }
    }

    #[test]
    fn algorithm1_step_by_hand() {
        // H = I, z = [1, 2], z' = [1, 0], cost = 0.5.
        // V(z) = 1/2 * 5 = 2.5; V(z') = 0.5; target = 0.5 + 0.5 = 1; delta = 1.5.
        // H' = I - 0.1 * 1.5 * [[1, 2], [2, 4]] = [[0.85, -0.3], [-0.3, 0.4]].
        let critic = QuadraticCritic::new(Matrix2::<f64>::identity());
        let s = settings(Algorithm::Direct, Regressor::DifferenceOfBases, false);
        let step = critic.step(&s, 1.0, &Vector2::new(1.0, 2.0), &Vector2::new(1.0, 0.0), 0.5);
        assert!((step.td_error - 1.5).abs() < 1e-15);
        let expected = Matrix2::new(0.85, -0.3, -0.3, 0.4);
        assert!((step.matrix - expected).abs().max() < 1e-15, "{}", step.matrix);
    }

    #[test]
    fn algorithm1_normalised_step_by_hand() {
        // Same as above; |z|^4 = 25, step = 0.1 / 26.
        let critic = QuadraticCritic::new(Matrix2::<f64>::identity());
        let s = settings(Algorithm::Direct, Regressor::DifferenceOfBases, true);
        let step = critic.step(&s, 1.0, &Vector2::new(1.0, 2.0), &Vector2::new(1.0, 0.0), 0.5);
        let eta = 0.1 / 26.0;
        let expected = Matrix2::new(1.0 - eta * 1.5, -eta * 3.0, -eta * 3.0, 1.0 - eta * 6.0);
        assert!((step.matrix - expected).abs().max() < 1e-15);
    }

    /// Algorithm 2 on the weight vector with plain arrays: w = [h00, h01, h11].
    fn algorithm2_by_arrays(
        h: [[f64; 2]; 2],
        phi: [f64; 3],
        cost: f64,
        rate: f64,
        normalized: bool,
    ) -> ([[f64; 2]; 2], f64) {
        let w = [h[0][0], h[0][1], h[1][1]];
        let delta = 0.5 * (w[0] * phi[0] + w[1] * phi[1] + w[2] * phi[2]) - cost;
        let n2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2];
        let eta = if normalized { rate / (1.0 + n2) } else { rate };
        let w2 = [w[0] - eta * delta * phi[0], w[1] - eta * delta * phi[1], w[2] - eta * delta * phi[2]];
        ([[w2[0], w2[1]], [w2[1], w2[2]]], delta)
    }

    fn assert_matches(step: &CriticStep<f64, 2>, expected: ([[f64; 2]; 2], f64)) {
        let (m, delta) = expected;
        assert!((step.td_error - delta).abs() < 1e-14, "{} vs {}", step.td_error, delta);
        for (i, row) in m.iter().enumerate() {
            for (j, want) in row.iter().enumerate() {
                assert!((step.matrix[(i, j)] - want).abs() < 1e-14, "({i},{j}) {}", step.matrix);
            }
        }
    }

    #[test]
    fn algorithm2_difference_of_bases_by_hand() {
        // z = [1, 2], z' = [0.5, 1]: basis(z) = [1, 4, 4], basis(z') = [0.25, 1, 1];
        // phi = [0.75, 3, 3]. H = [[2, 0.5], [0.5, 1]]: w = [2, 0.5, 1];
        // 1/2 w.phi = 1/2 (1.5 + 1.5 + 3) = 3; cost 1 -> delta = 2.
        let h = [[2.0, 0.5], [0.5, 1.0]];
        let critic = QuadraticCritic::new(Matrix2::new(2.0, 0.5, 0.5, 1.0));
        for normalized in [false, true] {
            let s = settings(Algorithm::Modified, Regressor::DifferenceOfBases, normalized);
            let step = critic.step(&s, 1.0, &Vector2::new(1.0, 2.0), &Vector2::new(0.5, 1.0), 1.0);
            let expected = algorithm2_by_arrays(h, [0.75, 3.0, 3.0], 1.0, 0.1, normalized);
            assert!((expected.1 - 2.0).abs() < 1e-15);
            assert_matches(&step, expected);
        }
    }

    #[test]
    fn algorithm2_basis_of_difference_by_hand() {
        // tau = z - z' = [0.5, 1]: basis(tau) = [0.25, 1, 1].
        let h = [[2.0, 0.5], [0.5, 1.0]];
        let critic = QuadraticCritic::new(Matrix2::new(2.0, 0.5, 0.5, 1.0));
        let s = settings(Algorithm::Modified, Regressor::BasisOfDifference, false);
        let step = critic.step(&s, 1.0, &Vector2::new(1.0, 2.0), &Vector2::new(0.5, 1.0), 1.0);
        assert_matches(&step, algorithm2_by_arrays(h, [0.25, 1.0, 1.0], 1.0, 0.1, false));
    }

    #[test]
    fn rate_scale_and_discount_enter_the_step() {
        let critic = QuadraticCritic::new(Matrix2::<f64>::identity());
        let mut s = settings(Algorithm::Direct, Regressor::DifferenceOfBases, false);
        s.discount = 0.5;
        // V(z) = 2.5, V(z') = 0.5, target = 0.5 + 0.5 * 0.5 = 0.75, delta = 1.75.
        let step = critic.step(&s, 2.0, &Vector2::new(1.0, 2.0), &Vector2::new(1.0, 0.0), 0.5);
        assert!((step.td_error - 1.75).abs() < 1e-15);
        assert!((step.matrix[(0, 0)] - (1.0 - 0.2 * 1.75)).abs() < 1e-15);
    }

    #[test]
    fn greedy_gain_and_guard() {
        // H_cc = 2, H_cs = [2, -4] -> G = -[1, -2].
        let h = nalgebra::Matrix3::new(1.0, 0.0, 2.0, 0.0, 1.0, -4.0, 2.0, -4.0, 2.0);
        let (g, ok) = QuadraticCritic::new(h).greedy_gain::<2, 1>(1e-8);
        assert!(ok);
        assert_eq!(g, SMatrix::<f64, 1, 2>::new(-1.0, 2.0));
        let mut h2 = h;
        h2[(2, 2)] = 1e-9;
        assert!(!QuadraticCritic::new(h2).control_block_ok::<2, 1>(1e-8));
        h2[(2, 2)] = -1.0;
        assert!(!QuadraticCritic::new(h2).control_block_ok::<2, 1>(1e-8));
    }

    #[test]
    fn the_guard_is_strict_and_a_guarded_gain_stays_finite() {
        let guard = 1e-8;
        let with_control_entry = |cc: f64| {
            QuadraticCritic::new(nalgebra::Matrix3::new(1.0, 0.0, 2.0, 0.0, 1.0, -4.0, 2.0, -4.0, cc))
        };
        assert!(!with_control_entry(guard).control_block_ok::<2, 1>(guard), "H_cc = guard fails");
        assert!(with_control_entry(2.0 * guard).control_block_ok::<2, 1>(guard));
        for cc in [0.0, -1.0, guard] {
            let (g, ok) = with_control_entry(cc).greedy_gain::<2, 1>(guard);
            assert!(!ok & g.iter().all(|v| v.is_finite()), "H_cc = {cc}: {g}");
        }
    }

    #[test]
    fn greedy_gain_of_two_controls_by_hand() {
        // S = 2, M = 2: H_cc = diag(2, 4), H_cs = [[2, -4], [4, 8]], so
        // G = -H_cc^-1 H_cs = -[[1, -2], [1, 2]].
        let h = nalgebra::Matrix4::new(
            1.0, 0.0, 2.0, 4.0, //
            0.0, 1.0, -4.0, 8.0, //
            2.0, -4.0, 2.0, 0.0, //
            4.0, 8.0, 0.0, 4.0,
        );
        let (g, ok) = QuadraticCritic::new(h).greedy_gain::<2, 2>(1e-8);
        assert!(ok);
        assert_eq!(g, nalgebra::Matrix2::new(-1.0, 2.0, -1.0, -2.0));
        assert!(QuadraticCritic::new(h).control_block_ok::<2, 2>(1e-8));
        // A singular control block fails the guard.
        let mut singular = h;
        singular[(3, 3)] = 0.0;
        assert!(!QuadraticCritic::new(singular).control_block_ok::<2, 2>(1e-8));
    }

    #[test]
    fn the_update_state_checks_visit_every_entry() {
        let finite = SMatrix::<f64, 3, 3>::identity();
        assert!(Rls::<3>::state_finite(&finite) & !Rls::<3>::state_nar(&finite));
        for (i, bad) in [(0, f64::NAN), (4, f64::INFINITY), (8, f64::NEG_INFINITY)] {
            let mut p = finite;
            p[i] = bad;
            assert!(!Rls::<3>::state_finite(&p), "entry {i} = {bad}");
        }
        assert!(Gradient::state_finite::<f64>(&()) & !Gradient::state_nar::<f64>(&()));
        use crate::fixed_point::Fix64;
        let fix = SMatrix::<Fix64, 3, 3>::identity();
        assert!(Rls::<3>::state_finite(&fix) & !Rls::<3>::state_nar(&fix));
        for nars in [1, 2, 3, 9] {
            let mut p = fix;
            p.iter_mut().take(nars).for_each(|x| *x = Fix64::NAR);
            assert!(Rls::<3>::state_nar(&p) & !Rls::<3>::state_finite(&p), "{nars} NaR entries");
        }
    }

    #[test]
    fn rls_step_by_arrays() {
        // D = 2 (W = 3), P = diag(2, 1, 0.5), H = [[2, 0.5], [0.5, 1]], z = [1, 2], z' = [0.5, 1],
        // gamma = 1, lambda = 0.9, cost 1: phi = [0.75, 3, 3] (as in the Algorithm 2 test).
        let critic = QuadraticCritic::new(Matrix2::new(2.0, 0.5, 0.5, 1.0));
        let mut s = RlsSettings {
            discount: 1.0,
            forgetting: 0.9,
            initial_covariance: 1.0,
            max_covariance_trace: 1e6,
        };
        let p = SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(2.0, 1.0, 0.5));
        let step = critic.rls_step(&s, 1.0, &p, &Vector2::new(1.0, 2.0), &Vector2::new(0.5, 1.0), 1.0);
        // By hand with arrays: w = [2, 0.5, 1], w.phi = 6, e = 2 * 1 - 6 = -4;
        // P phi = [1.5, 3, 1.5], phi.P phi = 1.125 + 9 + 4.5 = 14.625, denominator 15.525.
        let w = [2.0, 0.5, 1.0];
        let phi = [0.75, 3.0, 3.0];
        let pphi = [1.5, 3.0, 1.5];
        let den = 0.9 + phi.iter().zip(pphi).map(|(a, b)| a * b).sum::<f64>();
        let k: Vec<f64> = pphi.iter().map(|v| v / den).collect();
        let e = 2.0 - w.iter().zip(phi).map(|(a, b)| a * b).sum::<f64>();
        let w2: Vec<f64> = w.iter().zip(&k).map(|(a, b)| a + b * e).collect();
        assert!((step.critic.td_error - 2.0).abs() < 1e-15);
        assert!((step.critic.matrix[(0, 0)] - w2[0]).abs() < 1e-14);
        assert!((step.critic.matrix[(0, 1)] - w2[1]).abs() < 1e-14);
        assert!((step.critic.matrix[(1, 0)] - w2[1]).abs() < 1e-14);
        assert!((step.critic.matrix[(1, 1)] - w2[2]).abs() < 1e-14);
        for (i, ki) in k.iter().enumerate() {
            for (j, pj) in pphi.iter().enumerate() {
                let pij = if i == j { [2.0, 1.0, 0.5][i] } else { 0.0 };
                let want = (pij - ki * pj) / 0.9;
                assert!((step.state[(i, j)] - want).abs() < 1e-14, "P[{i}][{j}]");
            }
        }
        assert!(!step.reset);
        // A covariance beyond its bound is reset to p0 I.
        s.max_covariance_trace = 1.0;
        let reset = critic.rls_step(&s, 1.0, &p, &Vector2::new(1.0, 2.0), &Vector2::new(0.5, 1.0), 1.0);
        assert!(reset.reset);
        assert_eq!(reset.state, SMatrix::<f64, 3, 3>::identity());
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: RngSeed::Fixed(5), .. ProptestConfig::default() })]
        #[test]
        fn basis_reproduces_the_quadratic_form(
            entries in proptest::collection::vec(-10.0f64..10.0, 21),
            z in proptest::collection::vec(-10.0f64..10.0, 6),
        ) {
            let w = SVector::<f64, 21>::from_iterator(entries.iter().copied());
            let h = from_weights::<f64, 6, 21>(&w);
            prop_assert_eq!(weights::<f64, 6, 21>(&h), w);
            let z = SVector::<f64, 6>::from_iterator(z.iter().copied());
            let lhs = 0.5 * w.dot(&quadratic_basis::<f64, 6, 21>(&z));
            let rhs = QuadraticCritic::new(h).value(&z);
            prop_assert!((lhs - rhs).abs() <= 1e-9 * (1.0 + rhs.abs()), "{} vs {}", lhs, rhs);
        }

        #[test]
        fn algorithm2_matrix_form_equals_weight_form(
            entries in proptest::collection::vec(-5.0f64..5.0, 10),
            z in proptest::collection::vec(-3.0f64..3.0, 4),
            zn in proptest::collection::vec(-3.0f64..3.0, 4),
            cost in 0.0f64..10.0,
        ) {
            let w = SVector::<f64, 10>::from_iterator(entries.iter().copied());
            let critic = QuadraticCritic::new(from_weights::<f64, 4, 10>(&w));
            let z = SVector::<f64, 4>::from_iterator(z.iter().copied());
            let zn = SVector::<f64, 4>::from_iterator(zn.iter().copied());
            let s = settings(Algorithm::Modified, Regressor::DifferenceOfBases, true);
            let step = critic.step(&s, 1.0, &z, &zn, cost);
            let phi = quadratic_basis::<f64, 4, 10>(&z) - quadratic_basis::<f64, 4, 10>(&zn);
            let delta = 0.5 * w.dot(&phi) - cost;
            let w2 = w - phi * (0.1 / (1.0 + phi.norm_squared()) * delta);
            prop_assert!((step.td_error - delta).abs() <= 1e-9 * (1.0 + delta.abs()));
            let got = weights::<f64, 4, 10>(&step.matrix);
            prop_assert!((got - w2).abs().max() <= 1e-9 * (1.0 + w2.abs().max()));
        }
    }
}
