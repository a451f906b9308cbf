#!/usr/bin/python3
"""Side by side with PyTorch: a sampled mini-batch training step on blocks.

`hetnet-bench minibatch --dump DIR` samples one batch of blocks (1024 seeds,
fanouts 10 then 5, on the 10 M-edge two-type graph), writes it with its input
features and labels, and times our step three ways (see bench_minibatch.cpp):
on a fresh sample every step (sampling included), on the sampled subgraph,
and on the dumped batch again and again ("fixed"). This script then trains the
same two models on the same dumped batch in plain PyTorch, as its users would
write them (index_select gathers, index_add_ scatters, torch.optim.Adam), at
its best: jemalloc preloaded with memory retained (MALLOC_CONF
dirty_decay_ms:-1,muzzy_decay_ms:-1), OpenBLAS with its pool sized to the
same thread count (OPENBLAS_NUM_THREADS: torch.set_num_threads does not size
it, and an oversized pool on a busy machine made PyTorch 20-40x slower here).

  R-GCN   32 -> 32 (relu) -> 8, two bases: W_r = sum_b a_rb V_b, mean over
          each relation's in-edges, a self term h_j W_0 + b
  HetGAT  32 -> 4 heads x 8 (concat, elu) -> 1 head x 8: per relation W_r,
          a_src, a_dst, softmax over each destination's in-edges; a self term
  HGT     32 -> 32 (4 heads, gated skip) -> 8 (layers/hgt.h's equations)
  GATv2   GATv2Conv per relation, summed: 32 -> 4 heads x 8 (elu) -> 1 head x 8

One step: forward on the two blocks, cross-entropy on the seeds, backward,
Adam. PyTorch's step has no sampling; the headline compares it with our
"fixed" step (the same work); our step with sampling is shown beside it, serial
(sample, then train) and with graph::NodeLoader sampling the next batch on its
own thread while this one trains.
Usage: bench/compare_torch.sh --minibatch [--threads 1,2] [--json FILE]
"""
import json
import os
import sys

from torch_bench import (describe_blas, preload_jemalloc_retained, side_by_side,  # noqa: E402
                         side_by_side_arguments, time_runs, write_comparison,
                         write_json)

preload_jemalloc_retained()

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

MODELS = ("rgcn", "hetgat", "hgt", "gatv2")


def load(dir_):
    with open(os.path.join(dir_, "minibatch.json")) as f:
        meta = json.load(f)
    raw = np.fromfile(os.path.join(dir_, "minibatch.bin"), dtype=np.uint8)
    blocks = []
    for b in meta["blocks"]:
        rels = []
        for r in b["relations"]:
            e, off = r["edges"], r["offset"]
            ids = raw[off:off + 8 * e].view(np.int32).astype(np.int64)
            rels.append((r["src"], r["dst"], torch.from_numpy(ids[:e].copy()), torch.from_numpy(ids[e:].copy())))
        blocks.append({"num_src": b["num_src"], "num_dst": b["num_dst"], "rels": rels})
    at, x = meta["features_offset"], []
    for n in blocks[0]["num_src"]:
        x.append(torch.from_numpy(raw[at:at + 4 * n * meta["in"]].view(np.float32).reshape(n, meta["in"]).copy()))
        at += 4 * n * meta["in"]
    lo = meta["labels_offset"]
    y = torch.from_numpy(raw[lo:lo + 4 * meta["seeds"]].view(np.int32).astype(np.int64))
    return meta, blocks, x, y


