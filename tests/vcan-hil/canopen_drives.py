"""Runs inside the VM: four CiA 402 drives emulated by the Python `canopen` package's LocalNode
(2.4.1, not ours; its SDO server and NMT slave, our EDS as their object dictionary), nodes 1
and 2 on vcan0 and 3 and 4 on vcan1, for our firmware master (`firmware-host --drive-profile
cia402`) to configure and start. canopen answers NMT reset with no boot-up of its own, so this
script sends it (a drive does), and its heartbeats go from a thread. Once every node is Operational, each one's RPDO1 is mapped
from what our master wrote into its dictionary, and canopen decodes the RPDO1s that follow.
Writes what each node holds as JSON; the host checks it against what the master must write
(tests/vcan-hil/check.py). Usage: canopen_drives.py EDS OUT.json READY_FILE SECONDS"""
import json
import sys
import time
import traceback

import can
import canopen

# what the host checks: (index, sub) of each object our master configures
OBJECTS = [(0x6060, 0), (0x6072, 0), (0x605A, 0), (0x6007, 0), (0x1029, 1), (0x1016, 1),
           (0x1017, 0), (0x1400, 1), (0x1400, 2), (0x1400, 5), (0x1600, 0), (0x1600, 1),
           (0x1600, 2), (0x1800, 1), (0x1800, 2), (0x1A00, 0), (0x1A00, 1), (0x1A00, 2),
           (0x1A00, 3), (0x1801, 1), (0x1801, 2), (0x1A01, 0), (0x1A01, 1)]


def main(eds, out, ready, seconds):
    seen = {"nodes": {}}
    nets, nodes = [], {}
    try:
        for channel, ids in [("vcan0", (1, 2)), ("vcan1", (3, 4))]:
            net = canopen.Network()
            net.connect(interface="socketcan", channel=channel)
            # heartbeats from a thread: python-can's periodic sender needs the kernel's
            # CAN_BCM, which this guest does not load
            net.bus._send_periodic_internal = (  # noqa: SLF001 - python-can's own fallback
                lambda *a, bus=net.bus, **k: can.BusABC._send_periodic_internal(bus, *a, **k))
            nets.append(net)
            for n in ids:
                node = canopen.LocalNode(n, eds)
                net.add_node(node)
                nodes[n] = node

        def on_nmt(node):
            def cb(can_id, data, timestamp):
                command, target = data[0], data[1]
                if command in (0x81, 0x82) and target in (0, node.id):
                    # reset: INITIALISING (the boot-up message), then PRE-OPERATIONAL
                    node.nmt.send_command(0x82)
                    node.nmt.send_command(0x80)
            return cb

        for node in nodes.values():
            node.network.subscribe(0, on_nmt(node))
        open(ready, "w").close()
        deadline = time.time() + seconds
        while time.time() < deadline and not all(
                n.nmt.state == "OPERATIONAL" for n in nodes.values()):
            time.sleep(0.05)
        seen["operational"] = sorted(n for n, node in nodes.items()
                                     if node.nmt.state == "OPERATIONAL")
        rpdos = {n: [] for n in nodes}
        for n, node in nodes.items():
            node.rpdo.read()
            node.rpdo[1].add_callback(
                lambda pdo, n=n: rpdos[n].append((pdo[0x6040].raw, pdo[0x6071].raw)))
        time.sleep(min(2.0, max(0.0, deadline - time.time())))
        for n, node in nodes.items():
            seen["nodes"][n] = {
                "objects": {f"{i:04X}:{s}": int.from_bytes(node.get_data(i, s), "little")
                            for i, s in OBJECTS},
                "rpdo1_cob_id": node.rpdo[1].cob_id,
                "rpdos": len(rpdos[n]),
                "rpdo_values": sorted(set(rpdos[n]))[:4],
            }
    except Exception:  # noqa: BLE001 - whatever failed goes to the host, which fails the case
        seen["error"] = traceback.format_exc()[-800:]
    finally:
        for net in nets:
            net.disconnect()
        with open(out, "w") as f:
            json.dump(seen, f)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]))
