#!/usr/bin/env bash
# The control step's instruction count on a Cortex-M4F: tests/timing-budget (the node's
# on_frame for one cycle's frames plus its tick, over 1,200 varied cycles) built for
# thumbv7em-none-eabihf and run on QEMU's mps2-an386 with exact instruction counting.
# Fails when max > 4000 or max/min > 1.25. Installs qemu-system-arm (apt-get) if missing.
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
awk -v min="$min" -v max="$max" 'BEGIN {
    ratio = max / min
    ok = max <= 4000 && ratio <= 1.25
    printf "timing budget: max %d <= 4000 and max/min %.3f <= 1.25: %s\n", max, ratio, ok ? "ok" : "FAILED"
    exit ok ? 0 : 1
}'
