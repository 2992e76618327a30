#!/usr/bin/env bash
# The project's test command and CI's one entry point (.ci/run runs it with CI=true: then no test
# may skip). It installs what it needs on a fresh machine (once: qemu-system-arm, the thumb
# targets, rustfmt and clippy), then runs every check, each test once.
#
# Two halves run at the same time, because most firmware builds are single-threaded (one codegen
# unit, fat LTO) and the two overlap on two cores:
# - the inner workspaces (one target directory, target/inner/; output prefixed `[inner]`): the
#   firmware workspace firmware-template/ (the template, its on-target rigs under rigs/ and the
#   board's example under boards/) and the fuzz targets tests/fuzz/;
# - the host workspace (target/): clippy, then the test build.
# Then every host test runs (the QEMU tests reusing the inner builds), the generated tables are
# checked and rustdoc runs.
#
# Usage: bash scripts/ci.sh            everything
#        bash scripts/ci.sh PART...    only these parts of the inner half, each with the QEMU runs
#                                      and tests that otherwise run with the host tests:
#          firmware  the template and qemu/: fmt, clippy (three feature sets), host tests, builds,
#                    QEMU runs
#          rigs      the icount plugin, the timing rig (M4F; M7 in f64) and the fixed-point rig (M0, M3):
#                    clippy, unit tests, builds; then their QEMU tests and the wall-clock test
#          fuzz      the cargo-fuzz targets: fmt, build, a smoke run of each from a fixed seed
#          board     the STM32F429I-DISC1 example: clippy, release build, sizes (no run: it needs
#                    the board and a probe)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
t0="$(date +%s)"

# `==> [+m:ss] what`: the time since the start of this run.
step() {
  local t=$(($(date +%s) - t0))
  printf '\n==> [+%d:%02d] %s\n' $((t / 60)) $((t % 60)) "$*"
}

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

setup() {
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
}

# An ELF's sizes (flash = .vector_table + .text + .rodata + .data; static RAM = .data + .bss +
# .uninit), if a size tool is installed.
elf_size() {
  local tool
  for tool in llvm-size size; do
    if command -v "$tool" >/dev/null 2>&1; then
      "$tool" "$1"
      "$tool" -A "$1" | grep -E '^\.(vector_table|text|rodata|data|bss|uninit) '
      return
    fi
  done
  echo "(no llvm-size or size: sizes not printed)"
}

# `timeout` QEMU (or a cargo runner) into a log, so that a HardFault cannot spin forever (never
# pipe QEMU into head); prints the log, fails naming `what` if the run or any `grep -q` pattern
# of `expect` (one per line) fails.
qemu_run() { # what expect command...
  local what=$1 expect=$2 log pattern
  shift 2
  log="$(mktemp)"
  if ! timeout --kill-after=10 300 "$@" >"$log" 2>&1; then
    cat "$log"
    echo "$what failed" >&2
    exit 1
  fi
  cat "$log"
  while IFS= read -r pattern; do
    grep -q -- "$pattern" "$log" || { echo "$what: no line matching '$pattern'" >&2; exit 1; }
  done <<<"$expect"
  rm -f "$log"
}

host="$(rustc -vV | sed -n 's/^host: //p')"
# The parts the host tests repeat (QEMU runs, timing tests) run only when a part runs on its own.
all=0

