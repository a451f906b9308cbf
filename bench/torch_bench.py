"""Helpers shared by the PyTorch side-by-sides (compare_torch.py, compare_torch_train.py)."""
import argparse
import json
import os
import statistics
import sys
import time

JEMALLOC = "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2"
RETAIN = "dirty_decay_ms:-1,muzzy_decay_ms:-1"  # freed memory stays mapped: no page faults per step


def preload_jemalloc_retained():
    """Re-runs this script with jemalloc preloaded and its freed memory retained (PyTorch at its
    best for a training loop), unless it already runs so; call before importing torch."""
    if os.path.exists(JEMALLOC) and JEMALLOC not in os.environ.get("LD_PRELOAD", ""):
        os.environ["LD_PRELOAD"] = JEMALLOC
        os.environ["MALLOC_CONF"] = RETAIN
        os.execv(sys.executable, [sys.executable] + sys.argv)


def ours_env():
    """The environment for our own binary: without the jemalloc preload meant for PyTorch (ours
    runs with the allocator it ships with, as its users run it; under the preload it was ~5%
    slower on the training step)."""
    env = dict(os.environ)
    for key in ("LD_PRELOAD", "MALLOC_CONF"):
        env.pop(key, None)
    return env


def bench_arguments(doc, script_dir):
    """The options every side-by-side takes: --bench, --threads, --json."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", default=os.path.join(script_dir, "..", "build", "hetnet-bench"), help="hetnet-bench binary")
    ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated (default 1,2)")
    ap.add_argument("--json", help="write the comparison to this file")
    return ap


def time_runs(fn, min_runs=5, min_seconds=0.3):
    """One cold run, then warm runs until both minimums are met: (cold s, median warm s, warm runs)."""
    t0 = time.perf_counter()
    fn()
    cold = time.perf_counter() - t0
    warm = []
    while len(warm) < min_runs or sum(warm) < min_seconds:
        t0 = time.perf_counter()
        fn()
        warm.append(time.perf_counter() - t0)
    return cold, statistics.median(warm), len(warm)


def write_json(path, obj):
    """Writes obj as JSON atomically (a temporary file, then a rename)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2)
    os.replace(tmp, path)
