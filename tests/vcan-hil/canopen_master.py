"""Runs inside the VM: the Python `canopen` package (2.4.1, not ours) as the CANopen master of
our emulated CiA 402 drive (`hil-sim drive --can vcan0 --node 1`), over the real vcan0. It
loads the drive's EDS, waits for its boot-up, reads 0x1000, 0x1018 and 0x6041 by SDO, maps
TPDO1 (statusword, velocity actual) on every SYNC, starts the node, sends SYNC at 100 Hz for a
second and counts the TPDOs. Writes what it saw as JSON to the path it is given; the host
checks it (tests/vcan-hil/check.py). Usage: canopen_master.py EDS OUT.json READY_FILE"""
import json
import sys
import time
import traceback

import canopen


def main(eds, out, ready):
    seen = {"steps": []}
    net = canopen.Network()
    net.connect(interface="socketcan", channel="vcan0")
    try:
        node = canopen.RemoteNode(1, eds)
        net.add_node(node)
        seen["eds_objects"] = len(list(node.object_dictionary.keys()))
        # listening: the drive may boot now (the guest starts it when this file appears)
        open(ready, "w").close()
        node.nmt.wait_for_bootup(30)
        seen["steps"].append("boot-up")
        seen["device_type"] = node.sdo.upload(0x1000, 0).hex()
        seen["vendor_id"] = node.sdo.upload(0x1018, 1).hex()
        seen["statusword"] = int.from_bytes(node.sdo.upload(0x6041, 0), "little")
        seen["steps"].append("SDO reads")
        node.tpdo.read()
        tpdo = node.tpdo[1]
        tpdo.clear()
        tpdo.add_variable(0x6041)
        tpdo.add_variable(0x606C)
        tpdo.trans_type = 1
        tpdo.enabled = True
        node.tpdo.save()
        seen["steps"].append("TPDO1 mapped")
        received = []
        tpdo.add_callback(lambda pdo: received.append(pdo[0x6041].raw))
        node.nmt.state = "OPERATIONAL"
        seen["steps"].append("started")
        # SYNC at 100 Hz for a second, sent one by one (python-can's periodic sender needs the
        # kernel's CAN_BCM, which this guest does not load)
        for _ in range(100):
            net.sync.transmit()
            time.sleep(0.01)
        time.sleep(0.05)
        seen["tpdos"] = len(received)
        seen["tpdo_statuswords"] = sorted(set(received))
        seen["tpdo1_length"] = tpdo.length
    except Exception:  # noqa: BLE001 - whatever failed goes to the host, which fails the case
        seen["error"] = traceback.format_exc()[-800:]
    finally:
        net.disconnect()
        with open(out, "w") as f:
            json.dump(seen, f)


if __name__ == "__main__":
    main(*sys.argv[1:])
