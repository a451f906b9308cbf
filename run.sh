#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds, and runs the main job: HetNet with
# the per-class critic trained on Predator-Capture-Prey, then evaluated on the
# fixed evaluation episodes.
#   ./run.sh [OUT_DIR] [more hetnet train options...]
#   (default OUT_DIR: results/pcp-hetnet-<date-time>; it must not exist yet)
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HETNET_ROOT/scripts/common.sh"
out="${1:-$HETNET_ROOT/results/pcp-hetnet-$(date +%Y%m%d-%H%M%S)}"
shift || true

ensure_packages
build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release
hetnet="$HETNET_ROOT/build/hetnet"
mkdir -p "$(dirname "$out")"
say "training HetNet (per-class critic) on PCP -> $out"
"$hetnet" train --env pcp --model hetnet --critic per-class --seed 1 --out "$out" "$@"
say "the same checkpoint, evaluated greedily"
"$hetnet" eval --checkpoint "$out/checkpoint.safetensors" --greedy
say "reference points on the same episodes"
"$hetnet" eval --env pcp --policy oracle
"$hetnet" eval --env pcp --policy random
say "results: $out (config.json, log.csv, checkpoint.safetensors, curve.svg, eval.json)"
echo "watch one episode: build/hetnet render --checkpoint $out/checkpoint.safetensors"
