#!/usr/bin/env bash
# train -> files -> resume -> eval --checkpoint, end to end on a tiny task.
set -eu
hetnet="$1"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
small=(--env pp --dim 3 --vision 1 --predators 1 --max-steps 10 --hidden 8 --heads 2 --head-dim 4 --batch 4 --updates 2 --eval-episodes 10 --quiet)
# `! grep` does not stop a `set -e` script; this does: PATTERN FILE must not match
absent() { if grep -q "$@"; then echo "FAIL: found '$1' in $2" >&2; exit 1; fi; }
"$hetnet" train "${small[@]}" --epochs 2 --out "$tmp/run" >/dev/null
for f in config.json log.csv timing.csv checkpoint.safetensors curve.svg eval.json; do
    [ -s "$tmp/run/$f" ] || { echo "missing $f"; exit 1; }
done
[ "$(wc -l <"$tmp/run/log.csv")" -eq 3 ] || { echo "log.csv should have a header and 2 rows"; exit 1; }
"$hetnet" train --resume "$tmp/run" --epochs 3 --quiet >/dev/null
[ "$(wc -l <"$tmp/run/log.csv")" -eq 4 ] || { echo "resume should add one row"; exit 1; }
grep -q '"epochs": "3"' "$tmp/run/config.json" || { echo "config.json should record the extended target"; exit 1; }
grep -q '"resumed_from_epoch": 2' "$tmp/run/config.json" || { echo "config.json should record the resume"; exit 1; }
grep -q '"episodes": 10' "$tmp/run/eval.json" || { echo "a resume should keep the run's --eval-episodes"; exit 1; }
# a row written after the last checkpoint (the run was killed before the next one) is dropped on resume
echo "4,0,0,0,0,0,0,0,0,0" >>"$tmp/run/log.csv"
"$hetnet" train --resume "$tmp/run" --epochs 4 --quiet >/dev/null
[ "$(grep -c '^4,' "$tmp/run/log.csv")" -eq 1 ] || { echo "resume should replace the rows after the checkpoint"; exit 1; }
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
if ls "$tmp/nan" | grep -q tmp; then echo "FAIL: a diverging run left a temporary file"; exit 1; fi
# --init-from: a binary model starts from a real-valued run's matching parameters, and says so
"$hetnet" train "${small[@]}" --epochs 1 --message-bits 4 --init-from "$tmp/run/checkpoint.safetensors" --out "$tmp/warm" 2>"$tmp/warm.err" >/dev/null
grep -q "^initialised [0-9]* of [0-9]* tensors .*not in it: hetnet.gat0.P.bits.encoder.W" "$tmp/warm.err" ||
    { echo "--init-from should say what it copied: $(cat "$tmp/warm.err")"; exit 1; }
grep -q "\"init_from\": \"$tmp/run/checkpoint.safetensors\"" "$tmp/warm/config.json"
"$hetnet" train --resume "$tmp/warm" --epochs 2 --quiet >/dev/null
[ "$(wc -l <"$tmp/warm/log.csv")" -eq 3 ]
# a curriculum: the 3 x 3 run starts a 4 x 4 one, its observation encoders' rows mapped
"$hetnet" train "${small[@]:0:2}" --dim 4 "${small[@]:4}" --epochs 1 --init-from "$tmp/run/checkpoint.safetensors" --out "$tmp/bigger" 2>"$tmp/bigger.err" >/dev/null
grep -q "rows mapped from the other game's observations: hetnet.P.encoder.W (117x8) -> (180x8)" "$tmp/bigger.err" ||
    { echo "--init-from should map the encoders' rows across grid sizes: $(cat "$tmp/bigger.err")"; exit 1; }
