#!/usr/bin/python3
"""Side by side with PyTorch: full-graph R-GCN training on a Debian-archive-sized graph.

`hetnet-bench fullgraph --dump DIR` generates the graph (64 k packages, 2,250
maintainers, 600 tags, 10 relations, 959 k edges; bench/bench_fullgraph.cpp),
writes it with the package features and labels, and times our step. This
script trains the same model on the same graph in plain PyTorch:

  R-GCN  package 8 | maintainer 16 | tag 16 (learned embeddings) -> 64 (relu)
         -> 50 classes on packages; per relation a full W_r, the mean over
         each destination's in-edges, a self term h_j W_0 + b per type
  step   forward over the whole graph, cross-entropy on the 60% training
         packages, backward, torch.optim.Adam (lr 0.01)

in each of the formulations a PyTorch user would write, every one timed:
  index_add   x.index_select(0, src), zeros.index_add_(0, dst, .), / degree
  sparse_csr  per relation the mean as a sparse (D, N) matrix of 1/degree
              built once, torch.sparse.mm on it
  sparse_coo  the same matrix in COO form
each with our layer's plan (layers/rgcn.cpp): per relation, the mean first
and then W_r, or W_r first on the rows of the sources the relation uses and
then the mean, whichever costs less by the same measure
at PyTorch's best: jemalloc preloaded with memory retained (MALLOC_CONF
dirty_decay_ms:-1,muzzy_decay_ms:-1), OpenBLAS with its pool sized to the
thread count (OPENBLAS_NUM_THREADS). The headline ratio is against the fastest
formulation at each thread count.
Usage: bench/compare_torch.sh --fullgraph [--threads 1,2] [--json FILE]
"""
import json
import os
import sys

from torch_bench import (describe_blas, parse_threads, preload_jemalloc_retained,  # noqa: E402
                         side_by_side, side_by_side_arguments, time_runs, write_comparison,
                         write_json)

preload_jemalloc_retained()

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

FORMULATIONS = ("index_add", "sparse_csr", "sparse_coo")


def load(dir_):
    with open(os.path.join(dir_, "fullgraph.json")) as f:
        meta = json.load(f)
    raw = np.fromfile(os.path.join(dir_, "fullgraph.bin"), dtype=np.uint8)
    rels = []
    for r in meta["relations"]:
        e, off = r["edges"], r["offset"]
        ids = raw[off:off + 8 * e].view(np.int32).astype(np.int64)
        rels.append((r["src"], r["dst"], torch.from_numpy(ids[:e].copy()), torch.from_numpy(ids[e:].copy())))
    P = meta["num_nodes"][0]
    at = meta["features_offset"]
    x = torch.from_numpy(raw[at:at + 4 * P * meta["package_in"]].view(np.float32).reshape(P, meta["package_in"]).copy())
    lo, to = meta["labels_offset"], meta["train_offset"]
    y = torch.from_numpy(raw[lo:lo + 4 * P].view(np.int32).astype(np.int64))
    train = torch.from_numpy(raw[to:to + 4 * meta["train"]].view(np.int32).astype(np.int64))
    return meta, rels, x, y, train


def edge_cost(rows, width):
    """One gathered element against one multiply-add, as ours weighs them (layers/rgcn.cpp)."""
    return 6.0 if rows * width * 4 <= 1 << 20 else 20.0


