//! Closed loops through host-sim's runner (the wing simulated on the host, no firmware): the two
//! presets on the paper's scenarios ([`paper_behaviour`]), the `rls` preset ([`beyond_the_paper`]),
//! the fault scenarios ([`faults`]), the uncertain scenario's Monte Carlo ([`uncertain_sweep`]),
//! the fixed-point controllers against `f64` ([`fixed_point`]) and the golden traces under
//! `tests/fixtures/` ([`golden`]). One test binary, one module per topic.

mod beyond_the_paper;
mod faults;
// Its file stays at tests/tests/, where the core's documentation cites it.
#[path = "../fixed_point.rs"]
mod fixed_point;
mod golden;
mod paper_behaviour;
mod uncertain_sweep;