class RGCN(torch.nn.Module):
    def __init__(self, n_types, n_rels, d_in, d_out, bases, act):
        super().__init__()
        self.coef = torch.nn.Parameter(torch.randn(n_rels, bases) / bases)
        self.V = torch.nn.Parameter(torch.randn(bases, d_in, d_out) / d_in ** 0.5)
        self.self_w = torch.nn.ModuleList([torch.nn.Linear(d_in, d_out) for _ in range(n_types)])
        self.act = act

    def forward(self, block, h):
        W = torch.einsum("rb,bio->rio", self.coef, self.V)
        out = [self.self_w[t](h[t][:d]) for t, d in enumerate(block["num_dst"])]
        for r, (s, t, src, dst) in enumerate(block["rels"]):
            d = block["num_dst"][t]
            deg = torch.zeros(d).index_add_(0, dst, torch.ones(len(dst))).clamp_(min=1)
            # the cheaper order, as ours: multiply before or after the mean
            e, ns, di, do = len(src), h[s].shape[0], W[r].shape[0], W[r].shape[1]
            if e * di + d * di * do < ns * di * do + e * do:
                agg = torch.zeros(d, di).index_add_(0, dst, h[s].index_select(0, src))
                out[t] = out[t] + (agg / deg.unsqueeze(1)) @ W[r]
            else:
                msg = (h[s] @ W[r]).index_select(0, src)
                out[t] = out[t] + torch.zeros(d, msg.shape[1]).index_add_(0, dst, msg) / deg.unsqueeze(1)
        return [self.act(o) for o in out]


class HetGAT(torch.nn.Module):
    def __init__(self, n_types, rel_types, d_in, heads, head_dim, act):
        super().__init__()
        kf = heads * head_dim
        self.K, self.F, self.act = heads, head_dim, act
        self.self_w = torch.nn.ModuleList([torch.nn.Linear(d_in, kf) for _ in range(n_types)])
        self.rel_w = torch.nn.ModuleList([torch.nn.Linear(d_in, kf) for _ in rel_types])
        self.a_src = torch.nn.Parameter(torch.randn(len(rel_types), heads, head_dim) * 0.3)
        self.a_dst = torch.nn.Parameter(torch.randn(len(rel_types), heads, head_dim) * 0.3)

    def forward(self, block, h):
        K, Fh = self.K, self.F
        selfs = [self.self_w[t](h[t][:d]) for t, d in enumerate(block["num_dst"])]
        out = list(selfs)
        for r, (s, t, src, dst) in enumerate(block["rels"]):
            d = block["num_dst"][t]
            wh = self.rel_w[r](h[s])
            el = (wh.view(-1, K, Fh) * self.a_src[r]).sum(-1)
            er = (selfs[t].view(-1, K, Fh) * self.a_dst[r]).sum(-1)
            e = F.leaky_relu(el.index_select(0, src) + er.index_select(0, dst), 0.2)
            m = torch.zeros(d, K).scatter_reduce(0, dst.unsqueeze(1).expand(-1, K), e, reduce="amax",
                                                 include_self=False).detach()
            ex = (e - m.index_select(0, dst)).exp()
            alpha = ex / torch.zeros(d, K).index_add_(0, dst, ex).index_select(0, dst)
            msg = (wh.index_select(0, src).view(-1, K, Fh) * alpha.unsqueeze(-1)).view(-1, K * Fh)
            out[t] = out[t] + torch.zeros(d, K * Fh).index_add_(0, dst, msg)
        return [self.act(o) for o in out]


def softmax_by(dst, e, d):
    """Softmax of the edge scores e (E, K) over the edges into each of d destinations."""
    k = e.shape[1]
    m = torch.zeros(d, k).scatter_reduce(0, dst.unsqueeze(1).expand(-1, k), e, reduce="amax", include_self=False).detach()
    ex = (e - m.index_select(0, dst)).exp()
    return ex / torch.zeros(d, k).index_add_(0, dst, ex).index_select(0, dst)


