#!/usr/bin/env bash
# train -> files -> resume -> eval --checkpoint, end to end on a tiny task.
set -eu
hetnet="$1"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
small=(--env pp --dim 3 --vision 1 --predators 1 --max-steps 10 --hidden 8 --heads 2 --head-dim 4 --batch 4 --updates 2 --eval-episodes 10 --quiet)
"$hetnet" train "${small[@]}" --epochs 2 --out "$tmp/run" >/dev/null
for f in config.json log.csv timing.csv checkpoint.safetensors curve.svg eval.json; do
    [ -s "$tmp/run/$f" ] || { echo "missing $f"; exit 1; }
done
[ "$(wc -l <"$tmp/run/log.csv")" -eq 3 ] || { echo "log.csv should have a header and 2 rows"; exit 1; }
"$hetnet" train --resume "$tmp/run" --epochs 3 --quiet >/dev/null
[ "$(wc -l <"$tmp/run/log.csv")" -eq 4 ] || { echo "resume should add one row"; exit 1; }
"$hetnet" eval --checkpoint "$tmp/run/checkpoint.safetensors" --episodes 10 --json | grep -q '"avg_steps"'
grep -q '"policy": "hetnet (per-class critic)"' "$tmp/run/eval.json"
# the same settings and seed give the same log
"$hetnet" train "${small[@]}" --epochs 2 --out "$tmp/again" >/dev/null
head -3 "$tmp/run/log.csv" | cmp - "$tmp/again/log.csv"
echo "train, resume and eval work"
