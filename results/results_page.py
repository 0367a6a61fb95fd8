#!/usr/bin/env python3
"""Fills the generated parts of docs/results.md from the committed result files.

    python3 results/results_page.py           # rewrite docs/results.md in place
    python3 results/results_page.py --check   # exit 1 if docs/results.md is out of date
    python3 results/results_page.py --diagnostics OUT.svg LABEL=RUN_FOLDER ...
                                              # plot per-head training diagnostics
                                              # (results/diagnostics.py)

Sources (all committed, all written by `predator_prey reproduce` / `eval`; see
results/regenerate.sh): `results/*/results.json` (Tables 1 and 2 of each reproduce folder),
`results/*/*/curve.jsonl` (training curves), `results/*/*/eval-1000.json` and the ablation
JSON files. The page marks what this script owns:

    <!-- BEGIN GENERATED name -->  ...  <!-- END GENERATED name -->   (a block: a table)
    <!--v key-->value<!--/v-->                                          (a number in the prose)

Everything between the markers is replaced; everything else is left as written. Standard
library only.
"""

import json
import re
import sys
import tomllib
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "results.md"
SCHEMES = ["roi", "e2e", "shield"]
SCHEME_NAMES = {"roi": "ROI-guided", "e2e": "end-to-end", "shield": "shielding"}
MA = 5  # updates in a moving average (the curve module's window)


# Each file is read once (the page quotes some of them dozens of times); callers only read the
# returned data.
@lru_cache(maxsize=None)
def load(path):
    with open(ROOT / path) as f:
        return json.load(f)


@lru_cache(maxsize=None)
def curve(folder, run):
    rows = []
    with open(ROOT / "results" / folder / run / "curve.jsonl") as f:
        for line in f:
            if line.strip():
                rows.append(json.loads(line))
    return rows


@lru_cache(maxsize=None)
def env_curve(folder, run):
    """The curve with `env_steps` in environment steps: a run trained with an action repeat of
    k (`scheme_settings.action_repeat` in its experiment.toml) counts decisions, each k
    environment steps."""
    with open(ROOT / "results" / folder / run / "experiment.toml", "rb") as f:
        k = tomllib.load(f).get("scheme_settings", {}).get("action_repeat", 1)
    return [dict(r, env_steps=r["env_steps"] * k) for r in curve(folder, run)]


def summary(folder):
    return load(f"results/{folder}/results.json")


def run_of(folder, label):
    for r in summary(folder)["runs"]:
        if r["label"] == label:
            return r
    raise SystemExit(f"results/{folder}/results.json has no run {label}")


def opt(x, digits):
    return "–" if x is None else f"{x:.{digits}f}"


def millions(steps):
    m = steps / 1e6
    return f"{m:.1f}" if abs(m * 10 - round(m * 10)) < 1e-9 else f"{m:.2f}"


def thousands(x):
    return f"{x:,.0f}"


def events(m):
    return f"{m['agent_collision_events_per_1000']:.0f} / {m['obstacle_collision_events_per_1000']:.0f}"


# ---- blocks -------------------------------------------------------------------------------


def table1(folder):
    s = summary(folder)
    out = ["| scheme | paper (mean of layouts) | ours, per layout | ours, mean |",
           "| --- | --- | --- | --- |"]
    for scheme in SCHEMES:
        runs = [r for r in s["runs"] if r["scheme"] == scheme]
        if not runs:
            continue
        per = [f"L{r['layout']}: {opt(None if r['steps_to_80_percent'] is None else r['steps_to_80_percent'] / 1e6, 3)}"
               for r in runs]
        known = [r["steps_to_80_percent"] / 1e6 for r in runs if r["steps_to_80_percent"] is not None]
        mean = sum(known) / len(known) if known else None
        paper = s["paper_steps_to_80_percent_millions"][scheme]
        out.append(f"| {scheme} | {paper:.3f} | {', '.join(per)} | {opt(mean, 3)} |")
    return out


