# Shared by run.sh and test.sh: install what is missing, configure, build.
# Sourced, not run.

HETNET_PACKAGES="cmake ninja-build g++ libeigen3-dev libomp-dev catch2 libcli11-dev nlohmann-json3-dev libopenmpi-dev openmpi-bin libxsmm-dev"

say() { printf '\033[1m==> %s\033[0m\n' "$*" >&2; }

ensure_packages() {
    local missing=()
    for p in $HETNET_PACKAGES; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    say "installing missing packages: ${missing[*]}"
    local sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        if command -v sudo >/dev/null 2>&1; then sudo="sudo"; else
            echo "error: packages missing (${missing[*]}) and not root; install them with apt-get" >&2
            return 1
        fi
    fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# build DIR [cmake args...]: configure (once) and build in DIR, for this machine's CPU
# (-DHETNET_NATIVE=ON) unless the arguments say otherwise: every target, or only the ones
# named in HETNET_TARGETS (e.g. HETNET_TARGETS=hetnet: the program alone).
build() {
    local dir="$1"
    shift
    say "configuring and building in $dir"
    cmake -S "$HETNET_ROOT" -B "$dir" -G Ninja -DHETNET_NATIVE=ON "$@" >"$dir.configure.log" 2>&1 || {
        cat "$dir.configure.log" >&2
        return 1
    }
    if [ -n "${HETNET_TARGETS:-}" ]; then
        # shellcheck disable=SC2086
        cmake --build "$dir" -j "$(nproc)" --target $HETNET_TARGETS
    else
        cmake --build "$dir" -j "$(nproc)"
    fi
}
