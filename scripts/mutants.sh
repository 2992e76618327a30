#!/usr/bin/env bash
# Mutation testing of the safety-critical code with cargo-mutants: every viable mutant must be
# caught by the tests, or be listed in scripts/mutants-equivalent.txt (a mutant that no test can
# tell from the original, with the reason). Not part of scripts/ci.sh: it rebuilds the code once
# per mutant.
#
# What it mutates, and the tests that must catch it:
# - core: core/src/safety.rs and core/src/snapshot.rs whole, and the guard and health checks of
#   core/src/controller.rs (sanitize, learn, protect, remember) and core/src/critic.rs (the greedy
#   gain's guard, the update state's finiteness and NaR checks); the core's unit tests
#   (`cargo test -p adaptrack --lib`), which run in a second: the cost is the build;
# - store: firmware-template/src/store/{flash.rs, gate.rs}; the firmware library's host unit
#   tests (`cargo test --lib --target HOST` in firmware-template/, its own workspace).
#
# Writes target/mutants-report/GROUP-summary.txt (per file: caught, missed, unviable, timeout;
# each missed mutant, marked equivalent or not) and cargo-mutants' own output under
# target/mutants-report/GROUP/mutants.out/ ($MUTANTS_REPORT instead of target/mutants-report if
# set). Exits 1 if a viable mutant survives that the list does not name (a timeout counts as
# caught: the mutant hangs a test), 2 on a usage error, 3 if cargo-mutants could not run (e.g.
# the unmutated tests fail).
#
# Time, measured with one job (niced) on two cores shared with two other developers' builds, each
# file on its own: safety.rs 27 minutes (56 mutants), snapshot.rs 72 (196), the guards of
# controller.rs and critic.rs 23 (66), the store 24 (189; gate.rs alone 2 once the store's target
# directory is built). A run of everything, not timed end to end, comes to about 2 hours (one
# core baseline, a full build of a fresh copy of the tree, 8 to 14 minutes, instead of three); a
# core mutant is an incremental build of the test binary, 10 to 25 s. docs/BENCHMARKS.md
# (section 8) has the counts.
#
# Usage: bash scripts/mutants.sh [core | store | FILE]...   (default: core store; a FILE, e.g.
#        core/src/snapshot.rs or firmware-template/src/store/gate.rs, runs that file alone)
# Installs cargo-mutants (`cargo install cargo-mutants --locked`) if it is missing.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
report="${MUTANTS_REPORT:-$root/target/mutants-report}"
equivalent="$root/scripts/mutants-equivalent.txt"
t0="$(date +%s)"

core_all=(core/src/safety.rs core/src/snapshot.rs core/src/controller.rs core/src/critic.rs)
store_all=(src/store/flash.rs src/store/gate.rs)
usage="usage: bash scripts/mutants.sh [core | store | FILE]...  (FILE: one of ${core_all[*]} firmware-template/${store_all[0]} firmware-template/${store_all[1]})"
core_files=() store_files=()
[ "$#" -gt 0 ] || set -- core store
for arg in "$@"; do
  case "$arg" in
    core) core_files+=("${core_all[@]}") ;;
    store) store_files+=("${store_all[@]}") ;;
    firmware-template/src/store/flash.rs | firmware-template/src/store/gate.rs)
      store_files+=("${arg#firmware-template/}") ;;
    core/src/safety.rs | core/src/snapshot.rs | core/src/controller.rs | core/src/critic.rs)
      core_files+=("$arg") ;;
    *) echo "$usage" >&2; exit 2 ;;
  esac
done
groups=()
[ "${#core_files[@]}" -eq 0 ] || groups+=(core)
[ "${#store_files[@]}" -eq 0 ] || groups+=(store)

if ! cargo mutants --version >/dev/null 2>&1; then
  cargo install cargo-mutants --locked
fi
cargo mutants --version
mkdir -p "$report"

# One test timeout for every mutant (a mutant that hangs a test is caught by it); the builds have
# their own, generous one (a busy machine took 14 minutes for the core's baseline). One job each
# (the core's `--jobs 1`; in place is one job by construction).
common=(--timeout 120 --build-timeout 2400 --no-shuffle)

