#!/bin/sh
# Runs inside the VM: real vcan0, the simulator and the firmware twin as separate processes,
# can-utils as a third client. Each case leaves its files in /out/<case>; the host checks them.
set -u
echo; echo "vcan HIL: guest kernel $(uname -r)"
# CAN, and the virtio disk that carries the results out, in the order the host computed from
# the modules' own depends= (tests/vcan-hil/modules.py). A failure is named with the kernel's
# words, on the console, which the host reads. BREAK=module-order loads them backwards, to
# show that report.
order=/mods/load-order
[ "${BREAK:-}" = module-order ] && tac /mods/load-order > /tmp/order && order=/tmp/order
failed=0
while read -r m; do
    if ! err=$(insmod "/mods/$m.ko" 2>&1); then
        echo "vcan HIL: module $m did not load: $err; kernel: $(dmesg | tail -n 2 | tr '\n' ' ')"
        failed=1
    fi
done < "$order"
# Without its modules no case can run: the host reports the lines above.
[ $failed = 0 ] || poweroff -f
# vcan0: FDCAN1's bus (every native drive; CiA 402 drives FL and RL); vcan1: FDCAN2's (CiA 402
# drives FR and RR)
for i in vcan0 vcan1; do ip link add dev $i type vcan && ip link set up $i; done

# after_tracking PERIODS [PERIOD_ID]: returns once the controller's status reports Tracking and
# PERIODS control periods have followed it, counted by the frame the controller sends once a
# period on vcan0 (the torque command 0x010; the SYNC 0x080 with CiA 402 drives): the same point
# of the run however fast this guest is. ControllerStatus is 0x060, its state the high nibble
# of byte 1 (Tracking = 4).
after_tracking() {
    id=${2:-010}
    candump -L vcan0,060:7FF,$id:7FF | awk -v n="$1" -v id="$id" '
        { split($3, f, "#") }
        f[1] == "060" && substr(f[2], 3, 1) == "4" { tracking = 1 }
        tracking && f[1] == id && ++seen >= n { exit }'
}

# case NAME SCENARIO [EXTRA] [PROFILE]: firmware-host, candump and hil-sim on vcan0 (and vcan1
# with PROFILE cia402, which the scenario's drive_profile must say too); EXTRA is a shell
# command run alongside (a third-party client).
case_run() {
    name=$1 scenario=$2 extra=${3:-} profile=${4:-native}
    out=/out/$name
    mkdir -p "$out"
    echo "vcan HIL: running $name"
    began=$(date +%s)
    buses="--can vcan0" dumped=vcan0
    [ "$profile" = cia402 ] && buses="--can vcan0 --can2 vcan1" dumped="vcan0 vcan1"
    # shellcheck disable=SC2086 # one interface name a word
    candump -L $dumped > "$out/candump.log" &
    dump=$!
    if [ "${BREAK:-}" != no-firmware ]; then
        # shellcheck disable=SC2086
        firmware-host --drive-profile "$profile" $buses --clock lockstep --summary "$out/fw.json" > "$out/fw.log" 2>&1 &
        fw=$!
    fi
    if [ -n "$extra" ]; then
        # A subshell, so that it knows after_tracking; EXTRA ends with exec, so $ex is the
        # client itself.
        (eval "$extra") > "$out/extra.log" 2>&1 &
        ex=$!
    fi
    # shellcheck disable=SC2086
    hil-sim run $buses --clock lockstep --scenario "/scen/$scenario.toml" --no-plots --out "$out" > "$out/sim.log" 2>&1
    echo $? > "$out/sim.rc"
    # The third client stops first, for good, so that every frame it sent is queued at the
    # firmware (which drains its socket before its summary) and in candump.
    if [ -n "$extra" ]; then
        kill $ex 2>/dev/null
        wait $ex 2>/dev/null
    fi
    if [ "${BREAK:-}" != no-firmware ]; then
        kill -INT $fw
        wait $fw
        echo $? > "$out/fw.rc"
    fi
    sleep 0.2
    kill -INT $dump
    wait $dump
    # What an EXTRA left waiting (a case that never reached tracking) ends with its case.
    killall -q candump cangen 2>/dev/null
    echo "vcan HIL: $name: simulator exit $(cat "$out/sim.rc"), firmware exit $(cat "$out/fw.rc" 2>/dev/null) ($(( $(date +%s) - began )) s)"
    [ "$(cat "$out/sim.rc")" = 0 ] || tail -n 3 "$out/sim.log"
}

