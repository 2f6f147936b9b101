#!/usr/bin/env bash
# Keeps can-protocol/ssmr.dbc true: frames from the Rust encoder, read back by python-can and
# decoded by cantools from the DBC, must carry the values the encoder was given (see
# can-protocol/tests/cross_decode.py). Installs python3 (apt-get) and the two Python packages
# (PyPI, into target/pyenv) when they are missing.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
    as_root apt-get update -q
    as_root apt-get install -y -q python3 python3-venv
fi
venv=target/pyenv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check cantools==45.1.0 python-can==4.6.1

out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo run --quiet -p can-protocol --example dbc-vectors -- "$out" 200
"$venv/bin/python" can-protocol/tests/cross_decode.py can-protocol/ssmr.dbc "$out/frames.log" "$out/expected.jsonl"
