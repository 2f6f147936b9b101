#!/usr/bin/env bash
# Every test of the project, in the order CI runs them. Needs only the Rust toolchain (rustup):
# it installs the Cortex-M4F target and the components it uses, and each script installs what
# it needs. `--quick` runs formatting, lints, the no_std builds and the cargo tests only.
#
# Every step's output goes to this script's stdout as it comes (no second open of the log,
# which would truncate it when stdout is a file), and a copy to a file per step, from which the
# closing summary takes the step's last lines.
set -euo pipefail
cd "$(dirname "$0")/.."

quick=false
case "${1:-}" in
    "") ;;
    --quick) quick=true ;;
    *) echo "usage: bash tests/all.sh [--quick]" >&2; exit 1 ;;
esac

steps=$(mktemp -d)
trap 'rm -rf "$steps"' EXIT
# step TITLE: closes the last step with its wall time (to $steps/times) and opens this one.
step() {
    if [ -n "${step_title:-}" ]; then
        printf '%4d s  %s\n' $((SECONDS - step_start)) "$step_title" >> "$steps/times"
    fi
    step_title=$*
    step_start=$SECONDS
    printf '\n== %s\n' "$*"
}
# keep NAME CMD...: runs CMD with its output to stdout and to $steps/NAME.
keep() { local name=$1; shift; "$@" 2>&1 | tee "$steps/$name"; }
last() { tail -n "${2:-1}" "$steps/$1"; }

step "toolchain: the version rust-toolchain.toml pins, with its target and components"
# Installed explicitly: rustup does not install it by itself where RUSTUP_AUTO_INSTALL=0.
toolchain=$(sed -n 's/^channel = "\(.*\)"$/\1/p' rust-toolchain.toml)
rustup toolchain install "$toolchain" --profile minimal -c rustfmt -c clippy -t thumbv7em-none-eabihf
rustup show active-toolchain

step "formatting"
cargo fmt --all --check

step "lints"
cargo clippy --workspace --all-targets -- -D warnings
for crate in hil-sim controller-core can-protocol firmware; do python3 tests/module-cycles.py $crate/src; done
python3 tests/code-size.py hil-sim/src

step "docs: every public item of controller-core and can-protocol documented (missing_docs), no broken link; every relative link and anchor of the Markdown pages"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
python3 tests/docs-check.py

step "the library crates' examples: one controller step loop, one candump decoder"
cargo run -q -p controller-core --example step
cargo run -q -p can-protocol --example decode

step "controller-core and can-protocol for the Cortex-M4F (no_std, no heap)"
cargo build --release -p controller-core -p can-protocol --target thumbv7em-none-eabihf

step "the declared MSRV: the library crates checked with Cargo.toml's rust-version"
msrv=$(sed -n 's/^rust-version = "\(.*\)"$/\1/p' Cargo.toml)
rustup toolchain install "$msrv" --profile minimal
CARGO_TARGET_DIR=target/msrv cargo "+$msrv" check -p controller-core -p can-protocol -p firmware --no-default-features --lib

if ! $quick; then
    # hil-sim's release build (fat LTO, one codegen unit: minutes, its last one on one core),
    # for the long runs and the benchmark, meanwhile: the two steps after it build in target
    # directories of their own (the QEMU harness's, cargo-fuzz's), so nothing waits on its lock
    step "hil-sim's release build, in the background while the Cortex-M4F timing and the fuzzing run"
    cargo build --release -q -p hil-sim > "$steps/release" 2>&1 &
    release=$!

    step "timing budget: the control step on a Cortex-M4F under QEMU (and its stack, for the size budget)"
    keep timing bash tests/timing-budget.sh

    step "fuzzing the can-protocol receiver (cargo-fuzz, 60 s; beside the release build, which halves its inputs)"
    keep fuzz bash tests/fuzz-smoke.sh 60

    step "hil-sim's release build, waited for"
    wait "$release" || { cat "$steps/release"; echo "hil-sim's release build failed"; exit 1; }

    step "the STM32G474 binary: lints, build and size budget (statics and the measured stack)"
    cargo clippy --release -p firmware --target thumbv7em-none-eabihf -- -D warnings
    cargo clippy --release -p firmware --target thumbv7em-none-eabihf --features cia402 -- -D warnings
    keep size bash tests/firmware-size.sh
fi

step "unit, closed-loop and command-line tests"
keep cargo cargo test --workspace

if ! $quick; then
    step "DBC cross-check: Rust encoder -> candump log -> python-can + cantools; the EDS through canopen"
    keep dbc bash tests/dbc-cross-check.sh

    step "campaign: the 200 runs of examples/sweep/, unsharded and on a single-node Slurm cluster as 4 shards merged by a dependent job (same bytes)"
    keep sweep bash tests/sweep-check.sh

    step "long runs: 8 simulated hours as exact as 10 minutes (circle; figure-eight with the crab adaptation off), in-process, on the release build"
    keep long bash tests/long-runs.sh

    step "simulator speed: hil-sim bench on the release build (printed against its targets: wall time on a shared machine is a measurement, not a pass or fail)"
    keep bench cargo run --release -q -p hil-sim -- bench --repeat 5

    step "run.mcap for Foxglove: the main job's, read back by the mcap package and checked against log.csv and bus.log"
    keep mcap bash tests/mcap-check.sh

    step "the documentation's generated tables (results, faults, the reduced plant, the SMC gains, the robust laws, the README's headline rows) as the release build prints them"
    keep tables python3 tests/tables-check.py "$(. tests/lib.sh && target_dir)/release/hil-sim"

    step "HIL on a real vcan bus in a QEMU VM: simulator and firmware twin as separate processes"
    keep vcan bash tests/vcan-hil.sh
fi

# One closing line over all test binaries (cargo prints one per binary, the last often empty).
step "summary"
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$steps/cargo"
if ! $quick; then
    grep "^firmware size" "$steps/size"
    grep -E "^(build|timing)" "$steps/timing"
    last dbc 2
    grep '^sweep-check:' "$steps/sweep"
    tail -n 2 "$steps/long"
    grep '^mcap-check:' "$steps/mcap"
    last tables
    grep 'x real time' "$steps/bench"
    last fuzz
    grep '^module order:' "$steps/vcan"
    last vcan
fi
echo "wall time per step (total $SECONDS s):"
cat "$steps/times"
