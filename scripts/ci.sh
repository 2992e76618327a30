#!/usr/bin/env bash
# The project's test command: installs what it needs on a fresh machine (once, scripts/ci-lib.sh:
# qemu-system-arm, the thumb targets, rustfmt and clippy), then runs every check, each test once.
# The inner workspaces' checks (firmware-template/, firmware-timing/ and the icount plugin,
# firmware-fixed/, fuzz/: scripts/ci-{firmware,timing,fixed,fuzz}.sh, one target directory
# `target/inner/`) run while the host workspace is linted and its tests are built (in `target/`):
# most of the firmware builds are single-threaded (codegen-units 1, fat LTO), so on two cores the
# two halves overlap. Their output is prefixed `[inner]`. Then every host test runs, the QEMU tests
# (host/firmware agreement, instruction budgets and goals) reusing the inner builds.
# Usage: bash scripts/ci.sh        (CI runs it through .ci/run, with CI=true: then no test may skip)
set -euo pipefail
# shellcheck source=ci-lib.sh
. "$(dirname "$0")/ci-lib.sh"
cd "$ci_root"
# The step scripts leave the tests to `cargo test --workspace` below (each test runs once).
export ADAPTRACK_CI_ALL=1

step "cargo fmt --check"
cargo fmt --all --check

inner_checks() {
  bash scripts/ci-firmware.sh
  bash scripts/ci-timing.sh
  bash scripts/ci-fixed.sh
  bash scripts/ci-fuzz.sh
  bash scripts/ci-board.sh
}
step "inner workspaces (prefixed [inner]): firmware-template, timing firmware and icount plugin, fixed point, fuzz"
inner_log="$(mktemp)"
(set -o pipefail; inner_checks 2>&1 | tee "$inner_log" | sed -u 's/^/[inner] /') &
inner_pid=$!
trap 'kill "$inner_pid" 2>/dev/null || true' EXIT

# The host workspace builds into its own `target/`.
(
  unset CARGO_TARGET_DIR
  step "cargo clippy (all targets, -D warnings)"
  cargo clippy --workspace --all-targets -- -D warnings
  step "host tests: build"
  cargo test --workspace --no-run
)

step "waiting for the inner workspaces' checks"
if ! wait "$inner_pid"; then
  echo "the inner workspaces' checks failed (their output, unprefixed, follows)" >&2
  cat "$inner_log" >&2
  exit 1
fi
trap - EXIT
rm -f "$inner_log"

unset CARGO_TARGET_DIR
step "host tests (with the QEMU tests: host/firmware agreement, timing budgets and goals)"
cargo test --workspace

# The tables between results markers in README.md and docs/REPRODUCTION.md against a fresh seeded
# run (the 1000-seed sweep included), with the debug binaries just built: no release build.
step "generated tables (scripts/results.sh --check --sweep --debug)"
bash scripts/results.sh --check --sweep --debug

# The core for thumbv7em-none-eabihf with no default features, in release: firmware-timing/ builds
# exactly that (it depends on adaptrack with `default-features = false` and no features, with the
# same dependency versions as Cargo.lock), so it is not built a second time here.

step "rustdoc (-D warnings)"
RUSTDOCFLAGS="-D warnings" cargo doc -p adaptrack -p flexwing --no-deps

step "all checks passed"
