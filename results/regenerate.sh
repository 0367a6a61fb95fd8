#!/usr/bin/env bash
# Regenerates every number in docs/results.md from the committed checkpoints (no training):
#   bash results/regenerate.sh
# It re-evaluates every run into the JSON files under results/, then rebuilds the page's tables
# from them (results/results_page.py; `git diff` then shows any number that changed).
# Evaluation is deterministic (1,000 episodes from seed 1,000,000; arg-max index, Beta modes).
# About 50 minutes on the project's 2-core VM. Writes JSON next to the runs and prints tables.
set -euo pipefail
cd "$(dirname "$0")/.."
pp() { cargo run --release --quiet --example predator_prey -- "$@"; }
# eval_runs FOLDER POLICY RUN...: evaluates FOLDER/RUN/POLICY as trained into FOLDER/RUN/eval-1000.json.
eval_runs() {
  local folder=$1 policy=$2 run
  shift 2
  for run in "$@"; do
    pp eval --policy "$folder/$run/$policy" --episodes 1000 --json "$folder/$run/eval-1000.json"
  done
}

# Tables 1 and 2, the curves and the random-radius test of the fast-preset runs (evaluates only:
# every run there is trained to its budget).
pp reproduce --steps 600000 --preset fast --episodes 1000 --seed 0 --out results/fast-600k

# The paper-preset runs, every scheme x layout as far as each is trained (Tables 1 and 2, the
# curve figures, the random-radius test; each run's metrics as eval-1000.json beside it).
pp reproduce --evaluate-only --episodes 1000 --out results/paper
pp eval --policy results/paper/roi-layout3/checkpoint --episodes 1000 --random-roi \
  --json results/paper/roi-layout3/eval-1000-random-roi.json

# The hrl preset's runs before lead pursuit (results/hrl: its Tables 1 and 2 and the
# random-radius test).
pp reproduce --evaluate-only --episodes 1000 --out results/hrl
# The hrl preset's lead-pursuit runs (results/hrl-lead), whose exports the committed ROI-guided
# policies are (the same numbers).
for layout in 1 2 3; do
  pp eval --policy "results/hrl-lead/roi-layout$layout/checkpoint" --episodes 1000 \
    --json "results/hrl-lead/roi-layout$layout/eval-1000.json"
  pp eval --policy "results/checkpoints/roi-layout$layout" --episodes 1000
done
pp eval --policy results/hrl-lead/roi-layout3/checkpoint --episodes 1000 --random-roi \
  --json results/hrl-lead/roi-layout3/eval-1000-random-roi.json

# Predator-predator collisions: the paper-preset MPC schemes with the neighbours' shifted plans
# instead of their current positions (examples/configs/share_plans.toml).
mkdir -p results/ablation-share-plans
for run in roi-layout1 roi-layout2 roi-layout3 shield-layout1 shield-layout2 shield-layout3; do
  pp eval --policy "results/paper/$run/checkpoint" --episodes 1000 \
    --settings examples/configs/share_plans.toml --json "results/ablation-share-plans/$run.json"
done

# Why ROI-guided collided: the scripted pincer under three obstacle weights, and the ROI policies
# trained with W_obs = 1000 evaluated under both weights.
mkdir -p results/ablation-w-obs
for layout in 2 3; do
  for w in 1000 10000 100000; do
    pp eval --layout "$layout" --episodes 1000 --settings "examples/configs/mpc_w_obs_$w.toml" \
      --json "results/ablation-w-obs/scripted-layout$layout-w$w.json"
  done
  for w in 1000 100000; do
    pp eval --policy "results/fast-600k-wobs1000/roi-layout$layout/checkpoint" --episodes 1000 \
      --settings "examples/configs/mpc_w_obs_$w.toml" \
      --json "results/ablation-w-obs/roi-wobs1000-policy-layout$layout-w$w.json"
  done
done

# The policies trained with shared plans (fast preset): each evaluated as trained.
eval_runs results/fast-600k-share-plans checkpoint \
  roi-layout1 roi-layout2 roi-layout3 shield-layout1 shield-layout2 shield-layout3

# Layout 3 seeds 1 and 2 of the fast-preset ROI-guided and shielding runs, and the ROI-guided
# ablations (examples/configs/ablation_roi_*.toml), each evaluated as trained (the action repeat
# and the index rule are in its checkpoint's settings).
eval_runs results/fast-600k-seeds checkpoint \
  roi-layout3-seed1 roi-layout3-seed2 shield-layout3-seed1 shield-layout3-seed2
eval_runs results/ablation-roi checkpoint \
  nearest-layout3 nearest-layout3-seed1 nearest-layout3-seed2 nearest-layout2 \
  repeat4-layout3 repeat4-layout3-seed1 repeat4-layout3-seed2 repeat4-layout2 \
  repeat2-layout3 radius3-layout3 entropy0-layout3 relative-layout3

# The ablations at the paper's settings (layout 3, 1.2 or 2.4 M steps), from their exported policies.
eval_runs results/ablation-roi policy \
  paper-nearest-layout3 paper-repeat4-layout3 paper-relative-layout3 paper-entropy0-layout3 \
  paper-minibatches16-layout3 paper-updates20k-roi-layout3 paper-updates20k-shield-layout3

# docs/results.md's tables and the numbers quoted in its text, from the files written above.
python3 results/results_page.py
