#!/usr/bin/env bash
# Files in and out: only regular files are read or replaced, an output never
# overwrites an input, sizes are bounded, one process per run directory, and a
# killed run resumes with its lock released, its temp files cleaned and one log
# row per epoch. Usage: cli_files.sh HETNET
set -u
hetnet="$1"
source "$(dirname "$0")/cli_lib.sh"
# waits (up to 10 s) until process PID holds the lock of run directory DIR
wait_for_lock() {
    for _ in $(seq 100); do
        [ "$(cat "$1/.lock" 2>/dev/null)" = "$2" ] && return 0
        sleep 0.1
    done
}
tiny=(--env pp --dim 3 --predators 1 --max-steps 10 --hidden 8 --heads 2 --head-dim 4 --batch 2 --updates 1
      --eval-episodes 5 --quiet)

# inputs that are not regular files: refused at once, never read forever
mkfifo "$tmp/fifo"
expect_error "is a FIFO, not a regular file" timeout 20 "$hetnet" train --config "$tmp/fifo" --out "$tmp/a"
expect_error "is a character device, not a regular file" "$hetnet" train --config /dev/zero --out "$tmp/a"
expect_error "is a character device, not a regular file" "$hetnet" eval --checkpoint /dev/zero
expect_error "is a FIFO, not a regular file" timeout 20 "$hetnet" eval --env pcp --starts "$tmp/fifo"
[ -e "$tmp/a" ] && fail "a refused config left the run directory $tmp/a"
head -c 2000000 /dev/zero | tr '\0' 'x' >"$tmp/big.conf"
expect_error "more than the 1048576 allowed" "$hetnet" train --config "$tmp/big.conf" --out "$tmp/a"
printf 'epochs = 3\n%s\n' "$(head -c 5000 /dev/zero | tr '\0' 'y')" >"$tmp/long.conf"
expect_error "expected 'name = value', got 'yyy" "$hetnet" train --config "$tmp/long.conf" --out "$tmp/a"
[ "$(wc -c <"$tmp/err")" -lt 400 ] || fail "a 5000-byte config line was echoed whole"
# a config file's values: whole strings (a NUL byte is refused, not an end), '#' inside quotes is
# part of the value, no nameless line, no config within a config
printf 'lr = 0.001\0junk\n' >"$tmp/nul.conf"
expect_error "nul.conf:1: a NUL byte" "$hetnet" train --config "$tmp/nul.conf" --out "$tmp/a"
printf 'out = "%s/o#1"\nepochs = 1\nupdates = 1\nbatch = 2\nenv = pp\ndim = 3\npredators = 1\nmax-steps = 5\neval-episodes = 2\nquiet = true\n' "$tmp" >"$tmp/hash.conf"
"$hetnet" train --config "$tmp/hash.conf" >/dev/null 2>"$tmp/err" || fail "a '#' inside a quoted value: $(cat "$tmp/err")"
[ -s "$tmp/o#1/log.csv" ] || fail "the run directory named with a '#' was not made"
printf 'lr-decay = true\nno-lr-decay = true\n' >"$tmp/both.conf"
expect_error "--lr-decay: At Most 1 required but received 2" "$hetnet" train --config "$tmp/both.conf" --out "$tmp/a"
printf ' = 3\n' >"$tmp/nameless.conf"
expect_error "nameless.conf:1: expected 'name = value', got '= 3'" "$hetnet" train --config "$tmp/nameless.conf" --out "$tmp/a"
# a value "false" for an option that is not a flag is refused, not dropped; a flag reads it
printf 'epochs = false\n' >"$tmp/false.conf"
expect_error "--epochs: Value false not in range" "$hetnet" train --config "$tmp/false.conf" --out "$tmp/a"
printf 'epochs =\n' >"$tmp/empty.conf"
expect_error "empty.conf:1: 'epochs' has no value (a flag takes true or false)" "$hetnet" train --config "$tmp/empty.conf" --out "$tmp/a"
printf 'Epochs = 3\n' >"$tmp/upper.conf"
expect_error "upper.conf:1: 'Epochs' is not an option name" "$hetnet" train --config "$tmp/upper.conf" --out "$tmp/a"
printf '\xef\xbb\xbfepochs = 1\nupdates = 1\nbatch = 2\nenv = pp\ndim = 3\npredators = 1\nmax-steps = 5\neval-episodes = 2\nquiet = true\nno-lr-decay = yes\n' >"$tmp/bom.conf"
"$hetnet" train --config "$tmp/bom.conf" --out "$tmp/bom" >/dev/null 2>"$tmp/err" || fail "a byte-order mark: $(cat "$tmp/err")"
grep -q '"lr_decay": "none"' "$tmp/bom/config.json" || fail "no-lr-decay = yes did not turn the decay off"
printf 'config = %s/hash.conf\n' "$tmp" >"$tmp/nested.conf"
expect_error "nested.conf:1: a config file cannot read another" "$hetnet" train --config "$tmp/nested.conf" --out "$tmp/a"
[ -e "$tmp/a" ] && fail "a refused config left the run directory $tmp/a"
# the same for a start file's cells
printf 'episode,prey_row,prey_col,P0_row,P0_col,P1_row,P1_col,A0_row,A0_col\n0,1\0x,1,2,2,3,3,4,4\n' >"$tmp/nul.csv"
expect_error "column 2: '1.x00x' is not a finite number" "$hetnet" eval --env pcp --starts "$tmp/nul.csv"

