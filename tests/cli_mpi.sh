#!/usr/bin/env bash
# mpirun -np 2: data-parallel training equals one process, resumes with any rank count,
# stops in bounded time when a rank hangs or dies; sweeps share runs over ranks.
set -u
hetnet="$1"
source "$(dirname "$0")/cli_lib.sh"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1  # CI runs as root
export OMPI_MCA_rmaps_base_oversubscribe=1                        # 2 ranks on any machine
mpi=(mpirun -q -np 2)
small=(--env pcp --hidden 16 --heads 2 --head-dim 4 --batch 8 --updates 2 --eval-episodes 10 --quiet)

# 1. two processes of one thread = one process of two threads, bit for bit: the same worlds,
#    the same shards, and a + b == b + a (the gradient sum of two ranks has no other order)
"${mpi[@]}" "$hetnet" train "${small[@]}" --epochs 3 --threads 1 --out "$tmp/np2" >/dev/null 2>"$tmp/np2.err" ||
    fail "mpirun -np 2 train failed: $(head -c 600 "$tmp/np2.err")"
"$hetnet" train "${small[@]}" --epochs 3 --threads 2 --out "$tmp/t2" >/dev/null
cmp -s "$tmp/np2/checkpoint.safetensors" "$tmp/t2/checkpoint.safetensors" ||
    fail "2 ranks x 1 thread and 1 process x 2 threads should write the same checkpoint"
cmp -s "$tmp/np2/log.csv" "$tmp/t2/log.csv" || fail "the two should log the same epochs"
cmp -s "$tmp/np2/eval.json" "$tmp/t2/eval.json" || fail "the two should evaluate the same"
grep -q '"processes": 2' "$tmp/np2/config.json" || fail "config.json should record 2 processes"
grep -q "2 processes x 1 thread," "$tmp/np2.err" || fail "the first line should say 2 processes"

# without --threads, the ranks on one machine share its cores (never each rank all of them)
"${mpi[@]}" "$hetnet" train "${small[@]}" --epochs 1 --out "$tmp/share" >/dev/null 2>&1 || fail "mpirun train without --threads failed"
cores=$(nproc)
share=$((cores / 2 > 0 ? cores / 2 : 1))
grep -q "\"threads\": $share," "$tmp/share/config.json" || fail "2 ranks on $cores cores should take $share thread(s) each: $(grep threads "$tmp/share/config.json")"

# 2. resume with another number of ranks: 2 -> 1 process, and 1 -> 2, continue the same run
cp -r "$tmp/np2" "$tmp/np2b"
"$hetnet" train --resume "$tmp/np2" --epochs 4 --threads 2 --quiet >/dev/null
"${mpi[@]}" "$hetnet" train --resume "$tmp/t2" --epochs 4 --threads 1 --quiet >/dev/null 2>&1 || fail "mpirun resume failed"
cmp -s "$tmp/np2/checkpoint.safetensors" "$tmp/t2/checkpoint.safetensors" ||
    fail "a run resumed with 1 process and one resumed with 2 should agree"
# without --threads, one process takes the run's 2 slices (2 ranks x 1 thread) as 2 threads
"$hetnet" train --resume "$tmp/np2b" --epochs 4 --quiet >/dev/null
cmp -s "$tmp/np2/checkpoint.safetensors" "$tmp/np2b/checkpoint.safetensors" ||
    fail "a 2-rank run resumed in one process without --threads should continue on 2 slices"

# 3. a hung rank (stopped with SIGSTOP) stops the job within the timeout, naming it; the last
#    checkpoint is intact and --resume continues from it
rank_pid() {  # the pid of rank $1 of the job training into $2
    local p
    for p in $(pgrep -f -- "--out $2"); do
        tr '\0' '\n' <"/proc/$p/environ" 2>/dev/null | grep -qx "OMPI_COMM_WORLD_RANK=$1" && { echo "$p"; return; }
    done
}
ended() {  # waits up to 30 s for job $1 to end; kills it and fails when it does not
    local _
    for _ in $(seq 60); do kill -0 "$1" 2>/dev/null || return 0; sleep 0.5; done
    kill -9 "$1"
    return 1
}
long=("${small[@]}" --epochs 150 --threads 1 --checkpoint-every 1 --mpi-timeout 2)
"${mpi[@]}" "$hetnet" train "${long[@]}" --out "$tmp/hang" >/dev/null 2>"$tmp/hang.err" &
job=$!
for _ in $(seq 100); do [ -s "$tmp/hang/checkpoint.safetensors" ] && break; sleep 0.2; done
pid=$(rank_pid 1 "$tmp/hang")
[ -n "$pid" ] && kill -STOP "$pid"
start=$SECONDS
if ! ended $job; then
    fail "a stopped rank should end the job within 30 s"
    [ -n "$pid" ] && kill -9 "$pid"
