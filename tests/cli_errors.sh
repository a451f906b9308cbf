#!/usr/bin/env bash
# The command line refuses bad input with one clear line on stderr and a
# non-zero exit, and never overwrites a run directory. Usage: cli_errors.sh HETNET
set -u
hetnet="$1"
source "$(dirname "$0")/cli_lib.sh"
expect_error "not in {commnet,hetnet,ic3net}" "$hetnet" train --model foo --out "$tmp/a"
expect_error "not in {centralized,per-agent,per-class}" "$hetnet" train --critic none --out "$tmp/a"
expect_error "xyz not in {pp,pcp,pp10,pcp10,pp20,pcp20,fc}" "$hetnet" eval --env xyz
expect_error "pcp30 not in {pp,pcp,pp10,pcp10,pp20,pcp20,fc}" "$hetnet" reproduce --out "$tmp/r30" --envs pcp30
expect_error "episodes" "$hetnet" eval --episodes 0
# an option error is one line, the program's name first (no second line pointing at --help)
[ "$("$hetnet" eval --env xyz 2>&1 >/dev/null)" = "hetnet: --env: xyz not in {pp,pcp,pp10,pcp10,pp20,pcp20,fc}" ] ||
    fail "an option error should be one line: $("$hetnet" eval --env xyz 2>&1)"
