#!/usr/bin/env bash
# Fixed-point checks (issue 9): installs what they need on a fresh machine (qemu-system-arm, the
# thumbv6m-none-eabi and thumbv7m-none-eabi targets, rustfmt and clippy), lints and unit-tests the
# fixed-point firmware (firmware-fixed/, its own workspace), builds it for the Cortex-M0 and the
# Cortex-M3 and runs its nominal STA2 scenario (I32F32) under QEMU on `microbit` and `lm3s6965evb`,
# and builds the instruction-counting plugin (tools/icount-plugin/) that the host test
# tests/tests/fixed_firmware.rs uses (run by `cargo test --workspace`: the firmware's results equal
# host-sim's `--precision i32f32` bit for bit, and every tick fits its instruction budget).
# Usage: bash scripts/ci-fixed.sh        (scripts/ci.sh calls it before the host tests)
# Time: about 2.5 minutes cold (two fat-LTO firmware builds, the plugin), 15 s warm.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

step "fixed-point set-up: qemu-system-arm"
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  as_root apt-get update
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-arm
fi
qemu-system-arm --version | head -n 1

step "fixed-point set-up: Rust targets and components"
installed_targets="$(rustup target list --installed)"
for target in thumbv6m-none-eabi thumbv7m-none-eabi; do
  grep -qx "$target" <<<"$installed_targets" || rustup target add "$target"
done
installed_components="$(rustup component list --installed)"
for component in rustfmt clippy; do
  grep -q "^$component" <<<"$installed_components" || rustup component add "$component"
done
host="$(rustc -vV | sed -n 's/^host: //p')"

root="$(pwd)"
# The inner workspaces have their own target dirs and triples: do not let an outer setting
# redirect or reconfigure them (the test clears the same variables, so it reuses these builds).
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS \
  CARGO_BUILD_RUSTFLAGS RUSTDOCFLAGS

step "fixed-point firmware: fmt, clippy (M0, M3, host), unit tests on the host"
cd "$root/firmware-fixed"
cargo fmt --check
cargo clippy --release --target thumbv6m-none-eabi -- -D warnings
cargo clippy --release --target thumbv7m-none-eabi -- -D warnings
cargo clippy --target "$host" --all-targets -- -D warnings
cargo test --target "$host"

run_board() { # target cpu machine
  local log elf
  log="$(mktemp)"
  elf="target/$1/release/adaptrack-fixed"
  cargo build --release --target "$1"
  if command -v llvm-size >/dev/null 2>&1; then llvm-size "$elf"; elif command -v size >/dev/null 2>&1; then size "$elf"; fi
  # `timeout` ends QEMU too (a HardFault would otherwise spin forever); never pipe QEMU into head.
  if ! timeout --kill-after=10 300 qemu-system-arm -cpu "$2" -machine "$3" -nographic \
      -semihosting-config enable=on,target=native -icount shift=0,align=off,sleep=off \
      -kernel "$elf" >"$log" 2>&1; then
    cat "$log"
    echo "fixed-point firmware on QEMU $3 failed" >&2
    exit 1
  fi
  cat "$log"
  grep -q '^result sta2-i32f32 ticks 10001 .* saturated 0 faults 0$' "$log" \
    || { echo "the STA2 scenario did not run cleanly on $3" >&2; exit 1; }
  rm -f "$log"
}

step "fixed-point firmware: nominal STA2 (I32F32) on QEMU microbit (Cortex-M0)"
run_board thumbv6m-none-eabi cortex-m0 microbit
step "fixed-point firmware: nominal STA2 (I32F32) on QEMU lm3s6965evb (Cortex-M3)"
run_board thumbv7m-none-eabi cortex-m3 lm3s6965evb

step "icount plugin (for the per-tick instruction counts of tests/tests/fixed_firmware.rs)"
cd "$root/tools/icount-plugin"
cargo build --release

step "fixed-point checks passed"
