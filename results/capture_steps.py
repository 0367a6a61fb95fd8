#!/usr/bin/env python3
"""Step at which each prey is caught, per episode, for a few committed policies (issue 20: how
end-to-end beats ROI-guided on the open layouts). Renders episodes seed, seed+1, ... with
`predator_prey render` and reads the capture steps the summary marks (the `caught (step)`
labels), so it needs the release binary:

    cargo build --release --example predator_prey
    python3 results/capture_steps.py [EPISODES [FILTER]]

(FILTER: only the policies whose title contains it, e.g. "layout 3").

Prints per policy: episodes where all prey were caught in one step, the mean step of the
first and the last capture."""
import glob, os, re, subprocess, sys, tempfile

BIN = os.environ.get("PREDATOR_PREY", "target/release/examples/predator_prey")
POLICIES = {
    "layout 1, end-to-end (hrl preset, 5 M)": "results/hrl/e2e-layout1/checkpoint",
    "layout 1, shielding (hrl preset, 5 M)": "results/hrl/shield-layout1/checkpoint",
    "layout 1, ROI-guided, lead pursuit (2 M)": "results/ablation-heads/hrl_lead4-layout1-seed0/checkpoint",
    "layout 1, ROI-guided, lead pursuit (the `hrl` preset, 5 M)": "results/hrl-lead/roi-layout1/checkpoint",
    "layout 1, ROI-guided, ROIs on the prey's goals (2 M)": "results/ablation-heads/hrl_goal-layout1-seed0/checkpoint",
    "layout 1, ROI-guided, before the lead (4.4 M)": "results/hrl/roi-layout1/checkpoint",
    "layout 1, ROI around the predator itself only (2 M)": "results/ablation-heads/hrl_own_only-layout1-seed0/checkpoint",
    "layout 2, end-to-end (hrl preset, 5 M)": "results/hrl/e2e-layout2/checkpoint",
    "layout 2, ROI-guided, lead pursuit (2 M)": "results/ablation-heads/hrl_lead4-layout2-seed0/checkpoint",
    "layout 2, ROI-guided, lead pursuit (the `hrl` preset, 5 M)": "results/hrl-lead/roi-layout2/checkpoint",
    "layout 3, shielding (hrl preset, 5 M)": "results/hrl/shield-layout3/checkpoint",
    "layout 3, ROI-guided, lead pursuit (the `hrl` preset, 5 M)": "results/hrl-lead/roi-layout3/checkpoint",
}
FIRST_SEED = 1_000_000


def capture_steps(policy, seed, out):
    subprocess.run([BIN, "render", "--policy", policy, "--seed", str(seed), "--out", out],
                   check=True, capture_output=True)
    svg = open(glob.glob(os.path.join(out, "*_summary.svg"))[0]).read()
    os.remove(glob.glob(os.path.join(out, "*_summary.svg"))[0])
    return [int(s) for s in re.findall(r"<text[^>]*>(\d{1,3})</text>", svg)]


def main():
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    only = sys.argv[2] if len(sys.argv) > 2 else ""
    print("| policy | episodes | all caught in one step | first capture [steps] | last capture [steps] |")
    print("| --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for title, policy in POLICIES.items():
            if only not in title:
                continue
            rows = [capture_steps(policy, FIRST_SEED + e, os.path.join(tmp, str(e))) for e in range(episodes)]
            full = [r for r in rows if r]
            together = sum(1 for r in full if len(set(r)) == 1)
            first = sum(min(r) for r in full) / len(full)
            last = sum(max(r) for r in full) / len(full)
            print(f"| {title} | {episodes} | {together} | {first:.1f} | {last:.1f} |")


if __name__ == "__main__":
    main()
