#!/usr/bin/env bash
# The control step's instruction count on a Cortex-M4F: tests/timing-budget (the node's
# on_frame for one cycle's frames plus its tick, over 1,200 varied cycles) built for
# thumbv7em-none-eabihf and run on QEMU's mps2-an386 with exact instruction counting.
# Then each velocity law's controller-core step alone: the continuous laws (vfo-sta, vfo-eso)
# fail past 4000 instructions or max/min 1.25.
# The node tracks the paper circle twice: as its preset (closed form), whose periods are the
# checked line, and as an uploaded route of half-second segments; then it runs a go-to-pose
# mission (the posture law), then velocity mode (a set-point at 50 Hz). Each run's periods are
# held to the same ceiling, the path runs' to max/min too (the preset's also to its baseline
# below).
# Fails when max > 4400 on either drive profile (issue 32's ceiling, under the chip's 8500: 10 %
# of the 1 ms period of the 170 MHz STM32G474 at 2 cycles per instruction), max/min > 1.25
# (near-constant time), or max is more than 5 % away from
# the committed baseline (a change that moves the cost must commit the new figure: the
# regression guard): baseline-max with native drives, baseline-max-cia402 with CiA 402 drives. Installs qemu-system-arm (apt-get) if missing.
set -euo pipefail
cd "$(dirname "$0")/timing-budget"

source ../lib.sh
need_packages qemu-system-arm:qemu-system-arm
rustup target add thumbv7em-none-eabihf >/dev/null 2>&1

# the board's App with native drives, then with CiA 402 drives (--features cia402), each against
# its own committed baseline
# the measured stack of a control period, per build, for tests/firmware-size.sh's RAM budget
stack_dir=$(cd ../.. && target_dir)
measure() { # FEATURES BASELINE-FILE CEILING STACK-FILE
    local features=$1 baseline_file=$2 ceiling=$3 stack_file=$4 status=0 out line min median max baseline
    cargo build --release --quiet $features
    out=$(timeout 300 cargo run --release --quiet $features 2>&1) || status=$?
    echo "$out"
    LAST_OUT=$out
    if [ "$status" != 0 ]; then
        echo "timing budget: FAILED (the measurement program exited with $status)"
        return 1
    fi
    line=$(grep '^control_step instructions:' <<<"$out") || { echo "timing budget: FAILED (no result line)"; return 1; }
    sed -nE 's/^stack: control period ([0-9]+) bytes.*/\1/p' <<<"$out" > "$stack_dir/$stack_file"
    [ -s "$stack_dir/$stack_file" ] || { echo "timing budget: FAILED (no stack line)"; return 1; }
    read -r min median max < <(sed -E 's/.*min=([0-9]+) median=([0-9]+) max=([0-9]+).*/\1 \2 \3/' <<<"$line")
    # route and goal runs: the ceiling and max/min; velocity mode: the ceiling, its max/min
    # printed (its step has no kinematic law, and one period in 20 decodes a set-point, about
    # 300 instructions: its spread is that frame's)
    for run in route goal velocity; do
        line=$(grep "^$run periods:" <<<"$out") || { echo "timing budget: FAILED (no $run line)"; return 1; }
        awk -v ceiling="$ceiling" -v line="$line" -v run="$run" 'BEGIN {
            split(line, f, /min=/); min = f[2] + 0
            split(line, f, /max=/); max = f[2] + 0
            ratio = max / min
            near = run == "velocity" || ratio <= 1.25
            fits = max <= ceiling && near
            printf "timing budget, %s periods: max %d <= %d and max/min %.3f%s: %s\n", run, max, ceiling, ratio, run == "velocity" ? " (printed)" : " <= 1.25", fits ? "ok" : "FAILED"
            exit fits ? 0 : 1
        }' || status=1
    done
    baseline=$(tr -dc 0-9 < "$baseline_file")
    awk -v min="$min" -v max="$max" -v base="$baseline" -v file="$baseline_file" -v ceiling="$ceiling" 'BEGIN {
        ratio = max / min
        fits = max <= ceiling && ratio <= 1.25
        drift = max > base * 1.05 ? "over" : (max < base * 0.95 ? "under" : "")
        printf "timing budget: max %d <= %d and max/min %.3f <= 1.25: %s\n", max, ceiling, ratio, fits ? "ok" : "FAILED"
        if (drift != "")
            printf "timing baseline: max %d is more than 5 %% %s tests/timing-budget/%s (%d): FAILED (commit the new max there, with the reason)\n", max, drift, file, base
        else
            printf "timing baseline: max %d within 5 %% of tests/timing-budget/%s (%d): ok\n", max, file, base
        exit (fits && drift == "") ? 0 : 1
    }' || status=1
    return $status
}
# each velocity law's controller-core step alone (the native build prints them): the
# continuous laws of issue 14 within 4000 instructions and near-constant time, next to the
# paper's vfo-pid-smc
laws() { # OUTPUT
    local status=0 name min median max
    while read -r name min median max; do
        awk -v name="$name" -v min="$min" -v median="$median" -v max="$max" 'BEGIN {
            ratio = max / min
            checked = name != "vfo-pid-smc"
            fits = max <= 4000 && ratio <= 1.25
            printf "law %s: median %d, max %d, max/min %.3f%s\n", name, median, max, ratio,
                checked ? (fits ? " (<= 4000 and <= 1.25: ok)" : " (<= 4000 and <= 1.25: FAILED)") : " (the paper'"'"'s, for comparison)"
            exit (checked && !fits) ? 1 : 0
        }' || status=1
    done < <(sed -nE 's/^law ([a-z-]+) instructions: min=([0-9]+) median=([0-9]+) max=([0-9]+).*/\1 \2 \3 \4/p' <<<"$1")
    [ "$(grep -c '^law ' <<<"$1")" = 3 ] || { echo "timing budget: FAILED (expected 3 law lines)"; status=1; }
    return $status
}
status=0
measure "" baseline-max 4400 stack-native || status=1
laws "$LAST_OUT" || status=1
measure "--features cia402" baseline-max-cia402 4400 stack-cia402 || status=1
exit $status
