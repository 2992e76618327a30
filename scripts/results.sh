#!/usr/bin/env bash
# Regenerates every table and figure quoted in README.md and docs/REPRODUCTION.md: JSON and text
# into out/results/, figures into docs/figures/, and the tables between the markers
# `<!-- results:NAME begin -->` / `<!-- results:NAME end -->` of README.md and docs/REPRODUCTION.md
# (host-sim/src/bin/results-tables.rs writes them from the JSON). About a minute on two cores.
#
# `--check` regenerates only the seeded runs behind the marked tables (reproduce, compare and poles
# on the wing, the four faults, the four plant files: a few seconds), rewrites copies of the two
# files and fails with a diff when the committed ones differ. The 1000-seed sweep's blocks (`sweep`,
# `compare-median`) are left out of the check (the sweep alone takes 10-15 s in release, 45 s of
# CPU in debug); add `--sweep` to check them too. `--debug` uses the debug build (what `cargo test`
# builds, so CI reuses it) instead of building host-sim in release; the results are the same to the
# bit.
# Usage: bash scripts/results.sh [--check [--sweep] [--debug]]
set -euo pipefail
cd "$(dirname "$0")/.."

check=0 sweep=0 profile=release
for arg in "$@"; do
  case "$arg" in
    --check) check=1 ;;
    --sweep) sweep=1 ;;
    --debug) profile=debug ;;
    *) echo "usage: bash scripts/results.sh [--check [--sweep] [--debug]]" >&2; exit 2 ;;
  esac
done
if [ "$check" = 0 ] && { [ "$sweep" = 1 ] || [ "$profile" = debug ]; }; then
  echo "--sweep and --debug go with --check" >&2; exit 2
fi

# The host workspace's builds, in target/ (whatever CARGO_TARGET_DIR says).
unset CARGO_TARGET_DIR
if [ "$profile" = release ]; then
  cargo build -q -p host-sim --release --bins
else
  # The binaries `cargo test --workspace` builds (same features: no rebuild after the test build).
  cargo test -q --workspace --no-run
fi
hs=target/$profile/host-sim
tables=target/$profile/results-tables
plants=(wing dc-motor-speed mass-spring-damper aircraft-pitch)
docs=(README.md docs/REPRODUCTION.md)
# The paper's printed optimizer gains (its table "Final control laws").
paper_ota1=-0.0535,-0.0897,-0.1386,-0.3704,-0.3545
paper_ota2=-0.0422,-0.1487,-0.3479,-0.4356,-0.1217
# The 1000-seed sweep of the uncertain scenario (its JSON is sweep_robust_1000.json).
sweep_1000=(sweep --seeds 1000 --mode sta1 --mode sta2 --mode ota1 --mode ota2 --mode lqt --mode pid)

# The runs behind the marked tables (file names as results-tables reads them).
table_runs() {
  local r=$1
  "$hs" reproduce --out "$r/reproduce_nominal" >"$r/reproduce_nominal.txt"
  for scenario in nominal uncertain; do
    "$hs" compare --scenario "$scenario" --json "$r/compare_robust_$scenario.json" >/dev/null
  done
  "$hs" compare --preset rls --json "$r/compare_rls_nominal.json" >/dev/null
  "$hs" poles "--gains=$paper_ota1" >"$r/poles_paper_ota1.txt"
  "$hs" poles "--gains=$paper_ota2" >"$r/poles_paper_ota2.txt"
  for p in "${plants[@]}"; do
    "$hs" compare --plant "docs/plants/$p.toml" --json "$r/plant_$p.json" >/dev/null
    "$hs" run --plant "docs/plants/$p.toml" --mode qlqt --out "$r/plant_${p}_qlqt" >/dev/null
  done
  for fault in dropout stuck spike saturation; do
    "$hs" run --mode ota2 --fault "$fault" --out "$r/fault_$fault" >/dev/null
  done
}

