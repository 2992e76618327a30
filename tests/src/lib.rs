//! Cross-crate tests live in `tests/`. This library holds what several of them share: running the
//! firmware workspaces' own cargo builds and QEMU from a test ([`inner`]) and the timing tests'
//! absolute goals ([`goals`]), and the property tests' coverage counts
//! ([`coverage`]) and closed loops with wild sensor values ([`wild`]).

pub mod coverage;
pub mod goals;
pub mod inner;
pub mod wild;
