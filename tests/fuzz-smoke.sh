#!/usr/bin/env bash
# Runs the can-protocol decoder fuzz target (cargo-fuzz, nightly) for a fixed time; a finding
# (panic, uncounted frame, accepted frame that does not re-encode) fails it. Installs the
# dated nightly of tests/lib.sh and cargo-fuzz when they are missing.
set -euo pipefail
cd "$(dirname "$0")/../can-protocol"
source ../tests/lib.sh
seconds=${1:-60}

rustup toolchain list | grep -q "^$NIGHTLY" || rustup toolchain install "$NIGHTLY" --profile minimal
[ "$(cargo fuzz --version 2>/dev/null)" = "cargo-fuzz 0.13.2" ] ||
    cargo install cargo-fuzz --locked --version 0.13.2
cargo "+$NIGHTLY" fuzz build receive
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo "+$NIGHTLY" fuzz run receive -- -max_total_time="$seconds" -print_final_stats=1 >"$log" 2>&1 || status=$?
if [ "$status" != 0 ]; then
    tail -n 60 "$log"
    echo "fuzz receive: FINDING (exit $status); the input is in can-protocol/fuzz/artifacts/receive/"
    exit "$status"
fi
runs=$(awk '/^stat::number_of_executed_units/ { print $2 }' "$log")
echo "fuzz receive: ${runs:-?} inputs in ${seconds} s, no finding"
