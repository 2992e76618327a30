#!/usr/bin/env bash
# Timing checks (issue 6): installs what they need on a fresh machine (qemu-system-arm, the
# thumbv7em-none-eabihf target, rustfmt and clippy), lints and unit-tests the timing firmware
# (firmware-timing/, its own workspace) and the instruction-counting QEMU plugin
# (tools/icount-plugin/, its own workspace, built from crates.io's qemu-plugin-sys), then runs the
# timing tests: tests/tests/timing_mcu.rs (every tick's instructions on the Cortex-M4F under QEMU,
# against the budgets and the 5 % spread) and tests/tests/timing_host.rs (host wall-clock bound).
# Usage: bash scripts/ci-timing.sh        (scripts/ci.sh calls it before the host tests)
# Time: about 1 minute cold for the plugin and the timing firmware, 10 s warm; plus, when run on its
# own, the first build of the workspace's test profile (about 5 minutes cold on 2 cores), which
# `cargo test --workspace` then reuses: the timing tests are built with `--workspace` so that the
# features match that step's.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

step "timing set-up: qemu-system-arm (TCG plugins need QEMU >= 4.2; Debian 12 has 7.2)"
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  as_root apt-get update
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-arm
fi
qemu-system-arm --version | head -n 1

step "timing set-up: Rust target and components"
installed_targets="$(rustup target list --installed)"
grep -qx thumbv7em-none-eabihf <<<"$installed_targets" || rustup target add thumbv7em-none-eabihf
installed_components="$(rustup component list --installed)"
for component in rustfmt clippy; do
  grep -q "^$component" <<<"$installed_components" || rustup component add "$component"
done
host="$(rustc -vV | sed -n 's/^host: //p')"

root="$(pwd)"
# The inner workspaces have their own target dirs and triples: do not let an outer setting
# redirect or reconfigure them (the tests clear the same variables, so they reuse these builds).
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS \
  CARGO_BUILD_RUSTFLAGS RUSTDOCFLAGS

step "icount plugin: fmt, clippy (-D warnings), unit tests, release build"
cd "$root/tools/icount-plugin"
cargo fmt --check
cargo clippy --all-targets -- -D warnings
cargo test
cargo build --release
ls -l target/release/libadaptrack_icount_plugin.so

step "timing firmware: fmt, clippy for thumbv7em-none-eabihf and the host, the runs' unit tests, build"
cd "$root/firmware-timing"
cargo fmt --check
cargo clippy --release -- -D warnings
cargo clippy --target "$host" --all-targets -- -D warnings
# On the host: every segment of every run passes through its condition (saturation, the guards,
# bad input), so the timing test below measures what it claims to.
cargo test --target "$host"
cargo build --release
elf=target/thumbv7em-none-eabihf/release/adaptrack-timing
if command -v llvm-size >/dev/null 2>&1; then llvm-size "$elf"; elif command -v size >/dev/null 2>&1; then size "$elf"; fi

step "timing tests: instructions per tick on the Cortex-M4F (QEMU + plugin), host wall clock"
cd "$root"
cargo test --workspace --test timing_mcu --test timing_host -- --nocapture --test-threads=1

step "timing checks passed"
