#!/usr/bin/env bash
# Seeded damage to a run directory's appended files (log.csv, timing.csv, eval_curve.csv), then
# `train --resume`: each resume either goes on with exactly one log row per epoch, or stops with
# one clear line and a non-zero exit; it never hangs or crashes. Usage: cli_fuzz_rundir.sh HETNET [N]
set -u
hetnet="$1"
rounds="${2:-40}"
source "$(dirname "$0")/cli_lib.sh"
tiny=(--env pp --dim 3 --predators 1 --max-steps 6 --hidden 4 --heads 2 --head-dim 2 --batch 2 --updates 1
      --eval-episodes 3 --quiet --checkpoint-every 1)
"$hetnet" train "${tiny[@]}" --epochs 3 --out "$tmp/base" >/dev/null 2>&1 || { echo "the base run failed"; exit 1; }
RANDOM=20261218
files=(log.csv timing.csv eval_curve.csv)
went_on=0 refused=0
for ((k = 0; k < rounds; ++k)); do
    rm -rf "$tmp/run" && cp -r "$tmp/base" "$tmp/run"
    f="$tmp/run/${files[RANDOM % 3]}"
    size=$(stat -c %s "$f")
    case $((RANDOM % 4)) in
        0) head -c $((RANDOM % (size + 1))) "$f" >"$tmp/cut" && cp "$tmp/cut" "$f" ;;            # cut anywhere
        1) printf "\\x$(printf %02x $((RANDOM % 256)))" | dd of="$f" bs=1 seek=$((RANDOM % size)) conv=notrunc 2>/dev/null ;;  # a byte
        2) printf '%s\n' "9,x,,$RANDOM,nan" >>"$f" ;;                                             # a junk row
        3) printf '' >"$f" ;;                                                                     # emptied
    esac
    timeout 60 "$hetnet" train --resume "$tmp/run" --epochs 5 --quiet >"$tmp/out" 2>"$tmp/err"
    rc=$?
    if [ "$rc" -eq 124 ]; then fail "round $k: the resume hung"; continue; fi
    if [ "$rc" -ge 128 ]; then fail "round $k: the resume died of signal $((rc - 128))"; continue; fi
    if [ "$rc" -eq 0 ]; then
        epochs=$(tail -n +2 "$tmp/run/log.csv" | cut -d, -f1 | tr '\n' ' ')
        [ "$epochs" = "1 2 3 4 5 " ] || fail "round $k ($(basename "$f")): log.csv epochs after the resume: $epochs"
        ((went_on++))
    else
        [ "$(grep -c . "$tmp/err")" -le 2 ] || fail "round $k: $(grep -c . "$tmp/err") lines on stderr: $(head -c 300 "$tmp/err")"
        ((refused++))
    fi
done
echo "run-directory fuzz: $went_on resumed, $refused refused, $fails failures"
exit "$fails"
