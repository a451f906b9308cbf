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
# --config reads the same options from a file
printf 'epochs = 1\nbatch = 2\nupdates = 1\nseed = 7\n' >"$tmp/opts.toml"
"$hetnet" train "${small[@]}" --config "$tmp/opts.toml" --out "$tmp/cfg" >/dev/null
grep -q '"seed": "7"' "$tmp/cfg/config.json"
grep -q '"batch": "4"' "$tmp/cfg/config.json"  # the command line's --batch 4 wins over the file's
[ "$(wc -l <"$tmp/cfg/log.csv")" -eq 2 ]
# a diverging run stops with a message and a non-zero exit, leaving no half-written file
if "$hetnet" train "${small[@]}" --epochs 20 --lr 1e4 --grad-clip 1e30 --out "$tmp/nan" 2>"$tmp/nan.err" >/dev/null; then
    echo "a diverging run should fail"; exit 1
fi
grep -q "training stopped in epoch" "$tmp/nan.err"
! ls "$tmp/nan" | grep -q tmp
echo "train, resume, config files and eval work"
