#!/usr/bin/python3
"""Side by side with PyTorch: the HetNet training step, per env-step.

The same policy as `hetnet train --env pcp` (vision 0, per-class critic; `--team pcp10`: the 10x10
team of 3 predators + 2 capture agents, against our `team5_10x10_hetnet_per_class_complete` case;
`--team team10`: pcp20's team of 6 + 4 on the 10x10 grid, against `team10_10x10_hetnet_per_class_complete`):
per class Linear(29, 64) -> ReLU -> LSTMCell(64, 64); two HetGAT layers over
the team graph (P, A and two state nodes per team; relations p2p, p2a, a2p,
p2s, a2s; 4 heads x 16 concatenated, then 4 heads averaged to 5 / 6 / 8
outputs); log-softmax per class; a per-class critic on relu(h_S). One update
= 40 steps of 32 teams (the LSTM state carried, detached every 5 steps), the
MAHAC loss (policy gradient with given advantages, value MSE, entropy),
backward, gradient-norm clipping, Adam. Written in plain PyTorch as its users
would write it (index_select / index_add_ message passing, torch.nn.LSTMCell,
torch.optim.Adam), at its best: jemalloc preloaded with memory retained
(MALLOC_CONF dirty_decay_ms:-1, muzzy_decay_ms:-1: no page faults from
returning temporaries to the kernel every step), OpenBLAS, the same thread count.

Ours: `hetnet-bench train --filter pcp_v0_hetnet_per_class_segments_fresh`,
run by this script in the same run: the whole update, which also steps
the worlds and samples actions (PyTorch's side does neither: its figure is
the policy's share alone, so the ratio favours PyTorch).
Usage: bench/compare_torch_train.sh [--team pcp|pcp10|team10] [--threads 1,2] [--rounds N] [--cpu C (with --threads 1)] [--json FILE]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

from torch_bench import (RETAIN, bench_arguments, describe_blas, ours_env, preload_jemalloc_retained,  # noqa: E402
                         require_fast_blas, time_runs, write_json)

preload_jemalloc_retained()

import warnings  # noqa: E402

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

warnings.filterwarnings("ignore", message="scatter_reduce")

B, T, H, K, FH = 32, 40, 64, 4, 16
OUT = {"P": 5, "A": 6, "S": 8}
# the team (--team): grid side, predators, capture agents, and our bench case of the same team
TEAMS = {"pcp": (5, 2, 1, "pcp_v0_hetnet_per_class_segments_fresh"),
         "pcp10": (10, 3, 2, "team5_10x10_hetnet_per_class_complete"),
         "team10": (10, 6, 4, "team10_10x10_hetnet_per_class_complete")}
DIM, N_P, N_A, OURS_CASE = TEAMS["pcp"]
OBS = DIM * DIM + 4  # vision 0: one cell, its position one-hot and 4 class counts


def set_team(name):
    global DIM, N_P, N_A, OURS_CASE, OBS
    DIM, N_P, N_A, OURS_CASE = TEAMS[name]
    OBS = DIM * DIM + 4


def team_relations():
    """(name, src type, dst type, src ids, dst ids) for B teams, every ordered pair of distinct agents
    by class (relations without an edge left out); S has 2 nodes per team (fed by P, by A)."""
    count = {"P": N_P, "A": N_A}
    rel = {}
    for b in range(B):
        for s_t in ("P", "A"):
            for d_t in ("P", "A"):
                for i in range(count[s_t]):
                    for j in range(count[d_t]):
                        if s_t == d_t and i == j:
                            continue
                        e = rel.setdefault((s_t.lower() + "2" + d_t.lower(), s_t, d_t), ([], []))
                        e[0].append(count[s_t] * b + i), e[1].append(count[d_t] * b + j)
            for i in range(count[s_t]):
                e = rel.setdefault((s_t.lower() + "2s", s_t, "S"), ([], []))
                e[0].append(count[s_t] * b + i), e[1].append(2 * b + (0 if s_t == "P" else 1))
    return [(k, s_t, d_t, torch.tensor(s), torch.tensor(d)) for (k, s_t, d_t), (s, d) in rel.items()]


class HetGAT(torch.nn.Module):
    def __init__(self, in_dim, out_dim, rels, counts, last):
        super().__init__()
        self.rels, self.counts, self.last = rels, counts, last
        self.out_dim = out_dim
        self.self_w = torch.nn.ModuleDict({t: torch.nn.Linear(in_dim[t], K * out_dim[t]) for t in counts})
        self.rel_w = torch.nn.ModuleDict({r[0]: torch.nn.Linear(in_dim[r[1]], K * out_dim[r[2]]) for r in rels})
        self.a_src = torch.nn.ParameterDict({r[0]: torch.nn.Parameter(torch.randn(1, K, out_dim[r[2]]) * 0.1) for r in rels})
        self.a_dst = torch.nn.ParameterDict({r[0]: torch.nn.Parameter(torch.randn(1, K, out_dim[r[2]]) * 0.1) for r in rels})

    def forward(self, h):
        out = {}
        for t, n in self.counts.items():
            fo = self.out_dim[t]
            self_t = self.self_w[t](h[t])
            z = self_t
            for name, s, d_t, src, dst in self.rels:
                if d_t != t:
                    continue
                wh = self.rel_w[name](h[s])
                el = (wh.view(-1, K, fo) * self.a_src[name]).sum(-1)
                er = (self_t.view(-1, K, fo) * self.a_dst[name]).sum(-1)
                e = F.leaky_relu(el.index_select(0, src) + er.index_select(0, dst), 0.2)
                idx = dst.unsqueeze(1).expand(-1, K)
                m = torch.zeros(n, K).scatter_reduce(0, idx, e, reduce="amax", include_self=False).detach()
                ex = (e - m.index_select(0, dst)).exp()
                den = torch.zeros(n, K).index_add_(0, dst, ex)
                alpha = ex / den.index_select(0, dst)
                msg = wh.index_select(0, src).view(-1, K, fo) * alpha.unsqueeze(-1)
                z = z + torch.zeros(n, K * fo).index_add_(0, dst, msg.reshape(-1, K * fo))
            out[t] = z.view(-1, K, fo).mean(1) if self.last else torch.relu(z)
        return out


class HetNetPolicy(torch.nn.Module):
    def __init__(self):
        super().__init__()
        rels = team_relations()
        counts = {"P": B * N_P, "A": B * N_A, "S": 2 * B}
        self.enc = torch.nn.ModuleDict({c: torch.nn.Linear(OBS, H) for c in ("P", "A")})
        self.lstm = torch.nn.ModuleDict({c: torch.nn.LSTMCell(H, H) for c in ("P", "A")})
        self.gat1 = HetGAT({"P": H, "A": H, "S": 4}, {"P": FH, "A": FH, "S": FH}, rels, counts, last=False)
        self.gat2 = HetGAT({"P": K * FH, "A": K * FH, "S": K * FH}, OUT, rels, counts, last=True)
        self.critic = torch.nn.ModuleDict({c: torch.nn.Linear(OUT["S"], 1) for c in ("P", "A")})
        self.state_in = torch.tensor([[float(N_P), float(N_A), float(DIM), 0.0]]).repeat(2 * B, 1)

    def step(self, obs, mem):
        h = {}
        new = {}
        for c in ("P", "A"):
            x = torch.relu(self.enc[c](obs[c]))
            hc, cc = self.lstm[c](x, mem[c])
            new[c] = (hc, cc)
            h[c] = hc
        h["S"] = self.state_in
        out = self.gat2(self.gat1(h))
        logp = {c: F.log_softmax(out[c], dim=1) for c in ("P", "A")}
        hs = torch.relu(out["S"])
        values = {"P": self.critic["P"](hs[0::2]), "A": self.critic["A"](hs[1::2])}
        return logp, values, new


def make_update(policy, opt, gen):
    # fixed inputs: one-hot cell positions (vision 0), actions, advantages and returns
    def onehot(rows, blind):
        o = torch.zeros(rows, OBS)
        o[torch.arange(rows), torch.randint(0, DIM * DIM, (rows,), generator=gen)] = 1.0
        if blind:
            o[:, DIM * DIM:] = -1.0
        return o
    obs = [{"P": onehot(B * N_P, False), "A": onehot(B * N_A, True)} for _ in range(T)]
    acts = [{"P": torch.randint(0, 5, (B * N_P, 1), generator=gen), "A": torch.randint(0, 6, (B * N_A, 1), generator=gen)}
            for _ in range(T)]
    adv = [{c: torch.randn(B * (N_P if c == "P" else N_A), 1, generator=gen) for c in ("P", "A")} for _ in range(T)]
    ret = [{c: torch.randn(B, 1, generator=gen) for c in ("P", "A")} for _ in range(T)]

    def update():
        opt.zero_grad(set_to_none=True)
        mem = {c: (torch.zeros(B * n, H), torch.zeros(B * n, H)) for c, n in (("P", N_P), ("A", N_A))}
        loss = 0.0
        for t in range(T):
            if t > 0 and t % 5 == 0:
                mem = {c: (hc.detach(), cc.detach()) for c, (hc, cc) in mem.items()}
            logp, values, mem = policy.step(obs[t], mem)
            for c in ("P", "A"):
                lp = logp[c]
                loss = loss - (lp.gather(1, acts[t][c]) * adv[t][c]).mean() - 0.01 * -(lp.exp() * lp).sum(1).mean()
                loss = loss + 0.5 * ((values[c] - ret[t][c]) ** 2).mean()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.75)
        opt.step()
    return update


def time_torch(th):
    """(median s per update, warm runs) of the PyTorch update at th threads, in this process."""
    torch.set_num_threads(th)
    torch.manual_seed(3)
    gen = torch.Generator().manual_seed(5)
    policy = HetNetPolicy()
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    _, med, runs = time_runs(make_update(policy, opt, gen), min_runs=8, min_seconds=1.5)
    return med, runs


def main():
    ap = bench_arguments(__doc__, os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--torch-worker", metavar="OUT", help=argparse.SUPPRESS)
    ap.add_argument("--rounds", type=int, default=1,
                    help="alternate ours and PyTorch this many times; report each round's ratio and their median")
    ap.add_argument("--cpu", type=int, default=None,
                    help="run both sides on this one CPU (with --threads 1): on a virtual machine whose cores run at "
                         "different speeds, both figures of a ratio then come from the same core")
    ap.add_argument("--team", default="pcp", choices=sorted(TEAMS),
                    help="pcp: 5x5, 2 predators + 1 capture agent (default); pcp10: 10x10, 3 + 2; "
                         "team10: 10x10, 6 + 4 (pcp20's team of 10 agents)")
    args = ap.parse_args()
    set_team(args.team)
    threads = [int(x) for x in args.threads.split(",")]
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}: need at least 1")
    if args.cpu is not None and not args.torch_worker:
        allowed = sorted(os.sched_getaffinity(0))
        if threads != [1]:
            ap.error(f"--cpu {args.cpu} needs --threads 1 (got --threads {args.threads}): two threads on one core measure nothing")
        if args.cpu not in allowed:
            ap.error(f"--cpu {args.cpu}: not a CPU this process may run on (allowed: {', '.join(map(str, allowed))})")
        os.sched_setaffinity(0, {args.cpu})  # inherited by ours and by the PyTorch workers
    if args.torch_worker:  # one thread count, in a process whose BLAS pool has that size
        med, runs = time_torch(threads[0])
        write_json(args.torch_worker, {"med": med, "runs": runs})
        return
    blas = require_fast_blas("compare_torch_train")
    case = OURS_CASE
    # each round times ours, then PyTorch at every thread count: a ratio per round from
    # measurements a few seconds apart (this VM's speed drifts by 10-25% over minutes)
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            ours_json = os.path.join(tmp, "ours.json")
            subprocess.run([args.bench, "train", "--threads", args.threads, "--filter", case, "--json", ours_json],
                           check=True, stdout=subprocess.DEVNULL, env=ours_env())
            with open(ours_json) as f:
                ours = {int(r["threads"]): r for r in json.load(f)["results"] if r["suite"] == "train" and r["case"] == case}
            rows = []
            # one worker per thread count: OpenBLAS sizes its pool at start-up (torch.set_num_threads
            # does not resize it), and a pool larger than the count competes with itself on a busy machine
            for th in threads:
                out = os.path.join(tmp, f"torch-{th}.json")
                env = dict(os.environ, OPENBLAS_NUM_THREADS=str(th), OMP_NUM_THREADS=str(th))
                subprocess.run([sys.executable, os.path.abspath(__file__), "--threads", str(th), "--team", args.team, "--torch-worker", out],
                               check=True, env=env)
                with open(out) as f:
                    w = json.load(f)
                med, runs = w["med"], w["runs"]
                torch_sps = B * T / med
                ours_sps = ours[th]["env_steps_per_s"]
                rows.append({"round": k + 1, "threads": th, "cpu": args.cpu, "torch_ms_per_update": med * 1e3, "torch_env_steps_per_s": torch_sps,
                             "ours_ms_per_same_steps": B * T / ours_sps * 1e3,  # ours, for as many env-steps
                             "ours_env_steps_per_s": ours_sps, "speedup": ours_sps / torch_sps, "torch_runs": runs})
            rounds.append(rows)
            if args.rounds > 1:
                print(f"round {k + 1}/{args.rounds}: " + ", ".join(f"{r['threads']} thread(s) {r['speedup']:.1f}x" for r in rows),
                      file=sys.stderr)
    print(f"HetNet training step ({args.team}: {DIM}x{DIM}, {N_P} predators + {N_A} capture agents, vision 0, per-class critic; "
          f"{B} teams x {T} steps per update), median update")
    print(f"torch {torch.__version__}, LD_PRELOAD={os.environ.get('LD_PRELOAD', '')}, MALLOC_CONF={os.environ.get('MALLOC_CONF', '')}"
          " (ours: without the preload)" + (f"; both on CPU {args.cpu}" if args.cpu is not None else ""))
    print(f"PyTorch's BLAS: {describe_blas(blas)}")
    print(f"{'round':>5} {'threads':>7} {'torch ms':>9} {'torch steps/s':>14} {'ours steps/s':>13} {'speedup':>8}")
    for rows in rounds:
        for r in rows:
            print(f"{r['round']:>5} {r['threads']:>7} {r['torch_ms_per_update']:>9.1f} {r['torch_env_steps_per_s']:>14.0f} "
                  f"{r['ours_env_steps_per_s']:>13.0f} {r['speedup']:>7.1f}x")
    summary = []
    for i, th in enumerate(threads):
        ratios = [rows[i]["speedup"] for rows in rounds]
        summary.append({"threads": th, "median_speedup": statistics.median(ratios), "min_speedup": min(ratios),
                        "max_speedup": max(ratios)})
        if len(rounds) > 1:
            print(f"{th} thread(s): median {statistics.median(ratios):.1f}x over {len(rounds)} rounds "
                  f"({min(ratios):.1f}-{max(ratios):.1f}x)")
    if args.json:
        write_json(args.json, {"torch": torch.__version__, "blas": blas, "malloc_conf": RETAIN, "ours_env": "no LD_PRELOAD", "cpu": args.cpu,
                               "results": [r for rows in rounds for r in rows],
                               "rounds": len(rounds), "summary": summary})


if __name__ == "__main__":
    main()
