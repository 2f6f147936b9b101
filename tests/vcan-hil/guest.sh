#!/bin/sh
# Runs inside the VM: real vcan0, the simulator and the firmware twin as separate processes,
# can-utils as a third client. Each case leaves its files in /out/<case>; the host checks them.
set -u
# CAN, then the virtio disk that carries the results out.
for m in can-dev vcan can can-raw virtio virtio_ring virtio_pci_modern_dev virtio_pci_legacy_dev \
    virtio_pci virtio_blk; do
    insmod /mods/$m.ko
done
ip link add dev vcan0 type vcan && ip link set up vcan0

# case NAME SCENARIO [EXTRA]: firmware-host, candump and hil-sim on vcan0; EXTRA is a shell
# command run alongside (a third-party client).
case_run() {
    name=$1 scenario=$2 extra=${3:-}
    out=/out/$name
    mkdir -p "$out"
    echo "vcan HIL: running $name"
    candump -L vcan0 > "$out/candump.log" &
    dump=$!
    if [ "${BREAK:-}" != no-firmware ]; then
        firmware-host --can vcan0 --clock lockstep --summary "$out/fw.json" > "$out/fw.log" 2>&1 &
        fw=$!
    fi
    if [ -n "$extra" ]; then
        sh -c "$extra" > "$out/extra.log" 2>&1 &
        ex=$!
    fi
    hil-sim run --can vcan0 --clock lockstep --scenario "/scen/$scenario.toml" --no-plots --out "$out" > "$out/sim.log" 2>&1
    echo $? > "$out/sim.rc"
    [ -n "$extra" ] && kill $ex 2>/dev/null
    if [ "${BREAK:-}" != no-firmware ]; then
        kill -INT $fw
        wait $fw
        echo $? > "$out/fw.rc"
    fi
    sleep 0.2
    kill -INT $dump
    wait $dump
    echo "vcan HIL: $name: simulator exit $(cat "$out/sim.rc"), firmware exit $(cat "$out/fw.rc" 2>/dev/null)"
    [ "$(cat "$out/sim.rc")" = 0 ] || tail -n 3 "$out/sim.log"
}

case_run nominal nominal
case_run perturbed perturbed
case_run drive-silent drive-silent
# A stop typed with can-utils, 4 s (wall) into the run: well into tracking in this guest.
case_run estop estop "sleep 4; cansend vcan0 000#06"
# Garbage at 500 frames/s: random extended IDs, lengths and data, from 3 s (wall) on.
case_run garbage garbage "sleep 3; cangen vcan0 -e -g 2 -I r -L r -D r"

for i in 1 2 3 4 5 6 7 8 9 10; do [ -b /dev/vda ] && break; sleep 0.2; done
cd /out && tar cf /dev/vda .
echo "vcan HIL: guest done"
