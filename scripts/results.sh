#!/usr/bin/env bash
# Regenerates every table and figure quoted in README.md, docs/REPRODUCTION.md and
# docs/BENCHMARKS.md: JSON and text into out/results/, figures into docs/figures/, and the tables
# and sentences between the markers `<!-- results:NAME begin -->` / `<!-- results:NAME end -->` of
# those files (host-sim/src/bin/results-tables.rs writes them from the JSON). About a minute on
# two cores.
#
# `--check` regenerates only the seeded runs behind the marked blocks (reproduce, compare, tune and
# poles on the wing, the four faults, the four plant files, the Q-learning runs, the accuracy of
# each scalar type, the example jtrk_transient: a few seconds), rewrites copies of the three files
# and fails with a diff when the committed ones differ. The blocks that need the 1000-seed sweeps
# (`sweep`, `compare-median`, `qlqt-sweep`, `qlqt-probe-seeds`, `rls-targets`, `readme-summary`) are left out of the
# check (each sweep takes 5-25 s on two cores in release or debug, 2026-12-22: the nominal
# probing-seed sweep 22 s, the uncertain learner sweep 13 s in debug); add `--sweep` to check them
# too. `--debug` uses the debug build (what `cargo test` builds, so CI reuses it) instead of
# building host-sim in release; the results are the same to the bit.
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
  cargo build -q -p host-sim --release --bins --example jtrk_transient
else
  # The binaries `cargo test --workspace` builds (same features: no rebuild after the test build).
  cargo test -q --workspace --no-run
fi
hs=target/$profile/host-sim
tables=target/$profile/results-tables
jtrk_transient=target/$profile/examples/jtrk_transient
plants=(wing dc-motor-speed mass-spring-damper aircraft-pitch)
docs=(README.md docs/REPRODUCTION.md docs/BENCHMARKS.md)
# The paper's printed optimizer gains (its table "Final control laws").
paper_ota1=-0.0535,-0.0897,-0.1386,-0.3704,-0.3545
paper_ota2=-0.0422,-0.1487,-0.3479,-0.4356,-0.1217
# The 1000-seed sweep of the uncertain scenario (its JSON is sweep_robust_1000.json).
sweep_1000=(sweep --seeds 1000 --mode sta1 --mode sta2 --mode ota1 --mode ota2 --mode lqt --mode pid)
qlqt_sweep_1000=(sweep --seeds 1000 --mode qlqt --mode qlqt-ota)
# The second flight in rough air: the uncertain scenario's 1000 seeds, each started from the
# snapshot of a first flight on the calm wing with the same reference and sample time
# (table_runs' calm_uncertain_MODE.snapshot), the learner with four reference states.
qlqt_restored_sweep() { # dir
  local mode
  for mode in qlqt qlqt-ota; do
    "$hs" sweep --seeds 1000 --mode "$mode" --reference-order 4 --restore "$1/calm_uncertain_$mode.snapshot" \
      --json "$1/sweep_${mode}_restored_1000.json" >/dev/null
  done
}
# The learner on the nominal wing over 1000 probing seeds (`--seed` seeds its probing; the
# nominal plant and reference do not depend on it).
qlqt_probe_sweeps() { # dir
  "$hs" sweep --scenario nominal --seeds 1000 --mode qlqt --mode qlqt-ota \
    --json "$1/sweep_qlqt_nominal_1000.json" >/dev/null
}
rls_sweep_100=(sweep --preset rls --seeds 100)
# As results-tables writes them (QLQT_INITIAL_GAINS), without the brackets.
qlqt_initial_gains=(0,0,0,-20,0,20,0 0.2,-2,-1,-50,0,50,3)

