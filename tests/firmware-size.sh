#!/usr/bin/env bash
# The STM32G474 binary, with native and with CiA 402 drives: builds for thumbv7em-none-eabihf
# and fits its budget of 128 KiB flash
# (vector table, code, read-only data and the initial values of .data) and 32 KiB of static
# RAM (.data, .bss, .uninit; the stack comes on top). Uses llvm-size from rustup's llvm-tools.
set -euo pipefail
cd "$(dirname "$0")/.."
source tests/lib.sh

rustup target add thumbv7em-none-eabihf >/dev/null 2>&1
rustup component add llvm-tools >/dev/null 2>&1
size_tool="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin/llvm-size"
status=0
# the native build, then the CiA 402 one (FDCAN1 and FDCAN2)
for features in "" "--features cia402"; do
    cargo build --release -p firmware --target thumbv7em-none-eabihf $features
    "$size_tool" -A "$(target_dir)/thumbv7em-none-eabihf/release/firmware" | awk -v build="${features:-native drives}" '
        $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
        $1 == ".data" { flash += $2; ram += $2 }
        $1 == ".bss" || $1 == ".uninit" { ram += $2 }
        END {
            ok = flash <= 131072 && ram <= 32768
            printf "firmware size (%s): flash %d bytes (%.1f KiB of 128), static RAM %d bytes (%.1f KiB of 32): %s\n",
                build, flash, flash / 1024, ram, ram / 1024, ok ? "ok" : "FAILED"
            exit ok ? 0 : 1
        }' || status=1
done
exit $status
