#!/usr/bin/env python3
"""The README's results table from committed runs.csv files (hetnet reproduce's output).

Usage: scripts/results_table.py RUNS.csv [RUNS.csv ...]
Prints a Markdown table: per method, mean +- std over seeds (standard error) of the average
steps on each env the files hold (pp, pcp, pcp10, ...: in the order they first appear) and
start set, the bits per agent-step each agent sent (mean over seeds; a
file written before the bandwidth was counted has no bits column, and its rows show the figure
the model's message layout implies on pp and pcp, marked *, and "not counted" elsewhere), and
how many seeds each cell holds.
"""
import csv
import math
import sys
from collections import defaultdict

NAMES = {
    "hetnet-centralized": "HetNet, centralized critic",
    "hetnet-per-class": "HetNet, per-class critic",
    "hetnet-per-agent": "HetNet, per-agent critic",
    "ic3net": "IC3Net",
    "commnet": "CommNet",
    "hetnet-no-comm": "HetNet without communication (ablation)",
}
# bits per agent-step of the real-valued models at the presets (docs/method.md, section 3),
# for files from before the bandwidth was counted; IC3Net sends only while its gate is on
IMPLIED = {"pp": {"hetnet": 2688, "commnet": 2048, "ic3net": None, "hetnet-no-comm": 0},
           "pcp": {"hetnet": 4565, "commnet": 2048, "ic3net": None, "hetnet-no-comm": 0}}


def name_of(key):
    """'hetnet-per-class-b8-dec64' -> 'HetNet, per-class critic, 8-bit messages (gumbel), MLP decoders of 64'."""
    extras = []
    while True:  # trailing -warmW and -decH, in either order
        head, _, tail = key.rpartition("-")
        if head and tail.startswith("warm") and tail[4:].isdigit():
            extras.insert(0, f"bits for the last {tail[4:]} epochs")
        elif head and tail.startswith("dec") and tail[3:].isdigit():
            extras.insert(0, f"MLP decoders of {tail[3:]}")
        else:
            break
        key = head
    suffix = "".join(", " + e for e in extras)
    for base, name in NAMES.items():
        if key == base:
            return name + suffix
        if key.startswith(base + "-b"):
            rest = key[len(base) + 2:]
            method = "gumbel"
            for m in ("ste", "relaxed"):
                if rest.endswith("-" + m):
                    method, rest = m, rest[:-len(m) - 1]
            bits, _, last = rest.partition("-last")
            if not last:
                return f"{name}, {bits}-bit messages ({method}){suffix}"
            first = f"{bits}-bit messages" if bits != "0" else "real-valued messages"
            second = f"{last} bits" if last != "0" else "real-valued"
            return f"{name}, {first}, the last layer {second} ({method}){suffix}"
    return key + suffix


def implied_bits(env, key):
    if key == "hetnet-no-comm":
        return 0
    if key.startswith("hetnet"):
        return IMPLIED[env]["hetnet"]
    return IMPLIED[env].get(key)


def main(paths):
    steps = defaultdict(list)   # (method, env, starts) -> [avg_steps per seed]
    bits = defaultdict(list)    # (method, env) -> [bits per agent-step, our starts]
    order = []
    envs = []
    for path in paths:
        with open(path) as f:
            for row in csv.DictReader(f):
                m = row["method"]
                if m not in order:
                    order.append(m)
                if row["env"] not in envs:
                    envs.append(row["env"])
                steps[(m, row["env"], row["starts"])].append(float(row["avg_steps"]))
                b = row.get("bits_per_agent_step")
                if row["starts"] == "ours" and b not in (None, "", "-1"):
                    bits[(m, row["env"])].append(float(b))

    def cell(m, env, starts):
        v = steps.get((m, env, starts), [])
        if not v:
            return "(not run)"
        mean = sum(v) / len(v)
        if len(v) == 1:  # one seed has no spread: its value alone
            return f"{mean:.2f} [1 seed]"
        sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))
        text = f"{mean:.2f} +- {sd:.2f} (se {sd / math.sqrt(len(v)):.2f})"
        return text if len(v) >= 3 else text + f" [{len(v)} seed{'s' if len(v) > 1 else ''}]"

    def bits_cell(m, env):
        v = bits.get((m, env))
        if v:
            return f"{sum(v) / len(v):.0f}"
        if not steps.get((m, env, "ours")):
            return "-"  # not run on this env
        if env not in IMPLIED:
            return "not counted"  # the implied figures are the 5x5 presets'
        b = implied_bits(env, m)
        return "gated, <= 2048*" if b is None else f"{b}*"

    upper = [e.upper() for e in envs]
    print(f"| method | bits per agent-step, {' / '.join(upper)} | "
          + " | ".join(f"{u}, our starts | {u}, published" for u in upper) + " |")
    print("|---|---|" + "---|---|" * len(envs))
    for m in order:
        print(f"| {name_of(m)} | {' / '.join(bits_cell(m, e) for e in envs)} | "
              + " | ".join(f"{cell(m, e, 'ours')} | {cell(m, e, 'published')}" for e in envs) + " |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
