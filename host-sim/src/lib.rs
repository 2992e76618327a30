//! host-sim: the paper's flexible-wing experiments driven through the adaptrack core at 1 kHz.
//!
//! Plant models ([`plant`]), plant files for any linear plant ([`plant_file`]), references and scenarios ([`scenario`]), the simulation loop
//! ([`run`]), metrics ([`metrics`]), poles ([`poles`]), outputs ([`output`], [`plots`],
//! [`table`]) and the command line ([`cli`]). `cargo run -p host-sim --release` runs the default
//! comparison.
pub mod baselines;
pub mod cli;
pub mod config_file;
pub mod experiments;
pub mod faults;
pub mod linalg;
pub mod metrics;
pub mod output;
pub mod plant;
pub mod plant_file;
pub mod plots;
pub mod poles;
pub mod policy;
pub mod qlqt;
pub mod run;
pub mod scenario;
pub mod table;

/// docs/TUNING.md, the tuning guide (its Rust examples run as doc tests).
#[doc = include_str!("../../docs/TUNING.md")]
pub mod tuning_guide {}
