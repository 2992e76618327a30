#!/usr/bin/env bash
# Firmware checks: formats, lints, tests, builds and runs firmware-template/ (its own workspace) on
# QEMU's mps2-an386 (Cortex-M4F). Run on its own, it first installs what it needs (scripts/ci-lib.sh).
# Usage: bash scripts/ci-firmware.sh        (scripts/ci.sh calls it before the host tests)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"
cd "$ci_root/firmware-template"

step "firmware: cargo fmt --check"
cargo fmt --check

step "firmware: clippy for thumbv7em-none-eabihf (-D warnings): log (default), defmt, no logging"
cargo clippy --release -- -D warnings
cargo clippy --release --no-default-features --features defmt -- -D warnings
cargo clippy --release --no-default-features -- -D warnings

step "firmware library on the host ($host): clippy, unit tests and doctests, rustdoc"
cargo clippy --target "$host" --all-targets -- -D warnings
cargo test --target "$host"
RUSTDOCFLAGS="-D warnings" cargo doc --target "$host" --no-deps --lib

step "firmware: release builds (defmt, no logging, default)"
cargo build --release --no-default-features --features defmt
cargo build --release --no-default-features
cargo build --release
elf_size "$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/adaptrack-firmware"

run_on_qemu() {
  local log
  log="$(mktemp)"
  # `timeout` ends QEMU too (a HardFault would otherwise spin forever); never pipe QEMU into head.
  if ! timeout --kill-after=10 300 cargo run --release "$@" >"$log" 2>&1; then
    cat "$log"
    echo "firmware run on QEMU failed ($*)" >&2
    exit 1
  fi
  cat "$log"
  grep -qx 'ticks 10001' "$log" || { echo "firmware did not run 10001 ticks" >&2; exit 1; }
  grep -qx 'overruns 0' "$log" || { echo "firmware overran its 1 ms deadline" >&2; exit 1; }
  rm -f "$log"
}

# (tests/tests/firmware_qemu.rs runs the default build once more, compares it with the host bit for
# bit and holds its worst task to 1 ms at 168 MHz.)
step "firmware: the defmt build on QEMU (defmt-rtt; the summary still goes to semihosting)"
run_on_qemu --no-default-features --features defmt
if [ "${ADAPTRACK_CI_ALL:-}" != 1 ]; then
  step "firmware: nominal OTA2 scenario on QEMU (log feature, semihosting)"
  run_on_qemu
fi

step "firmware checks passed"
