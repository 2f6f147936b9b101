#!/usr/bin/env bash
# The STM32G474 binary, with native and with CiA 402 drives: builds for thumbv7em-none-eabihf
# and fits its budget of 192 KiB flash
# (vector table, code, read-only data and the initial values of .data) and 64 KiB of RAM: the
# statics (.data, .bss, .uninit) and the stack. The stack is the control period's, measured by
# stack painting under QEMU (tests/timing-budget.sh, which runs first and leaves it in the
# target directory), plus 2 KiB for what is not measured there: the thread-mode executor's
# receive tasks and store task (its buffers are statics, counted; its call stack through
# sequential-storage and postcard is not measured) and embassy's FDCAN interrupt handlers,
# each entry with its 104-byte FPU exception frame. The flash budget is three quarters of bank
# 1's 256 KiB, where the code runs in dual-bank mode (memory.x; the parameter store is in bank
# 2): 64 KiB kept for what comes next. It was a quarter of the chip's 512 KiB until the routes
# (issue 33: the checks, the cursor, the upload) took the binary past 128 KiB. The RAM budget is
# issue 33's 64 KiB in all, two thirds of the 96 KiB SRAM (the 32 KiB CCM SRAM is unused): the
# route buffers are 20 KiB of the statics. Uses llvm-size from rustup's llvm-tools.
set -euo pipefail
cd "$(dirname "$0")/.."
source tests/lib.sh

rustup target add thumbv7em-none-eabihf >/dev/null 2>&1
rustup component add llvm-tools >/dev/null 2>&1
size_tool="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin/llvm-size"
status=0
unmeasured=2048
# the native build, then the CiA 402 one (FDCAN1 and FDCAN2)
for features in "" "--features cia402"; do
    stack_file="$(target_dir)/stack-$([ -z "$features" ] && echo native || echo cia402)"
    [ -s "$stack_file" ] || { echo "firmware size: no measured stack in $stack_file: run tests/timing-budget.sh first" >&2; exit 1; }
    stack=$(tr -dc 0-9 < "$stack_file")
    cargo build --release -p firmware --target thumbv7em-none-eabihf $features
    "$size_tool" -A "$(target_dir)/thumbv7em-none-eabihf/release/firmware" | awk -v build="${features:-native drives}" -v stack="$stack" -v unmeasured="$unmeasured" '
        $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
        $1 == ".data" { flash += $2; ram += $2 }
        $1 == ".bss" || $1 == ".uninit" { ram += $2 }
        END {
            total = ram + stack + unmeasured
            ok = flash <= 196608 && total <= 65536
            printf "firmware size (%s): flash %d bytes (%.1f KiB of 192), RAM %d bytes (%.1f KiB of 64: statics %d, control stack %d measured, %d for the interrupt handlers and thread mode): %s\n",
                build, flash, flash / 1024, total, total / 1024, ram, stack, unmeasured, ok ? "ok" : "FAILED"
            exit ok ? 0 : 1
        }' || status=1
done
exit $status
