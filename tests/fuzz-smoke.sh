#!/usr/bin/env bash
# Runs the can-protocol decoder fuzz target (cargo-fuzz, nightly) for a fixed time; a finding
# (panic, uncounted frame, accepted frame that does not re-encode) fails it. Installs the
# nightly toolchain and cargo-fuzz when they are missing.
set -euo pipefail
cd "$(dirname "$0")/../can-protocol"
seconds=${1:-60}

rustup toolchain list | grep -q '^nightly' || rustup toolchain install nightly --profile minimal
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --version 0.13.2
cargo +nightly fuzz build receive
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo +nightly fuzz run receive -- -max_total_time="$seconds" -print_final_stats=1 >"$log" 2>&1 || status=$?
if [ "$status" != 0 ]; then
    tail -n 60 "$log"
    echo "fuzz receive: FINDING (exit $status); the input is in can-protocol/fuzz/artifacts/receive/"
    exit "$status"
fi
runs=$(awk '/^stat::number_of_executed_units/ { print $2 }' "$log")
echo "fuzz receive: ${runs:-?} inputs in ${seconds} s, no finding"
