#!/usr/bin/env bash
# Timing checks (issue 6): lints and unit-tests the timing firmware (firmware-timing/, its own
# workspace) and the instruction-counting QEMU plugin (tools/icount-plugin/, its own workspace,
# built from crates.io's qemu-plugin-sys) and builds both. The timing tests themselves,
# tests/tests/timing_mcu.rs (every tick's instructions on the Cortex-M4F under QEMU, against the
# budgets, the absolute goals and the 5 % spread) and tests/tests/timing_host.rs (host wall-clock
# bound), run in scripts/ci.sh's `cargo test --workspace`; run on its own, this script runs them
# too, after installing what it needs (scripts/ci-lib.sh).
# Usage: bash scripts/ci-timing.sh        (scripts/ci.sh calls it before the host tests)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"

step "icount plugin: fmt, clippy (-D warnings), unit tests, release build"
cd "$ci_root/tools/icount-plugin"
cargo fmt --check
cargo clippy --all-targets -- -D warnings
cargo test
cargo build --release
ls -l "$CARGO_TARGET_DIR/release/libadaptrack_icount_plugin.so"

step "timing firmware: fmt, clippy for thumbv7em-none-eabihf and the host, the runs' unit tests, build"
cd "$ci_root/firmware-timing"
cargo fmt --check
cargo clippy --release -- -D warnings
cargo clippy --target "$host" --all-targets -- -D warnings
# On the host: every segment of every run passes through its condition (saturation, the guards,
# bad input), so the timing test measures what it claims to.
cargo test --target "$host"
cargo build --release
elf_size "$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/adaptrack-timing"

if [ "${ADAPTRACK_CI_ALL:-}" != 1 ]; then
  step "timing tests: instructions per tick on the Cortex-M4F (QEMU + plugin), host wall clock"
  cd "$ci_root"
  cargo test --workspace --test timing_mcu --test timing_host -- --nocapture --test-threads=1
fi

step "timing checks passed"