case_run nominal nominal
case_run drive-silent drive-silent
# A stop typed with can-utils, 2 s of tracking into the run.
case_run estop estop "after_tracking 2000 && exec cansend vcan0 000#06"
# Garbage at 500 frames/s (wall clock): random extended IDs, lengths and data, from 2 s of
# tracking on.
case_run garbage garbage "after_tracking 2000 && exec cangen vcan0 -e -g 2 -I r -L r -D r"
# CiA 402 drives on two buses: the paper circle at p = 0.875 (the master configures the
# emulated drives by SDO, starts them and drives them by SYNC and PDOs), and NMT stop-all typed
# with can-utils on both buses 2 s into tracking, which stops the drives without the controller.
# Velocity mode: set-points typed with can-utils, 1 s at 50 Hz (ssmr-param's frames, printed
# without a bus beforehand), from the first tracking period on; then silence, and the node's
# deadman stops the robot.
ssmr-param drive 0.4 0.2 --seconds 1 --rate 50 --dry-run > /tmp/teleop-frames
case_run teleop-deadman teleop-deadman \
    "after_tracking 1 && for f in \$(cat /tmp/teleop-frames); do cansend vcan0 \$f; sleep 0.02; done; exec sleep 30"
case_run cia402 cia402 "" cia402
case_run cia402-nmt-stop cia402-nmt-stop \
    "after_tracking 2000 080 && cansend vcan0 000#0200 && exec cansend vcan1 000#0200" cia402

# The node's transmit queue refuses every frame for 1 s: a pfifo with no room as vcan0's root
# qdisc, so that each write gets ENOBUFS. firmware-host alone, on the realtime clock (lockstep
# would not tick without frames): it must neither stall nor exit, and count every frame refused.
mkdir -p /out/tx-refused
echo "vcan HIL: running tx-refused"
began=$(date +%s)
fw=
[ "${BREAK:-}" != no-firmware ] && {
    firmware-host --can vcan0 --duration 4 --summary /out/tx-refused/fw.json > /out/tx-refused/fw.log 2>&1 &
    fw=$!
}
sleep 1.5
# the window's bounds, from the guest's uptime (10 ms steps): the qdisc refuses from some time
# in the first tc's run to some time in the second's, and each takes a while in this guest
up() { cut -d' ' -f1 /proc/uptime; }
a0=$(up)
/usr/sbin/tc qdisc add dev vcan0 root pfifo limit 0 > /out/tx-refused/tc.log 2>&1
a1=$(up)
sleep 1
d0=$(up)
/usr/sbin/tc qdisc del dev vcan0 root >> /out/tx-refused/tc.log 2>&1
d1=$(up)
echo "{\"least_s\": $(echo "$d0 $a1" | awk '{ print $1 - $2 }'), \"most_s\": $(echo "$d1 $a0" | awk '{ print $1 - $2 + 0.01 }')}" > /out/tx-refused/window.json
[ -n "$fw" ] && { wait $fw; echo $? > /out/tx-refused/fw.rc; }
echo "vcan HIL: tx-refused: firmware exit $(cat /out/tx-refused/fw.rc) ($(( $(date +%s) - began )) s), $(head -c 300 /out/tx-refused/fw.json 2>/dev/null) $(cat /out/tx-refused/tc.log)"

# end_alone NAME: the end of a case run outside case_run: firmware-host ($fw) stopped and its
# exit kept, then candump ($dump) once the last frames are in.
end_alone() {
    kill -INT "$fw"
    wait "$fw"
    echo $? > "/out/$1/fw.rc"
    sleep 0.2
    kill -INT "$dump"
    wait "$dump"
}

# A route uploaded by ssmr-param, the host tool, to firmware-host on vcan0: firmware-host alone
# on the realtime clock (it waits for drives that never come, which stops neither an upload nor
# a commit: the App takes the route at its next Ready period). The lane change planned, each
# segment a segmented SDO download of its 60-byte record, then the commit.
mkdir -p /out/route-upload
echo "vcan HIL: running route-upload"
began=$(date +%s)
candump -L vcan0 > /out/route-upload/candump.log &
dump=$!
firmware-host --can vcan0 --duration 90 --summary /out/route-upload/fw.json > /out/route-upload/fw.log 2>&1 &
fw=$!
sleep 0.5
ssmr-param --can vcan0 --timeout 2 route /scen/lane-change.toml > /out/route-upload/upload.log 2>&1
echo $? > /out/route-upload/upload.rc
end_alone route-upload
echo "vcan HIL: route-upload: ssmr-param exit $(cat /out/route-upload/upload.rc), firmware $(cat /out/route-upload/fw.rc) ($(( $(date +%s) - began )) s): $(tail -c 200 /out/route-upload/upload.log)"