# FireCommander through the same trainer: train, resume bit for bit, evaluate, render
fc=(--env fc --max-steps 12 --no-lr-decay --no-entropy-decay --hidden 8 --heads 2 --head-dim 4 --batch 4 --updates 2 --eval-episodes 5 --reward-scale 0.01 --quiet)
"$hetnet" train "${fc[@]}" --epochs 2 --out "$tmp/fc" >/dev/null
"$hetnet" train --resume "$tmp/fc" --epochs 3 --quiet >/dev/null
"$hetnet" train "${fc[@]}" --epochs 3 --out "$tmp/fc3" >/dev/null
cmp "$tmp/fc/log.csv" "$tmp/fc3/log.csv" || { echo "an fc resume should continue the run exactly"; exit 1; }
# a resume without --threads keeps the run's own count (the batch is split one slice per thread)
"$hetnet" train "${fc[@]}" --epochs 2 --threads 1 --out "$tmp/fc1" >/dev/null
"$hetnet" train --resume "$tmp/fc1" --epochs 3 --quiet >/dev/null
"$hetnet" train "${fc[@]}" --epochs 3 --threads 1 --out "$tmp/fc13" >/dev/null
cmp "$tmp/fc1/log.csv" "$tmp/fc13/log.csv" || { echo "a resume should keep the run's thread count"; exit 1; }
grep -q '"threads": 1,' "$tmp/fc1/config.json"
grep -q '"env.game": "fire"' "$tmp/fc/config.json"
"$hetnet" eval --checkpoint "$tmp/fc/checkpoint.safetensors" --episodes 5 --json | grep -q '"env": "fc"'
"$hetnet" render --checkpoint "$tmp/fc/checkpoint.safetensors" --episode 1 | grep -q "burning"
# the start sets: ours, the published ones and a file give their own episodes
"$hetnet" eval --env pcp --policy search --starts published --json | grep -q '"episodes": 100'
"$hetnet" eval --env pcp --policy oracle --starts published --json | grep -q '"avg_steps": 5.77'
"$hetnet" eval-set --env pcp --episodes 7 --out "$tmp/seven.csv"
"$hetnet" eval --env pcp --policy oracle --starts "$tmp/seven.csv" --json | grep -q '"episodes": 7'
"$hetnet" render --env pcp --policy search --starts published --episode 99 | grep -q "episode 99 of published"
# the ablation is a model of its own
"$hetnet" train --env pcp --hidden 8 --heads 2 --head-dim 4 --batch 2 --updates 1 --eval-episodes 5 --quiet --epochs 1 --no-comm --out "$tmp/nocomm" >/dev/null
grep -q '"comm": "0"' "$tmp/nocomm/config.json"
grep -q 'no communication' "$tmp/nocomm/eval.json"
# --hidden sizes the baselines too
"$hetnet" train --env pcp --model commnet --hidden 16 --batch 2 --updates 1 --eval-episodes 5 --quiet --epochs 1 --out "$tmp/cn" >/dev/null
grep -q '"commnet_hidden": "16"' "$tmp/cn/config.json"
# reproduce: two runs at once, a table on both start sets; a re-run skips the finished runs
tiny_recipe=(--envs pcp --methods hetnet-per-class,hetnet-no-comm --seeds 1 --updates 1 --batch 2 --hidden 8 --heads 2 --head-dim 4 --eval-episodes 5)
tiny=("${tiny_recipe[@]}" --epochs 1)
"$hetnet" reproduce "${tiny[@]}" --jobs 2 --out "$tmp/repro" >/dev/null 2>"$tmp/repro.err"
for f in table.md results.json runs.csv curves_pcp.svg reproduce.json pcp/hetnet-per-class/seed1/result.csv; do
    [ -s "$tmp/repro/$f" ] || { echo "reproduce: missing $f"; exit 1; }
