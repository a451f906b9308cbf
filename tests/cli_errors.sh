#!/usr/bin/env bash
# The command line refuses bad input with one clear line on stderr and a
# non-zero exit, and never overwrites a run directory. Usage: cli_errors.sh HETNET
set -u
hetnet="$1"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0
# expect_error "what it must say" command...
expect_error() {
    local want="$1"
    shift
    "$@" >"$tmp/out" 2>"$tmp/err"
    local rc=$?
    local lines
    lines=$(grep -c . "$tmp/err")
    if [ "$rc" -eq 0 ] || ! grep -q -- "$want" "$tmp/err"; then
        echo "FAIL: '$*' exited $rc, stderr: $(cat "$tmp/err")"
        fails=$((fails + 1))
    elif [ "$lines" -gt 2 ]; then  # CLI11 adds "Run with --help" after its own line
        echo "FAIL: '$*' printed $lines lines on stderr"
        fails=$((fails + 1))
    fi
}
expect_error "not in {commnet,hetnet,ic3net}" "$hetnet" train --model foo --out "$tmp/a"
expect_error "not in {centralized,per-agent,per-class}" "$hetnet" train --critic none --out "$tmp/a"
expect_error "not in {pcp,pp}" "$hetnet" eval --env xyz
expect_error "episodes" "$hetnet" eval --episodes 0
expect_error "agents + prey must fit" "$hetnet" train --predators 30 --out "$tmp/a"
mkdir -p "$tmp/full" && echo keep >"$tmp/full/precious.txt"
expect_error "already exists and is not empty" "$hetnet" train --out "$tmp/full" --epochs 1
grep -q keep "$tmp/full/precious.txt" || { echo "FAIL: the existing directory was touched"; fails=$((fails + 1)); }
expect_error "nothing to resume" "$hetnet" train --resume "$tmp/none"
printf 'garbage' >"$tmp/bad.safetensors"
expect_error "too short to be a safetensors file" "$hetnet" eval --checkpoint "$tmp/bad.safetensors"
expect_error "File does not exist" "$hetnet" eval --checkpoint "$tmp/missing.safetensors"
if [ "$fails" -eq 0 ]; then echo "all CLI error checks passed"; fi
exit "$fails"
