#!/usr/bin/env python3
"""Probes of what this VM's "slow mode" slows (docs/mpc.md, "The VM's slow mode is the branch
predictor", 2026-12-25, stop 37).

Writes a small C program (x86-64 inline assembly), compiles it with gcc -O2 and runs it ROUNDS
times on CPU --cpu, printing one line per round:

  clock       dependent register adds per ns (one per cycle: the core clock in GHz)
  taken500    always-taken conditional jumps per ns, 500 distinct jumps in straight-line code
  taken3000   the same with 3,000 distinct jumps
  taken8000   the same with 8,000
  nottaken    3,000 distinct never-taken conditional jumps per ns

With --solve "ARGS", each round also runs `mpc_solve ARGS --output /dev/null` on the same CPU
and prints its median solve time, so that the probes and the solver are read side by side:

  python3 results/vm_probe.py --rounds 40 --interval 4 \\
    --solve "--input track.json --starts one"

Needs gcc and an x86-64 CPU. Nothing else in the project uses it.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

BLOCK_TAKEN = '"bt $0, %1\\n\\tjnc 1f\\n\\tadd $1, %0\\n\\t1:\\n\\t"\n'
BLOCK_NOT_TAKEN = '"bt $63, %1\\n\\tjc 1f\\n\\tadd $1, %0\\n\\t1:\\n\\t"\n'


def jumps(name, count, block):
    return (
        f"__attribute__((noinline)) uint64_t {name}(uint64_t acc, uint64_t x) {{\n"
        f"  __asm__ volatile(\n{block * count} : \"+r\"(acc) : \"r\"(x));\n  return acc;\n}}\n"
    )


SOURCE = (
    "#include <stdint.h>\n#include <stdio.h>\n#include <time.h>\n"
    "static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);"
    " return t.tv_sec + t.tv_nsec * 1e-9; }\n"
    + jumps("taken500", 500, BLOCK_TAKEN)
    + jumps("taken3000", 3000, BLOCK_TAKEN)
    + jumps("taken8000", 8000, BLOCK_TAKEN)
    + jumps("nottaken3000", 3000, BLOCK_NOT_TAKEN)
    + """
#define RATE(f, n, reps) ({ uint64_t acc = 0; double t0 = now(); \\
  for (int i = 0; i < (reps); i++) acc = f(acc, 0x5a); sink += acc; \\
  (double)(n) * (reps) / (now() - t0) / 1e9; })
int main(void) {
  uint64_t sink = 0, x = 0;
  long n = 100000000;
  double t0 = now();
  for (long i = 0; i < n; i++)
    __asm__ volatile("add $1, %0\\n\\tadd $1, %0\\n\\tadd $1, %0\\n\\tadd $1, %0" : "+r"(x));
  double clock = 4.0 * n / (now() - t0) / 1e9;
  sink += x;
  double a = RATE(taken500, 500, 240000), b = RATE(taken3000, 3000, 40000),
         c = RATE(taken8000, 8000, 15000), d = RATE(nottaken3000, 3000, 40000);
  printf("clock %.2f taken500 %.2f taken3000 %.2f taken8000 %.2f nottaken %.2f (%lu)\\n",
         clock, a, b, c, d, (unsigned long)(sink & 1));
  return 0;
}
"""
)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--interval", type=float, default=4.0, help="seconds between rounds")
    parser.add_argument("--cpu", default="1", help="taskset CPU list")
    parser.add_argument("--solve", help="mpc_solve arguments to time each round as well")
    parser.add_argument(
        "--mpc-solve",
        default="target/release/examples/mpc_solve",
        help="the mpc_solve binary (cargo build --release -p hrl-mpc --example mpc_solve)",
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = os.path.join(tmp, "probe.c"), os.path.join(tmp, "probe")
        with open(src, "w") as f:
            f.write(SOURCE)
        subprocess.run(["gcc", "-O2", src, "-o", exe], check=True)
        for r in range(args.rounds):
            line = subprocess.run(
                ["taskset", "-c", args.cpu, exe], check=True, capture_output=True, text=True
            ).stdout.split(" (")[0]
            if args.solve:
                out = subprocess.run(
                    ["taskset", "-c", args.cpu, args.mpc_solve, *args.solve.split(),
                     "--output", "/dev/null"],
                    check=True, capture_output=True, text=True,
                ).stderr
                m = re.search(r"solve time \[us\]: median (\S+)", out)
                line += f" solve_median_us {m.group(1) if m else '?'}"
            print(time.strftime("%H:%M:%S"), line, flush=True)
            if r + 1 < args.rounds:
                time.sleep(args.interval)


if __name__ == "__main__":
    sys.exit(main())