done
grep -q "The published starts" "$tmp/repro/table.md"
grep -q "search team" "$tmp/repro/table.md"
# one seed has no spread: a bare value, never "+- 0.00 (se 0.00)"
absent "(se 0.00)" "$tmp/repro/table.md"
grep -Eq '^\| HetNet, per-class critic \| -?[0-9]+\.[0-9]{2} \| [0-9]+\.[0-9]{2} \|' "$tmp/repro/table.md"
[ "$(grep -c '^pcp,' "$tmp/repro/runs.csv")" -eq 4 ]  # 2 runs x 2 start sets
# a result.csv edited out of range (or another run's) is not taken as finished: that run is finished again
cp -r "$tmp/repro" "$tmp/repro_edit"
sed -i 's/^\(pcp,hetnet-no-comm,1,ours,[0-9]*\),[0-9.]*,/\1,1e300,/' "$tmp/repro_edit/pcp/hetnet-no-comm/seed1/result.csv"
"$hetnet" reproduce "${tiny[@]}" --out "$tmp/repro_edit" >/dev/null 2>"$tmp/edit.err"
grep -q "hetnet-no-comm/seed1/result.csv is cut, edited or another run's" "$tmp/edit.err" ||
    { echo "an edited result.csv was taken: $(cat "$tmp/edit.err")"; exit 1; }
grep -q "1 finished before" "$tmp/edit.err"
absent "e+300" "$tmp/repro_edit/table.md"
# FireCommander in reproduce: our set only (it has no published one), its own reference teams
"$hetnet" reproduce --envs fc --methods hetnet-no-comm --seeds 1 --updates 1 --batch 2 --hidden 8 --heads 2 \
    --head-dim 4 --eval-episodes 3 --epochs 1 --reward-scale 0.01 --out "$tmp/repro_fc" >/dev/null 2>"$tmp/fc.err" ||
    { echo "reproduce --envs fc failed: $(cat "$tmp/fc.err")"; exit 1; }
grep -q "first 3 of env/eval_sets/fc_5x5.csv" "$tmp/repro_fc/table.md"
absent "The published starts" "$tmp/repro_fc/table.md"
absent "oracle" "$tmp/repro_fc/table.md"
[ "$(grep -c '^fc,' "$tmp/repro_fc/runs.csv")" -eq 1 ]  # one run x one start set
absent "(published)" "$tmp/fc.err"
"$hetnet" reproduce "${tiny[@]}" --jobs 2 --out "$tmp/repro" >/dev/null 2>"$tmp/again.err"
grep -q "(2 finished before)" "$tmp/again.err"
absent "start " "$tmp/again.err"
if "$hetnet" reproduce "${tiny_recipe[@]}" --epochs 2 --out "$tmp/repro" >/dev/null 2>"$tmp/other.err"; then
    echo "reproduce into a folder of other settings should fail"; exit 1
fi
grep -q "'epochs' is 1 there, 2 here" "$tmp/other.err" || { echo "the refusal names the setting: $(cat "$tmp/other.err")"; exit 1; }
if "$hetnet" reproduce "${tiny[@]}" --ppo-epochs 2 --out "$tmp/repro" >/dev/null 2>"$tmp/other.err"; then
    echo "reproduce with PPO into a folder made without it should fail"; exit 1
fi
grep -q "'ppo_epochs' is 1 there, 2 here" "$tmp/other.err" || { echo "the refusal names PPO: $(cat "$tmp/other.err")"; exit 1; }
# a reproduction from before PPO's settings existed (its recipe lacks them) ran at their
# defaults: the same recipe as one pass per rollout now, and a different one from PPO
grep -q '"ppo_epochs": "1"' "$tmp/repro/reproduce.json" || { echo "reproduce.json lacks PPO's settings"; exit 1; }
mkdir -p "$tmp/old" && cp "$(dirname "$0")/../docs/results/paper_budget/reproduce.json" "$tmp/old/"
absent ppo "$tmp/old/reproduce.json"
if "$hetnet" reproduce --out "$tmp/old" --table-only --envs pp --seeds 1 --ppo-epochs 5 >/dev/null 2>&1; then
    echo "a pre-PPO reproduction folder was taken for a PPO one"; exit 1
