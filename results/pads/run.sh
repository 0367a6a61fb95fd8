#!/usr/bin/env bash
# The moving-obstacle tutorial's training runs (docs/tutorials/moving_obstacle.md): MAPPO's fast
# preset on the pads task, 600 k env steps, seed 0, with the potential-based shaping (the
# default) and without it (the time cost alone), each evaluated over 200 episodes.
#   bash results/pads/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
bin="${BIN:-target/release/examples/pads}"
[ -n "${BIN:-}" ] || cargo build --release --example pads
for variant in shaped unshaped; do
  out="results/pads/$variant-seed0"
  config='{}'
  [ "$variant" = unshaped ] && config='{"shaping": {"kind": "none"}}'
  rm -rf "$out"
  "$bin" train --steps 600000 --seed 0 --config "$config" --out "$out" > "$out.log" 2>&1
  "$bin" eval --policy "$out/checkpoint" --episodes 200 --config "$config" > "$out/eval-200.md" 2>&1
  echo "$(date +%T) done $out"
done
