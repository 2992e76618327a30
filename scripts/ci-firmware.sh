#!/usr/bin/env bash
# Firmware checks: installs what the firmware needs on a fresh machine (qemu-system-arm, the
# thumbv7em-none-eabihf target), then formats, lints, tests, builds and runs firmware-template/
# (its own workspace) on QEMU's mps2-an386 (Cortex-M4F).
# Usage: bash scripts/ci-firmware.sh        (scripts/ci.sh calls it before the host tests)
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

step "set-up: qemu-system-arm"
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  as_root apt-get update
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-arm
fi
qemu-system-arm --version

step "set-up: Rust target and components"
installed_targets="$(rustup target list --installed)"
grep -qx thumbv7em-none-eabihf <<<"$installed_targets" || rustup target add thumbv7em-none-eabihf
installed_components="$(rustup component list --installed)"
for component in rustfmt clippy; do
  grep -q "^$component" <<<"$installed_components" || rustup component add "$component"
done
host="$(rustc -vV | sed -n 's/^host: //p')"

cd firmware-template
# The firmware has its own workspace, target dir and target triple: do not let an outer setting
# redirect or reconfigure it (the host test tests/tests/firmware_qemu.rs clears the same ones, so
# it reuses this build).
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS \
  CARGO_BUILD_RUSTFLAGS RUSTDOCFLAGS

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

elf=target/thumbv7em-none-eabihf/release/adaptrack-firmware
if command -v llvm-size >/dev/null 2>&1; then llvm-size "$elf"; elif command -v size >/dev/null 2>&1; then size "$elf"; fi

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

step "firmware: nominal OTA2 scenario on QEMU (log feature, semihosting)"
run_on_qemu
step "firmware: the same with the defmt feature (defmt-rtt; the summary still goes to semihosting)"
run_on_qemu --no-default-features --features defmt

step "firmware checks passed"
