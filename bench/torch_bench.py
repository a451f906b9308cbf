"""Helpers shared by the PyTorch side-by-sides (compare_torch.py, compare_torch_train.py)."""
import json
import os
import statistics
import time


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
