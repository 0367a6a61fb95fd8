#!/usr/bin/env python3
"""Cheap tests for when the fast path's extra starts can help (docs/mpc.md, "Triggers for the
extra starts, measured").

    python3 results/mpc_start_triggers.py DIR NAME [NAME ...]

DIR holds, per NAME, the problem file NAME.json and the `mpc_solve --output` files
out_NAME_one.json and out_NAME_sidesteps.json. For each test it prints, per file: the solved
problems, how many the test flags (the extra starts would run), how many the sidesteps improve by
more than 1e-3 (relative), and how many of those the test does not flag (lost). Needs numpy.
"""
import json
import math
import os
import sys

import numpy as np

N, DT = 5, 1.0
OBSTACLE_MARGIN, SEPARATION_MARGIN = 2.5, 3.5
A = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
B = np.array([[0.5 * DT * DT, 0], [0, 0.5 * DT * DT], [DT, 0], [0, DT]])
# x_k = A^k x_0 + S[k] U, U = (u_0, ..., u_4).
S = [np.zeros((4, 2 * N))]
for k in range(1, N + 1):
    Sk = A @ S[-1]
    Sk[:, 2 * (k - 1):2 * k] += B
    S.append(Sk)
A_POW = [np.linalg.matrix_power(A, k) for k in range(N + 1)]


def quadratic(p):
    """The problem's quadratic cost as (H, g, c): J_quad(U) = U'HU/2 + g'U + c (paper weights)."""
    x0 = np.array(p["x0"])
    if p["kind"] == "tracking":
        t = np.array(p["target"])
        H, g, c = 2 * 0.1 * np.eye(2 * N), np.zeros(2 * N), 100 * np.sum((x0[:2] - t) ** 2)
        for k in range(1, N):
            P, off = S[k][:2], (A_POW[k] @ x0)[:2] - t
            H += 2 * 100 * P.T @ P
            g += 2 * 100 * P.T @ off
            c += 100 * off @ off
    else:
        u_ref = np.array(p["u_ref"])
        H = 2 * np.eye(2 * N)
        H[0, 0] = H[1, 1] = 200
        g = np.zeros(2 * N)
        g[:2] = -200 * u_ref
        c = 100 * u_ref @ u_ref
    return x0, H, g, c


def keep_outs(p):
    return [(np.array(o), OBSTACLE_MARGIN) for o in p["obstacles"]] + [
        (np.array(o), SEPARATION_MARGIN) for o in p["others"]
    ]


def pressed(p, plan, delta, obstacles_only=False):
    """The first plan comes within a keep-out's margin (+ delta) of its centre."""
    xs = np.array(plan["x"])[1:, :2]
    for centre, margin in keep_outs(p):
        if obstacles_only and margin != OBSTACLE_MARGIN:
            continue
        if np.min(np.hypot(*(xs - centre).T)) < margin + delta:
            return True
    return False


def other_side_bound(p, plan):
    """For each keep-out the first plan presses: the free quadratic optimum plus the least cost
    of putting one stage's position a margin beyond the centre, on the side away from the
    plan's closest point (closed form); flags when any is below the plan's objective."""
    x0, H, g, c = quadratic(p)
    H_inv = np.linalg.inv(H)
    u_free = -H_inv @ g
    q_free = 0.5 * u_free @ H @ u_free + g @ u_free + c
    xs = np.array(plan["x"])[1:, :2]
    for centre, margin in keep_outs(p):
        d = np.hypot(*(xs - centre).T)
        k = int(np.argmin(d))
        if d[k] >= margin:
            continue
        n = centre - xs[k]
        n /= np.linalg.norm(n)
        least = math.inf
        for stage in range(1, N + 1):
            a = S[stage][:2].T @ n
            shortfall = margin + n @ centre - n @ (A_POW[stage] @ x0)[:2] - a @ u_free
            least = min(least, 0.0 if shortfall <= 0 else shortfall**2 / (2 * a @ H_inv @ a))
        if q_free + least <= plan["objective"] * (1 + 1e-3):
            return True
    return False


TESTS = [
    ("presses a keep-out", lambda p, a: pressed(p, a, 0.0)),
    ("presses a keep-out (+0.3 m)", lambda p, a: pressed(p, a, 0.3)),
    ("presses an obstacle", lambda p, a: pressed(p, a, 0.0, obstacles_only=True)),
    ("gap bound > 0.2 of the objective", lambda p, a: (a.get("optimality_gap") or math.inf) > 0.2 * abs(a["objective"])),
    ("gap bound > 0.5 of the objective", lambda p, a: (a.get("optimality_gap") or math.inf) > 0.5 * abs(a["objective"])),
    ("the other side's bound is below the plan", other_side_bound),
]


def main(folder, names):
    for name in names:
        load = lambda f: json.load(open(os.path.join(folder, f)))
        problems = load(f"{name}.json")["problems"]
        one = load(f"out_{name}_one.json")["solutions"]
        sidesteps = load(f"out_{name}_sidesteps.json")["solutions"]
        rows = [(p, a, b) for p, a, b in zip(problems, one, sidesteps) if a["status"] == "solved"]
        better = [b["objective"] < a["objective"] * (1 - 1e-3) - 1e-12 for _, a, b in rows]
        print(f"{name}: {len(rows)} solved, the sidesteps improve {sum(better)}")
        for label, test in TESTS:
            flags = [test(p, a) for p, a, _ in rows]
            lost = sum(1 for f, b in zip(flags, better) if b and not f)
            print(f"  {label}: flags {sum(flags)} ({100 * sum(flags) / len(rows):.0f} %), lost {lost}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
