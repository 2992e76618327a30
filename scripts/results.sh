#!/usr/bin/env bash
# Regenerates every table and figure quoted in README.md and docs/REPRODUCTION.md: JSON and text
# into out/results/, figures into docs/figures/. About a minute on two cores.
# Usage: bash scripts/results.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -q -p host-sim --release
hs=target/release/host-sim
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
run sweep_robust_1000 sweep --seeds 1000 --mode sta1 --mode sta2 --mode ota1 --mode ota2 --mode lqt --mode pid --json "$r/sweep_robust_1000.json"
run sweep_rls_100 sweep --preset rls --seeds 100 --json "$r/sweep_rls_100.json"
run regulator_rls regulator --preset rls --json "$r/regulator_rls.json"
run regulator_robust regulator --preset robust --json "$r/regulator_robust.json"
run tune tune
run poles_paper_ota1 poles --gains=-0.0535,-0.0897,-0.1386,-0.3704,-0.3545
run poles_paper_ota2 poles --gains=-0.0422,-0.1487,-0.3479,-0.4356,-0.1217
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
echo "results in $r, figures in $f"