# The core's files, and the functions of controller.rs and critic.rs under test (cargo-mutants
# matches --re against the names `--list` prints, which start with the file).
core_re='^core/src/(safety|snapshot)\.rs:'
core_re+='|^core/src/controller\.rs:.*::(sanitize|learn|protect|remember)( |$)'
core_re+='|^core/src/critic\.rs:.*::(greedy_gain|control_block_ok|state_finite|state_nar)( |$)'

# Runs cargo-mutants for one group; its exit status 0 (all caught), 2 (missed) and 3 (timeouts)
# mean it ran.
run_group() { # group
  local status=0
  case "$1" in
    core)
      local files=()
      for f in "${core_files[@]}"; do files+=(--file "$f"); done
      # Line tables only: full debug info only slows building and linking each mutant.
      CARGO_PROFILE_DEV_DEBUG=line-tables-only nice -n 19 cargo mutants -p adaptrack --jobs 1 "${common[@]}" \
        "${files[@]}" --re "$core_re" -o "$report/core" -- --lib || status=$?
      ;;
    store)
      local host files=()
      host="$(rustc -vV | sed -n 's/^host: //p')"
      for f in "${store_files[@]}"; do files+=(--file "$f"); done
      # cargo-mutants copies only the directory it runs in, and the firmware workspace's members
      # reach the core and flexwing by relative paths: mutate a scratch copy of the whole tree in
      # place instead (tracked and untracked files, nothing ignored), with a target directory of
      # its own that later runs reuse. The firmware's dev profile (opt-level "s", one codegen
      # unit, full debug info) is for the target; its host tests need none of it, and a mutant
      # builds in a fraction of the time without it. (In place means one job.)
      local tree="$report/store-tree"
      rm -rf "$tree"
      mkdir -p "$tree"
      git ls-files -z -co --exclude-standard | tar -c --null -T - | tar -x -C "$tree"
      (cd "$tree/firmware-template" && CARGO_TARGET_DIR="$report/store-target" \
        CARGO_PROFILE_DEV_OPT_LEVEL=0 CARGO_PROFILE_DEV_CODEGEN_UNITS=16 CARGO_PROFILE_DEV_DEBUG=line-tables-only \
        nice -n 19 cargo mutants --in-place "${common[@]}" "${files[@]}" --cargo-arg="--target=$host" \
        -o "$report/store" -- --lib) || status=$?
      ;;
  esac
  case "$status" in
    0 | 2 | 3) ;;
    *) echo "cargo-mutants failed for $1 (exit $status); see $report/$1/mutants.out/" >&2; exit 3 ;;
  esac
}

# The reviewed equivalent mutants: each line `NAME  # reason` (NAME as cargo-mutants prints it);
# blank lines and lines starting with `#` are comments.
listed() { # name
  grep -v '^\s*\(#\|$\)' "$equivalent" | sed 's/  *# .*$//' | grep -Fxq -- "$1"
}

unexplained=0
for group in "${groups[@]}"; do
  g0="$(date +%s)"
  summary="$report/$group-summary.txt"
  : >"$summary"
  run_group "$group"
  out="$report/$group/mutants.out"
  prefix=""
  files=("${core_files[@]}")
  if [ "$group" = store ]; then prefix="firmware-template/" files=("${store_files[@]}"); fi
  {
    echo "== $group ($(($(date +%s) - g0)) s)"
    printf '%-44s %7s %7s %9s %8s\n' file caught missed unviable timeout
    for f in "${files[@]}"; do
      counts=()
      for kind in caught missed unviable timeout; do
        counts+=("$(grep -c "^$f:" "$out/$kind.txt" || true)")
      done
      printf '%-44s %7s %7s %9s %8s\n' "$prefix$f" "${counts[@]}"
    done
  } | tee -a "$summary"
  while IFS= read -r mutant; do
    [ -n "$mutant" ] || continue
    if listed "$mutant"; then
      echo "missed, equivalent: $mutant" | tee -a "$summary"
    else
      echo "MISSED: $mutant" | tee -a "$summary"
      unexplained=$((unexplained + 1))
    fi
  done <"$out/missed.txt"
done
t=$(($(date +%s) - t0))
printf 'total: %d:%02d\n' $((t / 60)) $((t % 60))
if [ "$unexplained" -gt 0 ]; then
  echo "$unexplained surviving mutant(s) not in scripts/mutants-equivalent.txt: add a test that catches each, or list it with the reason it cannot be caught" >&2
  exit 1
fi