fi
"$hetnet" reproduce --out "$tmp/old" --table-only --envs pp --seeds 1 >/dev/null 2>"$tmp/old.err" ||
    { echo "a pre-PPO reproduction folder was refused: $(cat "$tmp/old.err")"; exit 1; }
# binary messages: trained, evaluated with sampled and with deterministic bits, the bandwidth counted
small=(--updates 1 --batch 2 --hidden 8 --heads 2 --head-dim 4 --eval-episodes 5 --epochs 1)
"$hetnet" train "${small[@]}" --env pcp --message-bits 4 --quiet --out "$tmp/bits" >/dev/null 2>&1
"$hetnet" eval --checkpoint "$tmp/bits/checkpoint.safetensors" --episodes 5 >"$tmp/bits.out"
grep -q "messages 4 bits (gumbel), sampled bits: 8.0 bits per agent per step" "$tmp/bits.out" ||
    { echo "eval does not count the bits: $(cat "$tmp/bits.out")"; exit 1; }
"$hetnet" eval --checkpoint "$tmp/bits/checkpoint.safetensors" --episodes 5 --greedy-bits --json >"$tmp/bits.json"
grep -q '"messages": "4 bits (gumbel), deterministic bits"' "$tmp/bits.json"
grep -q '"bits_per_agent_step": 8' "$tmp/bits.json"
grep -q '"bandwidth_ratio"' "$tmp/bits/eval.json"
"$hetnet" reproduce "${small[@]:0:12}" --epochs 2 --envs pcp --seeds 1 --methods hetnet-per-class-b4,commnet-b4-ste,hetnet-per-class-b4-relaxed,hetnet-per-class-b4-warm1,hetnet-per-class-b4-last0,hetnet-per-class-b4-dec8 --out "$tmp/repro_bits" >/dev/null 2>&1
grep -q "HetNet, per-class critic, 4 bits (gumbel)" "$tmp/repro_bits/table.md"
grep -q "CommNet, 4 bits (ste)" "$tmp/repro_bits/table.md"
grep -q "HetNet, per-class critic, 4 bits (relaxed)" "$tmp/repro_bits/table.md"
# a width per layer: the last layer real-valued
grep -q "HetNet, per-class critic, 4 bits, the last layer real-valued (gumbel)" "$tmp/repro_bits/table.md"
grep -q '"last_layer_bits": "0"' "$tmp/repro_bits/pcp/hetnet-per-class-b4-last0/seed1/config.json"
# a warm method: the real-valued model for the first epochs, then the bits from its parameters
grep -q "HetNet, per-class critic, 4 bits (gumbel), the last 1 epochs after real-valued ones" "$tmp/repro_bits/table.md"
grep -q '"init_from": ".*/pcp/hetnet-per-class-first1/seed1/checkpoint.safetensors"' "$tmp/repro_bits/pcp/hetnet-per-class-b4-warm1/seed1/config.json"
[ "$(tail -n +2 "$tmp/repro_bits/pcp/hetnet-per-class-first1/seed1/log.csv" | wc -l)" -eq 1 ]
grep -q "bits per agent-step" "$tmp/repro_bits/table.md"
# a decoder per method (-decH): its row says so, its run has it, the method without it has none
grep -q "HetNet, per-class critic, 4 bits (gumbel, MLP decoder of 8)" "$tmp/repro_bits/table.md"
grep -q '"bit_decoder_hidden": "8"' "$tmp/repro_bits/pcp/hetnet-per-class-b4-dec8/seed1/config.json"
absent '"bit_decoder_hidden"' "$tmp/repro_bits/pcp/hetnet-per-class-b4/seed1/config.json"
# a warm method's first stage is real-valued on every layer, whatever the bit options
"$hetnet" reproduce "${small[@]:0:12}" --epochs 2 --envs pcp --seeds 1 --methods hetnet-per-class-b0-last4-warm1 --bit-decoder-hidden 8 --bit-stop-gradient --out "$tmp/repro_warm" >/dev/null 2>&1
grep -q '"last_layer_bits": "-1"' "$tmp/repro_warm/pcp/hetnet-per-class-first1/seed1/config.json"
grep -q '"message_bits": "0"' "$tmp/repro_warm/pcp/hetnet-per-class-first1/seed1/config.json"
absent '"bit_decoder_hidden"\|"bit_stop_gradient"' "$tmp/repro_warm/pcp/hetnet-per-class-first1/seed1/config.json"
grep -q '"bit_decoder_hidden": "8"' "$tmp/repro_warm/pcp/hetnet-per-class-b0-last4-warm1/seed1/config.json"
grep -q '"last_layer_bits": "4"' "$tmp/repro_warm/pcp/hetnet-per-class-b0-last4-warm1/seed1/config.json"
# the decoder and stop-gradient options reach only the HetNet methods whose layers they act on
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods commnet-b4,hetnet-per-class-b4,hetnet-per-class-b4-last0 --bit-decoder-hidden 8 --bit-stop-gradient --out "$tmp/repro_dec" >/dev/null 2>&1
grep -q '"bit_decoder_hidden": "8"' "$tmp/repro_dec/pcp/hetnet-per-class-b4/seed1/config.json"
grep -q '"bit_stop_gradient": "1"' "$tmp/repro_dec/pcp/hetnet-per-class-b4/seed1/config.json"
grep -q '"bit_decoder_hidden": "8"' "$tmp/repro_dec/pcp/hetnet-per-class-b4-last0/seed1/config.json"
absent '"bit_stop_gradient"' "$tmp/repro_dec/pcp/hetnet-per-class-b4-last0/seed1/config.json"
absent '"bit_decoder_hidden"\|"bit_stop_gradient"' "$tmp/repro_dec/pcp/commnet-b4/seed1/config.json"
grep -q "MLP of 8 hidden units" "$tmp/repro_dec/table.md"
# -dec8 is --bit-decoder-hidden 8 for one method: the same run, loss for loss
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class-b4-dec8 --bit-stop-gradient --out "$tmp/repro_dec8" >/dev/null 2>&1
cmp "$tmp/repro_dec/pcp/hetnet-per-class-b4/seed1/log.csv" "$tmp/repro_dec8/pcp/hetnet-per-class-b4-dec8/seed1/log.csv"
# the bits' entropy penalty: shown as training goes, recorded where it applies, absent where not
"$hetnet" train "${small[@]}" --env pcp --message-bits 4 --bit-entropy-coef 0.5 --out "$tmp/bits_ent" >/dev/null 2>"$tmp/bits_ent.err"
grep -q "| bit entropy 0\.[0-9]* |" "$tmp/bits_ent.err" || { echo "no bit entropy in the progress: $(cat "$tmp/bits_ent.err")"; exit 1; }
grep -q '"bit_entropy_coef": "0.5"' "$tmp/bits_ent/config.json"
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class,hetnet-per-class-b4 --bit-entropy-coef 0.5 --out "$tmp/repro_ent" >/dev/null 2>&1
grep -q '"bit_entropy_coef": "0.5"' "$tmp/repro_ent/pcp/hetnet-per-class-b4/seed1/config.json"
if grep -q bit_entropy_coef "$tmp/repro_ent/pcp/hetnet-per-class/seed1/config.json"; then
    echo "the real-valued method of a --bit-entropy-coef reproduction was given the penalty"; exit 1