else
    wait $job && fail "a job with a stopped rank should exit non-zero"
    grep -q "rank 1 did not reach" "$tmp/hang.err" || fail "the message should name rank 1: $(head -c 600 "$tmp/hang.err")"
    echo "hung rank: the job stopped $((SECONDS - start)) s after the rank did"
fi
[ -n "$pid" ] && kill -9 "$pid" 2>/dev/null
"$hetnet" eval --checkpoint "$tmp/hang/checkpoint.safetensors" --episodes 5 >/dev/null ||
    fail "the last checkpoint should still load"
"${mpi[@]}" "$hetnet" train --resume "$tmp/hang" --quiet >/dev/null 2>&1 || fail "the stopped job should resume"
[ "$(tail -n 1 "$tmp/hang/log.csv" | cut -d, -f1)" = 150 ] || fail "the resumed job should reach its last epoch"

# 3b. a rank stopped while the job starts (inside MPI's start-up, which has no deadline of its
#     own): the start-up watchdog ends the job within the timeout
"${mpi[@]}" "$hetnet" train "${long[@]}" --out "$tmp/early" >/dev/null 2>"$tmp/early.err" &
job=$!
pid=""
for _ in $(seq 500); do pid=$(rank_pid 1 "$tmp/early"); [ -n "$pid" ] && break; sleep 0.01; done
[ -n "$pid" ] && kill -STOP "$pid"
if ! ended $job; then
    fail "a rank stopped during start-up should end the job within 30 s"
else
    wait $job && fail "a job whose rank stopped during start-up should exit non-zero"
    grep -q "did not complete within 2 s\|did not reach" "$tmp/early.err" ||
        fail "the message should say the job did not start: $(head -c 600 "$tmp/early.err")"
fi
[ -n "$pid" ] && kill -9 "$pid" 2>/dev/null

# 4. a rank that dies (SIGKILL): the launcher stops the job and names the rank
mpirun -np 2 "$hetnet" train "${long[@]}" --out "$tmp/dead" >"$tmp/dead.out" 2>&1 &  # no -q: its report
job=$!
for _ in $(seq 100); do [ -s "$tmp/dead/checkpoint.safetensors" ] && break; sleep 0.2; done
pid=$(rank_pid 1 "$tmp/dead")
[ -n "$pid" ] && kill -9 "$pid"
if ! ended $job; then
    fail "a killed rank should end the job within 30 s"
else
    wait $job && fail "a job with a killed rank should exit non-zero"
    grep -q "rank 1" "$tmp/dead.out" || fail "the launcher should name rank 1: $(head -c 600 "$tmp/dead.out")"
fi

# 5. bad input under mpirun: one message (rank 0's), a non-zero exit, for argument and job errors
expect_error "smaller than the job's 2 processes" "${mpi[@]}" "$hetnet" train --env pcp --batch 1 --out "$tmp/b1"
[ -e "$tmp/b1" ] && fail "a refused run should leave no directory"
expect_error "already exists and is not empty" "${mpi[@]}" "$hetnet" train "${small[@]}" --out "$tmp/np2"
expect_error "nope not in" "${mpi[@]}" "$hetnet" train --env nope --out "$tmp/x"

# 6. a sweep: the runs are shared out over the ranks; the root writes the table; a re-run
#    skips the finished runs
sweep=(reproduce --out "$tmp/sweep" --envs pp --methods commnet,hetnet-per-class --seeds 2 --epochs 1 --updates 1
       --batch 2 --hidden 8 --eval-episodes 5)
"${mpi[@]}" "$hetnet" "${sweep[@]}" >/dev/null 2>"$tmp/sweep.err" || fail "mpirun reproduce failed: $(head -c 600 "$tmp/sweep.err")"
[ "$(grep -c 'start' "$tmp/sweep.err")" -eq 4 ] || fail "4 runs should start: $(cat "$tmp/sweep.err")"
grep -q "on rank 1" "$tmp/sweep.err" || fail "rank 1 should train some of the runs"
grep -q "on rank 0" "$tmp/sweep.err" || fail "rank 0 should train some of the runs"
[ -s "$tmp/sweep/table.md" ] || fail "the root should write table.md"
[ "$(tail -n +2 "$tmp/sweep/runs.csv" | wc -l)" -eq 8 ] || fail "runs.csv should hold 4 runs x 2 start sets"
"${mpi[@]}" "$hetnet" "${sweep[@]}" >/dev/null 2>"$tmp/sweep2.err" || fail "the re-run failed"
grep -q "(4 finished before)" "$tmp/sweep2.err" || fail "a re-run should skip the finished runs: $(cat "$tmp/sweep2.err")"
grep -q "start" "$tmp/sweep2.err" && fail "a re-run should train nothing"

[ "$fails" -eq 0 ] && echo "mpi: all checks passed"
exit $((fails > 0))