# The inner workspaces' build environment: one target directory, `target/inner/`, so that the
# crates they have in common (nalgebra and the rest, for the same target and profile) are built
# once. The host workspace keeps `target/` (its profiles share nothing with theirs, and apart it
# can build at the same time without waiting for their lock). The host tests' inner builds
# (tests/src/inner.rs) use ADAPTRACK_INNER_TARGET_DIR too, so they reuse these builds. Nothing else
# of an outer build may leak into the inner workspaces (their own target triples and flags).
# Debug builds (host tests and lints; never the firmware's release builds, whose instruction counts
# are measured) with line tables only: full debug info only slows compiling and linking them. No
# incremental state either: a clean build gains nothing from writing it.
export ADAPTRACK_INNER_TARGET_DIR="$root/target/inner"
export CARGO_PROFILE_DEV_DEBUG=line-tables-only
export CARGO_INCREMENTAL=0
inner_env() {
  export CARGO_TARGET_DIR="$ADAPTRACK_INNER_TARGET_DIR"
  unset CARGO_BUILD_TARGET_DIR CARGO_BUILD_TARGET RUSTFLAGS CARGO_ENCODED_RUSTFLAGS CARGO_BUILD_RUSTFLAGS \
    RUSTDOCFLAGS
}

# Formatting, of all three workspaces (the firmware workspace's covers its rigs and the board).
formatting() {
  step "cargo fmt --all --check: the host workspace, the firmware workspace, the fuzz targets"
  cargo fmt --all --check
  (cd firmware-template && cargo fmt --all --check)
  (cd tests/fuzz && cargo fmt --all --check)
}

# The firmware template (firmware-template/, the firmware workspace's root package), on QEMU's
# mps2-an386 (Cortex-M4F).
firmware() (
  inner_env
  cd "$root/firmware-template"
  step "firmware: clippy for thumbv7em-none-eabihf (-D warnings): log (default), defmt, no logging"
  cargo clippy --release -- -D warnings
  cargo clippy --release --no-default-features --features defmt -- -D warnings
  cargo clippy --release --no-default-features -- -D warnings

  step "firmware library on the host ($host): clippy, unit tests and doctests (the flash store's power cuts), rustdoc"
  cargo clippy --target "$host" --all-targets -- -D warnings
  cargo test --target "$host"
  RUSTDOCFLAGS="-D warnings" cargo doc --target "$host" --no-deps --lib

  step "qemu/ (shared with the rigs): clippy and doctests of the memory maps (a build-dependency: host) and of the semihosting exit and handlers (M4F, M0, host)"
  (cd qemu/memory-map && cargo clippy --target "$host" --all-targets -- -D warnings && cargo test --target "$host")
  (
    cd qemu/semihosting
    cargo clippy --release -- -D warnings
    cargo clippy --release --target thumbv6m-none-eabi -- -D warnings
    cargo clippy --target "$host" --all-targets -- -D warnings
    cargo test --target "$host"
  )

  step "firmware: release builds (defmt, no logging, default)"
  cargo build --release --no-default-features --features defmt
  cargo build --release --no-default-features
  cargo build --release
  elf_size "$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/adaptrack-firmware"

  local ran=$'^ticks 10001$\n^overruns 0$'
  # (tests/tests/on_target/firmware_qemu.rs runs the default build once more, compares it with the
  # host bit for bit and holds its worst task to 1 ms at 168 MHz.)
  step "firmware: the defmt build on QEMU (defmt-rtt; the summary still goes to semihosting)"
  qemu_run "the firmware's defmt build on QEMU" "$ran" cargo run --release --no-default-features --features defmt
  if [ "$all" = 0 ]; then
    step "firmware: nominal OTA2 scenario on QEMU (log feature, semihosting)"
    qemu_run "the firmware on QEMU" "$ran" cargo run --release
  fi
  step "firmware checks passed"
)

