#!/usr/bin/env bash
# Rebuilds a `hetnet reproduce` folder from what docs/results/NAME/ holds (the inverse of
# collect_reproduce.sh, without the checkpoints), so that a table can be extended by more seeds
# or methods on any machine: every finished run gets back its files and its result.csv (its rows
# of runs.csv), and a re-run of the folder's command with more --seeds or --methods trains only
# what is missing.
#   scripts/restore_reproduce.sh NAME DEST
#   hetnet reproduce --out DEST <the recipe in DEST/reproduce.json> --seeds 4 ...
set -euo pipefail
name="${1:?usage: restore_reproduce.sh NAME DEST}"
dst="${2:?usage: restore_reproduce.sh NAME DEST}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
src="$root/docs/results/$name"
for f in reproduce.json runs.csv; do
    [ -f "$src/$f" ] || { echo "restore_reproduce.sh: $src has no $f (not a collected reproduce folder)" >&2; exit 1; }
done
if [ -e "$dst" ] && [ -n "$(ls -A "$dst" 2>/dev/null)" ]; then
    echo "restore_reproduce.sh: $dst exists and is not empty; choose another DEST" >&2
    exit 1
fi
mkdir -p "$dst"
cp "$src/reproduce.json" "$dst/reproduce.json"
header="$(head -n 1 "$src/runs.csv")"
restored=0
for run in "$src"/runs/*/*/seed*; do
    [ -d "$run" ] || continue
    rel="${run#"$src"/runs/}"  # ENV/METHOD/seedK
    IFS=/ read -r env method seeddir <<<"$rel"
    seed="${seeddir#seed}"
    rows="$(awk -F, -v e="$env" -v m="$method" -v s="$seed" 'NR > 1 && $1 == e && $2 == m && $3 == s' "$src/runs.csv")"
    [ -n "$rows" ] || { echo "restore_reproduce.sh: $rel has no rows in runs.csv; skipped" >&2; continue; }
    mkdir -p "$dst/$rel"
    cp "$run"/* "$dst/$rel/"
    printf '%s\n%s\n' "$header" "$rows" >"$dst/$rel/result.csv"
    restored=$((restored + 1))
done
echo "restored $restored finished runs of docs/results/$name into $dst"
