#!/usr/bin/env bash
# The project's test command: installs what it needs on a fresh machine, then runs every check.
# Usage: bash scripts/ci.sh        (CI runs it through .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

step "set-up: Rust targets and components"
for target in thumbv7em-none-eabihf; do
  rustup target list --installed | grep -qx "$target" || rustup target add "$target"
done
for component in rustfmt clippy; do
  rustup component list --installed | grep -q "^$component" || rustup component add "$component"
done

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy (all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings

step "firmware: QEMU, thumbv7em build, run, clippy, fmt"
bash scripts/ci-firmware.sh

step "timing: instructions per tick on the Cortex-M4F (QEMU + plugin), host wall clock"
bash scripts/ci-timing.sh

step "fixed point: M0/M3 firmware under QEMU (microbit, lm3s6965evb), lints, the icount plugin"
bash scripts/ci-fixed.sh

step "host tests"
cargo test --workspace

step "core for thumbv7em-none-eabihf (no default features, release)"
cargo build -p adaptrack --release --no-default-features --target thumbv7em-none-eabihf

step "rustdoc (-D warnings)"
RUSTDOCFLAGS="-D warnings" cargo doc -p adaptrack -p flexwing --no-deps

step "all checks passed"
