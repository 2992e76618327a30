#!/usr/bin/env bash
# Fuzz targets (fuzz/, its own workspace): formats and builds both cargo-fuzz targets with the
# stable toolchain (`cargo build`: the targets, libfuzzer-sys and its libFuzzer, without
# cargo-fuzz's coverage instrumentation and sanitizer), so that CI compiles them, and runs each
# for a fixed number of inputs from a fixed seed (ADAPTRACK_FUZZ_RUNS, default 10 000) as a smoke
# test: without coverage guidance libFuzzer only mutates short inputs, so this is no fuzzing.
# Fuzzing: `cargo install cargo-fuzz --locked && cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run tick`
# (and `restore`); with cargo-fuzz installed, this script does that for the same number of runs.
# Usage: bash scripts/ci-fuzz.sh        (scripts/ci.sh calls it)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"
cd "$ci_root/fuzz"

runs="${ADAPTRACK_FUZZ_RUNS:-10000}"

step "fuzz: fmt, build"
cargo fmt --check
if cargo fuzz --version >/dev/null 2>&1; then
  RUSTC_BOOTSTRAP=1 cargo fuzz build
  run_target() { RUSTC_BOOTSTRAP=1 timeout --kill-after=10 300 cargo fuzz run "$1" -- -runs="$runs" -seed=1; }
else
  echo "cargo-fuzz is not installed: building the targets with plain cargo (no coverage instrumentation)"
  cargo build --bins
  run_target() { timeout --kill-after=10 300 "$CARGO_TARGET_DIR/debug/$1" -runs="$runs" -seed=1; }
fi

for target in tick restore; do
  step "fuzz: $target, $runs runs from seed 1"
  run_target "$target"
done

step "fuzz checks passed"
