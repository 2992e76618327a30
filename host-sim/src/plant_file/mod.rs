//! Any plant: `host-sim run|compare|sweep --plant FILE.toml` simulates a linear plant given by
//! its continuous matrices, sampled by zero-order hold, with the Q-learning LQT learner on
//! settings derived from the file's physical quantities ([`defaults`]), against the model-based
//! LQT and a tuned PID. docs/TUNING.md describes the file and the defaults; docs/plants/ ships
//! examples.
//!
//! ```toml
//! name = "dc-motor-position"
//! ts = 0.01                            # sample time, s
//! a = [[0.0, 1.0], [0.0, -10.0]]       # continuous A (n x n, n = 1 to 6)
//! b = [[0.0], [20.0]]                  # continuous B (n x 1)
//! x0 = [0.0, 0.0]                      # initial state (default zero)
//! tracked = 0                          # index of the tracked state
//! duration = 40.0                      # s
//! command_limits = [-12.0, 12.0]       # optional saturation
//! tracking_weight = 1.0                # S in jtrk = mean 1/2 (S e^2 + M u^2)
//! command_weight = 0.001               # M (default 0.01 S (r_scale / u_scale)^2)
//! [reference]
//! kind = "steps"                       # or "sine" with amplitude, period, offset
//! times = [0.0, 10.0, 20.0, 30.0]
//! values = [1.0, -1.0, 0.5, 0.0]
//! ```
//!
//! What real plants have (optional; [`spec`] checks them, [`run::simulate`] applies them):
//! `noise = [..]` and `noise_seed` (white Gaussian measurement noise, one seeded realisation
//! for every controller of a run), `quantisation = [..]`, `delay` (s), `[disturbance]` with
//! `time` and `value`, `[drift]` with `b_end_factor` and `a_end_factor`. [`suite`] generates
//! seeded plants and runs the suite (`host-sim suite`); [`run::audit_adoptions`] re-runs each
//! gain the learner adopted, frozen.

pub mod control;
pub mod defaults;
pub mod model;
pub mod report;
pub mod run;
pub mod spec;
pub mod suite;

pub use run::{AdoptionAudit, PlantRun, PlantSummary, PlantTrace, audit_adoptions, compare, run_mode, sweep};
pub use spec::{PlantFileError, PlantSpec};
pub use suite::{SuiteOptions, SuiteResult, run_suite, suite_plant};