# a run too big for the machine is refused before its directory exists
expect_error "would need about" "$hetnet" train --batch 100000 --out "$tmp/big"
expect_error "would need about" "$hetnet" train --dim 64 --vision 16 --out "$tmp/big"
# ... and so is one too big for the address space the process is given (ulimit -v: 4 GB; not
# under AddressSanitizer, which reserves terabytes of address space for its shadow memory)
if "$hetnet" info | grep -q "^sanitizers: off"; then
    expect_error "its address-space limit" bash -c 'ulimit -v 4000000 && exec "$0" "$@"' "$hetnet" train --env pcp20 \
        --batch 128 --ppo-epochs 5 --out "$tmp/big"
fi
[ -e "$tmp/big" ] && fail "a refused run left its directory"

"$hetnet" train "${tiny[@]}" --epochs 2 --out "$tmp/run" >/dev/null 2>&1 || fail "the tiny run did not train"
cp -r "$tmp/run" "$tmp/early0"  # a finished 2-epoch run, to resume with odd files
ckpt="$tmp/run/checkpoint.safetensors"
cp "$ckpt" "$tmp/ckpt.copy"

# a dangling symbolic link as --out: one line, nothing made where it points
ln -s "$tmp/nowhere/run" "$tmp/dangling"
expect_error "is a symbolic link to nothing" "$hetnet" train "${tiny[@]}" --epochs 1 --out "$tmp/dangling"
[ -e "$tmp/nowhere" ] && fail "train --out on a dangling link made its target"

# outputs: never an input, never anything but a regular file
expect_error "is the same file as --checkpoint" "$hetnet" eval --checkpoint "$ckpt" --json-out "$ckpt"
ln -s "$ckpt" "$tmp/link.json"
expect_error "is a symbolic link" "$hetnet" eval --checkpoint "$ckpt" --json-out "$tmp/link.json"
cmp -s "$ckpt" "$tmp/ckpt.copy" || fail "eval overwrote its checkpoint"
[ -L "$tmp/link.json" ] || fail "the symlink given as --json-out was replaced"
# an output that cannot be written is refused before the work, not after it: no result line
expect_error "its folder '$tmp/nodir': No such file or directory" "$hetnet" eval --checkpoint "$ckpt" --json-out "$tmp/nodir/e.json"
[ -s "$tmp/out" ] && fail "eval evaluated before refusing a --json-out in a missing folder: $(head -c 200 "$tmp/out")"
expect_error "cannot write '$ckpt/x.csv': Not a directory" "$hetnet" eval-set --env pcp --out "$ckpt/x.csv"
long=$(head -c 300 /dev/zero | tr '\0' 'n')
expect_error "train: --out '$tmp/$long': File name too long" "$hetnet" train "${tiny[@]}" --epochs 1 --out "$tmp/$long"
expect_error "reproduce: --out '$tmp/$long': File name too long" "$hetnet" reproduce --out "$tmp/$long" --envs pp --seeds 1 --methods commnet
expect_error "reproduce: --out '$ckpt/r': Not a directory" "$hetnet" reproduce --out "$ckpt/r" --envs pp --seeds 1 --methods commnet
ln -s loop2 "$tmp/loop1" && ln -s loop1 "$tmp/loop2"
expect_error "train: --out '$tmp/loop1/run': Too many levels of symbolic links" "$hetnet" train "${tiny[@]}" --epochs 1 --out "$tmp/loop1/run"
expect_error "is a FIFO; only regular files are written" "$hetnet" eval-set --env pcp --out "$tmp/fifo"
[ -p "$tmp/fifo" ] || fail "the FIFO given as --out was replaced"
expect_error "is a character device" "$hetnet" eval-set --env pcp --out /dev/null
[ -c /dev/null ] || fail "/dev/null is no longer a device"
if [ -w /dev/full ]; then
    expect_error "cannot write to standard output" sh -c "\"$hetnet\" eval-set --env pcp >/dev/full"
fi

