#!/usr/bin/env bash
# Hardware-in-the-loop on a real virtual CAN bus. This machine's kernel has no CAN, so a small
# QEMU VM (TCG) boots Debian's own kernel with an initramfs: busybox, the CAN modules, can-utils
# and the hil-sim and firmware-host that `cargo test --workspace` built (with the libraries ldd
# names for them). In it, vcan0 is real, and the simulator and
# the firmware twin run as separate processes, both in lockstep (the guest runs ~5x slower
# than real time). The results come back on a raw disk image and are checked here
# (tests/vcan-hil/check.py). Ends with `vcan HIL: N passed, N failed`; exits non-zero on a
# failure or a time-out. VCAN_HIL_BREAK=no-firmware leaves the twin out, which must fail;
# VCAN_HIL_BREAK=module-order loads the modules backwards, which must be reported as such.
#
# The kernel modules are loaded in the order their own `depends=` strings give
# (tests/vcan-hil/modules.py); that order logic is checked first, on the committed fixture of
# a kernel that broke a hand-written order and on the kernel booted today.
set -euo pipefail
cd "$(dirname "$0")/.."
source tests/lib.sh

target=$(target_dir)
work="$target/vcan-hil"
mkdir -p "$work"
need_packages qemu-system-x86_64:qemu-system-x86 busybox:busybox-static candump:can-utils \
    cpio:cpio xz:xz-utils strip:binutils tc:iproute2
[ -x /usr/bin/python3.11 ] || { as_root apt-get update -q; as_root apt-get install -y -q python3.11; }
python=$(pyenv)

# fail MESSAGE: the closing lines of a run that could not check anything.
fail() {
    echo "vcan HIL: $*"
    echo "vcan HIL: 0 passed, 1 failed"
    exit 1
}

# The kernel: whatever linux-image-amd64 depends on today, booted as the uncompressed ELF.
kernel_package() {
    apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ { print $2; exit }'
}
kpkg=$(kernel_package)
if [ -z "$kpkg" ]; then
    as_root apt-get update -q
    kpkg=$(kernel_package)
