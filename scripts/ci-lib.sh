# Shared by scripts/ci.sh and its step scripts (ci-firmware.sh, ci-timing.sh, ci-fixed.sh,
# ci-fuzz.sh); sourced, not run. It defines `step`, runs the set-up once (installs what the checks
# need on a fresh machine: qemu-system-arm, the thumb targets, rustfmt and clippy; skipped when
# scripts/ci.sh has already done it) and sets the build environment of the inner workspaces.
# shellcheck shell=bash

ci_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ADAPTRACK_CI_T0="${ADAPTRACK_CI_T0:-$(date +%s)}"

# `==> [+m:ss] what`: the time since the start of this run (scripts/ci.sh's, if it runs this one).
step() {
  local t=$(($(date +%s) - ADAPTRACK_CI_T0))
  printf '\n==> [+%d:%02d] %s\n' $((t / 60)) $((t % 60)) "$*"
}

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

ci_setup() {
  step "set-up: qemu-system-arm (TCG plugins need QEMU >= 4.2; Debian 12 has 7.2), Rust targets and components"
  if ! command -v qemu-system-arm >/dev/null 2>&1; then
    as_root apt-get update
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-arm
  fi
  qemu-system-arm --version | head -n 1
  local installed missing=() target component
  installed="$(rustup target list --installed)"
  for target in thumbv7em-none-eabihf thumbv6m-none-eabi thumbv7m-none-eabi; do
    grep -qx "$target" <<<"$installed" || missing+=("$target")
  done
  if [ "${#missing[@]}" -gt 0 ]; then rustup target add "${missing[@]}"; fi
  installed="$(rustup component list --installed)"
  for component in rustfmt clippy; do
    grep -q "^$component" <<<"$installed" || rustup component add "$component"
  done
  export ADAPTRACK_CI_SET_UP=1
}

if [ "${ADAPTRACK_CI_SET_UP:-}" != 1 ]; then ci_setup; fi

host="$(rustc -vV | sed -n 's/^host: //p')"

# One target directory for the inner workspaces (firmware-template/, firmware-timing/,
# firmware-fixed/, tools/icount-plugin/, fuzz/), so that the crates they have in common (nalgebra
# and the rest, for the same target and profile) are built once: `target/inner/`. The host
# workspace keeps `target/` (its profiles share nothing with theirs, and apart it can build at the
# same time without waiting for their lock). The host tests' inner builds (tests/src/inner.rs) use
# ADAPTRACK_INNER_TARGET_DIR too, so they reuse these builds. Nothing else of an outer build may
# leak into the inner workspaces (their own target triples and flags).
export ADAPTRACK_INNER_TARGET_DIR="$ci_root/target/inner"
export CARGO_TARGET_DIR="$ADAPTRACK_INNER_TARGET_DIR"
unset CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS CARGO_BUILD_RUSTFLAGS \
  RUSTDOCFLAGS
# Debug builds (host tests and lints; never the firmware's release builds, whose instruction counts
# are measured) with line tables only: full debug info only slows compiling and linking them. No
# incremental state either: a clean build gains nothing from writing it.
export CARGO_PROFILE_DEV_DEBUG=line-tables-only
export CARGO_INCREMENTAL=0

# An ELF's sizes, if a size tool is installed.
elf_size() {
  if command -v llvm-size >/dev/null 2>&1; then llvm-size "$1"; elif command -v size >/dev/null 2>&1; then size "$1"; fi
}
