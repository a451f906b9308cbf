#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds, and runs the main job.
#   ./run.sh              install what is missing, build, run the main job
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HETNET_ROOT/scripts/common.sh"

ensure_packages
build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release
"$HETNET_ROOT/build/hetnet" info
say "benchmark: tape overhead on Linear + LSTMCell (full suite: build/hetnet-bench --help)"
"$HETNET_ROOT/build/hetnet-bench" autograd --threads 1 --json "$HETNET_ROOT/build/bench-autograd.json"
say "results: build/bench-autograd.json"