# FireCommander: the grid's options and its oracle are refused by name, and the other way round
expect_error "--reward is the grid world's, not FireCommander's" "$hetnet" eval --env fc --reward mixed
expect_error "--capture-vision is the grid world's" "$hetnet" train --env fc --capture-vision 1 --out "$tmp/a"
expect_error "--fires is FireCommander's (--env fc)" "$hetnet" eval --env pcp --fires 2
expect_error "the fire game's reference policies are search, random" "$hetnet" eval --env fc --policy oracle
expect_error "agents + fires" "$hetnet" eval --env fc --fires 30
expect_error "the fire game has no published start set" "$hetnet" eval --env fc --starts published
# a start file of another game: its columns name what this game's rows hold
expect_error "pcp_5x5.csv: line 2: 9 columns, expected 47 (episode, then the 46 numbers of a fire start: P0_row .. fire_seed)" "$hetnet" eval --env fc --starts "$(dirname "$0")/../env/eval_sets/pcp_5x5.csv"
expect_error "fc_5x5.csv: line 2: 47 columns, expected 9" "$hetnet" eval --env pcp --starts "$(dirname "$0")/../env/eval_sets/fc_5x5.csv"
expect_error "agents + prey must fit" "$hetnet" train --predators 30 --out "$tmp/a"
mkdir -p "$tmp/full" && echo keep >"$tmp/full/precious.txt"
expect_error "already exists and is not empty" "$hetnet" train --out "$tmp/full" --epochs 1
grep -q keep "$tmp/full/precious.txt" || { echo "FAIL: the existing directory was touched"; fails=$((fails + 1)); }
expect_error "nothing to resume" "$hetnet" train --resume "$tmp/none"
printf 'garbage' >"$tmp/bad.safetensors"
expect_error "too short to be a safetensors file" "$hetnet" eval --checkpoint "$tmp/bad.safetensors"
expect_error "File does not exist" "$hetnet" eval --checkpoint "$tmp/missing.safetensors"
# start files: every kind of bad row is named by file, line and column
printf 'episode,prey_row,prey_col,P0_row,P0_col,P1_row,P1_col,A0_row,A0_col\n0,1,1,2,2,3,3\n' >"$tmp/cols.csv"
expect_error "cols.csv: line 2: 7 columns, expected 9" "$hetnet" eval --env pcp --starts "$tmp/cols.csv"
printf '0,1,1,2,2,3,3,4,x\n' >"$tmp/nan.csv"
expect_error "nan.csv: line 1, column 9: 'x' is not a finite number" "$hetnet" eval --env pcp --starts "$tmp/nan.csv"
printf '0,1,1,2,2,3,3,4,5\n' >"$tmp/out.csv"
expect_error "out.csv: line 1, column 9: 5 is outside the 5x5 grid" "$hetnet" eval --env pcp --starts "$tmp/out.csv"
printf '0,1,1,2,2,1,1,4,4\n' >"$tmp/same.csv"
expect_error "same.csv: line 1, column 6: the prey and P1 share the cell (1, 1)" "$hetnet" eval --env pcp --starts "$tmp/same.csv"
printf 'episode,prey_row\n' >"$tmp/empty.csv"
expect_error "no start configurations" "$hetnet" eval --env pcp --starts "$tmp/empty.csv"
expect_error "cannot read" "$hetnet" eval --env pcp --starts "$tmp/missing.csv"
expect_error "there are published starts for 5x5 with 3 agents" "$hetnet" eval --env pcp --dim 6 --starts published
expect_error "has 100 start configurations; 101 were asked for" "$hetnet" eval --env pp --starts published --episodes 101
expect_error "not in {oracle,search,random}" "$hetnet" eval --policy nobody
expect_error "not in {episodes,segments}" "$hetnet" train --rollout forever --out "$tmp/a"
expect_error "hetnet-no-comm" "$hetnet" reproduce --out "$tmp/r" --methods nothing
expect_error "--progress-every: '-1' is outside \[0, 86400\]" "$hetnet" reproduce --out "$tmp/r" --progress-every -1
expect_error "--progress-every: 'nan' is not a finite number" "$hetnet" reproduce --out "$tmp/r" --progress-every nan
# settings outside their range, and what a resumed run may not change
expect_error "--lr: 'nan' is not a positive number" "$hetnet" train --lr nan --out "$tmp/a"
expect_error "--lr: '0' is not a positive number" "$hetnet" train --lr 0 --out "$tmp/a"
[ "$(head -1 "$tmp/err" | wc -c)" -lt 100 ] || fail "--lr 0 printed a long bound: $(head -1 "$tmp/err")"
expect_error "--seed: an empty value is not allowed" "$hetnet" train --seed '' --out "$tmp/a"
expect_error "--capture-vision: an empty value is not allowed" "$hetnet" train --capture-vision '' --out "$tmp/a"
expect_error "is not a whole number from 0 to 18446744073709551615" "$hetnet" train --seed 18446744073709551616 --out "$tmp/a"
expect_error "--ppo-epochs: Value 0 not in range 1 to 100" "$hetnet" train --ppo-epochs 0 --out "$tmp/a"
# whole numbers in decimal: CLI11 alone reads 010 as 8 and 0x10 as 16
expect_error "--epochs: '010' is not a whole number in decimal digits" "$hetnet" train --epochs 010 --out "$tmp/a"
expect_error "--epochs: '0x10' is not a whole number in decimal digits" "$hetnet" train --epochs 0x10 --out "$tmp/a"
expect_error "--seeds: ' 3' is not a whole number in decimal digits" "$hetnet" reproduce --seeds ' 3' --out "$tmp/a"
printf 'epochs = 010\n' > "$tmp/octal.toml"
expect_error "--epochs: '010' is not a whole number in decimal digits" "$hetnet" train --config "$tmp/octal.toml" --out "$tmp/a"
expect_error "--episode: Value 1000 not in range 0 to 999" "$hetnet" render --env pcp --policy random --episode 1000
expect_error "render --episode 150: the published starts has 100 start configurations; 151 were asked for" \
    "$hetnet" render --env pp --policy random --starts published --episode 150
# a path with a terminal escape and a newline is shown escaped, not sent to the terminal
"$hetnet" train --env pcp --epochs 1 --updates 1 --batch 2 --eval-episodes 1 --threads 1 --out "$tmp/"$'e\e[31m\nx' \
    >"$tmp/out" 2>"$tmp/err" || fail "training into a path with an escape failed: $(head -c 300 "$tmp/err")"
