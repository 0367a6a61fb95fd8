#!/usr/bin/env bash
# Issue 20's action-head ablations: ROI-guided, fast-preset budget (600 k steps), each variant of
# examples/configs/ablation_heads_*.toml on the layouts and seeds given, each run evaluated over
# 1,000 episodes (seed 1,000,000 on, as every evaluation on docs/results.md).
#   bash results/ablation-heads/run.sh "clipped_gaussian beta" "3 2" "0 1 2"
# A run whose eval-1000.json exists is skipped, so the script can be rerun after a stop.
set -euo pipefail
cd "$(dirname "$0")/../.."
variants="${1:-beta clipped_gaussian}"
layouts="${2:-3 2}"
seeds="${3:-0 1 2}"
# A copy of the binary, so that a rebuild while the queue runs does not change later runs
# (BIN=path uses a binary built before).
if [ -z "${BIN:-}" ]; then
  cargo build --release --example predator_prey
  bin="$(mktemp -d)/predator_prey"
  cp target/release/examples/predator_prey "$bin"
else
  bin="$BIN"
fi
for layout in $layouts; do
  for variant in $variants; do
    for seed in $seeds; do
      out="results/ablation-heads/$variant-layout$layout-seed$seed"
      [ -f "$out/eval-1000.json" ] && continue
      rm -rf "$out"
      "$bin" train --config "examples/configs/ablation_heads_$variant.toml" --scheme roi \
        --layout "$layout" --seed "$seed" --out "$out" --eval-episodes 0 > "$out.log" 2>&1
      "$bin" eval --policy "$out/checkpoint" --episodes 1000 --json "$out/eval-1000.json" >> "$out.log" 2>&1
      echo "$(date +%T) done $out"
    done
  done
done
