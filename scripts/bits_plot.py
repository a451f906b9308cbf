#!/usr/bin/env python3
"""Steps against bits per agent-step, from reproduce's runs.csv files (no plotting library).

Usage: scripts/bits_plot.py OUT.svg RUNS.csv [RUNS.csv ...]
One line per env (HetNet per-class: its binary methods and its real-valued one), mean over seeds
on our starts with +- one standard deviation, the x axis logarithmic; CommNet (real-valued and
each -bM) as single points (IC3Net is left out: its gate makes its bits a result, not a setting). Real-valued rows from before the bandwidth was counted take the figure of their
message layout (docs/method.md, section 3).
"""
import csv
import math
import sys
from collections import defaultdict

LAYOUT = {("pp", "hetnet-per-class"): 2688, ("pcp", "hetnet-per-class"): 4565,
          ("pp", "commnet"): 2048, ("pcp", "commnet"): 2048}
COLOURS = {"pp": "#1f77b4", "pcp": "#d62728"}


def main(out, paths):
    steps, bits = defaultdict(list), defaultdict(list)
    for p in paths:
        for r in csv.DictReader(open(p)):
            if r["starts"] != "ours":
                continue
            key = (r["env"], r["method"])
            steps[key].append(float(r["avg_steps"]))
            b = r.get("bits_per_agent_step")
            if b not in (None, "", "-1"):
                bits[key].append(float(b))
    pts = defaultdict(list)  # env -> [(bits, mean, sd, label)]
    for (env, m), v in steps.items():
        commnet = m == "commnet" or m.startswith("commnet-b")
        if not (commnet or m == "hetnet-per-class" or m.startswith("hetnet-per-class-b")):
            continue
        if m.endswith("-ste"):  # the plot is of Gumbel-Softmax bits; STE is in the table
            continue
        if any(t in m for t in ("-last", "-dec", "-relaxed", "-warm")):  # one width, Linear decoders: variants are in the table
            continue
        x = sum(bits[(env, m)]) / len(bits[(env, m)]) if bits[(env, m)] else LAYOUT.get((env, m))
        if x is None:
            continue
        mean = sum(v) / len(v)
        sd = math.sqrt(sum((y - mean) ** 2 for y in v) / (len(v) - 1)) if len(v) > 1 else 0
        pts[env].append((x, mean, sd, "CommNet" if commnet else "HetNet", len(v)))
    counts = sorted({q[4] for p in pts.values() for q in p})  # the seeds of each point
    seeds = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    W, H, L, R, T, B = 760, 420, 70, 150, 40, 60
    xs = [p[0] for e in pts.values() for p in e]
    ys = [p[1] + s * p[2] for e in pts.values() for p in e for s in (-1, 1)]
    x0, x1 = math.log10(min(xs) / 1.5), math.log10(max(xs) * 1.5)
    y0, y1 = math.floor(min(ys)) - 0.5, math.ceil(max(ys)) + 0.5
    X = lambda x: L + (math.log10(x) - x0) / (x1 - x0) * (W - L - R)
    Y = lambda y: T + (y1 - y) / (y1 - y0) * (H - T - B)
    o = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
         f'<rect width="{W}" height="{H}" fill="white"/>',
         f'<text x="{W / 2}" y="22" text-anchor="middle" font-size="14">Steps to finish against bits each agent sends per step (our starts, mean +- sd over {seeds} seeds)</text>']
    for k in range(int(math.ceil(x0)), int(math.floor(x1)) + 1):
        o.append(f'<line x1="{X(10 ** k)}" y1="{T}" x2="{X(10 ** k)}" y2="{H - B}" stroke="#ddd"/>')
        o.append(f'<text x="{X(10 ** k)}" y="{H - B + 18}" text-anchor="middle">{10 ** k}</text>')
    y = math.ceil(y0)
    while y <= y1:
        o.append(f'<line x1="{L}" y1="{Y(y)}" x2="{W - R}" y2="{Y(y)}" stroke="#eee"/>')
        o.append(f'<text x="{L - 8}" y="{Y(y) + 4}" text-anchor="end">{y}</text>')
        y += 1
    o.append(f'<text x="{(L + W - R) / 2}" y="{H - 15}" text-anchor="middle">bits per agent-step (log scale)</text>')
    o.append(f'<text x="18" y="{(T + H - B) / 2}" transform="rotate(-90 18 {(T + H - B) / 2})" text-anchor="middle">avg steps</text>')
    for i, (env, p) in enumerate(sorted(pts.items())):
        c = COLOURS.get(env, "black")
        het = sorted(q for q in p if q[3] == "HetNet")
        o.append('<polyline fill="none" stroke="%s" stroke-width="2" points="%s"/>' %
                 (c, " ".join(f"{X(q[0]):.1f},{Y(q[1]):.1f}" for q in het)))
        for x, m, sd, label, _ in p:
            o.append(f'<line x1="{X(x)}" y1="{Y(m - sd)}" x2="{X(x)}" y2="{Y(m + sd)}" stroke="{c}"/>')
            shape = (f'<circle cx="{X(x)}" cy="{Y(m)}" r="4" fill="{c}"/>' if label == "HetNet" else
                     f'<rect x="{X(x) - 4}" y="{Y(m) - 4}" width="8" height="8" fill="none" stroke="{c}" stroke-width="2"/>')
            o.append(shape)
        o.append(f'<circle cx="{W - R + 20}" cy="{T + 20 + 36 * i}" r="4" fill="{c}"/>')
        o.append(f'<text x="{W - R + 30}" y="{T + 24 + 36 * i}">HetNet, {env.upper()}</text>')
        o.append(f'<rect x="{W - R + 16}" y="{T + 34 + 36 * i}" width="8" height="8" fill="none" stroke="{c}" stroke-width="2"/>')
        o.append(f'<text x="{W - R + 30}" y="{T + 42 + 36 * i}">CommNet, {env.upper()}</text>')
    o.append("</svg>")
    with open(out + ".tmp", "w") as f:
        f.write("\n".join(o) + "\n")
    import os
    os.replace(out + ".tmp", out)


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