grep -q 'e\\x1b\[31m\\x0ax' "$tmp/out" || fail "the path was not shown escaped: $(cat "$tmp/out")"
if grep -q $'\e' "$tmp/out" "$tmp/err"; then fail "an escape character reached the output"; fi
# an option's message escapes what it quotes and stays short
expect_error '--env: \\x1b\[31mX not in' "$hetnet" train --env $'\e[31mX' --out "$tmp/a"
if grep -q $'\e' "$tmp/err"; then fail "a terminal escape in an option's value reached stderr"; fi
expect_error "--env: aaaa" "$hetnet" train --env "$(head -c 100000 /dev/zero | tr '\0' a)" --out "$tmp/a"
[ "$(wc -c <"$tmp/err")" -lt 700 ] || fail "a 100 KB option value was echoed whole ($(wc -c <"$tmp/err") bytes)"
bench="$(dirname "$hetnet")/hetnet-bench"  # not in a build without the benchmarks
if [ -x "$bench" ]; then
    expect_error "hetnet-bench: --threads: '02' is not a whole number in decimal digits" "$bench" --threads 1,02
fi
expect_error "--ppo-clip: '0' is outside" "$hetnet" train --ppo-clip 0 --out "$tmp/a"
# binary messages
expect_error "--message-bits: Value 65 not in range 0 to 64" "$hetnet" train --message-bits 65 --out "$tmp/a"
expect_error "--message-bits: Value -1 not in range 0 to 64" "$hetnet" train --message-bits -1 --out "$tmp/a"
expect_error "--binarize needs --message-bits M (1..64)" "$hetnet" train --binarize ste --out "$tmp/a"
expect_error "not in {gumbel,relaxed,ste}" "$hetnet" train --message-bits 8 --binarize dither --out "$tmp/a"
expect_error "--gumbel-tau: '0' is not a positive number" "$hetnet" train --message-bits 8 --gumbel-tau 0 --out "$tmp/a"
expect_error "--gumbel-tau: 'nan' is not a positive number" "$hetnet" train --message-bits 8 --gumbel-tau nan --out "$tmp/a"
expect_error "--gumbel-tau: 'inf' is not a positive number" "$hetnet" train --message-bits 8 --gumbel-tau inf --out "$tmp/a"
expect_error "--gumbel-tau needs --message-bits" "$hetnet" train --gumbel-tau 0.5 --out "$tmp/a"
expect_error "--binarize ste has none" "$hetnet" train --message-bits 8 --binarize ste --gumbel-tau 0.5 --out "$tmp/a"
expect_error "the bits after '-b' must be a whole number from 1 to 64" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b99
expect_error "unknown method 'hetnet-b8'" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-b8
expect_error "--last-layer-bits: Value 65 not in range 0 to 64" "$hetnet" train --message-bits 8 --last-layer-bits 65 --out "$tmp/a"
expect_error "--last-layer-bits is HetNet's" "$hetnet" train --model commnet --message-bits 8 --last-layer-bits 4 --out "$tmp/a"
expect_error "'-last' is HetNet's" "$hetnet" reproduce --out "$tmp/r" --methods commnet-b8-last4
expect_error "bit_entropy_coef = 0.1 needs Gumbel-Softmax bits" "$hetnet" train --bit-entropy-coef 0.1 --out "$tmp/a"
expect_error "straight-through bits, which have no probability" "$hetnet" train --message-bits 8 --binarize ste --bit-entropy-coef 0.1 --out "$tmp/a"
expect_error "--bit-entropy-coef: 'nan' is not a finite number" "$hetnet" train --message-bits 8 --bit-entropy-coef nan --out "$tmp/a"
expect_error "none of the methods sends them" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class,commnet-b8-ste --bit-entropy-coef 0.1
expect_error "--bit-noise scales the noise of Gumbel-Softmax bits: it needs --message-bits" "$hetnet" train --bit-noise 0.5 --out "$tmp/a"
expect_error "--bit-noise scales the noise of Gumbel-Softmax bits" "$hetnet" train --message-bits 8 --binarize ste --bit-noise 0 --out "$tmp/a"
expect_error "--bit-noise: '1.5' is outside" "$hetnet" train --message-bits 8 --bit-noise 1.5 --out "$tmp/a"
expect_error "--bit-noise scales the noise of Gumbel-Softmax bits, and none of the methods sends them" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class,commnet-b8-ste --bit-noise 0
expect_error "--bit-decoder-hidden shapes the decoder of HetNet's bits: it needs --model hetnet with --message-bits" "$hetnet" train --bit-decoder-hidden 32 --out "$tmp/a"
expect_error "commnet has none" "$hetnet" train --model commnet --message-bits 8 --bit-decoder-hidden 32 --out "$tmp/a"
expect_error "--bit-decoder-hidden: Value 5000 not in range" "$hetnet" train --message-bits 8 --bit-decoder-hidden 5000 --out "$tmp/a"
expect_error "--bit-decoder-hidden shapes the decoder of HetNet's bits, and none of the methods is HetNet with bits" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class,commnet-b8 --bit-decoder-hidden 32
expect_error "--bit-stop-gradient acts on the bits of HetNet's layers after the first: it needs --model hetnet" "$hetnet" train --message-bits 8 --last-layer-bits 0 --bit-stop-gradient --out "$tmp/a"
expect_error "--bit-stop-gradient acts on the bits of HetNet's layers after the first, and none of the methods sends them" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b8-last0,commnet-b8 --bit-stop-gradient
expect_error "the hidden units after '-dec' must be a whole number from 1 to 4096" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b8-dec0
expect_error "'-dec' shapes HetNet's decoders of the bits; commnet broadcasts" "$hetnet" reproduce --out "$tmp/r" --methods commnet-b8-dec64
expect_error "'-dec' shapes the decoder of the bits, and this method sends none" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-dec64
expect_error "names its decoder (-dec) and --bit-decoder-hidden gives every method's" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b8-dec64 --bit-decoder-hidden 32
expect_error "the bits after '-last' must be a whole number from 0" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b8-last65
expect_error "0 only before -lastL with L >= 1" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b0-last0
expect_error "--curriculum: stage '5:80': give DIM:STEPS:EPOCHS per stage" "$hetnet" reproduce --out "$tmp/r" --envs pcp20 --curriculum 5:80
expect_error "(grid side 2..1000, episode limit 1..100000, epochs 1..1000000)" "$hetnet" reproduce --out "$tmp/r" --envs pcp20 --curriculum 5:80:0
expect_error "--curriculum stage 2:10:1 on pcp20: environment: agents = 10 is not allowed" "$hetnet" reproduce --out "$tmp/r" --envs pcp20 --curriculum 2:10:1
expect_error "'fc' is not a grid game (allowed with it: pp, pcp" "$hetnet" reproduce --out "$tmp/r" --envs fc --curriculum 5:80:10
expect_error "both choose where a run starts" "$hetnet" reproduce --out "$tmp/r" --envs pcp --methods hetnet-per-class-b8-warm2 --curriculum 3:10:2
expect_error "the epochs after '-warm' must be a whole number" "$hetnet" reproduce --out "$tmp/r" --methods hetnet-per-class-b8-warm0
expect_error "takes bits for its last 5 epochs, but the runs have 5" "$hetnet" reproduce --out "$tmp/r" --epochs 5 --methods hetnet-per-class-b8-warm5
expect_error "--greedy-bits requires --checkpoint" "$hetnet" eval --env pcp --greedy-bits
[ -e "$tmp/a" ] && fail "a refused run left its directory"
"$hetnet" train --env pp --dim 3 --predators 1 --max-steps 10 --hidden 8 --heads 2 --head-dim 4 --batch 2 --updates 1 \
    --epochs 2 --eval-episodes 5 --quiet --out "$tmp/done" >/dev/null 2>&1
