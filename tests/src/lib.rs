//! Cross-crate tests live in `tests/`. This library holds what several of them share: running the
//! firmware workspaces' own cargo builds and QEMU from a test ([`inner`]).

pub mod inner;
