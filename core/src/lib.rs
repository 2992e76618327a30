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
//! use adaptrack::presets::PlantSpec;
//! use adaptrack::{Algorithm, Mode};
//! use nalgebra::SVector;
//!
//! // A plant of two states [position, velocity] and one command, the position tracked:
//! // tracker plus optimizer, Algorithm 2, the robust preset with unit weights, in f32.
//! let plant = PlantSpec::<f32, 2, 1, 3>::unit(0);
//! let config = plant.robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut controller = <adaptrack::controller_type!(f32, 2, 1, 3, 0)>::try_new(config)?; // validated once
//! // Each sample: measure X (the plant's units) and the reference for the tracked state.
//! let report = controller.tick(&SVector::from([0.5, 0.0]), 1.0);
//! let command = report.command[0]; // U_T for the actuator
//! assert!(command.is_finite() && report.status.is_empty() == false); // first tick: no learning yet
//! # Ok::<(), adaptrack::ConfigError>(())
//! ```
//!
//! The crate knows no plant: sizes are const generics ([`controller_type!`] names a controller's
//! type from its independent sizes), weights and units come from the configuration (the paper's example plant has its model and presets in a crate of its own).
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
#[cfg(feature = "serde")]
pub mod config_serde;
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

#[cfg(test)]
mod test_plant;

pub use config::{ConfigError, ControllerConfig, Mode};
pub use controller::{Controller, RateScale, TickReport};
pub use critic::{Algorithm, CriticUpdate, Gradient, GradientSettings, Regressor, Rls, RlsSettings};
pub use learner::{ActorStep, LearningSettings};
pub use scalar::Scalar;
pub use snapshot::{SnapshotError, SnapshotScalar};
pub use status::Status;
