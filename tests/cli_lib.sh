# Shared by the CLI test scripts: a scratch directory, a failure count, and
# expect_error "what it must say" command... : the command must exit non-zero
# with that text on stderr, in at most two lines (a run's header line may come before its error).
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0
fail() {
    echo "FAIL: $*"
    fails=$((fails + 1))
}
expect_error() {
    local want="$1"
    shift
    "$@" >"$tmp/out" 2>"$tmp/err"
    local rc=$?
    local lines
    lines=$(grep -c . "$tmp/err")
    if [ "$rc" -eq 0 ] || ! grep -q -- "$want" "$tmp/err"; then
        fail "'$*' exited $rc, stderr: $(head -c 400 "$tmp/err")"
    elif [ "$lines" -gt 2 ]; then
        fail "'$*' printed $lines lines on stderr"
    fi
}
