#!/usr/bin/env bash
# run.mcap for Foxglove: the main job with --mcap, read back by the mcap package from PyPI
# (tests/mcap-check.py) and checked against log.csv, bus.log and summary.json; prints its size.
set -euo pipefail
cd "$(dirname "$0")/.."
source tests/lib.sh
python=$(pyenv)
bin=$(workspace_bin hil-sim)
[ -x "$bin" ] || { echo "mcap-check: no hil-sim binary (the build failed)" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$bin" run --preset paper-circle --controller vfo-pid-smc --perturbation 0.875 --duration 40 --no-plots --mcap --out "$out" > /dev/null
"$python" tests/mcap-check.py "$out"
echo "mcap-check: run.mcap of the 40 s main job: $(( $(stat -c %s "$out/run.mcap") / 1000000 )) MB (log.csv $(( $(stat -c %s "$out/log.csv") / 1000000 )) MB, bus.log $(( $(stat -c %s "$out/bus.log") / 1000000 )) MB)"
