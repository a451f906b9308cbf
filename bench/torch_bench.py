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


def side_by_side_arguments(doc, script_dir, min_runs):
    """bench_arguments and what side_by_side's worker mode reads: --min-runs, and the internal
    --worker DIR and --out FILE."""
    import argparse
    ap = bench_arguments(doc, script_dir)
    ap.add_argument("--min-runs", type=int, default=min_runs, help=f"warm runs per figure, at least (default {min_runs})")
    ap.add_argument("--worker", help=argparse.SUPPRESS)  # internal: the dumped inputs' folder
    ap.add_argument("--out", help=argparse.SUPPRESS)
    return ap


def write_comparison(path, blas, rows, ours):
    """A side-by-side's JSON: PyTorch's version and BLAS, the allocator setting, the compared rows
    and our raw figures; nothing when path is empty."""
    if not path:
        return
    import torch
    write_json(path, {"torch": torch.__version__, "blas": blas, "malloc_conf": os.environ.get("MALLOC_CONF", ""),
                      "rows": rows, "ours": ours})
    print(f"wrote {path}")


def parse_threads(script, text):
    """--threads as a list of counts from 1 to 256, or an exit naming the script and the value."""
    try:
        threads = [int(t) for t in text.split(",")]
        assert threads and all(1 <= t <= 256 for t in threads)
    except (ValueError, AssertionError):
        sys.exit(f"{script}.py: --threads '{text}' is not a list of counts from 1 to 256")
    return threads


def side_by_side(script, suite, args, inspect):
    """The run both compare_torch_minibatch.py and compare_torch_fullgraph.py make: `hetnet-bench
    SUITE --dump DIR` (our figures, and the inputs dumped), then the calling script once per thread
    count as a worker on DIR (PyTorch, in a process whose OpenBLAS pool has that many threads:
    OPENBLAS_NUM_THREADS; torch.set_num_threads does not size it, and an oversized pool on a busy
    machine made PyTorch 10-50x slower). The script's worker mode takes --worker DIR --threads T
    --min-runs N --out FILE and writes its rows there. Returns (blas, our rows, their rows,
    inspect(DIR))."""
    import subprocess
    import tempfile
    threads = parse_threads(script, args.threads)
    if not os.access(args.bench, os.X_OK):
        sys.exit(f"{script}.py: {args.bench} not found; build first (bench/compare_torch.sh does)")
    blas = require_fast_blas(script)
    caller = os.path.abspath(sys.argv[0])
    with tempfile.TemporaryDirectory() as tmp:
        ours_json = os.path.join(tmp, "ours.json")
        subprocess.run([args.bench, suite, "--threads", args.threads, "--dump", tmp, "--json", ours_json,
                        "--min-runs", str(args.min_runs)], check=True, stdout=sys.stderr, env=ours_env())
        with open(ours_json) as f:
            ours = json.load(f)["results"]
        seen = inspect(tmp)
        theirs = []
        for th in threads:
            out = os.path.join(tmp, f"torch{th}.json")
            env = dict(os.environ, OPENBLAS_NUM_THREADS=str(th), OMP_NUM_THREADS=str(th))
            subprocess.run([sys.executable, caller, "--worker", tmp, "--threads", str(th), "--min-runs", str(args.min_runs),
                            "--out", out], check=True, env=env)
            with open(out) as f:
                theirs += json.load(f)
    return blas, ours, theirs, seen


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


def unpin_openblas_core():
    """Removes OPENBLAS_CORETYPE from this process's environment (and so from every PyTorch
    process it starts): a core type set there pins OpenBLAS to that kernel (e.g. Haswell on an
    AVX-512 machine), which is not PyTorch at its best. Returns what was removed, or None."""
    return os.environ.pop("OPENBLAS_CORETYPE", None)


def blas_in_use():
    """The BLAS this process's PyTorch runs its products on, read from the libraries mapped into
    the process after one product: {"kind": "openblas" | "mkl" | "reference" | "unknown",
    "library": path, "core": OpenBLAS's kernel (openblas_get_corename), "config":
    openblas_get_config, "coretype_env": OPENBLAS_CORETYPE as set in the environment}."""
    import ctypes
    import torch
    a = torch.ones(256, 256)
    float((a @ a).sum())
    libs = []
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 6 and parts[5].startswith("/"):
                name = os.path.basename(parts[5])
                if ("blas" in name or "mkl" in name) and parts[5] not in libs:
                    libs.append(parts[5])
    info = {"kind": "unknown", "library": ", ".join(libs) or "(none mapped)", "core": "", "config": "",
            "coretype_env": os.environ.get("OPENBLAS_CORETYPE", "")}
    openblas = [p for p in libs if "openblas" in p]
    if openblas:
        info["kind"], info["library"] = "openblas", openblas[0]
        for path in openblas:
            try:
                lib = ctypes.CDLL(path)
                lib.openblas_get_corename.restype = ctypes.c_char_p
                lib.openblas_get_config.restype = ctypes.c_char_p
                info["core"] = lib.openblas_get_corename().decode()
                info["config"] = lib.openblas_get_config().decode()
                break
            except (OSError, AttributeError):
                continue
    elif any("mkl" in os.path.basename(p) for p in libs):
        info["kind"] = "mkl"
    elif any(os.path.basename(p).startswith("libblas.so") for p in libs):
        info["kind"] = "reference"  # Debian's libblas3: the Netlib reference implementation
    return info


def describe_blas(info):
    text = {"openblas": "OpenBLAS", "mkl": "MKL", "reference": "the reference BLAS (Netlib)",
            "unknown": "an unidentified BLAS"}[info["kind"]] + f" ({info['library']})"
    if info["core"]:
        text += f", core {info['core']}"
    if info["coretype_env"]:
        text += f" pinned by OPENBLAS_CORETYPE={info['coretype_env']}"
    return text


def require_fast_blas(script, env=None):
    """Unpins OpenBLAS's core (unpin_openblas_core), probes the BLAS PyTorch loads under `env`
    (the workers' environment), prints it, and exits when it is the reference BLAS or unidentified:
    a ratio against that is not PyTorch at its best. Returns the probe's dict for the JSON."""
    import subprocess
    removed = unpin_openblas_core()
    if removed:
        print(f"{script}: OPENBLAS_CORETYPE={removed} was set; unset for PyTorch, so OpenBLAS picks this CPU's kernel",
              flush=True)
    if env is not None:
        env = {k: v for k, v in env.items() if k != "OPENBLAS_CORETYPE"}
    here = os.path.dirname(os.path.abspath(__file__))
    probe = subprocess.run([sys.executable, os.path.join(here, "torch_bench.py"), "--blas"], env=env,
                           capture_output=True, text=True)
    if probe.returncode != 0:
        sys.exit(f"{script}: could not load PyTorch to see its BLAS ({sys.executable}): "
                 f"{probe.stderr.strip().splitlines()[-1] if probe.stderr.strip() else 'exit ' + str(probe.returncode)}")
    info = json.loads(probe.stdout)
    print(f"{script}: PyTorch's BLAS: {describe_blas(info)}", flush=True)
    if info["kind"] in ("reference", "unknown"):
        sys.exit(f"{script}: PyTorch runs on {describe_blas(info)}, which is not PyTorch at its best; no ratio is "
                 "printed against it. Install OpenBLAS (apt-get install libopenblas0-pthread; bench/compare_torch.sh "
                 "does) and run again.")
    return info


if __name__ == "__main__" and sys.argv[1:] == ["--blas"]:
    print(json.dumps(blas_in_use()))