fi
[ -n "$kpkg" ] || fail "apt knows no linux-image-amd64"
kdir="$work/$kpkg"
if [ ! -f "$kdir/vmlinux" ]; then
    rm -rf "$kdir" && mkdir -p "$kdir"
    (cd "$kdir" && apt-get download "$kpkg" >/dev/null 2>&1)
    dpkg-deb -x "$kdir"/*.deb "$kdir/x"
    bz=$(ls "$kdir"/x/boot/vmlinuz-*)
    # The bzImage's payload is xz: decompress from its magic (FD 37 7A 58 5A 00).
    off=$(LC_ALL=C grep -obUaP '\xfd7zXZ\x00' "$bz" | head -n 1 | cut -d: -f1)
    tail -c +$((off + 1)) "$bz" | xz -dc --single-stream > "$kdir/vmlinux" 2>/dev/null || true
    [ -s "$kdir/vmlinux" ] || fail "cannot unpack the kernel of $kpkg"
fi
kver=${kpkg#linux-image-}
mods=$(ls -d "$kdir"/x/lib/modules/*)

# The load-order logic, on the fixture and on today's kernel: every module after what it needs.
order_ok=true
for source in tests/vcan-hil/modules-6.1.0-58.txt "$mods"; do
    "$python" tests/vcan-hil/modules.py check "$source" || order_ok=false
done
$order_ok || fail "the module load order is wrong (see the module order lines above)"

# The binaries the cargo tests built (the test profile: no build of every crate again for a
# static target), without their debug information.
{ read -r hil_sim || true; read -r firmware_host || true; read -r ssmr_param || true; } < <(workspace_bin hil-sim firmware-host ssmr-param)
[ -x "$hil_sim" ] && [ -x "$firmware_host" ] && [ -x "$ssmr_param" ] ||
    fail "cargo test --workspace built no hil-sim, firmware-host or ssmr-param"

# The initramfs.
root="$work/root"
rm -rf "$root" && mkdir -p "$root"/{bin,proc,sys,dev,tmp,out,mods,scen,lib64,lib/x86_64-linux-gnu}
cp "$(command -v busybox)" "$root/bin/"
"$python" tests/vcan-hil/modules.py install "$mods" "$root/mods" || fail "cannot collect the kernel modules"
for t in candump cansend cangen; do cp "$(command -v $t)" "$root/bin/"; done
# iproute2's tc (busybox's has no pfifo), at its own path: the tx-refused case's qdisc
mkdir -p "$root/usr/sbin" && cp "$(command -v tc)" "$root/usr/sbin/tc"
for b in "$hil_sim" "$firmware_host" "$ssmr_param"; do strip --strip-debug -o "$root/bin/$(basename "$b")" "$b"; done
for lib in $( (for b in "$(command -v candump)" "$hil_sim" "$firmware_host" "$ssmr_param"; do ldd "$b"; done) |
    awk '/=> \// { print $3 } /^[ \t]*\// { print $1 }' | sort -u); do
    cp --parents "$lib" "$root/" 2>/dev/null || cp "$lib" "$root/lib64/"
done
for lib in $(ldd "$(command -v tc)" | awk '/=> \// { print $3 } /^[ \t]*\// { print $1 }'); do
    cp --parents -L "$lib" "$root/" 2>/dev/null || true
done
cp tests/vcan-hil/*.toml hil-sim/routes/lane-change.toml "$root/scen/"
# Python in the guest, for the live exchange with a CANopen master we did not write: Debian's
# interpreter with the libraries ldd names for it and its extension modules, its standard
# library without what no test imports, and canopen with python-can and what they need, as
# pip put them in target/pyenv (pure Python, but wrapt's extension module).
pyroot="$root/usr/lib/python3.11"
mkdir -p "$root/usr/bin" "$root/usr/lib" "$root/pylib"
cp /usr/bin/python3.11 "$root/usr/bin/python3"
cp -r /usr/lib/python3.11 "$root/usr/lib/"
rm -rf "$pyroot"/{test,idlelib,tkinter,ensurepip,lib2to3,turtledemo,config-3.11-*,site-packages,dist-packages}
find "$pyroot" -name __pycache__ -prune -exec rm -rf {} +
for lib in $( (ldd /usr/bin/python3.11; for so in "$pyroot"/lib-dynload/*.so; do ldd "$so"; done) 2>/dev/null |
    awk '/=> \// { print $3 } /^[ \t]*\// { print $1 }' | sort -u); do
    cp --parents -L "$lib" "$root/" 2>/dev/null || true
done
site=$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
for pkg in canopen can packaging wrapt typing_extensions.py; do cp -r "$site/$pkg" "$root/pylib/"; done
cp tests/vcan-hil/canopen_master.py tests/vcan-hil/canopen_drives.py tests/vcan-hil/commission.py \
    tests/vcan-hil/route_client.py tests/vcan-hil/codecs_ssmr.py \
    hil-sim/cia402-drive.eds firmware/controller.eds "$root/scen/"
cp tests/vcan-hil/guest.sh "$root/guest.sh"
cat > "$root/init" <<INIT
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
BREAK=${VCAN_HIL_BREAK:-} sh /guest.sh
poweroff -f
INIT
chmod +x "$root/init"
(cd "$root" && find . | cpio -o -H newc 2>/dev/null | gzip -1) > "$work/initrd.gz"

# Boot, run, bring the results back.
rm -f "$work/results.img" && truncate -s 256M "$work/results.img"
echo "vcan HIL: booting $kver under QEMU (TCG)"
status=0
timeout 1200 qemu-system-x86_64 -M pc -accel tcg -smp 2 -m 1024 -nographic -no-reboot \
    -kernel "$kdir/vmlinux" -initrd "$work/initrd.gz" \
    -append "console=ttyS0 quiet panic=-1" \
    -drive file="$work/results.img",format=raw,if=virtio > "$work/console.log" 2>&1 || status=$?
grep -a '^vcan HIL' "$work/console.log" || true
console_tail() { echo "vcan HIL: the console's last lines ($work/console.log):"; tail -n 30 "$work/console.log"; }
if [ "$status" != 0 ]; then
    console_tail
    fail "the VM failed or timed out (exit $status)"
fi
if grep -aq '^vcan HIL: module .* did not load' "$work/console.log"; then
    fail "kernel modules did not load in the guest (lines above), so the cases could not run"
fi
rm -rf "$work/out" && mkdir -p "$work/out"
tar xf "$work/results.img" -C "$work/out" 2>/dev/null || true
if [ -z "$(ls -A "$work/out")" ]; then
    console_tail
    fail "no results came back: the guest's results disk was missing or empty"
fi
"$python" tests/vcan-hil/check.py "$work/out" can-protocol/ssmr.dbc