# The on-target rigs (firmware-template/rigs/): the instruction-counting QEMU plugin, what the
# timing rigs share, the timing rig (every tick's instructions on the Cortex-M4F) and the
# fixed-point rig (I32F32 on the FPU-less Cortex-M0 and M3). The tests that measure them,
# tests/tests/on_target/{timing_mcu,fixed_firmware}.rs, run with the host tests.
rigs() (
  inner_env
  local rigs="$root/firmware-template/rigs"
  step "icount plugin: clippy (-D warnings), unit tests, release build"
  cd "$rigs/icount-plugin"
  cargo clippy --all-targets -- -D warnings
  cargo test
  cargo build --release
  ls -l "$CARGO_TARGET_DIR/$host/release/libadaptrack_icount_plugin.so"

  step "timing scenario and markers: clippy and unit tests on the host"
  cd "$rigs/timing-scenario"
  cargo clippy --target "$host" --all-targets -- -D warnings
  cargo test --target "$host"

  step "timing rig: clippy for thumbv7em-none-eabihf (Cortex-M4F; and M7 with the f64 learner) and the host, the runs' unit tests, builds"
  cd "$rigs/timing"
  cargo clippy --release -- -D warnings
  cargo clippy --target "$host" --all-targets -- -D warnings
  # On the host: every segment of every run passes through its condition (saturation, the guards,
  # bad input), so the timing test measures what it claims to.
  cargo test --target "$host"
  cargo build --release
  elf_size "$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/adaptrack-timing"
  # The f64 learner's firmware for the Cortex-M7 (double-precision FPU): its own flags and target
  # directory, as tests/tests/on_target/timing_m7.rs builds and runs it.
  local m7=(--release --features fpu-f64 --config 'build.rustflags = ["-C", "target-cpu=cortex-m7"]'
    --target-dir "$CARGO_TARGET_DIR/cortex-m7")
  cargo clippy "${m7[@]}" --bin adaptrack-qlqt-f64 -- -D warnings
  cargo build "${m7[@]}" --bin adaptrack-qlqt-f64
  elf_size "$CARGO_TARGET_DIR/cortex-m7/thumbv7em-none-eabihf/release/adaptrack-qlqt-f64"

  step "fixed-point rig: clippy (M0, M3, host), unit tests on the host"
  cd "$rigs/fixed"
  local profile=release-small
  cargo clippy --profile "$profile" --target thumbv6m-none-eabi -- -D warnings
  cargo clippy --profile "$profile" --target thumbv7m-none-eabi -- -D warnings
  cargo clippy --target "$host" --all-targets -- -D warnings
  cargo test --target "$host"
  local board target cpu machine core
  for board in thumbv6m-none-eabi:cortex-m0:microbit:Cortex-M0 thumbv7m-none-eabi:cortex-m3:lm3s6965evb:Cortex-M3; do
    IFS=: read -r target cpu machine core <<<"$board"
    step "fixed-point rig: build for the $core; nominal STA2 (I32F32) on QEMU $machine"
    cargo build --profile "$profile" --target "$target"
    local elf="$CARGO_TARGET_DIR/$target/$profile/adaptrack-fixed"
    elf_size "$elf"
    # With the host tests, tests/tests/on_target/fixed_firmware.rs runs this build on QEMU (and
    # checks more).
    if [ "$all" = 0 ]; then
      qemu_run "the fixed-point rig on QEMU $machine" '^result sta2-i32f32 ticks 10001 .* saturated 0 faults 0$' \
        qemu-system-arm -cpu "$cpu" -machine "$machine" -nographic -semihosting-config enable=on,target=native \
        -icount shift=0,align=off,sleep=off -kernel "$elf"
    fi
  done

  if [ "$all" = 0 ]; then
    step "rigs' tests: instructions per tick on the Cortex-M4F, M7, M0 and M3 (QEMU + plugin), host wall clock"
    cd "$root"
    unset CARGO_TARGET_DIR
    cargo test -p adaptrack-tests --test on_target -- --nocapture timing_mcu:: timing_m7:: fixed_firmware::
    cargo test -p adaptrack-tests --test wall_clock -- --nocapture --test-threads=1
  fi
  step "rigs' checks passed"
)

