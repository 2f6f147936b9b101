# Shared by the test scripts (sourced): root for apt-get, cargo's target directory, the pinned
# nightly, and the Python tools in a venv under the target directory.

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

# The nightly that cargo-fuzz runs on, dated so that a new nightly cannot break the test run.
NIGHTLY=nightly-2026-05-20

# cargo's target directory, absolute, wherever CARGO_TARGET_DIR or a config file put it. Run
# from inside the workspace it is asked about.
target_dir() {
    cargo metadata --format-version 1 --no-deps |
        sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p'
}

# Installs the Debian packages given as "command:package" pairs whose command is missing.
need_packages() {
    local missing=() pair
    for pair in "$@"; do
        command -v "${pair%%:*}" >/dev/null || missing+=("${pair#*:}")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        as_root apt-get update -q
        as_root apt-get install -y -q "${missing[@]}"
    fi
}

# python3 with tests/requirements.txt in TARGET/pyenv; prints the interpreter's path. pip runs
# only when the venv is new or the requirements changed since it was filled.
pyenv() {
    if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
        as_root apt-get update -q >&2
        as_root apt-get install -y -q python3 python3-venv >&2
    fi
    local venv req here
    here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
    req="$here/requirements.txt"
    venv="$(cd "$here/.." && target_dir)/pyenv"
    [ -x "$venv/bin/python" ] || python3 -m venv "$venv" >&2
    if ! cmp -s "$req" "$venv/installed-requirements.txt"; then
        "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps -r "$req" >&2
        "$venv/bin/pip" check --disable-pip-version-check >&2
        cp "$req" "$venv/installed-requirements.txt"
    fi
    echo "$venv/bin/python"
}

# The executables of the workspace's binaries NAME... (hil-sim, firmware-host) that `cargo test
# --workspace` builds for its command-line tests (the test profile: optimised, debug
# assertions on), built here if missing or stale; prints their paths, one a line, in the
# order asked (a line is empty for a name it did not build). The campaign, MCAP and VM checks
# run these rather than a release build of every crate again.
workspace_bin() {
    local here artifacts name
    here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
    artifacts=$(cd "$here" && cargo test --workspace --no-run --message-format=json 2>/dev/null |
        grep '"kind":\["bin"\],"crate_types":\["bin"\]' | grep '"test":false') || true
    for name in "$@"; do
        grep "\"name\":\"$name\"" <<<"$artifacts" |
            sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -n 1 | grep . || echo
    done
}