# A route driven over SocketCAN: hil-sim's host uploads the short route to firmware-host on
# vcan0 through its SDO server (the same streamer as ssmr-param), commits it after 8 segments,
# starts it and streams the rest while the simulated robot drives it; the node arrives at the
# goal and holds it (13 s of tracking: the route's 10.8 s and the arrival).
mkdir -p /out/route-bus
echo "vcan HIL: running route-bus"
began=$(date +%s)
candump -L vcan0 > /out/route-bus/candump.log &
dump=$!
firmware-host --can vcan0 --clock lockstep --summary /out/route-bus/fw.json > /out/route-bus/fw.log 2>&1 &
fw=$!
hil-sim run --can vcan0 --clock lockstep --route /scen/short-route.toml --duration 13 --no-plots \
    --out /out/route-bus > /out/route-bus/sim.log 2>&1
echo $? > /out/route-bus/sim.rc
end_alone route-bus
echo "vcan HIL: route-bus: simulator exit $(cat /out/route-bus/sim.rc), firmware $(cat /out/route-bus/fw.rc) ($(( $(date +%s) - began )) s)"
[ "$(cat /out/route-bus/sim.rc)" = 0 ] || tail -n 3 /out/route-bus/sim.log

# A route uploaded by python canopen, an independent client: ssmr-param plans python-route.toml
# (no bus) into a CSV of segments, which tests/vcan-hil/route_client.py packs with its own
# encoder (struct.pack and its own CRC-32C, from the documented layout), downloads segment by
# segment to firmware-host's SDO server, commits, then selects and starts with can-protocol
# frames it builds itself. hil-sim simulates the robot and neither uploads nor starts
# (--route-client external); the node drives the route to its goal and holds it.
mkdir -p /out/route-canopen
echo "vcan HIL: running route-canopen"
began=$(date +%s)
ssmr-param route /scen/python-route.toml --dry-run --segments /tmp/python-route.csv > /out/route-canopen/plan.log 2>&1
candump -L vcan0 > /out/route-canopen/candump.log &
dump=$!
firmware-host --can vcan0 --clock lockstep --summary /out/route-canopen/fw.json > /out/route-canopen/fw.log 2>&1 &
fw=$!
PYTHONHOME=/usr PYTHONPATH=/pylib python3 /scen/route_client.py /tmp/python-route.csv /scen/controller.eds \
    /out/route-canopen/client.json > /out/route-canopen/client.log 2>&1 &
client=$!
hil-sim run --can vcan0 --clock lockstep --route /scen/python-route.toml --route-client external \
    --duration 8 --no-plots --out /out/route-canopen > /out/route-canopen/sim.log 2>&1
echo $? > /out/route-canopen/sim.rc
wait $client
end_alone route-canopen
echo "vcan HIL: route-canopen: simulator exit $(cat /out/route-canopen/sim.rc), firmware $(cat /out/route-canopen/fw.rc) ($(( $(date +%s) - began )) s): $(head -c 300 /out/route-canopen/client.json 2>/dev/null)"
[ "$(cat /out/route-canopen/sim.rc)" = 0 ] || tail -n 3 /out/route-canopen/sim.log

# Commissioning: python canopen as the client of the controller node's SDO server, from the
# node's EDS. Run 1 (the circle, 10 s): while tracking, the identity, the name and three
# refusals; once the node has stopped, the whole set read, tuning.velocity.tau_max halved in
# it, written back as one segmented DOMAIN and saved (0x1010). firmware-host restarts on the
# same store; the value reads back, and run 2 tracks with it.
mkdir -p /out/commission
echo "vcan HIL: running commission"
began=$(date +%s)
py() { PYTHONHOME=/usr PYTHONPATH=/pylib python3 /scen/commission.py "$1" /scen/controller.eds "/out/commission/$1.json"; }
candump -L vcan0 > /out/commission/candump.log &
dump=$!
firmware-host --can vcan0 --clock lockstep --store /tmp/node.store --summary /out/commission/fw1.json > /out/commission/fw1.log 2>&1 &
fw=$!
PYTHONHOME=/usr PYTHONPATH=/pylib python3 /scen/commission.py tracking /scen/controller.eds \
    /out/commission/tracking.json /tmp/commission-ready > /out/commission/tracking.log 2>&1 &
