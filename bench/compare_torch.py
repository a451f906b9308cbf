#!/usr/bin/python3
"""Side by side with PyTorch at its best: the same HetGAT layer, forward +
backward, and the same weighted per-edge-type aggregation, on the same
generated graphs, timed in one run at the same thread count.

Runs `hetnet-bench layer --dump DIR` (which writes the graphs and times our
kernels), then times the plain-PyTorch reference below on the dumped graphs,
in every combination of
  * the allocator's settings (a fresh worker process each, jemalloc preloaded):
      default   jemalloc's default decay: freed temporaries go back to the
                kernel within seconds and fault in again on the next step;
      retained  MALLOC_CONF=dirty_decay_ms:-1,muzzy_decay_ms:-1: freed memory
                stays mapped (what a careful user sets for a training loop);
  * the usual formulations of message passing:
      gathers   x.index_select(0, idx)  or  x[idx] (advanced indexing);
      scatters  zeros.index_add_(0, dst, m)  or  zeros.scatter_add_(0, dst
                expanded to m's shape, m).
The headline ratio is against the fastest PyTorch figure of all of them.
The same run measures this machine's page-fault cost (us per 4 KiB page of
fresh anonymous memory, first touch minus a second touch), so a reader can
judge how much the default setting costs on another machine.

The reference, per relation W_r, a_src, a_dst: gathers for the edge scores,
scatter_reduce(amax) + exp + a scatter-sum for the edge softmax, a scatter-sum
of the weighted messages. PyTorch gets OpenBLAS (libopenblas0-pthread) and
torch.set_num_threads equal to ours. Use bench/compare_torch.sh, which
installs those first.
"""
import argparse
import json
import mmap
import os
import statistics
import subprocess
import sys
import tempfile
import time

JEMALLOC = "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2"
SETTINGS = {"default": "", "retained": "dirty_decay_ms:-1,muzzy_decay_ms:-1"}
GATHERS = ("index_select", "indexing")
SCATTERS = ("index_add_", "scatter_add_")