# The fuzz targets (tests/fuzz/, their own workspace): built with the stable toolchain (`cargo
# build`: the targets, libfuzzer-sys and its libFuzzer, without cargo-fuzz's coverage
# instrumentation and sanitizer), so that CI compiles them, and each run for a fixed number of
# inputs from a fixed seed (ADAPTRACK_FUZZ_RUNS, default 10 000) as a smoke test: without coverage
# guidance libFuzzer only mutates short inputs, so this is no fuzzing. Fuzzing: `cargo install
# cargo-fuzz --locked && RUSTC_BOOTSTRAP=1 cargo fuzz run --fuzz-dir tests/fuzz tick` (and
# `restore`); with cargo-fuzz installed, this part does that for the same number of runs.
fuzz() (
  inner_env
  cd "$root/tests/fuzz"
  local runs="${ADAPTRACK_FUZZ_RUNS:-10000}" target
  step "fuzz: build"
  if cargo fuzz --version >/dev/null 2>&1; then
    RUSTC_BOOTSTRAP=1 cargo fuzz build --fuzz-dir .
    run_target() { RUSTC_BOOTSTRAP=1 timeout --kill-after=10 300 cargo fuzz run --fuzz-dir . "$1" -- -runs="$runs" -seed=1; }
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
)

# The STM32F429I-DISC1 example (firmware-template/boards/stm32f429i-disc/: stm32f4xx-hal and RTIC
# 2). It only builds: it needs the board and a debug probe (probe-rs) to run, and neither is here.
# The flash store it uses is tested on the host by the firmware part (firmware-template/tests/).
board() (
  inner_env
  cd "$root/firmware-template/boards/stm32f429i-disc"
  step "board: clippy for thumbv7em-none-eabihf (-D warnings)"
  cargo clippy --release -- -D warnings
  step "board: release build"
  cargo build --release
  step "board: sizes"
  elf_size "$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/adaptrack-stm32f429i-disc"
  step "board checks passed (built only: running it needs the board and probe-rs)"
)

# The host workspace builds into its own `target/` (scripts/results.sh reads its binaries there).
unset CARGO_TARGET_DIR
setup
formatting
if [ "$#" -gt 0 ]; then
  for part in "$@"; do
    case "$part" in
      firmware | rigs | fuzz | board) "$part" ;;
      *) echo "usage: bash scripts/ci.sh [firmware | rigs | fuzz | board]..." >&2; exit 2 ;;
    esac
  done
  step "checks passed: $*"
  exit 0
fi

# Everything: the inner checks leave the QEMU runs and timing tests to `cargo test --workspace`
# below (each test runs once).
all=1
inner_checks() {
  firmware
  rigs
  fuzz
  board
}
step "inner workspaces (prefixed [inner]): firmware template, rigs, fuzz targets, board"
inner_log="$(mktemp)"
(set -o pipefail; inner_checks 2>&1 | tee "$inner_log" | sed -u 's/^/[inner] /') &
inner_pid=$!
trap 'kill "$inner_pid" 2>/dev/null || true' EXIT

step "cargo clippy (all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
step "host tests: build"
cargo test --workspace --no-run

step "waiting for the inner workspaces' checks"
if ! wait "$inner_pid"; then
  echo "the inner workspaces' checks failed (their output, unprefixed, follows)" >&2
  cat "$inner_log" >&2
  exit 1
fi
trap - EXIT
rm -f "$inner_log"

step "host tests (with the QEMU tests: host/firmware agreement, timing budgets and goals)"
cargo test --workspace

# The tables between results markers in README.md and docs/REPRODUCTION.md against a fresh seeded
# run (the 1000-seed sweep included), with the debug binaries just built: no release build.
step "generated tables (scripts/results.sh --check --sweep --debug)"
bash scripts/results.sh --check --sweep --debug

# The core for thumbv7em-none-eabihf with no default features, in release: the timing rig builds
# exactly that (it depends on adaptrack with `default-features = false` and no features, with the
# same dependency versions as Cargo.lock), so it is not built a second time here.

step "rustdoc (-D warnings)"
RUSTDOCFLAGS="-D warnings" cargo doc -p adaptrack -p flexwing --no-deps

step "all checks passed"
