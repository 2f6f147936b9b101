#!/usr/bin/env bash
# Every test of the project, in the order CI runs them. Needs only the Rust toolchain (rustup):
# it installs the Cortex-M4F target and the components it uses.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "toolchain: thumbv7em-none-eabihf target, rustfmt, clippy"
rustup target add thumbv7em-none-eabihf
rustup component add rustfmt clippy

step "formatting"
cargo fmt --all --check

step "lints"
cargo clippy --workspace --all-targets -- -D warnings

step "controller-core and can-protocol for the Cortex-M4F (no_std, no heap)"
cargo build --release -p controller-core -p can-protocol --target thumbv7em-none-eabihf

step "the STM32G474 binary: lints, build and size budget"
cargo clippy --release -p firmware --target thumbv7em-none-eabihf -- -D warnings
size=$(bash tests/firmware-size.sh | tee /dev/stderr | tail -n 1)

step "timing budget: the control step on a Cortex-M4F under QEMU"
timing=$(bash tests/timing-budget.sh | tee /dev/stderr | tail -n 2)

step "unit, closed-loop and command-line tests"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo test --workspace 2>&1 | tee "$log"

step "DBC cross-check: Rust encoder -> candump log -> python-can + cantools"
dbc=$(bash tests/dbc-cross-check.sh | tee /dev/stderr | tail -n 1)

step "fuzzing the can-protocol receiver (cargo-fuzz, 60 s)"
fuzz=$(bash tests/fuzz-smoke.sh 60 | tee /dev/stderr | tail -n 1)

step "HIL on a real vcan bus in a QEMU VM: simulator and firmware twin as separate processes"
vcan=$(bash tests/vcan-hil.sh | tee /dev/stderr | tail -n 1)

# One closing line over all test binaries (cargo prints one per binary, the last often empty).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "\ntests: %d passed, %d failed\n", p, f }' "$log"
printf '%s\n%s\n%s\n%s\n%s\n' "$size" "$timing" "$dbc" "$fuzz" "$vcan"