def page_fault_us(mib=256, repeats=5):
    """Median us per 4 KiB page to first-touch fresh anonymous memory (the cost of a minor fault)."""
    import numpy as np
    n, page = mib << 20, 4096
    costs = []
    for _ in range(repeats):
        m = mmap.mmap(-1, n, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
        a = np.frombuffer(m, dtype=np.uint8)
        t0 = time.perf_counter()
        a[::page] = 1  # one write per page: every one faults
        t1 = time.perf_counter()
        a[::page] = 2  # the same writes again: no faults
        t2 = time.perf_counter()
        del a
        m.close()
        costs.append(((t1 - t0) - (t2 - t1)) / (n // page) * 1e6)
    return statistics.median(costs)


# ---------------------------------------------------------------- worker (runs under jemalloc)
def worker(args):
    import numpy as np
    import torch
    import torch.nn.functional as F
    import warnings
    from torch_bench import time_runs, write_json
    warnings.filterwarnings("ignore", message="scatter_reduce")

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

    def make_ops(gather, scatter):
        take = (lambda x, i: x.index_select(0, i)) if gather == "index_select" else (lambda x, i: x[i])
        if scatter == "index_add_":
            def scatter_into(out, dst, m):
                return out.index_add_(0, dst, m)
        else:
            def scatter_into(out, dst, m):
                return out.scatter_add_(0, dst.view(-1, *([1] * (m.dim() - 1))).expand_as(m), m)

        def scatter_sum(n, dst, m):
            return scatter_into(torch.zeros(n, *m.shape[1:]), dst, m)
        return take, scatter_sum, scatter_into

    class HetGATReference:
        def __init__(self, meta, rels, gen, take, scatter_sum):
            self.K, self.Fh, d = meta["heads"], meta["head_dim"], meta["d_in"]
            self.counts, self.rels = meta["node_counts"], rels
            self.take, self.scatter_sum = take, scatter_sum
            kf = self.K * self.Fh

            def p(*shape):
                return (torch.rand(*shape, generator=gen) * 2 - 1).requires_grad_(True)

            self.self_w = [(p(d, kf), p(kf)) for _ in self.counts]
            self.rel_w = [(p(d, kf), p(kf), p(1, self.K, self.Fh), p(1, self.K, self.Fh)) for _ in rels]
            self.params = [t for pair in self.self_w for t in pair] + [t for q in self.rel_w for t in q]
            self.h = [torch.rand(n, d, generator=gen) * 2 - 1 for n in self.counts]
            self.R = [torch.rand(n, kf, generator=gen) * 2 - 1 for n in self.counts]

        def forward(self):
            K, Fh, take, ssum = self.K, self.Fh, self.take, self.scatter_sum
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
                    e = F.leaky_relu(take(el, src) + take(er, dst), 0.2)
                    idx = dst.unsqueeze(1).expand(-1, K)
                    m = torch.zeros(n, K).scatter_reduce(0, idx, e, reduce="amax", include_self=False).detach()
                    ex = (e - take(m, dst)).exp()
                    alpha = ex / take(ssum(n, dst, ex), dst)
                    msg = take(wh, src).view(-1, K, Fh) * alpha.unsqueeze(-1)
                    z = z + ssum(n, dst, msg.view(-1, K * Fh))
                outs.append(torch.relu(z))
            return outs

        def step(self):
            for q in self.params:
                q.grad = None
            loss = sum((o * r).sum() for o, r in zip(self.forward(), self.R))
            loss.backward()

    def aggregate(rels, counts, X, w, take, scatter_into):
        """out[t] = sum over relations into t of scatter(dst, X[src] * w) into one buffer: weighted copy-sum, K = 1."""
        outs = []
        for t, n in enumerate(counts):
            out = torch.zeros(n, X[0].shape[1])
            for (s, d_t, src, dst), wr in zip(rels, w):
                if d_t == t:
                    scatter_into(out, dst, take(X[s], src) * wr)
            outs.append(out)
        return outs

    rows = []
    for c in args.cases.split(","):
        meta, rels = load_case(os.path.join(args.worker, c))
        for th in [int(x) for x in args.threads.split(",")]:
            torch.set_num_threads(th)
            for gather in GATHERS:
                for scatter in SCATTERS:
                    take, ssum, scatter_into = make_ops(gather, scatter)
                    gen = torch.Generator().manual_seed(11)
                    layer = HetGATReference(meta, rels, gen, take, ssum)
                    cold, med, runs = time_runs(layer.step, min_runs=args.min_runs)
                    X = [torch.rand(n, 64, generator=gen) for n in meta["node_counts"]]
                    w = [torch.rand(len(src), 1, generator=gen) for (_, _, src, _) in rels]
                    with torch.no_grad():
                        _, agg, _ = time_runs(lambda: aggregate(rels, meta["node_counts"], X, w, take, scatter_into),
                                              min_runs=args.min_runs)
                    rows.append({"case": c, "threads": th, "gather": gather, "scatter": scatter,
                                 "fwd_bwd_ms": med * 1e3, "fwd_bwd_cold_ms": cold * 1e3, "runs": runs,
                                 "agg_ms": agg * 1e3})
                    print(f"  {args.setting:<8} {c:<20} {th} threads {gather:>12} {scatter:>12}: "
                          f"{med * 1e3:9.2f} ms, aggregation {agg * 1e3:8.3f} ms", file=sys.stderr, flush=True)
    write_json(args.out, {"torch": torch.__version__, "setting": args.setting,
                          "malloc_conf": os.environ.get("MALLOC_CONF", ""), "rows": rows})


def summarize(cases, threads, ours, torch_rows):
    """Ours against PyTorch at its best: for ours at T threads, the fastest PyTorch figure at any
    thread count up to T, any allocator setting and any formulation (a user picks the fastest).
    ours: (case, threads) -> (layer ms, aggregation ms, edges)."""
    summary = []
    for c in cases:
        for th in threads:
            o_layer, o_agg, edges = ours[(c, th)]
            mine = [r for r in torch_rows if r["case"] == c and r["threads"] <= th]
            best = min(mine, key=lambda r: r["fwd_bwd_ms"])
            best_agg = min(mine, key=lambda r: r["agg_ms"])
            default = min((r for r in mine if r["setting"] == "default"), key=lambda r: r["fwd_bwd_ms"])
            summary.append({
                "case": c, "threads": th, "edges": edges,
                "ours_fwd_bwd_ms": o_layer, "ours_agg_ms": o_agg,
                "torch_best_fwd_bwd_ms": best["fwd_bwd_ms"],
                "torch_best_formulation": f"{best['setting']}, {best['gather']}, {best['scatter']}, {best['threads']} thr",
                "torch_default_alloc_fwd_bwd_ms": default["fwd_bwd_ms"],
                "layer_speedup": best["fwd_bwd_ms"] / o_layer,
                "layer_speedup_vs_default_alloc": default["fwd_bwd_ms"] / o_layer,
                "torch_best_agg_ms": best_agg["agg_ms"],
                "torch_best_agg_formulation": f"{best_agg['setting']}, {best_agg['gather']}, {best_agg['scatter']}, "
                                              f"{best_agg['threads']} thr",
                "agg_speedup": best_agg["agg_ms"] / o_agg,
            })
    return summary


def print_summary(summary):
    print("\nours against PyTorch at its best (the fastest of the rows above at no more threads than ours)")
    print(f"{'case':<20} {'thr':>3} {'ours ms':>9} {'torch ms':>9} {'speedup':>8}   {'agg ours':>9} {'agg torch':>9} "
          f"{'speedup':>8}   best PyTorch layer formulation")
    for s in summary:
        print(f"{s['case']:<20} {s['threads']:>3} {s['ours_fwd_bwd_ms']:>9.2f} {s['torch_best_fwd_bwd_ms']:>9.2f} "
              f"{s['layer_speedup']:>7.1f}x   {s['ours_agg_ms']:>9.3f} {s['torch_best_agg_ms']:>9.3f} "
              f"{s['agg_speedup']:>7.1f}x   {s['torch_best_formulation']}")


# ---------------------------------------------------------------- driver
def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", default=os.path.join(here, "..", "build", "hetnet-bench"), help="hetnet-bench binary")
    ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated (default 1,2)")
    ap.add_argument("--filter", default="", help="only layer cases whose name contains this text")
    ap.add_argument("--min-runs", type=int, default=3, help="warm runs per PyTorch figure, at least (default 3)")
    ap.add_argument("--json", help="write the comparison to this file")
    ap.add_argument("--worker", help=argparse.SUPPRESS)  # internal: the dumped graphs' folder
    ap.add_argument("--setting", help=argparse.SUPPRESS)
    ap.add_argument("--cases", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    try:
        threads = [int(x) for x in args.threads.split(",")]
    except ValueError:
        sys.exit(f"compare_torch: --threads '{args.threads}' is not a comma-separated list of integers")
    if any(t < 1 for t in threads) or args.min_runs < 1:
        sys.exit("compare_torch: thread counts and --min-runs must be at least 1")
    if not os.path.exists(JEMALLOC):
        sys.exit(f"compare_torch: {JEMALLOC} is missing (Debian's libjemalloc2); bench/compare_torch.sh installs it")

    sys.path.insert(0, here)
    from torch_bench import describe_blas, require_fast_blas
    blas = require_fast_blas("compare_torch", dict(os.environ, LD_PRELOAD=JEMALLOC, PYTHONPATH=here))
    fault_us = page_fault_us()
    with tempfile.TemporaryDirectory() as tmp:
        ours_json = os.path.join(tmp, "ours.json")
        cmd = [args.bench, "layer", "--threads", args.threads, "--dump", tmp, "--json", ours_json]
        if args.filter:
            cmd += ["--filter", args.filter]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        with open(ours_json) as f:
            results = json.load(f)["results"]
        ours = {(r["case"], int(r["threads"])): r for r in results if r["suite"] == "layer"}
        # the layer cases that dumped their graph (the whole-policy rows have none)
        cases = sorted({c for c, _ in ours if os.path.exists(os.path.join(tmp, c + ".json"))})
        if not cases:
            sys.exit(f"compare_torch: no layer case matches --filter '{args.filter}'")
        torch_rows, torch_version = [], ""
        for setting, conf in SETTINGS.items():
            # one worker per thread count: the BLAS pool is sized when the process starts
            # (torch.set_num_threads does not resize OpenBLAS's), so it gets the same count
            for th in threads:
                env = dict(os.environ, LD_PRELOAD=JEMALLOC, MALLOC_CONF=conf, PYTHONPATH=here,
                           OPENBLAS_NUM_THREADS=str(th), OMP_NUM_THREADS=str(th))
                out = os.path.join(tmp, f"{setting}-{th}.json")
                subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", tmp, "--setting", setting,
                                "--cases", ",".join(cases), "--threads", str(th), "--min-runs", str(args.min_runs),
                                "--out", out], check=True, env=env)
                with open(out) as f:
                    w = json.load(f)
                torch_version = w["torch"]
                for r in w["rows"]:
                    r["setting"] = setting
                    torch_rows.append(r)

    summary = summarize(cases, threads, {k: (v["fwd_bwd_ms"], v["agg_fwd_ms"], int(v["edges"]))
                                         for k, v in ours.items() if k[0] in cases}, torch_rows)

    print(f"\ntorch {torch_version}, jemalloc preloaded; page fault on this machine: {fault_us:.2f} us per 4 KiB page")
    print(f"PyTorch's BLAS: {describe_blas(blas)}")
    print("every PyTorch figure (median ms of warm runs): HetGAT layer forward+backward / weighted aggregation (d=64)")
    print(f"{'case':<20} {'thr':>3} {'allocator':<9} {'gather':>12} {'scatter':>12} {'layer ms':>10} {'agg ms':>9}")
    for r in torch_rows:
        print(f"{r['case']:<20} {r['threads']:>3} {r['setting']:<9} {r['gather']:>12} {r['scatter']:>12} "
              f"{r['fwd_bwd_ms']:>10.2f} {r['agg_ms']:>9.3f}")
    print_summary(summary)
    if args.json:
        from torch_bench import write_json
        write_json(args.json, {"torch": torch_version, "blas": blas, "threads": threads, "page_fault_us_per_4k": fault_us,
                               "settings": SETTINGS, "summary": summary, "torch_rows": torch_rows})


if __name__ == "__main__":
    main()
