#!/usr/bin/env bash
# A day-long run is as exact as its first minutes (issue 34): one-run sweeps, in-process (the
# firmware application on the bus), p = 0.875, summary only, of 8 simulated hours against 10
# minutes of the same scenario, vfo-pid-smc and vfo-eso; each steady window the last quarter.
# Each of the steady RMS position error, RMS heading error and chattering index of the 8 h run
# must be within 5 % of the short run's, or 0.1 mm / 0.0002 rad / 0.3 N, whichever is larger,
# and the run still tracking at its end (no step error, no stop).
#
# - the paper circle as it is;
# - the figure-eight with the crab feed-forward's adaptation off (tuning.vfo.gamma_crab = 0):
#   with it on, the adaptation is still converging at 10 minutes (vfo-eso's heading 0.0651 rad
#   at 640 s, 0.0697 at 2 h, 0.0699 at 8 h; without it 0.05275 and 0.05281), which no clock
#   explains. That pair is not run here (2 minutes more): CHANGELOG.md has its numbers.
# The figure-eight's short run is 640 s, so that its window holds whole 40 s loops.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
source tests/lib.sh
# the release build (the one the bench measures next in tests/all.sh): 1.85 times the speed of
# the test profile's, whose debug assertions and overflow checks these 16 simulated hours do
# not need (each short run is the same binary's)
cargo build --release -q -p hil-sim
bin="$(target_dir)/release"
[ -x "$bin/hil-sim" ] || { echo "long-runs: no hil-sim binary (the build failed)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# spec NAME PRESET DURATION [EXTRA LINE]
spec() {
    cat > "$work/$1.toml" <<EOF
preset = "$2"
controllers = ["vfo-eso", "vfo-pid-smc"]
samples = 1
seed = 7
transport = "in-process"

[set]
duration_s = $3
perturbation = 0.875
${4:-}
EOF
    "$bin/hil-sim" sweep --spec "$work/$1.toml" --out "$work/$1" --no-plots \
        --max-plant-steps 1000000000 > "$work/$1.log" 2>&1 ||
        { cat "$work/$1.log" >&2; exit 1; }
}

start=$SECONDS
spec circle-short paper-circle 600.0
spec circle-long paper-circle 28800.0
spec eight-short figure-eight 640.0 "tuning.vfo.gamma_crab = 0.0"
spec eight-long figure-eight 28800.0 "tuning.vfo.gamma_crab = 0.0"

python3 - "$work" <<'EOF'
import csv, sys
work = sys.argv[1]
metrics = [("steady_rms_pos_err_m", 1e-4, "m"), ("steady_rms_heading_err_rad", 2e-4, "rad"),
           ("chattering_index_n", 0.3, "N")]
def rows(name):
    with open(f"{work}/{name}/runs.csv") as f:
        return {r["controller"]: r for r in csv.DictReader(f)}
failed = 0
for pair in ["circle", "eight"]:
    short, long = rows(f"{pair}-short"), rows(f"{pair}-long")
    for c in sorted(short):
        s, l = short[c], long[c]
        for r in (s, l):
            if r["status"] != "ok" or r["final_state"] != "Tracking":
                print(f"long-runs: {pair} {c}: {r['status']} {r['final_state']} {r['cause']}: FAILED")
                failed += 1
        for key, floor, unit in metrics:
            a, b = float(s[key]), float(l[key])
            bound = max(0.05 * a, floor)
            ok = abs(b - a) <= bound
            verdict = "ok" if ok else "FAILED"
            print(f"long-runs: {pair} {c} {key}: 10 min {a:.6g}, 8 h {b:.6g} {unit} (bound +-{bound:.3g}): {verdict}")
            failed += not ok
print(f"long-runs: {'all within bounds' if not failed else f'{failed} FAILED'}")
sys.exit(1 if failed else 0)
EOF
echo "long-runs: 4 sweeps in $((SECONDS - start)) s"
