#!/usr/bin/env bash
# Data-parallel scaling of `hetnet train` on this machine, and its projection to N machines.
#
#   bench/mpi_scaling.sh [--epochs E] [--reps R] [--json FILE] [--model hetnet|commnet|ic3net]
#
# Side by side in one run, alternated R times: 1 process x 1 thread, 2 processes x 1 thread
# (mpirun -np 2) and 1 process x 2 threads (the same two slices of the batch, summed in
# memory instead of over MPI). Each is `hetnet train --env pcp` (vision 0, the default recipe,
# learning included) for E epochs; its figure is the median env-steps/s of its epochs after
# the first; the table gives the median over the R repetitions and the efficiency
# (speed-up / 2). Then the model of N machines (README, "Beyond one machine").
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
hetnet="${HETNET:-$root/build/hetnet}"
epochs=12 reps=3 json="" model=hetnet
while [ $# -gt 0 ]; do
    case "$1" in
        --epochs) epochs="$2"; shift 2 ;;
        --reps) reps="$2"; shift 2 ;;
        --json) json="$2"; shift 2 ;;
        --model) model="$2"; shift 2 ;;
        -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
        *) echo "mpi_scaling.sh: unknown option '$1' (allowed: --epochs, --reps, --json, --model, --help)" >&2; exit 2 ;;
    esac
done
case "$epochs$reps" in *[!0-9]*) echo "mpi_scaling.sh: --epochs and --reps take whole numbers" >&2; exit 2 ;; esac
[ "$epochs" -ge 2 ] && [ "$reps" -ge 1 ] || { echo "mpi_scaling.sh: --epochs must be >= 2 and --reps >= 1" >&2; exit 2; }
[ -x "$hetnet" ] || { echo "mpi_scaling.sh: $hetnet not found; build first (./test.sh or run.sh)" >&2; exit 2; }
"$hetnet" info | grep -q "mpi: built in" || { echo "mpi_scaling.sh: $hetnet was built without MPI" >&2; exit 2; }
command -v mpirun >/dev/null || { echo "mpi_scaling.sh: mpirun not found (apt-get install openmpi-bin)" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] && export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
args=(--env pcp --model "$model" --epochs "$epochs" --checkpoint-every 1000000 --eval-episodes 1 --quiet)

# median env-steps/s of a run's epochs after the first (timing.csv column 3)
median_rate() { tail -n +3 "$1/timing.csv" | cut -d, -f3 | sort -g | awk '{v[NR]=$1} END {print (NR%2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}'; }

declare -A rates
for rep in $(seq "$reps"); do
    for cfg in 1x1 2x1 1x2; do
        ranks=${cfg%x*} threads=${cfg#*x} dir="$tmp/$cfg-$rep"
        if [ "$ranks" -eq 1 ]; then
            "$hetnet" train "${args[@]}" --threads "$threads" --out "$dir" >/dev/null 2>"$dir.err"
        else
            mpirun -q -np "$ranks" "$hetnet" train "${args[@]}" --threads "$threads" --out "$dir" >/dev/null 2>"$dir.err"
        fi
        r=$(median_rate "$dir")
        rates[$cfg]="${rates[$cfg]:-} $r"
        printf '  rep %d  %s  %8.0f env-steps/s\n' "$rep" "$cfg" "$r" >&2
    done
done
params=$(sed -n 's/.*, \([0-9]*\) parameters).*/\1/p' "$tmp/1x1-1.err" | head -1)
update_steps=$((32 * 80))  # the default recipe: 32 worlds x 80-step segments per update

python3 - "$params" "$update_steps" "$json" "$model" "${rates[1x1]}" "${rates[2x1]}" "${rates[1x2]}" <<'EOF'
import json, math, statistics, sys
params, update_steps, out, model = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
runs = {k: [float(x) for x in v.split()] for k, v in zip(["1x1", "2x1", "1x2"], sys.argv[5:8])}
med = {k: statistics.median(v) for k, v in runs.items()}
print(f"hetnet train --env pcp --model {model} (vision 0, learning included), medians of {len(runs['1x1'])} alternated runs:")
print("| processes x threads | env-steps/s | speed-up | efficiency |")
print("|---|---|---|---|")
for k, label in [("1x1", "1 x 1"), ("2x1", "2 x 1 (mpirun -np 2)"), ("1x2", "1 x 2 (threads)")]:
    s = med[k] / med["1x1"]
    print(f"| {label} | {med[k]:.0f} | {s:.2f}x | {s / (int(k[0]) * int(k[2])):.0%} |")

# The model of N machines, weak scaling: every machine plays the default batch of 32 worlds
# at this machine's one-process speed, and the job sums one gradient of `params` floats per
# update (plus two sums of a few numbers). Rabenseifner's all-reduce (what Open MPI uses for
# large messages): 2 log2(N) latencies + 2 (N-1)/N x bytes / bandwidth; the two small sums
# cost 2 log2(N) latencies each. 90% efficiency: communication <= compute / 9.
grad_bytes = 4 * params
t_update = update_steps / med["1x1"]
print(f"\nper update: {grad_bytes / 1e6:.2f} MB of gradient ({params} parameters x 4 bytes), "
      f"{1 / t_update:.1f} updates/s on one process ({t_update * 1e3:.1f} ms each)")
print("bandwidth each machine needs for >= 90% efficiency (weak scaling, 32 worlds per machine):")
print("| machines | latency 2 us (InfiniBand) | latency 20 us (TCP, 10 GbE) |")
print("|---|---|---|")
projection = []
for n in (8, 64):
    row = {"machines": n}
    cells = []
    for name, alpha in (("infiniband_2us", 2e-6), ("tcp_20us", 20e-6)):
        budget = t_update / 9 - 3 * 2 * math.log2(n) * alpha
        need = 2 * (n - 1) / n * grad_bytes / budget if budget > 0 else float("inf")
        row[name + "_gbit_s"] = need * 8 / 1e9
        cells.append(f"{need * 8 / 1e9:.2f} Gbit/s" if budget > 0 else "not reachable (latency alone)")
    projection.append(row)
    print(f"| {n} | {cells[0]} | {cells[1]} |")
if out:
    with open(out + ".tmp", "w") as f:
        json.dump({"model": model, "runs_env_steps_per_s": runs, "median_env_steps_per_s": med,
                   "efficiency_2_processes": med["2x1"] / med["1x1"] / 2, "parameters": params,
                   "gradient_bytes": grad_bytes, "update_seconds_one_process": t_update,
                   "projection_90pct": projection}, f, indent=2)
    import os
    os.replace(out + ".tmp", out)
    print(f"\nwrote {out}")
EOF