class Mean:
    """Each relation's mean over in-edges, as the formulation computes it: over the source
    type's rows (full) or over the rows of the sources the relation uses (used)."""

    def __init__(self, kind, rels, counts):
        self.kind, self.rels, self.counts = kind, rels, counts
        self.deg, self.used, self.local, self.mats = [], [], [], {}
        for r, (s, t, src, dst) in enumerate(rels):
            deg = torch.zeros(counts[t]).index_add_(0, dst, torch.ones(len(dst))).clamp_(min=1)
            self.deg.append(deg.unsqueeze(1))
            used, local = torch.unique(src, return_inverse=True)
            self.used.append(used)
            self.local.append(local)
            if kind != "index_add":
                for rows, ids, n in (("full", src, counts[s]), ("used", local, len(used))):
                    a = torch.sparse_coo_tensor(torch.stack([dst, ids]), 1.0 / deg[dst], (counts[t], n)).coalesce()
                    self.mats[(r, rows)] = a.to_sparse_csr() if kind == "sparse_csr" else a

    def __call__(self, r, h, rows="full"):
        s, t, src, dst = self.rels[r]
        if self.kind == "index_add":
            ids = src if rows == "full" else self.local[r]
            agg = torch.zeros(self.counts[t], h.shape[1]).index_add_(0, dst, h.index_select(0, ids))
            return agg / self.deg[r]
        return torch.sparse.mm(self.mats[(r, rows)], h)


class RGCN(torch.nn.Module):
    """The layer as ours plans it: per relation, the mean first and then W_r (the means and the
    self term through one product), or W_r first on the rows of the sources the relation uses
    (when under 3/4 of the type's) and then the mean, whichever costs less by the same measure."""

    def __init__(self, n_types, rels, mean, d_in, d_out, only, act):
        super().__init__()
        self.rels, self.only, self.act = rels, only, act
        self.W = torch.nn.ParameterList([torch.nn.Parameter(torch.empty(d_in[s], d_out)) for s, _, _, _ in rels])
        for w in self.W:
            torch.nn.init.xavier_uniform_(w)
        self.self_w = torch.nn.ModuleList([torch.nn.Linear(d_in[t], d_out) for t in range(n_types)])
        self.plan = []  # per relation: "mean_first", "full" or "used"
        for r, (s, t, src, dst) in enumerate(rels):
            e, ns, nd, di = len(src), mean.counts[s], mean.counts[t], d_in[s]
            gather = 4 * len(mean.used[r]) < 3 * ns
            u = len(mean.used[r]) if gather else ns
            mean_first = edge_cost(ns, di) * e * di + nd * di * d_out
            product_first = (edge_cost(ns, di) * u * di if gather else 0) + u * di * d_out + edge_cost(u, d_out) * e * d_out
            if mean_first <= product_first:
                self.plan.append("mean_first")
            else:
                self.plan.append("used" if gather else "full")

    def forward(self, mean, h):
        out = {t: self.self_w[t](h[t]) for t in self.only}
        for r, (s, t, src, dst) in enumerate(self.rels):
            if t not in out:
                continue
            if self.plan[r] == "mean_first":
                out[t] = out[t] + mean(r, h[s]) @ self.W[r]
            elif self.plan[r] == "used":
                out[t] = out[t] + mean(r, h[s].index_select(0, mean.used[r]) @ self.W[r], "used")
            else:
                out[t] = out[t] + mean(r, h[s] @ self.W[r])
        return {t: self.act(o) for t, o in out.items()}


