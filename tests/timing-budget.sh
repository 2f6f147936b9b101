#!/usr/bin/env bash
# The control step's instruction count on a Cortex-M4F: tests/timing-budget (the node's
# on_frame for one cycle's frames plus its tick, over 1,200 varied cycles) built for
# thumbv7em-none-eabihf and run on QEMU's mps2-an386 with exact instruction counting.
# Fails when max > 8500 (the ceiling: 10 % of the 1 ms period of the 170 MHz STM32G474 at 2
# cycles per instruction), max/min > 1.25 (near-constant time), or max is more than 5 % away from
# the committed baseline-max (a change that moves the cost must commit the new figure: the
# regression guard). Installs qemu-system-arm (apt-get) if missing.
set -euo pipefail
cd "$(dirname "$0")/timing-budget"

source ../lib.sh
need_packages qemu-system-arm:qemu-system-arm
rustup target add thumbv7em-none-eabihf >/dev/null 2>&1

cargo build --release --quiet
status=0
out=$(timeout 300 cargo run --release --quiet 2>&1) || status=$?
echo "$out"
if [ "$status" != 0 ]; then
    echo "timing budget: FAILED (the measurement program exited with $status)"
    exit 1
fi
line=$(grep '^control_step instructions:' <<<"$out") || { echo "timing budget: FAILED (no result line)"; exit 1; }
read -r min median max < <(sed -E 's/.*min=([0-9]+) median=([0-9]+) max=([0-9]+).*/\1 \2 \3/' <<<"$line")
baseline=$(tr -dc 0-9 < baseline-max)
awk -v min="$min" -v max="$max" -v base="$baseline" 'BEGIN {
    ratio = max / min
    ceiling = 8500
    fits = max <= ceiling && ratio <= 1.25
    drift = max > base * 1.05 ? "over" : (max < base * 0.95 ? "under" : "")
    printf "timing budget (the board build, without the simulator diagnostics): max %d <= %d and max/min %.3f <= 1.25: %s\n", max, ceiling, ratio, fits ? "ok" : "FAILED"
    if (drift != "")
        printf "timing baseline: max %d is more than 5 %% %s tests/timing-budget/baseline-max (%d): FAILED (commit the new max there, with the reason)\n", max, drift, base
    else
        printf "timing baseline: max %d within 5 %% of tests/timing-budget/baseline-max (%d): ok\n", max, base
    exit (fits && drift == "") ? 0 : 1
}'
