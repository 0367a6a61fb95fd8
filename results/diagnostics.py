#!/usr/bin/env python3
"""Plots per-head training diagnostics of one or more runs as one self-contained SVG file.

    python3 results/diagnostics.py --out FILE.svg [--title T] LABEL=FOLDER [LABEL=FOLDER ...]
    python3 results/diagnostics.py --self-check     # plot synthetic edge cases, check the SVG

A bare FOLDER is labelled by its basename. Each FOLDER holds `curve.jsonl` (one JSON object per
PPO update, as written by hrl-learn's curve module). From Python:

    from diagnostics import plot_diagnostics
    plot_diagnostics([("beta", "results/ablation-heads/beta-layout3-seed0")], "/tmp/diag.svg")

One panel per quantity (two columns): normalised reward, full-capture rate, index entropy,
point (params) entropy, approx KL and clip fraction per head (index solid, point dashed), index
agreement with the nearest uncaught prey, and the exact KL (left axis, solid) with its
coefficient (right axis, dashed). Each run is one colour. Each series is smoothed by a moving
average over the last up-to-5 of its own points (the curve module's window); missing, null and
non-finite values are skipped. A run lacking both per-head keys of a panel shows the older
combined key (`entropy`, `approx_kl`, `clip_fraction`) dotted instead; a panel no run has data
for is left out. Standard library only.
"""

import argparse
import json
import math
import os
import sys
from xml.sax.saxutils import escape, quoteattr

MA = 5  # updates in a moving average (the curve module's window)
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728",
           "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
DASH = {"solid": None, "dashed": "6,3", "dotted": "1.5,2.5"}
# (title, [(key, style, legend name, axis)], fallback (key, legend name) or None)
PANELS = [
    ("normalised reward", [("mean_normalized_reward", "solid", None, 0)], None),
    ("full-capture rate", [("success_rate", "solid", None, 0)], None),
    ("index entropy", [("index_entropy", "solid", None, 0)], None),
    ("point (params) entropy", [("params_entropy", "solid", None, 0)], ("entropy", "combined")),
    ("approx KL", [("index_approx_kl", "solid", "index", 0),
                   ("params_approx_kl", "dashed", "point", 0)], ("approx_kl", "combined")),
    ("clip fraction", [("index_clip_fraction", "solid", "index", 0),
                       ("params_clip_fraction", "dashed", "point", 0)],
     ("clip_fraction", "combined")),
    ("index agreement (nearest uncaught prey)", [("index_agreement", "solid", None, 0)], None),
    ("exact KL / coefficient", [("kl", "solid", "kl (left)", 0),
                                ("kl_coef", "dashed", "kl_coef (right)", 1)], None),
]
PW, PH = 470, 220                      # panel size
ML, MR, MR2, MT, MB = 58, 14, 52, 26, 34  # panel margins (MR2: with a right axis)
PAD = 4                                # inset of the y range inside a panel's frame
FONT = "font-family='DejaVu Sans, Arial, sans-serif'"


def read_curve(folder):
    """Rows of `folder/curve.jsonl`; a partly written last line (a growing run) is skipped."""
    path = os.path.join(folder, "curve.jsonl")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no curve.jsonl in {folder!r}")
    rows = []
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict):
                rows.append(row)
    return rows