def torch_rows(meta, rels, x, y, train, threads, min_runs):
    rows = []
    counts = meta["num_nodes"]
    for th in threads:
        torch.set_num_threads(th)
        for kind in FORMULATIONS:
            torch.manual_seed(5)
            mean = Mean(kind, rels, counts)
            emb_m = torch.nn.Parameter(torch.empty(counts[1], meta["embed"]))
            emb_t = torch.nn.Parameter(torch.empty(counts[2], meta["embed"]))
            torch.nn.init.xavier_uniform_(emb_m)
            torch.nn.init.xavier_uniform_(emb_t)
            d_in = [meta["package_in"], meta["embed"], meta["embed"]]
            l1 = RGCN(3, rels, mean, d_in, meta["hidden"], [0, 1, 2], torch.relu)
            l2 = RGCN(3, rels, mean, [meta["hidden"]] * 3, meta["classes"], [0], lambda v: v)
            params = [emb_m, emb_t] + list(l1.parameters()) + list(l2.parameters())
            opt = torch.optim.Adam(params, lr=0.01)
            ytr = y[train]
            losses = []

            def step():
                opt.zero_grad(set_to_none=True)
                h = l2(mean, l1(mean, {0: x, 1: emb_m, 2: emb_t}))
                loss = F.cross_entropy(h[0][train], ytr)
                loss.backward()
                opt.step()
                losses.append(float(loss))
            try:
                for _ in range(10):
                    step()
            except RuntimeError as e:  # a formulation this PyTorch cannot differentiate
                print(f"  pytorch {kind:<10} {th} threads: not run ({str(e).splitlines()[0]})", file=sys.stderr)
                continue
            if not losses[-1] < losses[0]:
                sys.exit(f"compare_torch_fullgraph.py: {kind}: ten steps did not lower the loss ({losses[0]} -> {losses[-1]})")
            cold, med, runs = time_runs(step, min_runs=min_runs)
            rows.append({"formulation": kind, "threads": th, "ms_per_step": med * 1e3, "cold_ms": cold * 1e3,
                         "runs": runs, "loss_first": losses[0], "loss_tenth": losses[9]})
            print(f"  pytorch {kind:<10} {th} threads: {med * 1e3:8.1f} ms per step", file=sys.stderr, flush=True)
    return rows


def main():
    args = side_by_side_arguments(__doc__, os.path.dirname(os.path.abspath(__file__)), 5).parse_args()
    if args.worker:  # one thread count, in a process whose OpenBLAS pool has that many threads
        meta, rels, x, y, train = load(args.worker)
        write_json(args.out, torch_rows(meta, rels, x, y, train, [int(args.threads)], args.min_runs))
        return
    blas, ours, theirs, meta = side_by_side("compare_torch_fullgraph", "fullgraph", args, lambda d: load(d)[0])
    threads = parse_threads("compare_torch_fullgraph", args.threads)

    def our_ms(th):
        for r in ours:
            if r["case"] == "fullgraph_rgcn" and r["threads"] == str(th):
                return r["ms_per_step"]
        return None
    edges = sum(r["edges"] for r in meta["relations"])
    print(f"\nPyTorch {torch.__version__} (jemalloc, memory retained) vs ours, full-graph R-GCN step on "
          f"{sum(meta['num_nodes'])} nodes, {edges} edges:")
    print(f"PyTorch's BLAS: {describe_blas(blas)}")
    # PyTorch may run slower on more threads (here it did): the last column holds ours against its
    # fastest figure at this thread count or fewer
    print("| threads | PyTorch ms (" + ", ".join(FORMULATIONS) + ") | PyTorch best | ours ms | speed-up vs best "
          "| speed-up vs PyTorch's fastest at <= this many threads |")
    print("|---|---|---|---|---|---|")
    table = []
    for th in threads:
        rows = [r for r in theirs if r["threads"] == th]
        if not rows:
            continue
        best = min(rows, key=lambda r: r["ms_per_step"])
        mine = our_ms(th)
        ratio = best["ms_per_step"] / mine if mine else float("nan")
        cells = ", ".join(next((f"{r['ms_per_step']:.1f}" for r in rows if r["formulation"] == k), "-") for k in FORMULATIONS)
        fewer = min((r for r in theirs if r["threads"] <= th), key=lambda r: r["ms_per_step"])
        ratio_fewer = fewer["ms_per_step"] / mine if mine else float("nan")
        print(f"| {th} | {cells} | {best['formulation']} {best['ms_per_step']:.1f} | {mine:.1f} | {ratio:.2f}x "
              f"| {ratio_fewer:.2f}x ({fewer['formulation']}, {fewer['threads']} thread(s)) |")
        table.append({"threads": th, "torch": rows, "torch_best": best["formulation"], "torch_best_ms": best["ms_per_step"],
                      "ours_ms": mine, "speedup": ratio, "torch_fastest_at_most_these_threads_ms": fewer["ms_per_step"],
                      "speedup_vs_fastest_at_most_these_threads": ratio_fewer})
    write_comparison(args.json, blas, table, ours)


if __name__ == "__main__":
    main()