def table2(folder):
    s = summary(folder)
    out = ["| layout | scheme | full capture [%] paper / ours | avg. capture time [steps] paper / ours "
           "| collision episodes per 1,000 paper / ours | collision events per 1,000: "
           "predator–predator / predator–obstacle | normalised reward | env steps trained [M] "
           "| training wall time [s] |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in s["runs"]:
        m, p = r["metrics"], r["paper"]
        out.append(
            f"| {r['layout']} | {r['scheme']} | {p['full_capture_percent']:.2f} / {100 * m['full_capture_rate']:.2f} "
            f"| {opt(p['avg_capture_time'], 2)} / {opt(m['avg_capture_time'], 2)} "
            f"| {opt(p['collision_episodes_per_1000'], 0)} / {m['collision_episodes_per_1000']:.0f} "
            f"| {events(m)} | {m['mean_normalized_reward']:.3f} | {millions(r['env_steps'])} "
            f"| {thousands(r['wall_time_s'])} |")
    return out


def random_roi():
    paper = summary("paper")
    fast = summary("fast-600k")
    p = paper["paper_random_roi_layout3"]
    a, b = paper["random_roi_layout3"], fast["random_roi_layout3"]
    steps = millions(run_of("paper", "roi-layout3")["env_steps"])
    total = lambda m: m["collision_events_per_1000"] * m["episodes"] / 1000  # noqa: E731
    return [
        f"| | paper | ours (paper preset, {steps} M steps) | ours (fast, 600 k) |",
        "| --- | --- | --- | --- |",
        f"| full capture [%] | {p['full_capture_percent']:.1f} | {100 * a['full_capture_rate']:.2f} | {100 * b['full_capture_rate']:.2f} |",
        f"| avg. capture time [steps] | {p['avg_capture_time']:.2f} | {opt(a['avg_capture_time'], 2)} | {opt(b['avg_capture_time'], 2)} |",
        f"| collision events in all 1,000 episodes | {p['collision_events']:.0f} | {total(a):.0f} | {total(b):.0f} |",
    ]


def moving_average(rows, steps, key):
    """Mean of `key` over the MA updates ending at the update with `env_steps == steps`."""
    idx = next((i for i, r in enumerate(rows) if r["env_steps"] == steps), None)
    if idx is None:
        return None
    window = rows[max(0, idx - MA + 1):idx + 1]
    if any(key not in r for r in window):
        raise SystemExit(f"{key}: not logged in every update of the window ending at {steps} env steps")
    return sum(r[key] for r in window) / len(window)


def equal_steps():
    out = ["| layout | env steps | ROI-guided | end-to-end | shielding |",
           "| --- | --- | --- | --- | --- |"]
    for layout in (1, 2, 3):
        curves = {}
        for scheme in SCHEMES:
            path = ROOT / "results" / "paper" / f"{scheme}-layout{layout}" / "curve.jsonl"
            if path.exists():
                curves[scheme] = curve("paper", f"{scheme}-layout{layout}")
        per_update = curves[next(iter(curves))][0]["env_steps"]
        first = MA * per_update
        points = {first, 800_000, 1_200_000, 1_600_000, 2_000_000, 2_400_000}
        points |= {c[-1]["env_steps"] for c in curves.values()}
        for steps in sorted(points):
            cells = []
            for scheme in SCHEMES:
                c = curves.get(scheme)
                reward = moving_average(c, steps, "mean_normalized_reward") if c else None
                capture = moving_average(c, steps, "success_rate") if c else None
                cells.append("" if reward is None else f"{reward:.3f}, {100 * capture:.1f} %")
            if not any(cells):
                continue
            label = f"first {MA} updates ({millions(steps)} M)" if steps == first else f"{millions(steps)} M"
            out.append(f"| {layout} | {label} | " + " | ".join(cells) + " |")
    return out


def roi_runs():
    curves = {layout: curve("paper", f"roi-layout{layout}") for layout in (1, 2, 3)}
    points = {80_000, 800_000, 1_600_000, 2_000_000, 2_400_000, 2_800_000}
    points |= {c[-1]["env_steps"] for c in curves.values()}
    out = ["| env steps | layout 1 | layout 2 | layout 3 |", "| --- | --- | --- | --- |"]
    for steps in sorted(points):
        cells = []
        for layout in (1, 2, 3):
            row = next((r for r in curves[layout] if r["env_steps"] == steps), None)
            cells.append("" if row is None else
                         f"{row['mean_normalized_reward']:.3f}, {100 * row['success_rate']:.1f} %")
        if any(cells):
            label = "80 k" if steps == 80_000 else f"{millions(steps)} M"
            out.append(f"| {label} | " + " | ".join(cells) + " |")
    walls = [thousands(curves[layout][-1]["wall_time_s"]) + " s" for layout in (1, 2, 3)]
    out.append("| wall time so far | " + " | ".join(walls) + " |")
    return out


def fast_first_last():
    out = ["| layout | ROI-guided | end-to-end | shielding |", "| --- | --- | --- | --- |"]
    for layout in (1, 2, 3):
        cells = []
        for scheme in SCHEMES:
            parts = []
            for folder in ("fast-600k", "fast-600k-wobs1000"):
                c = curve(folder, f"{scheme}-layout{layout}")
                first = sum(r["mean_normalized_reward"] for r in c[:5]) / 5
                last = sum(r["mean_normalized_reward"] for r in c[-10:]) / 10
                parts.append(f"{first:.2f} → {last:.2f}")
            cells.append(f"{parts[0]} ({parts[1]})")
        out.append(f"| {layout} | " + " | ".join(cells) + " |")
    return out


def metric_cells(m):
    return (f"{100 * m['full_capture_rate']:.1f} | {opt(m['avg_capture_time'], 1)} "
            f"| {m['collision_episodes_per_1000']:.0f} | {events(m)} | {m['mean_normalized_reward']:.3f}")


def w_obs():
    out = ["| policy | layout | W_obs | full capture [%] | avg. capture time | collision episodes per 1,000 "
           "| events per 1,000: predator–predator / predator–obstacle | normalised reward |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    d = "results/ablation-w-obs"
    for layout in (2, 3):
        for w in (1000, 10000, 100000):
            m = load(f"{d}/scripted-layout{layout}-w{w}.json")
            out.append(f"| scripted pincer | {layout} | {w:,} | {metric_cells(m)} |")
        for w in (1000, 100000):
            m = load(f"{d}/roi-wobs1000-policy-layout{layout}-w{w}.json")
            out.append(f"| ROI-guided trained with W_obs = 1000 (fast, 600 k) | {layout} | {w:,} | {metric_cells(m)} |")
        m = load(f"results/paper/roi-layout{layout}/eval-1000.json")
        out.append(f"| ROI-guided trained with W_obs = 100,000 (paper preset) | {layout} | 100,000 | {metric_cells(m)} |")
    return out


def share_plans():
    out = ["| run (paper preset) | neighbours as | full capture [%] | avg. capture time | collision episodes per 1,000 "
           "| events per 1,000: predator–predator / predator–obstacle | normalised reward |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for scheme in ("roi", "shield"):
        for layout in (1, 2, 3):
            run = f"{scheme}-layout{layout}"
            base = load(f"results/paper/{run}/eval-1000.json")
            shared = load(f"results/ablation-share-plans/{run}.json")
            out.append(f"| {run} | current positions (default) | {metric_cells(base)} |")
            out.append(f"| {run} | shared plans | {metric_cells(shared)} |")
    return out


def share_plans_trained():
    out = ["| run (fast preset, 600 k steps) | trained and evaluated with | full capture [%] | avg. capture time "
           "| collision episodes per 1,000 | events per 1,000: predator–predator / predator–obstacle "
           "| normalised reward | training wall time [s] |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for scheme in ("roi", "shield"):
        for layout in (1, 2, 3):
            run = f"{scheme}-layout{layout}"
            base = run_of("fast-600k", run)
            shared = load(f"results/fast-600k-share-plans/{run}/eval-1000.json")
            wall = curve("fast-600k-share-plans", run)[-1]["wall_time_s"]
            out.append(f"| {run} | current positions (`results/fast-600k`) | {metric_cells(base['metrics'])} "
                       f"| {thousands(base['wall_time_s'])} |")
            out.append(f"| {run} | shared plans (`results/fast-600k-share-plans`) | {metric_cells(shared)} "
                       f"| {thousands(wall)} |")
    return out


def seed_runs():
    """Layout 3, fast preset, seeds 0-2: name -> (title, seed -> (env-step curve, eval metrics))."""
    def baseline(s):
        def at(seed):
            if seed == 0:
                return curve("fast-600k", f"{s}-layout3"), run_of("fast-600k", f"{s}-layout3")["metrics"]
            run = f"{s}-layout3-seed{seed}"
            return curve("fast-600k-seeds", run), load(f"results/fast-600k-seeds/{run}/eval-1000.json")
        return at

    def ablation(a):
        def at(seed):
            run = f"{a}-layout3" + ("" if seed == 0 else f"-seed{seed}")
            return env_curve("ablation-roi", run), load(f"results/ablation-roi/{run}/eval-1000.json")
        return at

    runs = {s: (SCHEME_NAMES[s], baseline(s)) for s in ("roi", "shield")}
    runs |= {a: (f"ROI-guided, {ABLATIONS[a]}", ablation(a)) for a in ("nearest", "repeat4")}
    return runs


def seeds_mean(name):
    """Mean evaluated full capture [%] of seeds 0-2."""
    _, run_at = seed_runs()[name]
    return 100 * sum(run_at(seed)[1]["full_capture_rate"] for seed in (0, 1, 2)) / 3


def seeds():
    """Layout 3, fast preset: per seed the first-5 / last-10-update means of the training curve
    and the deterministic evaluation (1,000 episodes)."""
    out = ["| scheme (layout 3, fast preset, 600 k steps) | seed 0 | seed 1 | seed 2 | evaluated, mean of seeds |",
           "| --- | --- | --- | --- | --- |"]
    for key, (name, run_at) in seed_runs().items():
        cells = []
        for seed in (0, 1, 2):
            c, m = run_at(seed)
            first = sum(r["mean_normalized_reward"] for r in c[:5]) / 5
            last = c[-10:]
            reward = sum(r["mean_normalized_reward"] for r in last) / len(last)
            capture = sum(r["success_rate"] for r in last) / len(last)
            cells.append(f"{first:.2f} → {reward:.2f} ({100 * capture:.1f} %); evaluated {100 * m['full_capture_rate']:.1f} %")
        out.append(f"| {name} | " + " | ".join(cells) + f" | {seeds_mean(key):.1f} % |")
    return out


ABLATIONS = {
    "nearest": "index: nearest uncaught prey",
    "repeat4": "action held 4 steps",
    "repeat2": "action held 2 steps",
    "radius3": "ROI radius 3 m",
    "entropy0": "no entropy bonus",
    "relative": "ROI angle from the predator–prey line",
    "minibatches16": "16 minibatches per epoch (80 Adam steps per update)",
}


def rollout_cells(rows, points):
    cells = []
    for steps in points:
        reward = moving_average(rows, steps, "mean_normalized_reward")
        capture = moving_average(rows, steps, "success_rate")
        cells.append("–" if reward is None else f"{reward:.2f}, {100 * capture:.1f} %")
    return cells


# The fast-preset ablation runs (seed 0) per layout, as results/ablation-roi/NAME-layoutL.
ABLATION_RUNS = {2: ("nearest", "repeat4"),
                 3: ("nearest", "repeat4", "repeat2", "radius3", "entropy0", "relative")}


def roi_ablations():
    """Fast preset, seed 0: the ROI-guided ablations against the fast-preset runs."""
    points = (100_000, 300_000, 600_000)
    out = ["| layout | run (fast preset, seed 0) | " + " | ".join(f"training at {p // 1000} k" for p in points)
           + " | full capture [%] | avg. capture time | collision episodes per 1,000 "
           "| events per 1,000: predator–predator / predator–obstacle | normalised reward |",
           "| --- | --- | " + " | ".join("---" for _ in points) + " | --- | --- | --- | --- | --- |"]
    for layout, ablations in ABLATION_RUNS.items():
        rows = [(f"{SCHEME_NAMES[s]} (`results/fast-600k`)", "fast-600k", f"{s}-layout{layout}",
                 run_of("fast-600k", f"{s}-layout{layout}")["metrics"]) for s in SCHEMES]
        rows += [(f"ROI-guided, {ABLATIONS[a]}", "ablation-roi", f"{a}-layout{layout}",
                  load(f"results/ablation-roi/{a}-layout{layout}/eval-1000.json")) for a in ablations]
        for title, folder, run, m in rows:
            cells = rollout_cells(env_curve(folder, run), points)
            out.append(f"| {layout} | {title} | " + " | ".join(cells) + f" | {metric_cells(m)} |")
    return out


def roi_ablations_paper():
    """Paper preset, layout 3: five of the ablations, against the paper-preset runs."""
    points = (400_000, 800_000, 1_200_000, 1_600_000, 2_000_000, 2_400_000)
    out = ["| run (paper preset, layout 3) | " + " | ".join(f"training at {millions(p)} M" for p in points)
           + " | evaluated at the end: env steps, full capture [%], avg. capture time, collision episodes per 1,000 |",
           "| --- | " + " | ".join("---" for _ in points) + " | --- |"]
    rows = [(f"{SCHEME_NAMES[s]} (`results/paper`)", "paper", f"{s}-layout3") for s in SCHEMES]
    rows += [(f"ROI-guided, {ABLATIONS[a]}", "ablation-roi", f"paper-{a}-layout3")
             for a in ("nearest", "repeat4", "relative", "entropy0", "minibatches16")]
    rows += [(f"{SCHEME_NAMES[s]}, an update every 20,000 env steps (4x the updates)", "ablation-roi",
              f"paper-updates20k-{s}-layout3") for s in ("roi", "shield")]
    for title, folder, run in rows:
        c = env_curve(folder, run)
        m = load(f"results/{folder}/{run}/eval-1000.json")
        out.append(f"| {title} | " + " | ".join(rollout_cells(c, points))
                   + f" | {millions(c[-1]['env_steps'])} M, {100 * m['full_capture_rate']:.1f}, "
                   f"{opt(m['avg_capture_time'], 1)}, {m['collision_episodes_per_1000']:.0f} |")
    return out


# The action-head ablations of issue 20 (fast preset, 600 k steps, seeds 0-2), as
# results/ablation-heads/VARIANT-layoutL-seedS, in the table's order, with what each changes.
HEAD_VARIANTS = {
    "beta": "fast preset (Beta point; the baseline, this code)",
    "clipped_gaussian": "clipped Gaussian point (RLlib's)",
    "clipped_gaussian_entropy0": "clipped Gaussian point, no entropy bonus",
    "marllib": "every MARLlib row (`marllib` preset at the fast sizes)",
    "marllib_huber": "every MARLlib row, but Huber δ 10 on the value (the overlay bug, fixed since)",
    "kl": "KL penalty 0.2 toward 0.01",
    "lambda1": "GAE λ = 1",
    "teammates": "critic sees the teammate's action",
    "per_head_clip": "a clipped surrogate per head",
    "tanh_gaussian": "tanh-squashed Gaussian point",
    "policy_uncaught": "policy's prey, redirected to the nearest uncaught once caught",
    "hold8": "index draw held 8 steps",
    "policy_uncaught_hold8": "both: redirected once caught, draw held 8 steps",
    "policy_uncaught_repeat4": "redirected once caught, each decision held 4 steps",
    "mask": "caught prey masked out of the index (`mask_indices`)",
    "mask_repeat4": "caught prey masked out, each decision held 4 steps",
}


def spread(values, fmt):
    mean = sum(values) / len(values)
    return f"{fmt.format(mean)} ({fmt.format(min(values))}–{fmt.format(max(values))})"


def head_mean(variant, layout, field):
    """Mean over the seeds of one head-ablation variant: `capture` [%], `time` or `agree`."""
    folder = ROOT / "results" / "ablation-heads"
    runs = [f"{variant}-layout{layout}-seed{seed}" for seed in (0, 1, 2)]
    runs = [r for r in runs if (folder / r / "eval-1000.json").exists()]
    if not runs:
        raise SystemExit(f"heads-mean/{variant}/{layout}: no evaluated run")
    if field == "capture":
        v = [100 * load(f"results/ablation-heads/{r}/eval-1000.json")["full_capture_rate"] for r in runs]
    elif field == "time":
        v = [load(f"results/ablation-heads/{r}/eval-1000.json")["avg_capture_time"] for r in runs]
    elif field == "agree":
        v = [sum(x["index_agreement"] for x in curve("ablation-heads", r)[-10:]) / 10 for r in runs]
        return f"{sum(v) / len(v):.2f}"
    else:
        raise SystemExit(f"heads-mean/{variant}/{layout}/{field}: expected capture, time or agree")
    return f"{sum(v) / len(v):.1f}"


def head_ablations():
    """Fast preset, 600 k steps, ROI-guided: each variant's seeds, evaluated over 1,000 episodes
    (mean and range over the seeds), and the last 10 updates' index diagnostics."""
    out = ["| layout | variant | seeds | full capture [%] | avg. capture time | collision episodes per 1,000 "
           "| normalised reward | index entropy, last 10 updates | index = nearest uncaught prey, last 10 updates |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    folder = ROOT / "results" / "ablation-heads"
    for layout in (3, 2):
        for variant, title in HEAD_VARIANTS.items():
            runs = [f"{variant}-layout{layout}-seed{seed}" for seed in (0, 1, 2)]
            runs = [r for r in runs if (folder / r / "eval-1000.json").exists()
                    and (folder / r / "curve.jsonl").exists()]
            if not runs:
                continue
            ms = [load(f"results/ablation-heads/{r}/eval-1000.json") for r in runs]
            last = [curve("ablation-heads", r)[-10:] for r in runs]
            entropy = [sum(x["index_entropy"] for x in rows) / len(rows) for rows in last]
            agree = [sum(x["index_agreement"] for x in rows) / len(rows) for rows in last]
            times = [m["avg_capture_time"] for m in ms if m["avg_capture_time"] is not None]
            out.append(
                f"| {layout} | {title} | {len(runs)} "
                f"| {spread([100 * m['full_capture_rate'] for m in ms], '{:.1f}')} "
                f"| {spread(times, '{:.1f}') if times else '–'} "
                f"| {spread([m['collision_episodes_per_1000'] for m in ms], '{:.0f}')} "
                f"| {spread([m['mean_normalized_reward'] for m in ms], '{:.3f}')} "
                f"| {spread(entropy, '{:.2f}')} | {spread(agree, '{:.2f}')} |")
    return out


def steps_to_80(rows, window):
    """Env steps at which the reward averaged over `window` updates first reaches 80 % of the
    final one (the mean of the last `window`): hrl_learn::curve::steps_to_fraction_of_final."""
    ys = [r["mean_normalized_reward"] for r in rows]
    w = max(1, min(window, len(ys)))
    smooth = [sum(ys[max(0, i + 1 - w):i + 1]) / len(ys[max(0, i + 1 - w):i + 1]) for i in range(len(ys))]
    final = smooth[-1]
    return next(r["env_steps"] for r, y in zip(rows, smooth) if (y >= 0.8 * final if final >= 0 else y <= 0.8 * final))


HRL_LAYOUTS = (1, 2, 3)


def hrl_runs():
    """The `hrl` preset's ROI-guided runs (results/hrl/roi-layoutL): rollout curve at some env
    steps (means over 400 k env steps, as the equal-steps table), steps to 80 % of the final reward, and the
    1,000-episode evaluation of the policy at the run's last update."""
    runs = {layout: env_curve("hrl", f"roi-layout{layout}") for layout in HRL_LAYOUTS}
    points = [400_000, 1_000_000, 2_000_000, 4_000_000, 8_000_000]
    out = ["| | " + " | ".join(f"layout {layout}" for layout in HRL_LAYOUTS) + " |",
           "| --- | " + " | ".join("---" for _ in HRL_LAYOUTS) + " |"]
    for steps in points:
        cells = []
        for layout in HRL_LAYOUTS:
            rows = runs[layout]
            r = span_mean(rows, steps, "mean_normalized_reward")
            c = span_mean(rows, steps, "success_rate")
            cells.append("" if r is None else f"{r:.3f}, {100 * c:.1f} %")
        if any(cells):
            out.append(f"| rollouts over the 400 k env steps to {millions(steps)} M | " + " | ".join(cells) + " |")
    out.append("| env steps trained [M] | " + " | ".join(millions(runs[l][-1]["env_steps"]) for l in HRL_LAYOUTS) + " |")
    out.append("| rollouts, last 50 updates | " + " | ".join(
        f"{sum(r['mean_normalized_reward'] for r in runs[l][-50:]) / 50:.3f}, "
        f"{100 * sum(r['success_rate'] for r in runs[l][-50:]) / 50:.1f} %" for l in HRL_LAYOUTS) + " |")
    out.append("| steps to 80 % of the final reward [M] (5-update window, Table 1's rule) | " + " | ".join(
        f"{steps_to_80(runs[l], MA) / 1e6:.2f}" for l in HRL_LAYOUTS) + " |")
    out.append("| the same, 100-update window (400 k env steps, the paper preset's 5 updates) | " + " | ".join(
        f"{steps_to_80(runs[l], 100) / 1e6:.2f}" for l in HRL_LAYOUTS) + " |")
    evals = {l: load(f"results/hrl/roi-layout{l}/eval-1000.json") for l in HRL_LAYOUTS}
    out.append("| full capture [%], 1,000 episodes | " + " | ".join(f"{100 * evals[l]['full_capture_rate']:.1f}" for l in HRL_LAYOUTS) + " |")
    out.append("| avg. capture time [steps] | " + " | ".join(opt(evals[l]["avg_capture_time"], 1) for l in HRL_LAYOUTS) + " |")
    out.append("| collision episodes per 1,000 | " + " | ".join(f"{evals[l]['collision_episodes_per_1000']:.0f}" for l in HRL_LAYOUTS) + " |")
    out.append("| collision events per 1,000: predator–predator / predator–obstacle | " + " | ".join(events(evals[l]) for l in HRL_LAYOUTS) + " |")
    out.append("| normalised reward | " + " | ".join(f"{evals[l]['mean_normalized_reward']:.3f}" for l in HRL_LAYOUTS) + " |")
    out.append("| training wall time [s] | " + " | ".join(thousands(runs[l][-1]["wall_time_s"]) for l in HRL_LAYOUTS) + " |")
    return out


def span_mean(rows, steps, key, span=400_000):
    """Mean of `key` over the updates in the `span` env steps ending at `steps` (None when no
    update ends there): 5 updates of the paper preset, 100 of the `hrl` preset's."""
    if not any(r["env_steps"] == steps for r in rows):
        return None
    window = [r[key] for r in rows if steps - span < r["env_steps"] <= steps]
    return sum(window) / len(window)


def hrl_equal_steps():
    """Every scheme under the `hrl` preset (results/hrl: ROI-guided with its decisions held, the
    baselines with the same learner) and under the paper preset, at equal environment steps
    (training rollouts over the last 400 k env steps: normalised reward, full capture; the
    first row over the 200 k to 0.2 M)."""
    out = ["| layout | env steps | ROI-guided, `hrl` | end-to-end, `hrl` | shielding, `hrl` "
           "| ROI-guided, paper | end-to-end, paper | shielding, paper |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for layout in HRL_LAYOUTS:
        curves = [env_curve("hrl", f"{scheme}-layout{layout}")
                  if (ROOT / "results" / "hrl" / f"{scheme}-layout{layout}" / "curve.jsonl").exists()
                  else [] for scheme in ("roi", "e2e", "shield")] + [
            curve("paper", f"{scheme}-layout{layout}") for scheme in SCHEMES]
        for steps in (200_000, 400_000, 600_000, 800_000, 1_200_000, 1_600_000, 2_000_000, 2_400_000):
            cells = []
            for c in curves:
                span = 200_000 if steps == 200_000 else 400_000
                if not any(r["env_steps"] == steps for r in c):
                    cells.append("")
                    continue
                r = span_mean(c, steps, "mean_normalized_reward", span)
                k = span_mean(c, steps, "success_rate", span)
                cells.append(f"{r:.3f}, {100 * k:.1f} %")
            if cells[0] and any(cells[1:]):
                out.append(f"| {layout} | {millions(steps)} M | " + " | ".join(cells) + " |")
    return out


HRL_VARIANTS = {
    "mask_repeat4": "the `hrl` preset (each decision held 4 steps)",
    "hrl_hold8": "each decision held 8 steps",
    "hrl_hold16": "each decision held 16 steps",
    "hrl_relative": "ROI angle from the predator–prey bearing",
    "hrl_hold8_relative": "held 8 steps, angle from the bearing",
}
HRL_POINTS = (200_000, 400_000, 600_000)


def window_mean(rows, end, key="mean_normalized_reward", span=100_000):
    """Mean of `key` over the updates in the `span` env steps ending at `end`."""
    window = [r[key] for r in rows if end - span < r["env_steps"] <= end]
    return sum(window) / len(window) if window else None


def hrl_ablations():
    """The `hrl` preset's ROI-guided with one change each (600 k env steps, seeds 0-2): training
    reward over the 100 k env steps to each point (mean and range over the seeds), then the
    1,000-episode evaluation; the fast-preset baselines of the same seeds for comparison."""
    out = ["| layout | variant | seeds | " + " | ".join(f"reward to {millions(p)} M" for p in HRL_POINTS)
           + " | full capture [%] | avg. capture time | collision episodes per 1,000 |",
           "| --- | --- | --- | " + " | ".join("---" for _ in HRL_POINTS) + " | --- | --- | --- |"]
    folder = ROOT / "results" / "ablation-heads"
    for layout in (3, 2):
        for variant, title in HRL_VARIANTS.items():
            runs = [f"{variant}-layout{layout}-seed{seed}" for seed in (0, 1, 2)]
            runs = [r for r in runs if (folder / r / "eval-1000.json").exists()]
            if not runs:
                continue
            out.append(seeds_row(layout, title, [("ablation-heads", r) for r in runs]))
        baselines = {"shielding, fast preset (older code)": [("fast-600k", f"shield-layout{layout}")]
                     + ([("fast-600k-seeds", f"shield-layout{layout}-seed{s}") for s in (1, 2)] if layout == 3 else []),
                     "end-to-end, fast preset (older code)": [("fast-600k", f"e2e-layout{layout}")]}
        for title, runs in baselines.items():
            out.append(seeds_row(layout, title, runs))
    return out


OPEN_LAYOUT_VARIANTS = {
    "hrl_own": "with its own position as a fourth reference",
    "hrl_lead4": "ROIs centred 4 s ahead of their prey (`reference_lead = 4`)",
    "hrl_lead4_hold2": "lead pursuit, decisions held 2 steps",
    "hrl_lead4_hold1": "lead pursuit, decisions held 1 step",
    "hrl_lead4_own": "lead pursuit and its own position as a fourth reference",
    "hrl_lead4_r15": "lead pursuit, a 15 m ROI",
    "hrl_lead4_ent03": "lead pursuit, entropy bonus 0.03",
    "hrl_lead4_own_ent03": "lead pursuit and its own position, entropy bonus 0.03",
    "hrl_lead4_vel": "lead pursuit, the prey's velocities observed",
    "hrl_goal": "lead pursuit, ROIs on the prey's goals (`reference_goal`)",
    "hrl_own_only": "every ROI around the predator itself (`roi_index = \"own\"`)",
    "hrl_own_only_hold1": "every ROI around the predator itself, decisions held 1 step",
}
OPEN_LAYOUT_POINTS = (200_000, 400_000, 800_000, 1_200_000, 1_600_000, 2_000_000)
OPEN_LAYOUT_BUDGET = 2_000_000


def open_layout_row(layout, title, runs):
    """One row of `hrl_open_layouts`: reward windows over every (folder, run), the evaluation
    over those that ended at the 2 M budget (empty when none did)."""
    def cell(values, fmt):
        return spread(values, fmt) if len(values) > 1 else fmt.format(values[0])

    curves = [env_curve(f, r) for f, r in runs]
    cells = [cell([window_mean(c, p) for c in curves], "{:.3f}") for p in OPEN_LAYOUT_POINTS]
    at_budget = [(f, r) for (f, r), c in zip(runs, curves)
                 if c[-1]["env_steps"] == OPEN_LAYOUT_BUDGET and (ROOT / "results" / f / r / "eval-1000.json").exists()]
    ms = [load(f"results/{f}/{r}/eval-1000.json") for f, r in at_budget]
    evals = (f" | {cell([100 * m['full_capture_rate'] for m in ms], '{:.1f}')}"
             f" | {cell([m['avg_capture_time'] for m in ms], '{:.1f}')}"
             f" | {cell([m['collision_episodes_per_1000'] for m in ms], '{:.0f}')} |") if ms else " | | | |"
    return f"| {layout} | {title} | {len(runs)} | " + " | ".join(cells) + evals


def hrl_open_layouts():
    """Layouts 1 and 2, where end-to-end and shielding pass ROI-guided, and layout 3: the `hrl` preset's
    ROI-guided (the long run, seed 0, and any 2 M runs of `mask_repeat4`), with its own
    reference, and with lead pursuit (2 M env steps, seeds 0-2 where run): training reward over
    the 100 k env steps to each point (mean and range over the seeds), the 1,000-episode
    evaluation of the runs that stopped at 2 M; the `hrl` baselines' reward (seed 0)."""
    out = ["| layout | variant | seeds | " + " | ".join(f"reward to {millions(p)} M" for p in OPEN_LAYOUT_POINTS)
           + " | full capture [%] at 2 M | avg. capture time | collision episodes per 1,000 |",
           "| --- | --- | --- | " + " | ".join("---" for _ in OPEN_LAYOUT_POINTS) + " | --- | --- | --- |"]
    folder = ROOT / "results" / "ablation-heads"
    for layout in (1, 2, 3):
        base = [("hrl", f"roi-layout{layout}")] + [
            ("ablation-heads", f"mask_repeat4-layout{layout}-seed{s}") for s in (0, 1, 2)
            if (folder / f"mask_repeat4-layout{layout}-seed{s}" / "eval-1000.json").exists()
            and env_curve("ablation-heads", f"mask_repeat4-layout{layout}-seed{s}")[-1]["env_steps"] == OPEN_LAYOUT_BUDGET]
        out.append(open_layout_row(layout, "the `hrl` preset", base))
        for variant, title in OPEN_LAYOUT_VARIANTS.items():
            runs = [("ablation-heads", f"{variant}-layout{layout}-seed{s}") for s in (0, 1, 2)
                    if (folder / f"{variant}-layout{layout}-seed{s}" / "eval-1000.json").exists()]
            if runs:
                out.append(open_layout_row(layout, title, runs))
        for scheme, title in (("e2e", "end-to-end, `hrl` preset"), ("shield", "shielding, `hrl` preset")):
            out.append(open_layout_row(layout, title, [("hrl", f"{scheme}-layout{layout}")]))
    return out


LEAD_POINTS = (200_000, 400_000, 800_000, 1_200_000, 2_000_000, 3_000_000, 4_000_000, 5_000_000)
LEAD_SCHEMES = (("hrl-lead", "roi", "ROI-guided, lead (the `hrl` preset)"),
                ("hrl", "roi", "ROI-guided, before the lead"),
                ("hrl", "e2e", "end-to-end"),
                ("hrl", "shield", "shielding"))


def hrl_lead_equal_steps():
    """The `hrl` preset's ROI-guided with lead pursuit (results/hrl-lead, seed 0: the 2 M run of
    `hrl_lead4` continued) against the runs before the lead and the baselines (results/hrl) at
    equal environment steps: training reward over the 200 k env steps to each point, and which
    scheme is highest there."""
    out = ["| layout | env steps | " + " | ".join(t for _, _, t in LEAD_SCHEMES)
           + " | highest | lead, seeds 1 / 2 |",
           "| --- | --- | " + " | ".join("---" for _ in LEAD_SCHEMES) + " | --- | --- |"]
    for layout in (1, 2, 3):
        curves = [env_curve(f, f"{s}-layout{layout}")
                  if (ROOT / "results" / f / f"{s}-layout{layout}" / "curve.jsonl").exists() else []
                  for f, s, _ in LEAD_SCHEMES]
        # Seeds 1 and 2 of the default preset's ROI-guided, where continued past 2 M.
        seeds = [env_curve("hrl-lead", f"roi-layout{layout}-seed{k}") for k in (1, 2)
                 if (ROOT / "results" / "hrl-lead" / f"roi-layout{layout}-seed{k}" / "curve.jsonl").exists()]
        for steps in LEAD_POINTS:
            values = [span_mean(c, steps, "mean_normalized_reward", 200_000) for c in curves]
            if values[0] is None:
                continue
            best = max((v, t) for v, (_, _, t) in zip(values, LEAD_SCHEMES) if v is not None)[1]
            cells = ["" if v is None else f"{v:.3f}" for v in values]
            others = [span_mean(c, steps, "mean_normalized_reward", 200_000) for c in seeds]
            other = " / ".join(f"{v:.3f}" for v in others if v is not None)
            out.append(f"| {layout} | {millions(steps)} M | " + " | ".join(cells) + f" | {best} | {other} |")
    return out


OWN_ONLY = "every ROI around the predator itself (`roi_index = \"own\"`)"
OWN_RUNS = ((1, "own_only-layout1", OWN_ONLY),
            (1, "lead_own-layout1", "lead pursuit and its own position as a fourth reference"),
            (1, "roi-layout1", "lead pursuit (the `hrl` preset)"),
            (2, "own_only-layout2", OWN_ONLY),
            (2, "roi-layout2", "lead pursuit (the `hrl` preset)"),
            (3, "own_only-layout3", OWN_ONLY),
            (3, "roi-layout3", "lead pursuit (the `hrl` preset)"))
OWN_POINTS = (1_000_000, 2_000_000, 3_000_000, 4_000_000, 5_000_000, 7_500_000, 10_000_000)


def hrl_lead_own():
    """Seed 0 (results/hrl-lead): the ROI around the predator itself and, on layout 1, lead
    pursuit with its own position, beside lead pursuit: training reward over the 200 k env
    steps to each point and the 1,000-episode evaluation at the end (runs that exist)."""
    out = ["| layout | variant | " + " | ".join(f"reward to {millions(p)} M" for p in OWN_POINTS)
           + " | trained [M] | full capture [%] | avg. capture time |",
           "| --- | --- | " + " | ".join("---" for _ in OWN_POINTS) + " | --- | --- | --- |"]
    for layout, run, title in OWN_RUNS:
        if not (ROOT / "results" / "hrl-lead" / run / "eval-1000.json").exists():
            continue
        c = env_curve("hrl-lead", run)
        m = load(f"results/hrl-lead/{run}/eval-1000.json")
        cells = [span_mean(c, p, "mean_normalized_reward", 200_000) for p in OWN_POINTS]
        out.append(f"| {layout} | {title} | " + " | ".join("" if v is None else f"{v:.3f}" for v in cells)
                   + f" | {millions(c[-1]['env_steps'])} | {100 * m['full_capture_rate']:.1f}"
                   + f" | {m['avg_capture_time']:.1f} |")
    return out


def hrl_lead_table2():
    """The `hrl` preset's ROI-guided with lead pursuit (results/hrl-lead, seed 0), evaluated
    over 1,000 episodes (`eval-1000.json`; on layout 3 also with r_ROI from 5-15 m), against
    the paper's Table 2; these are results/checkpoints/roi-layout{1,2,3}."""
    out = ["| layout | env steps | full capture [%] | avg. capture time | collision episodes per 1,000 | paper |",
           "| --- | --- | --- | --- | --- | --- |"]
    paper = {1: "100 % in 65.0", 2: "99.98 % in 75.2", 3: "99.4 % in 75.3, 6 collision episodes"}
    for layout in (1, 2, 3):
        run = f"roi-layout{layout}"
        m = load(f"results/hrl-lead/{run}/eval-1000.json")
        steps = env_curve("hrl-lead", run)[-1]["env_steps"]
        out.append(f"| {layout} | {millions(steps)} M | {100 * m['full_capture_rate']:.1f} "
                   f"| {m['avg_capture_time']:.1f} | {m['collision_episodes_per_1000']:.0f} | {paper[layout]} |")
    r = load("results/hrl-lead/roi-layout3/eval-1000-random-roi.json")
    out.append(f"| 3, r_ROI from 5–15 m | {millions(steps)} M "
               f"| {100 * r['full_capture_rate']:.1f} | {r['avg_capture_time']:.1f} "
               f"| {r['collision_episodes_per_1000']:.0f} | 99.5 % in 78.6 |")
    return out


def seeds_row(layout, title, runs):
    """One row of `hrl_ablations`: the (folder, run) seeds' reward windows and evaluations."""
    curves = [env_curve(f, r) for f, r in runs]
    ms = [load(f"results/{f}/{r}/eval-1000.json") for f, r in runs]
    cells = [spread([window_mean(c, p) for c in curves], "{:.3f}") for p in HRL_POINTS]
    return (f"| {layout} | {title} | {len(runs)} | " + " | ".join(cells)
            + f" | {spread([100 * m['full_capture_rate'] for m in ms], '{:.1f}')}"
            + f" | {spread([m['avg_capture_time'] for m in ms], '{:.1f}')}"
            + f" | {spread([m['collision_episodes_per_1000'] for m in ms], '{:.0f}')} |")


BLOCKS = {
    "head-ablations": head_ablations,
    "hrl-ablations": hrl_ablations,
    "hrl-open-layouts": hrl_open_layouts,
    "hrl-lead-equal-steps": hrl_lead_equal_steps,
    "hrl-lead-table2": hrl_lead_table2,
    "hrl-lead-own": hrl_lead_own,
    "hrl-runs": hrl_runs,
    "hrl-equal-steps": hrl_equal_steps,
    "table1-hrl": lambda: table1("hrl"),
    "table2-hrl": lambda: table2("hrl"),
    "roi-ablations": roi_ablations,
    "roi-ablations-paper": roi_ablations_paper,
    "table1-paper": lambda: table1("paper"),
    "table1-fast": lambda: table1("fast-600k"),
    "table2-paper": lambda: table2("paper"),
    "table2-fast": lambda: table2("fast-600k"),
    "random-roi": random_roi,
    "equal-steps": equal_steps,
    "roi-runs": roi_runs,
    "fast-first-last": fast_first_last,
    "w-obs": w_obs,
    "share-plans": share_plans,
    "share-plans-trained": share_plans_trained,
    "seeds": seeds,
}

# ---- inline values ------------------------------------------------------------------------
# key = FOLDER/RUN/FIELD (a run of results/FOLDER/results.json), or
#       budgets/FOLDER (each scheme's env steps per layout), or
#       seeds-mean/NAME (layout 3, fast preset: evaluated full capture, mean of seeds 0-2), or
#       heads-mean/VARIANT/LAYOUT/FIELD (an action-head ablation's mean over its evaluated seeds:
#       capture [%], time, or agree, the last 10 updates' index agreement), or
#       curve/FOLDER/RUN/STEPS/FIELD (a 5-update moving average of the training curve, STEPS in
#       environment steps, or `last`; FIELD reward, capture, entropy, index-entropy, point-entropy, kl or clip [%]), or
#       eval/PATH/FIELD (a metrics JSON under results/, without ".json").


def metric_field(m, field):
    fields = {
        "capture": lambda: f"{100 * m['full_capture_rate']:.1f}",
        "time": lambda: opt(m["avg_capture_time"], 1),
        "collisions": lambda: f"{m['collision_episodes_per_1000']:.0f}",
        "pp-events": lambda: f"{m['agent_collision_events_per_1000']:.0f}",
        "obstacle-events": lambda: f"{m['obstacle_collision_events_per_1000']:.0f}",
        "reward": lambda: f"{m['mean_normalized_reward']:.3f}",
    }
    if field not in fields:
        raise SystemExit(f"unknown field {field!r}; expected one of {sorted(fields)}")
    return fields[field]()


def budgets(folder):
    """`ROI-guided 4.4 / 2.8 / 2.0 M, ...`: each scheme's env steps on layouts 1 / 2 / 3."""
    runs = summary(folder)["runs"]
    out = []
    for scheme in SCHEMES:
        steps = [millions(r["env_steps"]) for r in sorted(runs, key=lambda r: r["layout"]) if r["scheme"] == scheme]
        if steps:
            out.append(f"{SCHEME_NAMES[scheme]} {' / '.join(steps)} M")
    return ", ".join(out)


def value(key):
    parts = key.split("/")
    if parts[0] == "budgets":
        return budgets(parts[1])
    if parts[0] == "hrl-budgets":
        return " / ".join(millions(env_curve("hrl", f"roi-layout{l}")[-1]["env_steps"]) for l in HRL_LAYOUTS)
    if parts[0] == "random-roi":
        return metric_field(summary(parts[1])["random_roi_layout3"], parts[2])
    if parts[0] == "heads-mean":
        return head_mean(parts[1], int(parts[2]), parts[3])
    if parts[0] == "seeds-mean":
        return f"{seeds_mean(parts[1]):.1f}"
    if parts[0] == "curve":
        _, folder, run, steps, field = parts
        # The ROI point's entropy: the whole minus the reference index's, where that is logged.
        rows = [dict(r, point_entropy=r["entropy"] - r["index_entropy"]) if "index_entropy" in r else r
                for r in env_curve(folder, run)]
        steps = rows[-1]["env_steps"] if steps == "last" else int(steps)
        columns = {"reward": "mean_normalized_reward", "capture": "success_rate", "entropy": "entropy",
                   "index-entropy": "index_entropy", "point-entropy": "point_entropy",
                   "kl": "approx_kl", "clip": "clip_fraction"}
        if field not in columns:
            raise SystemExit(f"{key}: unknown curve field {field!r}; expected one of {sorted(columns)}")
        v = moving_average(rows, steps, columns[field])
        if v is None:
            raise SystemExit(f"{key}: results/{folder}/{run} has no update at {steps} env steps")
        if field == "kl":
            return f"{v:.4f}"
        return f"{100 * v:.1f}" if field in ("capture", "clip") else f"{v:.3f}" if field == "reward" else f"{v:.2f}"
    if parts[0] == "eval":
        return metric_field(load("results/" + "/".join(parts[1:-1]) + ".json"), parts[-1])
    folder, run, field = parts
    r = run_of(folder, run)
    if field == "steps":
        return millions(r["env_steps"])
    if field == "wall":
        return thousands(r["wall_time_s"])
    if field == "steps-to-80":
        return opt(None if r["steps_to_80_percent"] is None else r["steps_to_80_percent"] / 1e6, 2)
    return metric_field(r["metrics"], field)


BLOCK = re.compile(r"(<!-- BEGIN GENERATED ([\w-]+) -->\n)(.*?)(<!-- END GENERATED \2 -->)", re.S)
INLINE = re.compile(r"(<!--v ([^>]+?)-->)(.*?)(<!--/v-->)")


def render(text):
    seen = set()

    def block(mt):
        name = mt.group(2)
        if name not in BLOCKS:
            raise SystemExit(f"docs/results.md: unknown generated block {name!r}; known: {sorted(BLOCKS)}")
        seen.add(name)
        return mt.group(1) + "\n".join(BLOCKS[name]()) + "\n" + mt.group(4)

    text = BLOCK.sub(block, text)
    text = INLINE.sub(lambda mt: mt.group(1) + value(mt.group(2).strip()) + mt.group(4), text)
    missing = sorted(set(BLOCKS) - seen)
    if missing:
        raise SystemExit(f"docs/results.md lacks the generated blocks {missing}")
    return text


def main():
    if sys.argv[1:2] == ["--diagnostics"]:
        sys.path.insert(0, str(ROOT / "results"))
        import diagnostics

        sys.exit(diagnostics.main(["--out", *sys.argv[2:3], *sys.argv[3:]]))
    check = "--check" in sys.argv[1:]
    old = PAGE.read_text()
    new = render(old)
    if check:
        if new != old:
            import difflib
            sys.stdout.writelines(difflib.unified_diff(
                old.splitlines(True), new.splitlines(True), "docs/results.md", "generated"))
            print("docs/results.md is out of date: run python3 results/results_page.py", file=sys.stderr)
            sys.exit(1)
        print("docs/results.md matches the committed results")
    else:
        PAGE.write_text(new)
        print(f"wrote {PAGE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