expect_error "--lr is fixed by the run's checkpoint" "$hetnet" train --resume "$tmp/done" --lr 0.1
expect_error "--epochs 1 is less than the run's 2 epochs" "$hetnet" train --resume "$tmp/done" --epochs 1
expect_error "--dim excludes --checkpoint" "$hetnet" eval --checkpoint "$tmp/done/checkpoint.safetensors" --dim 4
expect_error "--env excludes --checkpoint" "$hetnet" render --checkpoint "$tmp/done/checkpoint.safetensors" --env pcp
[ "$(wc -l <"$tmp/done/log.csv")" -eq 3 ] || { echo "FAIL: a refused resume changed the log"; fails=$((fails + 1)); }
# every floating-point option refuses NaN and infinities (a range check alone lets NaN through)
expect_error "--mpi-timeout: 'nan' is not a finite number" "$hetnet" train --mpi-timeout nan --out "$tmp/f1"
expect_error "--mpi-timeout: 'nan' is not a finite number" "$hetnet" reproduce --mpi-timeout nan --out "$tmp/f2"
expect_error "--gamma: 'nan' is not a finite number" "$hetnet" train --gamma nan --out "$tmp/f3"
expect_error "--lambda: '1.5' is outside" "$hetnet" train --lambda 1.5 --out "$tmp/f4"
expect_error "--entropy-coef: 'inf' is not a finite number" "$hetnet" train --entropy-coef inf --out "$tmp/f5"
expect_error "--value-coef: '-nan' is not a finite number" "$hetnet" reproduce --value-coef -nan --out "$tmp/f6"
expect_error "--comm-range: 'nan' is not a finite number" "$hetnet" train --comm-range nan --out "$tmp/f7"
expect_error "--ppo-clip: '0.1junk' is not a finite number" "$hetnet" train --ppo-clip 0.1junk --out "$tmp/f8"
# a flag and its negation together are a contradiction, refused (not "the last one wins")
expect_error "--lr-decay: At Most 1 required but received 2" "$hetnet" train --lr-decay --no-lr-decay --out "$tmp/f9"
expect_error "--entropy-decay: At Most 1 required but received 2" "$hetnet" reproduce --no-entropy-decay --entropy-decay --out "$tmp/f10"
# --init-from: a missing file, a file that is no checkpoint, a checkpoint of another model; no run folder left
tiny=(--env pp --dim 3 --predators 1 --max-steps 6 --hidden 4 --heads 2 --head-dim 2 --batch 2 --updates 1 --epochs 1 --eval-episodes 2 --quiet)
"$hetnet" train "${tiny[@]}" --out "$tmp/init_real" >/dev/null 2>&1
expect_error "train: --init-from: cannot read" "$hetnet" train "${tiny[@]}" --init-from "$tmp/none.safetensors" --out "$tmp/f11"
expect_error "train: --init-from: checkpoint" "$hetnet" train "${tiny[@]}" --init-from "$tmp/init_real/log.csv" --out "$tmp/f12"
expect_error "shares no parameter tensor" "$hetnet" train "${tiny[@]}" --model commnet --init-from "$tmp/init_real/checkpoint.safetensors" --out "$tmp/f13"
expect_error "--init-from is fixed by the run's checkpoint" "$hetnet" train --resume "$tmp/init_real" --init-from "$tmp/init_real/checkpoint.safetensors"
for d in f1 f2 f3 f4 f5 f6 f7 f8 f9 f10 f11 f12 f13; do [ ! -e "$tmp/$d" ] || { echo "FAIL: a refused option left $tmp/$d"; fails=$((fails + 1)); }; done
if [ "$fails" -eq 0 ]; then echo "all CLI error checks passed"; fi
exit "$fails"