# one writer per run directory: a second one is refused, naming the first's pid
# (10000 epochs: a tiny epoch takes 0.3 ms on an idle machine, and 400 of them ended before
# the kill below could land)
target=10000
"$hetnet" train --resume "$tmp/run" --epochs "$target" --quiet >/dev/null 2>&1 &
bg=$!
wait_for_lock "$tmp/run" "$bg"
expect_error "is in use by another hetnet process (pid $bg)" "$hetnet" train --resume "$tmp/run"
# kill it past its first checkpoint (epoch 10), which records the new target
for _ in $(seq 300); do
    [ "$(wc -l <"$tmp/run/log.csv")" -gt 16 ] && break
    sleep 0.05
done
kill -9 "$bg" 2>/dev/null
wait "$bg" 2>/dev/null
[ "$(wc -l <"$tmp/run/log.csv")" -le "$target" ] || fail "the run ended before it could be killed: the kill is not tested"
# killed mid-run: the lock died with it; stale temp files go; one log row per epoch after resume
: >"$tmp/run/checkpoint.safetensors.tmp-999999"
"$hetnet" train --resume "$tmp/run" --quiet >/dev/null 2>"$tmp/err" || fail "resume after SIGKILL: $(cat "$tmp/err")"
[ -e "$tmp/run/checkpoint.safetensors.tmp-999999" ] && fail "a stale temp file was not removed"
epochs=$(tail -n +2 "$tmp/run/log.csv" | cut -d, -f1 | tr '\n' ' ')
want=$(seq -s ' ' 1 "$target")
[ "$epochs" = "$want " ] || fail "log epochs after kill and resume: '$epochs', expected '$want '"
# the learning curve has one row per checkpoint, none lost to the kill, none twice
curve=$(tail -n +2 "$tmp/run/eval_curve.csv" | cut -d, -f1 | tr '\n' ' ')
[ "$curve" = "2 $(seq -s ' ' 10 10 "$target") " ] || fail "eval_curve epochs after kill and resume: '$curve'"

# a run holds its directory against any other command writing a file into it
cp -r "$tmp/early0" "$tmp/held"
"$hetnet" train --resume "$tmp/held" --epochs 1000000 --quiet >/dev/null 2>&1 &
bg=$!
wait_for_lock "$tmp/held" "$bg"
cp "$tmp/held/config.json" "$tmp/held.config"
expect_error "is in use by another hetnet process (pid $bg)" "$hetnet" eval --env pp --episodes 2 --json-out "$tmp/held/config.json"
expect_error "is in use by another hetnet process (pid $bg)" "$hetnet" eval-set --env pp --episodes 2 --out "$tmp/held/log.csv"
kill -9 "$bg" 2>/dev/null
wait "$bg" 2>/dev/null
head -1 "$tmp/held/log.csv" | grep -q "^epoch," || fail "eval-set replaced the log of a running train"

# a run directory's own files: a FIFO, a symbolic link or a device in their place is refused at
# once on resume (never waited on, never written through), and a lost header is restored
for f in log.csv timing.csv eval_curve.csv; do
    rm -rf "$tmp/odd" && cp -r "$tmp/early0" "$tmp/odd"
    rm "$tmp/odd/$f" && mkfifo "$tmp/odd/$f"
    expect_error "$f': it is a FIFO" timeout 20 "$hetnet" train --resume "$tmp/odd" --epochs 3
    rm "$tmp/odd/$f" && echo "epoch" >"$tmp/outside.csv" && ln -s "$tmp/outside.csv" "$tmp/odd/$f"
    expect_error "$f': it is a symbolic link" "$hetnet" train --resume "$tmp/odd" --epochs 3
    [ "$(cat "$tmp/outside.csv")" = "epoch" ] || fail "a resume wrote through a symlink in place of $f"
done
rm -rf "$tmp/odd" && cp -r "$tmp/early0" "$tmp/odd"
tail -n +2 "$tmp/odd/timing.csv" >"$tmp/odd/t" && mv "$tmp/odd/t" "$tmp/odd/timing.csv"
"$hetnet" train --resume "$tmp/odd" --epochs 3 --quiet >/dev/null 2>"$tmp/err" || fail "resume with a headerless timing.csv: $(cat "$tmp/err")"
[ "$(head -1 "$tmp/odd/timing.csv" | cut -d, -f1-2)" = "epoch,seconds" ] || fail "timing.csv's header was not restored"
[ "$(tail -n +2 "$tmp/odd/timing.csv" | cut -d, -f1 | tr '\n' ' ')" = "1 2 3 " ] || fail "timing rows: $(cat "$tmp/odd/timing.csv")"