class HGT(torch.nn.Module):
    """layers/hgt.h's equations: per-type K, Q, V and A, per relation block-diagonal attention and
    message matrices per head and a prior, one softmax over every relation's edges into a type,
    gelu, and the gated skip when the widths agree."""

    def __init__(self, n_types, rel_types, d_in, d, heads, skip):
        super().__init__()
        self.K, self.dk, self.skip = heads, d // heads, skip
        self.k = torch.nn.ModuleList([torch.nn.Linear(d_in, d) for _ in range(n_types)])
        self.q = torch.nn.ModuleList([torch.nn.Linear(d_in, d) for _ in range(n_types)])
        self.v = torch.nn.ModuleList([torch.nn.Linear(d_in, d) for _ in range(n_types)])
        self.a = torch.nn.ModuleList([torch.nn.Linear(d, d) for _ in range(n_types)])
        self.att = torch.nn.Parameter(torch.randn(len(rel_types), heads, self.dk, self.dk) / self.dk ** 0.5)
        self.msg = torch.nn.Parameter(torch.randn(len(rel_types), heads, self.dk, self.dk) / self.dk ** 0.5)
        self.pri = torch.nn.Parameter(torch.ones(len(rel_types), heads))
        self.gate = torch.nn.Parameter(torch.ones(n_types))

    def forward(self, block, h):
        K, dk = self.K, self.dk
        keys = [self.k[t](x).view(-1, K, dk) for t, x in enumerate(h)]
        vals = [self.v[t](x).view(-1, K, dk) for t, x in enumerate(h)]
        out = []
        for t, d in enumerate(block["num_dst"]):
            x_dst = h[t][:d]
            q = self.q[t](x_dst).view(-1, K, dk)
            scores, msgs, dsts = [], [], []
            for r, (s, tt, src, dst) in enumerate(block["rels"]):
                if tt != t:
                    continue
                kr = torch.einsum("nki,kij->nkj", keys[s], self.att[r])  # each head's K_i W_att^{r,i}
                scores.append((kr.index_select(0, src) * q.index_select(0, dst)).sum(-1) * self.pri[r] / dk ** 0.5)
                msgs.append(torch.einsum("nki,kij->nkj", vals[s], self.msg[r]).index_select(0, src))
                dsts.append(dst)
            dst_all = torch.cat(dsts)
            alpha = softmax_by(dst_all, torch.cat(scores), d)  # across the relations
            z = torch.zeros(d, K, dk).index_add_(0, dst_all, torch.cat(msgs) * alpha.unsqueeze(-1)).view(d, K * dk)
            o = self.a[t](F.gelu(z))
            if self.skip:
                beta = torch.sigmoid(self.gate[t])
                o = o * beta + x_dst * (1 - beta)
            out.append(o)
        return out


class GATv2(torch.nn.Module):
    """GATv2Conv per relation (layers/hetero_conv.h), summed into each type."""

    def __init__(self, rel_types, d_in, heads, head_dim):
        super().__init__()
        kf = heads * head_dim
        self.K, self.F = heads, head_dim
        self.src = torch.nn.ModuleList([torch.nn.Linear(d_in, kf, bias=False) for _ in rel_types])
        self.dst = torch.nn.ModuleList([torch.nn.Linear(d_in, kf, bias=False) for _ in rel_types])
        self.a = torch.nn.Parameter(torch.randn(len(rel_types), heads, head_dim) * 0.3)
        self.b = torch.nn.Parameter(torch.zeros(len(rel_types), kf))

    def forward(self, block, h):
        K, Fh = self.K, self.F
        out = [None] * len(block["num_dst"])
        for r, (s, t, src, dst) in enumerate(block["rels"]):
            d = block["num_dst"][t]
            ws, wd = self.src[r](h[s]), self.dst[r](h[t][:d])
            z = F.leaky_relu(ws.index_select(0, src) + wd.index_select(0, dst), 0.2).view(-1, K, Fh)
            alpha = softmax_by(dst, (z * self.a[r]).sum(-1), d)
            msg = (ws.index_select(0, src).view(-1, K, Fh) * alpha.unsqueeze(-1)).view(-1, K * Fh)
            o = torch.zeros(d, K * Fh).index_add_(0, dst, msg) + self.b[r]
            out[t] = o if out[t] is None else out[t] + o
        return out


