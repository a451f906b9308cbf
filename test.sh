#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds, and runs the whole test suite.
#   ./test.sh             Release build in build/, all tests
#   ./test.sh --sanitize  AddressSanitizer + UBSan build in build-asan/, all tests
set -euo pipefail
HETNET_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HETNET_ROOT/scripts/common.sh"

mode="${1:-release}"
case "$mode" in
    release) dir="$HETNET_ROOT/build"; args=(-DCMAKE_BUILD_TYPE=Release) ;;
    --sanitize) dir="$HETNET_ROOT/build-asan"
        args=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DHETNET_SANITIZE=ON -DHETNET_NATIVE=OFF -DHETNET_BENCH=OFF) ;;
    -h|--help) sed -n '2,4p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$mode' (allowed: --sanitize, --help)" >&2; exit 2 ;;
esac

ensure_packages
build "$dir" "${args[@]}"
say "running the test suite ($mode)"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
ctest --test-dir "$dir" --output-on-failure -j "$(nproc)"
