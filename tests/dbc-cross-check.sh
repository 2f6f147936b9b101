#!/usr/bin/env bash
# Keeps can-protocol/ssmr.dbc, hil-sim/cia402-drive.eds and firmware/controller.eds true (the EDS files: tests/eds-check.py, tests/node-eds-check.py): frames from the Rust encoder, read back by python-can and
# decoded by cantools from the DBC, must carry the values the encoder was given (see
# can-protocol/tests/cross_decode.py). Installs python3 (apt-get) and the two Python packages
# (PyPI, into target/pyenv) when they are missing.
set -euo pipefail
cd "$(dirname "$0")/.."

source tests/lib.sh
python=$(pyenv)

out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo run --quiet -p can-protocol --example dbc-vectors -- "$out" 200
"$python" can-protocol/tests/cross_decode.py can-protocol/ssmr.dbc "$out/frames.log" "$out/expected.jsonl"
# and the CiA 402 drive's EDS through the canopen package's parser
"$python" tests/eds-check.py hil-sim/cia402-drive.eds
# and the controller node's EDS, every parameter with its range, default and access
"$python" tests/node-eds-check.py firmware/controller.eds