def torch_rows(meta, blocks, x, y, threads, min_runs):
    import warnings
    warnings.filterwarnings("ignore", message="scatter_reduce")
    rows = []
    n_types, rel_types = len(blocks[0]["num_src"]), [(s, t) for s, t, _, _ in blocks[0]["rels"]]
    for th in threads:
        torch.set_num_threads(th)
        for name in MODELS:
            torch.manual_seed(5)
            act = lambda v: v
            if name == "rgcn":
                layers = [RGCN(n_types, len(rel_types), meta["in"], 32, 2, torch.relu),
                          RGCN(n_types, len(rel_types), 32, meta["classes"], 2, lambda v: v)]
            elif name == "hetgat":
                layers = [HetGAT(n_types, rel_types, meta["in"], 4, 8, F.elu),
                          HetGAT(n_types, rel_types, 32, 1, meta["classes"], lambda v: v)]
            elif name == "hgt":
                layers = [HGT(n_types, rel_types, meta["in"], 32, 4, True),
                          HGT(n_types, rel_types, 32, meta["classes"], 4, False)]
            else:
                layers = [GATv2(rel_types, meta["in"], 4, 8), GATv2(rel_types, 32, 1, meta["classes"])]
                act = F.elu
            params = [p for layer in layers for p in layer.parameters()]
            opt = torch.optim.Adam(params, lr=1e-3)

            def step():
                opt.zero_grad(set_to_none=True)
                h = layers[1](blocks[1], [act(v) for v in layers[0](blocks[0], x)])
                loss = F.cross_entropy(h[1], y)
                loss.backward()
                opt.step()
            cold, med, runs = time_runs(step, min_runs=min_runs)
            rows.append({"model": name, "threads": th, "ms_per_step": med * 1e3, "cold_ms": cold * 1e3, "runs": runs})
            print(f"  pytorch {name:<7} {th} threads: {med * 1e3:8.2f} ms per step", file=sys.stderr, flush=True)
    return rows


def main():
    args = side_by_side_arguments(__doc__, os.path.dirname(os.path.abspath(__file__)), 10).parse_args()
    if args.worker:  # one thread count, in a process whose OpenBLAS pool has that many threads
        meta, blocks, x, y = load(args.worker)
        write_json(args.out, torch_rows(meta, blocks, x, y, [int(args.threads)], args.min_runs))
        return
    blas, ours, theirs, (meta, blocks, x, y) = side_by_side("compare_torch_minibatch", "minibatch", args, load)

    def our_ms(model, kind, th):
        for r in ours:
            if r["case"] == f"minibatch_{model}_{kind}" and r["threads"] == str(th):
                return r["ms_per_step"]
        return None
    table = []
    print(f"\nPyTorch {torch.__version__} (jemalloc, memory retained) vs ours, one sampled batch of 1024 seeds "
          f"({sum(r[2].numel() for b in blocks for r in b['rels'])} edges in its two blocks):")
    print(f"PyTorch's BLAS: {describe_blas(blas)}")
    # PyTorch may run slower on more threads (on the 2-core VM it did): the last column but one holds
    # ours against its fastest figure for the model at this thread count or fewer
    print("| model | threads | PyTorch ms | ours, same batch ms | speed-up | vs PyTorch's fastest at <= this many threads "
          "| ours with sampling ms | ours with the loader ms |")
    print("|---|---|---|---|---|---|---|---|")
    for r in theirs:
        fixed, sampled = our_ms(r["model"], "fixed", r["threads"]), our_ms(r["model"], "blocks", r["threads"])
        loaded = our_ms(r["model"], "loader", r["threads"])  # sampled on the loader's thread meanwhile
        ratio = r["ms_per_step"] / fixed if fixed else float("nan")
        fewer = min(q["ms_per_step"] for q in theirs if q["model"] == r["model"] and q["threads"] <= r["threads"])
        ratio_fewer = fewer / fixed if fixed else float("nan")
        table.append(dict(r, ours_fixed_ms=fixed, ours_with_sampling_ms=sampled, ours_with_loader_ms=loaded, speedup=ratio,
                          torch_fastest_at_most_these_threads_ms=fewer, speedup_vs_fastest_at_most_these_threads=ratio_fewer))
        print(f"| {r['model']} | {r['threads']} | {r['ms_per_step']:.2f} | {fixed:.2f} | {ratio:.2f}x | {ratio_fewer:.2f}x "
              f"| {sampled:.2f} | {loaded:.2f} |")
    write_comparison(args.json, blas, table, ours)


if __name__ == "__main__":
    main()