if [ "$check" = 1 ]; then
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  table_runs "$tmp"
  skip=(--skip sweep --skip compare-median)
  note=" (not checked: the sweep's blocks; --sweep checks them)"
  if [ "$sweep" = 1 ]; then
    "$hs" "${sweep_1000[@]}" --json "$tmp/sweep_robust_1000.json" >/dev/null
    skip=()
    note=""
  fi
  mkdir -p "$tmp/docs/docs"
  for d in "${docs[@]}"; do cp "$d" "$tmp/docs/$d"; done
  "$tables" "$tmp" "${docs[@]/#/$tmp/docs/}" "${skip[@]}"
  status=0
  for d in "${docs[@]}"; do diff -u "$d" "$tmp/docs/$d" || status=1; done
  if [ "$status" != 0 ]; then
    echo "the generated tables differ from the committed ones (above: committed, then fresh);" \
      "bash scripts/results.sh rewrites them" >&2
    exit 1
  fi
  echo "the generated tables of ${docs[*]} match a fresh run$note"
  exit 0
fi

r=out/results
f=docs/figures
mkdir -p "$r" "$f"

run() { local name=$1; shift; echo "== host-sim $*" | tee "$r/$name.txt"; "$hs" "$@" | tee -a "$r/$name.txt"; }

run reproduce_nominal reproduce --out out/nominal
run reproduce_uncertain reproduce --scenario uncertain --out out/uncertain
run reproduce_paper reproduce --preset paper --out out/paper
run reproduce_rls reproduce --preset rls --out out/rls
for preset in robust rls; do
  for scenario in nominal uncertain; do
    run "compare_${preset}_${scenario}" compare --preset "$preset" --scenario "$scenario" --json "$r/compare_${preset}_${scenario}.json"
  done
done
run sweep_robust_1000 "${sweep_1000[@]}" --json "$r/sweep_robust_1000.json"
run sweep_rls_100 sweep --preset rls --seeds 100 --json "$r/sweep_rls_100.json"
run regulator_rls regulator --preset rls --json "$r/regulator_rls.json"
run regulator_robust regulator --preset robust --json "$r/regulator_robust.json"
run tune tune
run poles_paper_ota1 poles "--gains=$paper_ota1"
run poles_paper_ota2 poles "--gains=$paper_ota2"
for preset in robust rls; do
  for g in 0.5 2; do
    run "sensitivity_${preset}_g$g" compare --preset "$preset" --config "docs/configs/initial_gain_$g.toml" --json "$r/sensitivity_${preset}_g$g.json"
  done
done
for fault in dropout stuck spike saturation; do
  run "fault_$fault" run --mode ota2 --fault "$fault" --out "out/fault-$fault"
done
run value_function value-function --out "$f/value_function.png"
cargo run -q -p host-sim --release --example jtrk_transient | tee "$r/jtrk_transient.txt"

cp out/nominal/roll.png "$f/nominal_roll.png"
cp out/nominal/error.png "$f/nominal_error.png"
cp out/nominal/naci.png "$f/nominal_naci.png"
cp out/nominal/ota2/critics.png "$f/nominal_ota2_critics.png"
cp out/nominal/ota2/actors.png "$f/nominal_ota2_actors.png"
cp out/uncertain/roll.png "$f/uncertain_roll.png"
cp out/uncertain/ota2/poles.png "$f/uncertain_ota2_poles.png"
cp out/paper/roll.png "$f/paper_preset_roll.png"
cp out/rls/ota2/actors.png "$f/rls_ota2_actors.png"
cp out/fault-saturation/roll.png "$f/fault_saturation_roll.png"

# The marked tables: their runs again (a few seconds) into one folder, with the sweep above.
mkdir -p "$r/tables"
table_runs "$r/tables"
cp "$r/sweep_robust_1000.json" "$r/tables/"
"$tables" "$r/tables" "${docs[@]}"
echo "results in $r, figures in $f, tables in ${docs[*]}"
