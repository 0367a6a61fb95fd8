#!/usr/bin/env python3
"""Side-by-side timing of `mpc_solve` builds, with the VM's two speeds told apart
(docs/mpc.md, "Where a solve's time goes", 2026-12-25, stop 38).

Runs every binary on every problem file once per round, alternating within the round, on one
CPU (`taskset -c CPU`), and reads the median of the plans' own `solve_time_us` (the printed
median is in whole microseconds, too coarse for changes of a few per cent). On this VM the
whole machine switches between a fast and a slow mode (×1.3–1.5, "The VM's slow mode is the
branch predictor"), so a round counts only where every binary in it ran in the same mode: the
runs of a file are split, each binary's on their own, at the largest gap between their sorted
medians when that gap is a factor of at least --split (else they are all one mode), and a
round is kept where the binaries whose runs met both modes agree on its mode (so binaries of
different speeds, one start against the sidesteps, can be timed together). Prints, per file
and mode, the rounds kept, each binary's median and the median over rounds of its ratio to
the first binary:

  python3 results/ab_timing.py --bin main=target/main/mpc_solve --bin new=target/release/examples/mpc_solve \\
    --input track.json --input nc_track.json --rounds 60 --starts sidesteps

Nothing else should run meanwhile (a training run halves every figure). Nothing in the
project's tests uses it.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile


def median_solve_time(binary, problem, starts, cpu, out):
    command = [binary, "--input", problem, "--output", out, "--starts", starts]
    if cpu is not None and shutil.which("taskset"):
        command = ["taskset", "-c", str(cpu)] + command
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    with open(out) as f:
        times = [s["solve_time_us"] for s in json.load(f)["solutions"]]
    if not times:
        sys.exit(f"{problem}: no solutions in {out}")
    return statistics.median(times)


def fast_limit(medians, split):
    """The largest median of the fast mode: the runs split at their largest gap (as a factor)
    if it is at least `split`; without one, infinite (every run in one mode)."""
    ordered = sorted(medians)
    gaps = [(b / a, a) for a, b in zip(ordered, ordered[1:]) if a > 0]
    if not gaps:
        return float("inf")
    factor, below = max(gaps)
    return below if factor >= split else float("inf")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin", action="append", required=True, metavar="NAME=PATH",
                        help="an mpc_solve binary; the first is the baseline (two or more)")
    parser.add_argument("--input", action="append", required=True, metavar="FILE",
                        help="a problem file (repeatable)")
    parser.add_argument("--rounds", type=int, default=40)
    parser.add_argument("--starts", default="sidesteps", choices=["one", "sidesteps"])
    parser.add_argument("--cpu", type=int, default=1, help="the CPU to pin to (default 1)")
    parser.add_argument("--split", type=float, default=1.12,
                        help="the least gap factor between the two modes (default 1.12)")
    args = parser.parse_args()
    bins = []
    for spec in args.bin:
        name, sep, path = spec.partition("=")
        if not sep or not name or not os.access(path, os.X_OK):
            sys.exit(f"--bin {spec!r}: expected NAME=PATH to an executable mpc_solve")
        bins.append((name, path))
    if len(bins) < 2:
        sys.exit("--bin: give at least two binaries (the first is the baseline)")
    if len({name for name, _ in bins}) != len(bins):
        sys.exit("--bin: the names must differ")
    if args.rounds < 1:
        sys.exit("--rounds: expected at least 1")
    for problem in args.input:
        if not os.path.isfile(problem):
            sys.exit(f"--input {problem}: no such file")

    runs = {problem: [] for problem in args.input}
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(scratch, "plans.json")
        for _ in range(args.rounds):
            for problem in args.input:
                runs[problem].append({
                    name: median_solve_time(path, problem, args.starts, args.cpu, out)
                    for name, path in bins
                })

    base = bins[0][0]
    for problem, rounds in runs.items():
        # Each binary's runs split on their own (binaries of different speeds, one start
        # against the sidesteps, would otherwise split at the gap between them); a round's
        # mode is that of the binaries whose runs met both, where they agree.
        limits = {name: fast_limit([r[name] for r in rounds], args.split) for name, _ in bins}
        split_by = [name for name, limit in limits.items() if limit != float("inf")]

        def modes(r):
            return {r[name] <= limits[name] for name in split_by}

        mixed = sum(1 for r in rounds if len(modes(r)) > 1)
        for mode, fast in [("fast", True), ("slow", False)]:
            kept = [r for r in rounds if modes(r) == {fast}] if split_by else rounds
            if not kept or (not split_by and not fast):
                continue
            label = mode if split_by else "one mode"
            line = [f"{os.path.basename(problem)} {label}: {len(kept)} rounds"
                    f" ({mixed} mixed left out); {base} {statistics.median(r[base] for r in kept):.1f} us"]
            for name, _ in bins[1:]:
                ratio = statistics.median(r[name] / r[base] for r in kept)
                line.append(f"{name} {statistics.median(r[name] for r in kept):.1f} us ({ratio:.3f})")
            print("; ".join(line))


if __name__ == "__main__":
    main()