# killed before its first checkpoint: --resume starts it over from its config.json
"$hetnet" train "${tiny[@]}" --epochs 3 --out "$tmp/early" >/dev/null 2>&1 || fail "the early run did not train"
cp "$tmp/early/log.csv" "$tmp/early.log"
rm "$tmp/early/checkpoint.safetensors" "$tmp/early/eval.json"
"$hetnet" train --resume "$tmp/early" --quiet >/dev/null 2>"$tmp/err" || fail "resume without a checkpoint: $(cat "$tmp/err")"
grep -q "no checkpoint yet: starting the run over" "$tmp/err" || fail "the start-over was not said"
[ "$(tail -n +2 "$tmp/early/log.csv" | cut -d, -f1 | tr '\n' ' ')" = "1 2 3 " ] || fail "start-over log: $(cat "$tmp/early/log.csv")"
[ -s "$tmp/early/eval.json" ] || fail "the started-over run wrote no eval.json"
cmp -s "$tmp/early/log.csv" "$tmp/early.log" || fail "the started-over run differs from the first one (same seed)"

# a full disk (a 200 KiB tmpfs; needs root): the run stops with one line, the checkpoint stays
# good, a resume on the still-full disk changes nothing, and with room again the run finishes
# with exactly one row per epoch
mkdir -p "$tmp/small"
if [ "$(id -u)" = 0 ] && mount -t tmpfs -o size=200k tmpfs "$tmp/small" 2>/dev/null; then
    trap 'umount "$tmp/small" 2>/dev/null; rm -rf "$tmp"' EXIT  # never leave the mount behind
    expect_error "No space left on device; the last good checkpoint is kept" \
        "$hetnet" train "${tiny[@]}" --epochs 450 --checkpoint-every 1 --out "$tmp/small/run"
    "$hetnet" eval --checkpoint "$tmp/small/run/checkpoint.safetensors" --episodes 5 >/dev/null 2>&1 ||
        fail "the checkpoint left by a full disk does not load"
    rows=$(wc -l <"$tmp/small/run/log.csv")
    "$hetnet" train --resume "$tmp/small/run" --quiet >/dev/null 2>&1 && fail "a resume on a full disk succeeded"
    [ "$(wc -l <"$tmp/small/run/log.csv")" -le "$rows" ] || fail "a failed resume on a full disk added log rows"
    mount -o remount,size=4m "$tmp/small"
    "$hetnet" train --resume "$tmp/small/run" --quiet >/dev/null 2>"$tmp/err" || fail "resume with room: $(cat "$tmp/err")"
    epochs=$(tail -n +2 "$tmp/small/run/log.csv" | cut -d, -f1 | tr '\n' ' ')
    [ "$epochs" = "$(seq -s ' ' 1 450) " ] || fail "log epochs after a full disk: '$epochs'"
    umount "$tmp/small"
else
    echo "skipped the full-disk case: it needs root to mount a small tmpfs"
fi

# a run whose log.csv predates the clip_fraction column gains it on resume (0: one pass per rollout)
"$hetnet" train "${tiny[@]}" --epochs 2 --checkpoint-every 1 --out "$tmp/old" >/dev/null 2>&1 || fail "the tiny run did not train"
cut -d, -f1-10 "$tmp/old/log.csv" >"$tmp/old.log" && mv "$tmp/old.log" "$tmp/old/log.csv"
"$hetnet" train --resume "$tmp/old" --epochs 3 --quiet >/dev/null 2>"$tmp/err" || fail "resume of an old log: $(cat "$tmp/err")"
head -1 "$tmp/old/log.csv" | grep -q ',grad_norm,clip_fraction$' || fail "old log's header: $(head -1 "$tmp/old/log.csv")"
[ "$(tail -n +2 "$tmp/old/log.csv" | awk -F, '{print NF}' | sort -u)" = "11" ] || fail "old log rows: $(cat "$tmp/old/log.csv")"
[ "$(tail -n +2 "$tmp/old/log.csv" | cut -d, -f1 | tr '\n' ' ')" = "1 2 3 " ] || fail "old log epochs: $(cat "$tmp/old/log.csv")"

# a run's config.json cut short or replaced: the resume says so instead of forgetting the
# run's evaluation settings; moved away, the resume goes on from the checkpoint
"$hetnet" train "${tiny[@]}" --epochs 2 --out "$tmp/cj" >/dev/null 2>&1 || fail "cj run"
head -c 40 "$tmp/cj/config.json" >"$tmp/cut.json" && cp "$tmp/cut.json" "$tmp/cj/config.json"
expect_error "config.json' is not valid JSON (at byte" "$hetnet" train --resume "$tmp/cj" --epochs 3 --quiet
echo '[1, 2]' >"$tmp/cj/config.json"
expect_error "config.json' is not a JSON object; restore it" "$hetnet" train --resume "$tmp/cj" --epochs 3 --quiet
mv "$tmp/cj/config.json" "$tmp/cj.json"
"$hetnet" train --resume "$tmp/cj" --epochs 3 --quiet >/dev/null 2>&1 || fail "a resume without config.json should go on"

if [ "$fails" -eq 0 ]; then echo "all file checks passed"; fi
exit "$fails"