# The runs behind the marked tables (file names as results-tables reads them).
table_runs() {
  local r=$1
  "$hs" reproduce --out "$r/reproduce_nominal" >"$r/reproduce_nominal.txt"
  for scenario in nominal uncertain; do
    "$hs" compare --scenario "$scenario" --json "$r/compare_robust_$scenario.json" >/dev/null
  done
  "$hs" compare --preset rls --json "$r/compare_rls_nominal.json" >/dev/null
  "$hs" compare --preset paper --json "$r/compare_paper_nominal.json" >/dev/null
  "$hs" tune >"$r/tune.txt"
  "$jtrk_transient" --json "$r/jtrk_transient.json" >/dev/null
  # The optimizer frozen at (ten times) the DARE gain; learning from saturated samples.
  for config in optimizer_dare_gain optimizer_dare_gain_x10; do
    "$hs" run --mode ota2 --config "docs/configs/$config.toml" --out "$r/$config" >/dev/null
  done
  "$hs" run --mode sta1 --fault saturation --config docs/configs/learn_applied.toml --out "$r/learn_applied" >/dev/null
  # The rls preset's updates in f32 and f64 (docs/BENCHMARKS.md, R3).
  for precision in f32 f64; do
    "$hs" run --preset rls --mode ota2 --precision "$precision" --out "$r/rls_ota2_$precision" >/dev/null
  done
  # The accuracy of each scalar type (docs/BENCHMARKS.md, "Fixed point").
  for precision in f64 f32 i32f32 i16f16; do
    for scenario in nominal uncertain; do
      "$hs" run --mode sta2 --scenario "$scenario" --precision "$precision" --out "$r/precision_sta2_${scenario}_$precision" >/dev/null
    done
    if [ "$precision" != f32 ]; then
      "$hs" run --mode sta1 --precision "$precision" --out "$r/precision_sta1_nominal_$precision" >/dev/null
    fi
  done
  "$hs" poles "--gains=$paper_ota1" >"$r/poles_paper_ota1.txt"
  "$hs" poles "--gains=$paper_ota2" >"$r/poles_paper_ota2.txt"
  for p in "${plants[@]}"; do
    "$hs" compare --plant "docs/plants/$p.toml" --json "$r/plant_$p.json" >/dev/null
    "$hs" run --plant "docs/plants/$p.toml" --mode qlqt --out "$r/plant_${p}_qlqt" >/dev/null
  done
  for fault in dropout stuck spike saturation; do
    "$hs" run --mode ota2 --fault "$fault" --out "$r/fault_$fault" >/dev/null
  done
  # The rls preset's targets (docs/REPRODUCTION.md, "Beyond the paper").
  for preset in robust rls; do
    "$hs" regulator --preset "$preset" --json "$r/regulator_$preset.json" >/dev/null
    for g in 0.5 2; do
      "$hs" compare --preset "$preset" --config "docs/configs/initial_gain_$g.toml" \
        --json "$r/sensitivity_${preset}_g$g.json" >/dev/null
    done
  done
  # The Q-learning LQT's targets (docs/REPRODUCTION.md), nominal wing, seed 0.
  "$hs" run --mode qlqt --out "$r/qlqt_10" >/dev/null
  "$hs" run --mode qlqt --duration 30 --save "$r/qlqt.snapshot" --out "$r/qlqt_30" >/dev/null
  "$hs" run --mode qlqt --duration 30 --restore "$r/qlqt.snapshot" --out "$r/qlqt_restored" >/dev/null
  "$hs" run --mode qlqt --precision f32 --out "$r/qlqt_f32" >/dev/null
  for d in 10 30; do
    "$hs" run --mode qlqt-ota --duration "$d" --out "$r/qlqt_ota_$d" >/dev/null
    "$hs" run --mode sta2 --duration "$d" --out "$r/sta2_$d" >/dev/null
  done
  "$hs" run --mode lqt --duration 30 --out "$r/lqt_30" >/dev/null
  local i=0
  for g in "${qlqt_initial_gains[@]}"; do
    i=$((i + 1))
    "$hs" run --mode qlqt "--initial-gain=$g" --out "$r/qlqt_gain_$i" >/dev/null
  done
  # The first flight: the calm wing tracking the uncertain scenario's reference at its sample
  # time, with four reference states (two sinusoids); its snapshot starts the second flight.
  for mode in qlqt qlqt-ota; do
    "$hs" run --mode "$mode" --reference uncertain --ts 0.005 --reference-order 4 --duration 30 \
      --save "$r/calm_uncertain_$mode.snapshot" --out "$r/calm_uncertain_$mode" >/dev/null
  done
  for change in b=0.5@5 a=1.5@5; do
    for mode in qlqt qlqt-ota pid lqt; do
      "$hs" run --mode "$mode" --duration 30 --change "$change" --out "$r/change_${change%%=*}_$mode" >/dev/null
    done
  done
}

if [ "$check" = 1 ]; then
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  table_runs "$tmp"
  skip=(--skip sweep --skip compare-median --skip qlqt-sweep --skip qlqt-probe-seeds --skip rls-targets --skip readme-summary)
  note=" (not checked: the sweep's blocks; --sweep checks them)"
  if [ "$sweep" = 1 ]; then
    "$hs" "${sweep_1000[@]}" --json "$tmp/sweep_robust_1000.json" >/dev/null
    "$hs" "${qlqt_sweep_1000[@]}" --json "$tmp/sweep_qlqt_1000.json" >/dev/null
    qlqt_restored_sweep "$tmp"
    qlqt_probe_sweeps "$tmp"
    "$hs" "${rls_sweep_100[@]}" --json "$tmp/sweep_rls_100.json" >/dev/null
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
run sweep_qlqt_1000 "${qlqt_sweep_1000[@]}" --json "$r/sweep_qlqt_1000.json"
run sweep_rls_100 "${rls_sweep_100[@]}" --json "$r/sweep_rls_100.json"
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
cargo run -q -p host-sim --release --example jtrk_transient -- --json "$r/jtrk_transient.json" | tee "$r/jtrk_transient.txt"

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
cp "$r/sweep_robust_1000.json" "$r/sweep_qlqt_1000.json" "$r/sweep_rls_100.json" "$r/tables/"
qlqt_restored_sweep "$r/tables"
qlqt_probe_sweeps "$r/tables"
"$tables" "$r/tables" "${docs[@]}"
echo "results in $r, figures in $f, tables in ${docs[*]}"