def number(v):
    """`v` as a finite float, or None (missing, null, NaN, infinite, not a number)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def series(rows, key):
    """Smoothed (env_steps, value) points of `key`: each the mean of the last up-to-MA points."""
    raw = [(number(r.get("env_steps")), number(r.get(key))) for r in rows]
    raw = [(x, y) for x, y in raw if x is not None and y is not None]
    return [(x, sum(y for _, y in raw[max(0, i - MA + 1):i + 1]) / (i + 1 - max(0, i - MA + 1)))
            for i, (x, _) in enumerate(raw)]


def nice_ticks(lo, hi, target=4):
    """A domain covering [lo, hi] and 3-5 round ticks on it."""
    if not (hi - lo > 1e-12 * max(abs(lo), abs(hi), 1e-300)):  # flat (or single-point) range
        pad = abs(lo) * 0.1 if lo != 0 else 1.0
        lo, hi = lo - pad, hi + pad
    raw = (hi - lo) / target
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first, last = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    ticks = [k * step for k in range(first, last + 1)]
    extra = 1 if round(step / mag, 1) == 2.5 else 0  # 2.5 x 10^k needs one more decimal
    decimals = max(0, -math.floor(math.log10(step) + 1e-9) + extra)
    return ticks[0], ticks[-1], ticks, decimals


def tick_label(v, decimals):
    text = "%g" % round(v, decimals)
    return "0" if text == "-0" else text


class Svg:
    """Accumulates SVG elements."""

    def __init__(self):
        self.parts = []

    def text(self, x, y, s, size=11, anchor="start", weight="normal", color="#222", extra=""):
        self.parts.append(f"<text x='{x:.1f}' y='{y:.1f}' font-size='{size}' {FONT} "
                          f"text-anchor='{anchor}' font-weight='{weight}' fill='{color}'{extra}>"
                          f"{escape(s)}</text>")

    def line(self, x1, y1, x2, y2, color="#222", width=1.0, style="solid"):
        dash = f" stroke-dasharray='{DASH[style]}'" if DASH[style] else ""
        self.parts.append(f"<line x1='{x1:.1f}' y1='{y1:.1f}' x2='{x2:.1f}' y2='{y2:.1f}' "
                          f"stroke='{color}' stroke-width='{width}'{dash}/>")

    def polyline(self, pts, color, style, clip):
        dash = f" stroke-dasharray='{DASH[style]}'" if DASH[style] else ""
        coords = " ".join(f"{x:.1f},{y:.1f}" for x, y in pts)
        self.parts.append(f"<polyline points='{coords}' fill='none' stroke='{color}' "
                          f"stroke-width='1.6' stroke-linejoin='round'{dash} "
                          f"clip-path='url(#{clip})'/>")


def panel_series(runs_rows, spec, fallback):
    """[(run index, style, axis, points)] of one panel."""
    out = []
    for i, rows in enumerate(runs_rows):
        found = [(style, axis, series(rows, key)) for key, style, _, axis in spec]
        found = [f for f in found if f[2]]
        if not found and fallback:
            pts = series(rows, fallback[0])
            found = [("dotted", 0, pts)] if pts else []
        out += [(i, style, axis, pts) for style, axis, pts in found]
    return out


def draw_panel(svg, ox, oy, title, spec, fallback, lines, xdom, pid):
    """One panel with its top-left corner at (ox, oy)."""
    twin = any(axis == 1 for _, _, axis, _ in lines)
    x0, x1, y0, y1 = ox + ML, ox + PW - (MR2 if twin else MR), oy + MT, oy + PH - MB
    svg.parts.append(f"<clipPath id='{pid}'><rect x='{x0}' y='{y0}' width='{x1 - x0}' "
                     f"height='{y1 - y0}'/></clipPath>")
    svg.text(ox + 8, oy + 16, title, size=12, weight="bold")
    keys = [(name, style) for _, style, name, _ in spec if name]
    if fallback and any(style == "dotted" for _, style, _, _ in lines):
        keys.append(fallback[1:] + ("dotted",))
    kx = x1
    for name, style in reversed(keys):  # style key, right-aligned on the title line
        svg.text(kx, oy + 16, name, size=10, anchor="end", color="#444")
        kx -= 5.7 * len(name) + 5
        svg.line(kx - 20, oy + 12, kx, oy + 12, color="#444", width=1.4, style=style)
        kx -= 28
    xlo, xhi, xticks, xdec, xscale = xdom
    sx = lambda v: x0 + (v - xlo) / (xhi - xlo) * (x1 - x0)
    for t in xticks:
        svg.line(sx(t), y0, sx(t), y1, color="#e6e6e6")
        svg.line(sx(t), y1, sx(t), y1 + 4)
        svg.text(sx(t), y1 + 15, tick_label(t / xscale, xdec), size=10, anchor="middle")
    scales = {}
    for axis in sorted({a for _, _, a, _ in lines}):
        ys = [y for _, _, a, pts in lines if a == axis for _, y in pts]
        lo, hi, ticks, dec = nice_ticks(min(ys), max(ys))
        # inset by PAD so a line at the domain's edge does not sit on the frame
        scales[axis] = lambda v, lo=lo, hi=hi: (
            y1 - PAD - (v - lo) / (hi - lo) * (y1 - y0 - 2 * PAD))
        for t in ticks:
            y = scales[axis](t)
            if axis == 0:
                svg.line(x0, y, x1, y, color="#e6e6e6")
                svg.line(x0 - 4, y, x0, y)
                svg.text(x0 - 6, y + 3.5, tick_label(t, dec), size=10, anchor="end")
            else:
                svg.line(x1, y, x1 + 4, y)
                svg.text(x1 + 6, y + 3.5, tick_label(t, dec), size=10)
    svg.parts.append(f"<rect x='{x0}' y='{y0}' width='{x1 - x0}' height='{y1 - y0}' "
                     f"fill='none' stroke='#888'/>")
    for run, style, axis, pts in lines:
        svg.polyline([(sx(x), scales[axis](y)) for x, y in pts],
                     PALETTE[run % len(PALETTE)], style, pid)


def plot_diagnostics(runs, out_path, title="training diagnostics"):
    """Writes the diagnostics of `runs` ([(label, folder)]) as an SVG to `out_path`; returns it.

    Raises FileNotFoundError for a folder without curve.jsonl."""
    runs_rows = [read_curve(folder) for _, folder in runs]
    panels = [(t, s, f, panel_series(runs_rows, s, f)) for t, s, f in PANELS]
    panels = [p for p in panels if p[3]]
    xmax = max([x for *_, lines in panels for _, _, _, pts in lines for x, _ in pts] or [1.0])
    xlo, xhi, xticks, _ = nice_ticks(0.0, xmax)
    xscale, unit = (1e6, "M") if xhi >= 1e6 else (1e3, "k") if xhi >= 1e3 else (1.0, "")
    xdec = nice_ticks(0.0, xmax / xscale)[3]
    xdom = (0.0, xhi, [t for t in xticks if t >= 0], xdec, xscale)

    svg = Svg()
    width = 2 * PW + 20
    svg.text(width / 2, 24, title, size=16, anchor="middle", weight="bold")
    lx, ly = 14.0, 48.0  # legend: one entry per run, wrapping
    for i, ((label, _), rows) in enumerate(zip(runs, runs_rows)):
        name = label if rows else f"{label} (no rows)"
        w = 30 + 6.8 * len(name) + 18
        if lx + w > width - 10 and lx > 14:
            lx, ly = 14.0, ly + 18
        svg.line(lx, ly - 4, lx + 24, ly - 4, color=PALETTE[i % len(PALETTE)], width=3)
        svg.text(lx + 30, ly, name, size=12)
        lx += w
    top = ly + 14
    for k, (ptitle, spec, fallback, lines) in enumerate(panels):
        draw_panel(svg, 10 + (k % 2) * PW, top + (k // 2) * PH, ptitle, spec, fallback,
                   lines, xdom, f"clip{k}")
    rows_n = (len(panels) + 1) // 2
    bottom = top + rows_n * PH
    xname = f"env steps{f' ({unit})' if unit else ''}"
    if panels:
        svg.text(width / 2, bottom + 8, xname, size=12, anchor="middle")
    else:
        svg.text(width / 2, top + 30, "no data", size=14, anchor="middle", color="#888")
    height = bottom + 22 + (40 if not panels else 0)
    with open(out_path, "w") as f:
        f.write(f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height:.0f}' "
                f"viewBox='0 0 {width} {height:.0f}'>\n<title>{escape(title)}</title>\n"
                f"<rect width='100%' height='100%' fill='white'/>\n")
        f.write("\n".join(svg.parts) + "\n</svg>\n")
    return out_path


def parse_run(arg):
    """'LABEL=FOLDER' or 'FOLDER' -> (label, folder)."""
    label, sep, folder = arg.partition("=")
    if not sep:
        label, folder = os.path.basename(os.path.normpath(arg)), arg
    if not label or not folder:
        raise ValueError(f"bad run {arg!r}: expected LABEL=FOLDER or FOLDER")
    return label, folder


def self_check():
    """Plots synthetic edge cases (NaN, nulls, no rows, flat series, old keys) and parses it."""
    import tempfile
    import xml.etree.ElementTree as ET
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            "new": [{"env_steps": 4000 * u, "mean_normalized_reward": u / 10,
                     "success_rate": 0.5, "params_approx_kl": None,
                     "index_entropy": float("nan") if u == 3 else 1.0 - u / 20,
                     "kl": 1e-4 * u, "kl_coef": 0.2} for u in range(1, 9)],
            "old": [{"env_steps": 2000 * u, "entropy": 0.9, "approx_kl": 0.01}
                    for u in range(1, 4)],
            "empty": [],
        }
        runs = []
        for name, rows in cases.items():
            os.mkdir(os.path.join(tmp, name))
            with open(os.path.join(tmp, name, "curve.jsonl"), "w") as f:
                f.writelines(json.dumps(r) + "\n" for r in rows)
            runs.append((name, os.path.join(tmp, name)))
        out = plot_diagnostics(runs, os.path.join(tmp, "check.svg"), title="self-check <&>")
        ET.parse(out)
        plot_diagnostics([runs[2]], os.path.join(tmp, "empty.svg"))
        ET.parse(os.path.join(tmp, "empty.svg"))
    print("self-check passed")


def main(argv=None):
    ap = argparse.ArgumentParser(description="Plot per-head training diagnostics as an SVG.")
    ap.add_argument("--out", help="the SVG file to write")
    ap.add_argument("--title", default="training diagnostics")
    ap.add_argument("--self-check", action="store_true", help="run the built-in self-check")
    ap.add_argument("runs", nargs="*", metavar="LABEL=FOLDER")
    args = ap.parse_args(argv)
    if args.self_check:
        self_check()
        return 0
    if not args.out or not args.runs:
        ap.error("--out and at least one LABEL=FOLDER are required")
    try:
        runs = [parse_run(a) for a in args.runs]
        print(plot_diagnostics(runs, args.out, args.title))
    except (ValueError, FileNotFoundError) as e:
        print(f"diagnostics.py: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
