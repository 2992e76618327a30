//! host-sim: the paper's flexible-wing experiments driven through the adaptrack core at 1 kHz.
//! `cargo run -p host-sim --release` runs the default comparison.
//!
//! The modules form layers: each uses only modules of the layers below it (and of its own layer
//! where listed in order), never one above, so the crate has no import cycle.
//!
//! | layer | modules | what |
//! | --- | --- | --- |
//! | 1. foundations | [`linalg`], [`scenario`], [`rng`] | dense linear algebra (DARE, expm, eigenvalues); scenarios, references and the names on the command line; the seeded random streams |
//! | 2. parts of a run | [`plant`], [`poles`], [`policy`], [`faults`], [`config_file`] | plant models; poles; the controller interface and its impls for the core's controllers; fault injection; configuration overrides |
//! | 3. the loop | [`run`] | a [`run::RunSpec`], its plant, and [`run::drive`], which ticks a given controller and the plant together |
//! | 4. recording | [`trace`] | [`trace::simulate_with`]: a run with a given controller recorded into a [`trace::Trace`] |
//! | 5. metrics | [`metrics`] | RMS, NACI, jtrk, settling, bounds, poles: the [`metrics::Summary`] of a trace or of a streamed run |
//! | 6. baselines | [`baselines`] | model-based LQT (also over a learner's augmented state), PID and fixed taps (and their tuning), policy iteration |
//! | 7. the learner | [`qlqt`] | the Q-learning LQT learner on the wing: configuration, policy, the model-based gain it is measured against |
//! | 8. the registry | [`registry`] | which controller a spec names ([`registry::build_policy`]), and [`registry::simulate`] / [`registry::summarize_run`] with it |
//! | 9. analyses and outputs | [`plots`], [`output`], [`qlqt_report`], [`experiments`], [`table`], [`plant_file`] | figures, CSV/JSON, the learner's report, comparisons and sweeps, tables, any linear plant from a TOML file |
//! | 10. the command line | [`cli`] | `host-sim`'s subcommands |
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
pub mod qlqt_report;
pub mod registry;
pub mod rng;
pub mod run;
pub mod scenario;
pub mod table;
pub mod trace;

/// docs/TUNING.md, the tuning guide (its Rust examples run as doc tests).
#[doc = include_str!("../../docs/TUNING.md")]
pub mod tuning_guide {}
