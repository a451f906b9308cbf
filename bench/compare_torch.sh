#!/usr/bin/env bash
# Installs PyTorch (Debian's python3-torch) with OpenBLAS and jemalloc, builds,
# and runs bench/compare_torch.py: our HetGAT layer and aggregation vs PyTorch's,
# same graphs, same threads, one run.   Usage: bench/compare_torch.sh [--train|--minibatch|--fullgraph] [--threads 1,2] [--json FILE]
# (--train: bench/compare_torch_train.py, the whole HetNet training step, instead;
#  --minibatch: bench/compare_torch_minibatch.py, a sampled mini-batch step on blocks;
#  --fullgraph: bench/compare_torch_fullgraph.py, full-graph R-GCN training on a Debian-sized graph)
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$HETNET_ROOT/scripts/common.sh"
HETNET_PACKAGES="$HETNET_PACKAGES python3-torch python3-numpy libopenblas0-pthread libjemalloc2"
ensure_packages
build "$HETNET_ROOT/build" -DCMAKE_BUILD_TYPE=Release
script=compare_torch.py
if [ "${1:-}" = "--train" ]; then script=compare_torch_train.py; shift; fi  # the training step instead
if [ "${1:-}" = "--minibatch" ]; then script=compare_torch_minibatch.py; shift; fi  # a sampled mini-batch step
if [ "${1:-}" = "--fullgraph" ]; then script=compare_torch_fullgraph.py; shift; fi  # full-graph R-GCN training
exec /usr/bin/python3 "$HETNET_ROOT/bench/$script" --bench "$HETNET_ROOT/build/hetnet-bench" "$@"
