#!/usr/bin/env bash
# Board example checks: firmware-template/boards/stm32f429i-disc/ (STM32F429I-DISC1 on
# stm32f4xx-hal and RTIC 2; its own workspace). Installs the thumbv7em-none-eabihf target if
# missing, then: cargo fmt --check, clippy -D warnings, a release build, and the ELF's sizes.
# It only builds: the example needs the board and a debug probe (probe-rs) to run, and neither is
# here. The flash store it uses is tested on the host by scripts/ci-firmware.sh
# (firmware-template/tests/power_loss.rs).
# Usage: bash scripts/ci-board.sh
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "set-up: Rust target and components"
installed_targets="$(rustup target list --installed)"
grep -qx thumbv7em-none-eabihf <<<"$installed_targets" || rustup target add thumbv7em-none-eabihf
installed_components="$(rustup component list --installed)"
for component in rustfmt clippy; do
  grep -q "^$component" <<<"$installed_components" || rustup component add "$component"
done

cd firmware-template/boards/stm32f429i-disc
# Its own workspace, target dir and target triple: keep outer settings out.
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS \
  CARGO_BUILD_RUSTFLAGS RUSTDOCFLAGS

step "board: cargo fmt --check"
cargo fmt --check

step "board: clippy for thumbv7em-none-eabihf (-D warnings)"
cargo clippy --release -- -D warnings

step "board: release build"
cargo build --release

elf=target/thumbv7em-none-eabihf/release/adaptrack-stm32f429i-disc
step "board: sizes (flash = .vector_table + .text + .rodata + .data; static RAM = .data + .bss + .uninit)"
if command -v llvm-size >/dev/null 2>&1; then
  llvm-size "$elf"
  llvm-size -A "$elf" | grep -E '^\.(vector_table|text|rodata|data|bss|uninit) '
elif command -v size >/dev/null 2>&1; then
  size "$elf"
  size -A "$elf" | grep -E '^\.(vector_table|text|rodata|data|bss|uninit) '
else
  echo "(no llvm-size or size: sizes not printed)"
fi

step "board checks passed (built only: running it needs the board and probe-rs)"
