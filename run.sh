#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds, and runs the main job: HetNet with
# the per-class critic trained on Predator-Capture-Prey at the paper's setting
# (5x5, vision 0, 80 steps), then evaluated on both fixed start sets beside the
# reference teams (oracle, perfect-communication search, random).
#   ./run.sh [OUT_DIR] [more hetnet train options...]
#   (default OUT_DIR: results/pcp-hetnet-<date-time>; it must not exist yet)
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HETNET_ROOT/scripts/common.sh"
out="${1:-$HETNET_ROOT/results/pcp-hetnet-$(date +%Y%m%d-%H%M%S)}"
shift || true

ensure_packages
HETNET_TARGETS=hetnet build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release  # the program alone; ./test.sh builds the rest
hetnet="$HETNET_ROOT/build/hetnet"
mkdir -p "$(dirname "$out")"
say "training HetNet (per-class critic) on PCP, vision 0 -> $out"
# the default recipe: the paper's budget (1000 epochs, 25.6 M env-steps), backprop through 20 steps,
# on every core (docs/results/paper_budget)
"$hetnet" train --env pcp --model hetnet --critic per-class --seed 1 --out "$out" "$@"
for starts in ours published; do
    say "evaluation on the $starts start set (100 episodes, sampled actions), beside the reference teams"
    "$hetnet" eval --checkpoint "$out/checkpoint.safetensors" --starts "$starts"
    for policy in search oracle random; do
        "$hetnet" eval --env pcp --policy "$policy" --starts "$starts"
    done
done
say "results: $out (config.json, log.csv, eval_curve.csv, timing.csv, checkpoint.safetensors, curve.svg, eval.json)"
echo "the paper's HetNet: 10.01 +- 0.39 steps on PCP; watch one episode: build/hetnet render --checkpoint $out/checkpoint.safetensors"
