#!/usr/bin/env bash
# Fuzz targets (fuzz/, its own workspace): installs cargo-fuzz when missing (into target/), builds both targets
# with its coverage instrumentation and AddressSanitizer (`RUSTC_BOOTSTRAP=1` lets the stable
# toolchain accept its nightly flags), and runs each for a fixed number of inputs from a fixed
# seed (ADAPTRACK_FUZZ_RUNS, default 50 000: a few seconds each). Any crash, failed invariant or
# sanitizer report fails the script.
# Usage: bash scripts/ci-fuzz.sh        (scripts/ci.sh calls it)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"
cd "$ci_root/fuzz"

runs="${ADAPTRACK_FUZZ_RUNS:-50000}"

step "fuzz: cargo-fuzz (installed from crates.io when missing), fmt, build"
# Installed into target/cargo-fuzz/ (not ~/.cargo), built in a temporary directory of its own.
export PATH="$ci_root/target/cargo-fuzz/bin:$PATH"
if ! cargo fuzz --version >/dev/null 2>&1; then
  env -u CARGO_TARGET_DIR cargo install cargo-fuzz --version 0.13.2 --locked --root "$ci_root/target/cargo-fuzz"
fi
cargo fuzz --version
cargo fmt --check
RUSTC_BOOTSTRAP=1 cargo fuzz build

for target in tick restore; do
  step "fuzz: $target, $runs runs from seed 1"
  RUSTC_BOOTSTRAP=1 timeout --kill-after=10 300 cargo fuzz run "$target" -- -runs="$runs" -seed=1
done

step "fuzz checks passed"
