#!/usr/bin/env bash
# Our HetNet training step vs the same step in plain PyTorch (bench/compare_torch_train.py),
# with PyTorch's packages installed first.   Usage: bench/compare_torch_train.sh [--team pcp|pcp10|team10] [--threads 1,2] [--json FILE]
exec "$(dirname "${BASH_SOURCE[0]}")/compare_torch.sh" --train "$@"
