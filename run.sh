#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds, and runs the main job.
#   ./run.sh [OUT_DIR]    install what is missing, build, run the main job (results in OUT_DIR, default results/)
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HETNET_ROOT/scripts/common.sh"
out="${1:-$HETNET_ROOT/results}"

ensure_packages
build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release
hetnet="$HETNET_ROOT/build/hetnet"
mkdir -p "$out"
"$hetnet" info | tee "$out/build-info.txt"
say "reference policies on the fixed PCP and PP evaluation episodes"
for env in pcp pp; do
    for policy in oracle random; do
        "$hetnet" eval --env "$env" --policy "$policy" --episodes 100 --json-out "$out/eval-$env-$policy.json"
    done
done
say "one oracle episode on PCP"
"$hetnet" render --env pcp --policy oracle --episode 0 | tail -n 14
say "results: $out/eval-*.json"
