#!/usr/bin/env bash
# Copies what a `hetnet reproduce` folder says into docs/results/NAME/: the table, every run's
# figures and the curves, and each run's config.json, eval.json, eval_curve.csv, log.csv and
# timing.csv (not its checkpoint). The folder's README.md is written by hand.
#   scripts/collect_reproduce.sh REPRODUCE_DIR NAME
set -euo pipefail
src="${1:?usage: collect_reproduce.sh REPRODUCE_DIR NAME}"
name="${2:?usage: collect_reproduce.sh REPRODUCE_DIR NAME}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dst="$root/docs/results/$name"
[ -f "$src/table.md" ] || { echo "collect_reproduce.sh: $src has no table.md (not a reproduce folder, or not finished)" >&2; exit 1; }
mkdir -p "$dst/runs"
for f in table.md runs.csv results.json reproduce.json; do cp "$src/$f" "$dst/$f"; done
cp "$src"/curves_*.svg "$dst/"
for run in "$src"/*/*/seed*; do
    [ -f "$run/result.csv" ] || continue  # a run not finished yet
    rel="${run#"$src"/}"
    mkdir -p "$dst/runs/$rel"
    for f in config.json eval.json eval_curve.csv log.csv timing.csv; do
        [ -f "$run/$f" ] && cp "$run/$f" "$dst/runs/$rel/$f"
    done
done
echo "collected $src -> docs/results/$name"