client=$!
for i in $(seq 600); do [ -f /tmp/commission-ready ] && break; sleep 0.1; done
hil-sim run --can vcan0 --clock lockstep --scenario /scen/nominal.toml --no-plots --out /out/commission/before > /out/commission/before.log 2>&1
echo $? > /out/commission/before.rc
wait $client
py set > /out/commission/set.log 2>&1
kill -INT $fw; wait $fw; echo $? > /out/commission/fw1.rc
firmware-host --can vcan0 --clock lockstep --store /tmp/node.store --summary /out/commission/fw2.json > /out/commission/fw2.log 2>&1 &
fw=$!
py read > /out/commission/read.log 2>&1
hil-sim run --can vcan0 --clock lockstep --scenario /scen/nominal.toml --no-plots --out /out/commission/after > /out/commission/after.log 2>&1
echo $? > /out/commission/after.rc
kill -INT $fw; wait $fw; echo $? > /out/commission/fw2.rc
sleep 0.2
kill -INT $dump
wait $dump
echo "vcan HIL: commission: runs exit $(cat /out/commission/before.rc) $(cat /out/commission/after.rc), firmware $(cat /out/commission/fw1.rc) $(cat /out/commission/fw2.rc) ($(( $(date +%s) - began )) s), set $(head -c 300 /out/commission/set.json 2>/dev/null)"

# The Python canopen package as the master of our emulated CiA 402 drive (node 1): it loads the
# drive's EDS, reads by SDO, maps a TPDO, starts the node and counts the TPDOs on its SYNCs.
mkdir -p /out/canopen
echo "vcan HIL: running canopen"
candump -L vcan0 > /out/canopen/candump.log &
dump=$!
PYTHONHOME=/usr PYTHONPATH=/pylib python3 /scen/canopen_master.py /scen/cia402-drive.eds \
    /out/canopen/master.json /tmp/master-ready > /out/canopen/master.log 2>&1 &
master=$!
# the drive boots once the master listens (Python starts slowly in this guest), 60 s at most
for i in $(seq 600); do [ -f /tmp/master-ready ] && break; sleep 0.1; done
hil-sim drive --can vcan0 --node 1 --seconds 12 > /out/canopen/drive.json 2> /out/canopen/drive.log
echo $? > /out/canopen/drive.rc
wait $master
sleep 0.2
kill -INT $dump
wait $dump
echo "vcan HIL: canopen: drive exit $(cat /out/canopen/drive.rc), master $(head -c 300 /out/canopen/master.json 2>/dev/null)"

# The other way round: our firmware master (firmware-host, at 100 Hz: Python in this guest is
# slow) configures and starts four CiA 402 drives that canopen's LocalNode emulates, nodes 1, 2
# on vcan0 and 3, 4 on vcan1, from our EDS.
mkdir -p /out/canopen-drives
echo "vcan HIL: running canopen-drives"
candump -L vcan0 vcan1 > /out/canopen-drives/candump.log &
dump=$!
PYTHONHOME=/usr PYTHONPATH=/pylib python3 /scen/canopen_drives.py /scen/cia402-drive.eds \
    /out/canopen-drives/drives.json /tmp/drives-ready 60 > /out/canopen-drives/drives.log 2>&1 &
drives=$!
for i in $(seq 600); do [ -f /tmp/drives-ready ] && break; sleep 0.1; done
firmware-host --drive-profile cia402 --can vcan0 --can2 vcan1 --rate 100 --duration 90 \
    --summary /out/canopen-drives/fw.json > /out/canopen-drives/fw.log 2>&1 &
fw=$!
wait $drives
kill -INT $fw
wait $fw
echo $? > /out/canopen-drives/fw.rc
sleep 0.2
kill -INT $dump
wait $dump
echo "vcan HIL: canopen-drives: firmware exit $(cat /out/canopen-drives/fw.rc), drives $(head -c 300 /out/canopen-drives/drives.json 2>/dev/null)"

for i in 1 2 3 4 5 6 7 8 9 10; do [ -b /dev/vda ] && break; sleep 0.2; done
if [ -b /dev/vda ]; then
    cd /out && tar cf /dev/vda .
    echo "vcan HIL: guest done"
else
    echo "vcan HIL: the results disk /dev/vda did not appear; the block devices: $(ls /sys/block | tr '\n' ' ')"
fi
