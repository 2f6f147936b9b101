"""Python canopen 2.4.1 as an independent client of the controller node's route upload
(firmware-host, node 5, on vcan0): the planned segments (`ssmr-param route --segments`'s CSV)
packed here from the documented layout (firmware/README.md, "Routes": struct.pack("<If6f6f",
index, duration, *start, *end), then the CRC-32C of those 56 bytes), each downloaded to 0x2300
with canopen's segmented SDO, the upload begun and committed with 0x2302; then, once the node
is Ready, MissionCommand Select(Route) and Start as can-protocol frames built here (the E2E
CRC-8 and counter of codecs_ssmr). Waits for the node to track, then writes OUT (JSON) with
what it did, or the error. Usage: route_client.py SEGMENTS.csv EDS OUT"""
import csv
import json
import struct
import sys
import time

import can
import canopen
from codecs_ssmr import crc32c, e2e_frame

NODE = 5
READY, TRACKING = 3, 4  # ControllerState's numbers (0x2200:1)
MISSION_COMMAND = 0x050
START, SELECT = 1, 2  # MissionAction's numbers
ROUTE = 3  # Trajectory's number


def record(row):
    index, duration = int(row[0]), float(row[1])
    knots = [float(x) for x in row[2:14]]
    body = struct.pack("<If6f6f", index, duration, *knots)
    return body + struct.pack("<I", crc32c(body))


def wait_for(node, state, seconds):
    deadline = time.time() + seconds
    while (now := node.sdo.upload(0x2200, 1)[0]) != state:
        if time.time() > deadline:
            raise RuntimeError(f"the node is not in state {state} after {seconds} s: state {now}")
        time.sleep(0.05)


def main(segments, eds, out):
    seen = {}
    net = canopen.Network()
    try:
        with open(segments) as f:
            rows = list(csv.reader(f))[1:]
        # the node's SDO answers alone (vcan0 carries thousands of frames a second)
        net.connect(interface="socketcan", channel="vcan0",
                    can_filters=[{"can_id": 0x580 + NODE, "can_mask": 0x7FF}])
        node = net.add_node(NODE, eds)
        node.sdo.RESPONSE_TIMEOUT = 2.0
        node.sdo.download(0x2302, 0, b"\x01")  # begin
        for row in rows:
            node.sdo.download(0x2300, 0, record(row))
        node.sdo.download(0x2302, 0, b"\x02")  # commit
        seen["segments"] = len(rows)
        seen["taken"] = struct.unpack("<I", node.sdo.upload(0x2301, 3))[0]
        wait_for(node, READY, 100)
        for counter, (action, trajectory) in enumerate([(SELECT, ROUTE), (START, 0)]):
            data = e2e_frame(MISSION_COMMAND, counter, bytes([action << 4, trajectory]))
            net.bus.send(can.Message(arbitration_id=MISSION_COMMAND, data=data, is_extended_id=False))
        wait_for(node, TRACKING, 10)
        seen["tracking"] = True
        seen["start_refused"] = node.sdo.upload(0x2301, 11)[0]
    except Exception as e:  # noqa: BLE001 - the check reports it
        seen["error"] = f"{type(e).__name__}: {e}"
    finally:
        net.disconnect()
    with open(out, "w") as f:
        json.dump(seen, f)


if __name__ == "__main__":
    main(*sys.argv[1:])