fi
grep -q '"bit_entropy_coef": "0.5"' "$tmp/repro_ent/reproduce.json"
grep -q "its weight rising from 0 to 0.5 over the run (\`--bit-entropy-coef\`)" "$tmp/repro_ent/table.md" ||
    { echo "the table does not state the bits' entropy weight"; exit 1; }
if grep -q 'gumbel-tau' "$tmp/repro_ent/table.md"; then echo "the table names a temperature it was not given"; exit 1; fi
# a Gumbel-Softmax temperature other than 1 is stated in the table
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class-b4 --gumbel-tau 0.5 --out "$tmp/repro_tau" >/dev/null 2>&1
grep -q "The Gumbel-Softmax bits are trained at temperature 0.5 (\`--gumbel-tau\`; 1 by default)." "$tmp/repro_tau/table.md" ||
    { echo "the table does not state the temperature"; exit 1; }
grep -q '"gumbel_tau": "0.5"' "$tmp/repro_tau/pcp/hetnet-per-class-b4/seed1/config.json"
# a curriculum: two smaller grids before each run, each stage from the last one's checkpoint
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class,commnet --curriculum 3:10:2,4:10:1 --out "$tmp/repro_cur" >/dev/null 2>&1
for m in hetnet-per-class commnet; do
    [ "$(tail -n +2 "$tmp/repro_cur/pcp/$m-curriculum/seed1/stage0/log.csv" | wc -l)" -eq 2 ]
    grep -q '"env.dim": "4"' "$tmp/repro_cur/pcp/$m-curriculum/seed1/stage1/config.json"
    grep -q "\"init_from\": \".*/pcp/$m-curriculum/seed1/stage0/checkpoint.safetensors\"" "$tmp/repro_cur/pcp/$m-curriculum/seed1/stage1/config.json"
    grep -q "\"init_from\": \".*/pcp/$m-curriculum/seed1/stage1/checkpoint.safetensors\"" "$tmp/repro_cur/pcp/$m/seed1/config.json"
