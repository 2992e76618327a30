//! Properties of the core on its own, with the wing's presets and no simulator or firmware: the
//! paper's controller and the Q-learning LQT learner on wild inputs ([`wild_inputs`]), the
//! fixed-point controller at the edges of its range ([`fixed_properties`]), and `f32` against
//! `f64` ([`precision`]). One test binary, one module per topic; every case is drawn from a fixed
//! seed.

// Its file stays at tests/tests/, where the core's documentation cites it.
#[path = "../fixed_properties.rs"]
mod fixed_properties;
mod precision;
mod wild_inputs;
