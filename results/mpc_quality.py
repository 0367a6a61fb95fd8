#!/usr/bin/env python3
"""Quality of MPC solutions against the best known (docs/mpc.md).

    python3 results/mpc_quality.py NAME out_a.json out_b.json ...

Each file is an `mpc_solve --output` of the same problem file. For every problem the best known
objective is the least over the files (a solution whose status is not `solved` counts as
infinite); prints, per file, how many solutions are within 1e-3 (relative) of it.
"""
import json
import sys


def objectives(path):
    with open(path) as f:
        solutions = json.load(f)["solutions"]
    return [s["objective"] if s["status"] == "solved" else float("inf") for s in solutions]


def main(name, paths):
    columns = [objectives(p) for p in paths]
    n = len(columns[0])
    if any(len(c) != n for c in columns):
        sys.exit("the files hold different numbers of solutions")
    best = [min(c[i] for c in columns) for i in range(n)]
    for path, c in zip(paths, columns):
        ok = sum(1 for i in range(n) if c[i] <= best[i] * (1 + 1e-3) + 1e-12)
        print(f"{name} {path}: {ok}/{n} within 1e-3 of the best of these files")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
