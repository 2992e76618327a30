#!/usr/bin/env bash
# Fixed-point checks (issue 9): lints and unit-tests the fixed-point firmware (firmware-fixed/, its
# own workspace), builds it for the Cortex-M0 and the Cortex-M3 and runs its nominal STA2 scenario
# (I32F32) under QEMU on `microbit` and `lm3s6965evb`. The host test tests/tests/fixed_firmware.rs
# (run by `cargo test --workspace`) reuses these builds: the firmware's results equal host-sim's
# `--precision i32f32` bit for bit, and every tick fits its instruction budget and goal. Run on its
# own, it first installs what it needs (scripts/ci-lib.sh).
# Usage: bash scripts/ci-fixed.sh        (scripts/ci.sh calls it before the host tests)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"
cd "$ci_root/firmware-fixed"

step "fixed-point firmware: fmt, clippy (M0, M3, host), unit tests on the host"
cargo fmt --check
cargo clippy --release --target thumbv6m-none-eabi -- -D warnings
cargo clippy --release --target thumbv7m-none-eabi -- -D warnings
cargo clippy --target "$host" --all-targets -- -D warnings
cargo test --target "$host"

run_board() { # target cpu machine
  local log elf
  log="$(mktemp)"
  elf="$CARGO_TARGET_DIR/$1/release/adaptrack-fixed"
  cargo build --release --target "$1"
  elf_size "$elf"
  # In scripts/ci.sh, tests/tests/fixed_firmware.rs runs this build on QEMU (and checks more).
  if [ "${ADAPTRACK_CI_ALL:-}" = 1 ]; then return; fi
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

step "fixed-point firmware: build for the Cortex-M0; nominal STA2 (I32F32) on QEMU microbit"
run_board thumbv6m-none-eabi cortex-m0 microbit
step "fixed-point firmware: build for the Cortex-M3; nominal STA2 (I32F32) on QEMU lm3s6965evb"
run_board thumbv7m-none-eabi cortex-m3 lm3s6965evb

step "fixed-point checks passed"
