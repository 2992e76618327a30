//! Cross-crate tests live in `tests/`. This library holds what several of them share: running the
//! firmware workspaces' own cargo builds and QEMU from a test ([`inner`]) and the timing tests'
//! absolute goals ([`goals`]).

pub mod goals;
pub mod inner;