done
grep -q "Before each run, a curriculum (\`--curriculum 3:10:2,4:10:1\`)" "$tmp/repro_cur/table.md"
grep -q '"curriculum": "3:10:2,4:10:1"' "$tmp/repro_cur/reproduce.json"
# progress: every --progress-every seconds a line per run under way, naming its stage, from its log.csv
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class --curriculum 3:10:1500 --progress-every 0.1 --out "$tmp/repro_progress" >/dev/null 2>"$tmp/progress.err"
grep -Eq '^  \.\.\.    pcp HetNet, per-class critic seed 1, stage 1 of 1 \(3x3\): epoch [0-9]+/1500, [0-9]+\.[0-9]{2} steps, [0-9]+% finished; run ([0-9]+h)?[0-9]+m[0-9]{2}s$' "$tmp/progress.err" ||
    { echo "reproduce --progress-every printed no progress line: $(cat "$tmp/progress.err")"; exit 1; }
# the epochs it names are rows of that stage's log.csv, and they rise
grep -o 'epoch [0-9]*/1500' "$tmp/progress.err" | sed 's|epoch ||; s|/1500||' > "$tmp/progress.epochs"
sort -n -c "$tmp/progress.epochs" || { echo "progress epochs do not rise: $(cat "$tmp/progress.epochs")"; exit 1; }
while read -r e; do grep -q "^$e," "$tmp/repro_progress/pcp/hetnet-per-class-curriculum/seed1/stage0/log.csv" || { echo "progress names epoch $e, not in the stage's log.csv"; exit 1; }; done < "$tmp/progress.epochs"
# the default (300 s) prints none in a short run, and it is not part of the recipe: a re-run with another value is accepted
"$hetnet" reproduce "${small[@]:0:12}" --epochs 1 --envs pcp --seeds 1 --methods hetnet-per-class --curriculum 3:10:1500 --out "$tmp/repro_progress" >/dev/null 2>"$tmp/progress2.err" ||
    { echo "reproduce refused another --progress-every: $(cat "$tmp/progress2.err")"; exit 1; }
if grep -q '^  \.\.\.' "$tmp/progress2.err"; then echo "a finished folder printed progress"; exit 1; fi
echo "train, resume, config files, start sets, the ablation, reproduce, eval and binary messages work"
