#!/usr/bin/env bash
# Installs PyTorch (Debian's python3-torch) with OpenBLAS and jemalloc, builds,
# and runs bench/compare_torch_train.py: our HetNet training step vs the same
# step in plain PyTorch, same sizes, same threads, one run.
#   Usage: bench/compare_torch_train.sh [--threads 1,2] [--json FILE]
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$HETNET_ROOT/scripts/common.sh"
HETNET_PACKAGES="$HETNET_PACKAGES python3-torch python3-numpy libopenblas0-pthread libjemalloc2"
ensure_packages
build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release
exec /usr/bin/python3 "$HETNET_ROOT/bench/compare_torch_train.py" --bench "$HETNET_ROOT/build/hetnet-bench" "$@"
