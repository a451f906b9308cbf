#!/usr/bin/python3
"""Side by side with PyTorch: the same HetGAT layer, forward + backward, and
the same weighted per-edge-type aggregation, on the same generated graphs,
timed in one run at the same thread count.

Runs `hetnet-bench layer --dump DIR` (which writes the graphs and times our
kernels), then times the PyTorch reference below on the dumped graphs and
prints the ratio. PyTorch gets its users' usual setup: torch.set_num_threads
equal to ours, OpenBLAS (libopenblas0-pthread) and jemalloc preloaded as its
allocator. Use bench/compare_torch.sh, which installs those first.

The reference is plain PyTorch, as its users would write it: per relation
W_r, a_src, a_dst; index_select for gathers, scatter_reduce(amax) + exp +
index_add_ for the edge softmax, index_add_ for the weighted sum.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

JEMALLOC = "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2"

if os.path.exists(JEMALLOC) and JEMALLOC not in os.environ.get("LD_PRELOAD", ""):
    os.environ["LD_PRELOAD"] = JEMALLOC
    os.execv(sys.executable, [sys.executable] + sys.argv)

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch_bench import time_runs, write_json  # noqa: E402


def load_case(path):
    with open(path + ".json") as f:
        meta = json.load(f)
    raw = np.fromfile(path + ".bin", dtype=np.int32)
    rels = []
    for r in meta["relations"]:
        e, off = r["edges"], r["offset"] // 4
        src = torch.from_numpy(raw[off:off + e].astype(np.int64))
        dst = torch.from_numpy(raw[off + e:off + 2 * e].astype(np.int64))
        rels.append((r["src"], r["dst"], src, dst))
    return meta, rels


class HetGATReference:
    def __init__(self, meta, rels, gen):
        self.K, self.Fh, d = meta["heads"], meta["head_dim"], meta["d_in"]
        self.counts = meta["node_counts"]
        self.rels = rels
        kf = self.K * self.Fh

        def p(*shape):
            return (torch.rand(*shape, generator=gen) * 2 - 1).requires_grad_(True)

        self.self_w = [(p(d, kf), p(kf)) for _ in self.counts]
        self.rel_w = [(p(d, kf), p(kf), p(1, self.K, self.Fh), p(1, self.K, self.Fh)) for _ in rels]
        self.params = [t for pair in self.self_w for t in pair] + [t for q in self.rel_w for t in q]
        self.h = [torch.rand(n, d, generator=gen) * 2 - 1 for n in self.counts]
        self.R = [torch.rand(n, kf, generator=gen) * 2 - 1 for n in self.counts]

    def forward(self):
        K, Fh = self.K, self.Fh
        outs = []
        for t, n in enumerate(self.counts):
            W, b = self.self_w[t]
            self_t = self.h[t] @ W + b
            z = self_t
            for (s, d_t, src, dst), (Wr, br, a_src, a_dst) in zip(self.rels, self.rel_w):
                if d_t != t:
                    continue
                wh = self.h[s] @ Wr + br
                el = (wh.view(-1, K, Fh) * a_src).sum(-1)
                er = (self_t.view(-1, K, Fh) * a_dst).sum(-1)
                e = F.leaky_relu(el.index_select(0, src) + er.index_select(0, dst), 0.2)
                idx = dst.unsqueeze(1).expand(-1, K)
                m = torch.zeros(n, K).scatter_reduce(0, idx, e, reduce="amax", include_self=False).detach()
                ex = (e - m.index_select(0, dst)).exp()
                den = torch.zeros(n, K).index_add_(0, dst, ex)
                alpha = ex / den.index_select(0, dst)
                msg = wh.index_select(0, src).view(-1, K, Fh) * alpha.unsqueeze(-1)
                z = z + torch.zeros(n, K * Fh).index_add_(0, dst, msg.view(-1, K * Fh))
            outs.append(torch.relu(z))
        return outs

    def step(self):
        for q in self.params:
            q.grad = None
        outs = self.forward()
        loss = sum((o * r).sum() for o, r in zip(outs, self.R))
        loss.backward()


def aggregate(rels, counts, X, w):
    """out[t] = sum over relations into t of index_add_(dst, X[src] * w): weighted copy-sum, K = 1."""
    outs = []
    for t, n in enumerate(counts):
        out = torch.zeros(n, X[0].shape[1])
        for (s, d_t, src, dst), wr in zip(rels, w):
            if d_t == t:
                out.index_add_(0, dst, X[s].index_select(0, src) * wr)
        outs.append(out)
    return outs


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", default=os.path.join(here, "..", "build", "hetnet-bench"), help="hetnet-bench binary")
    ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated (default 1,2)")
    ap.add_argument("--json", help="write the comparison to this file")
    args = ap.parse_args()
    threads = [int(x) for x in args.threads.split(",")]

    with tempfile.TemporaryDirectory() as tmp:
        ours_json = os.path.join(tmp, "ours.json")
        subprocess.run([args.bench, "layer", "--threads", args.threads, "--dump", tmp, "--json", ours_json],
                       check=True, stdout=subprocess.DEVNULL)
        with open(ours_json) as f:
            ours = {(r["case"], int(r["threads"])): r for r in json.load(f)["results"] if r["suite"] == "layer"}
        # the layer cases that dumped their graph (the whole-policy rows have none)
        cases = sorted({c for c, _ in ours if os.path.exists(os.path.join(tmp, c + ".json"))})
        loaded = {c: load_case(os.path.join(tmp, c)) for c in cases}

    rows = []
    for c in cases:
        meta, rels = loaded[c]
        for th in threads:
            torch.set_num_threads(th)
            gen = torch.Generator().manual_seed(11)
            layer = HetGATReference(meta, rels, gen)
            cold, med, runs = time_runs(layer.step)
            X = [torch.rand(n, 64, generator=gen) for n in meta["node_counts"]]
            w = [torch.rand(len(src), 1, generator=gen) for (_, _, src, _) in rels]
            with torch.no_grad():
                _, agg_med, _ = time_runs(lambda: aggregate(rels, meta["node_counts"], X, w))
            o = ours[(c, th)]
            rows.append({
                "case": c, "threads": th, "edges": int(o["edges"]),
                "ours_fwd_bwd_ms": o["fwd_bwd_ms"], "torch_fwd_bwd_ms": med * 1e3,
                "torch_fwd_bwd_cold_ms": cold * 1e3, "layer_speedup": med * 1e3 / o["fwd_bwd_ms"],
                "ours_agg_ms": o["agg_fwd_ms"], "torch_agg_ms": agg_med * 1e3,
                "agg_speedup": agg_med * 1e3 / o["agg_fwd_ms"],
            })

    head = f"{'case':<20} {'thr':>3} {'ours ms':>9} {'torch ms':>9} {'speedup':>8}   {'agg ours':>9} {'agg torch':>9} {'speedup':>8}"
    print("HetGAT layer forward+backward, and weighted aggregation (d=64), median of warm runs")
    print(f"torch {torch.__version__}, BLAS via libblas.so.3 alternative, LD_PRELOAD={os.environ.get('LD_PRELOAD', '')}")
    print(head)
    for r in rows:
        print(f"{r['case']:<20} {r['threads']:>3} {r['ours_fwd_bwd_ms']:>9.2f} {r['torch_fwd_bwd_ms']:>9.2f} "
              f"{r['layer_speedup']:>7.1f}x   {r['ours_agg_ms']:>9.3f} {r['torch_agg_ms']:>9.3f} {r['agg_speedup']:>7.1f}x")
    if args.json:
        write_json(args.json, {"torch": torch.__version__, "threads": threads, "results": rows})


if __name__ == "__main__":
    main()
