//! # adaptrack
//!
//! An online, model-free, actor–critic adaptive tracking controller for microcontrollers: a Rust
//! implementation of Abouheaf, Gueaieb and Spinello, *Online Multi-Objective Model-Independent
//! Adaptive Tracking Mechanism for Dynamical Systems* (Robotics 8(4), 2019).
//!
//! Two linear feedback laws are learned online with no model of the plant:
//! - the **tracker** `C_k = Omega_a E_k`, `E_k = [e_k, e_{k-1}, e_{k-2}]` (a self-tuning discrete
//!   PID), with a quadratic critic `Omega_c` over `[E_k; C_k]` ([`tracker`]);
//! - the **optimizer** `U_k = Upsilon_a X_k`, with a quadratic critic `Upsilon_c` over
//!   `[X_k; U_k]` ([`optimizer`]).
//!
//! Each critic is trained by value iteration, Algorithm 1 (direct, eq. `critic1`) or Algorithm 2
//! (modified Bellman form, eq. `critic2`) ([`critic`]); each actor steps toward its critic's greedy
//! gain (eqs. `actor1`/`actor2`, [`actor`]). The plant receives `U_T = U_k + C_k`
//! ([`controller`]).
//!
//! The crate is `no_std`, allocates nothing and cannot panic in the tick: sizes are const
//! generics over nalgebra's static matrices, the configuration is validated once
//! ([`ControllerConfig::validate`]), bad input gets a safe command and a status flag
//! ([`safety`], [`Status`]), and an update that fails its health check is never committed.
//!
//! ```
//! use adaptrack::{presets, Algorithm, Mode, WingController};
//! use nalgebra::SVector;
//!
//! // The paper's wing, tracker plus optimizer, Algorithm 2, the robust preset, in f32.
//! let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut controller = WingController::<f32>::try_new(config)?;
//! // Each 1 ms: measure X = [v_l, p, r, phi, psi] (SI, rad) and the roll reference (rad).
//! let x = SVector::<f32, 5>::from([40.0, 1.6, 0.8, -0.8, 0.2]);
//! let report = controller.tick(&x, 0.1);
//! let command = report.command[0]; // U_T for the control bar
//! assert!(command.is_finite() && report.status.is_empty() == false); // first tick: no learning yet
//! # Ok::<(), adaptrack::ConfigError>(())
//! ```
//!
//! Logging for the code that embeds the crate goes through the [`log`] shim (features `defmt` or
//! `log`, at most one).
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod log;

pub mod actor;
pub mod config;
pub mod controller;
pub mod critic;
pub mod fixed_point;
pub mod learner;
mod linalg;
pub mod optimizer;
pub mod presets;
pub mod probing;
pub mod qlqt;
pub mod safety;
pub mod scalar;
pub mod snapshot;
pub mod status;
pub mod tracker;

pub use config::{ConfigError, ControllerConfig, Mode};
pub use controller::{Controller, RateScale, TickReport};
pub use critic::{Algorithm, Regressor};
pub use learner::{ActorStep, LearningSettings};
pub use scalar::Scalar;
pub use snapshot::{SnapshotError, SnapshotScalar};
pub use status::Status;

/// The controller for the paper's flexible wing: 5 states, 1 control, a 6 x 6 state critic,
/// 3 error samples and a 4 x 4 tracker critic.
pub type WingController<T> = Controller<T, 5, 1, 6, 3, 0, 3, 4>;

pub use presets::WingConfig;
