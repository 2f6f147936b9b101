"""Python canopen 2.4.1 as the independent client of the controller node (firmware-host, node 5)
on vcan0, from the node's EDS. One phase per run:

  tracking OUT READY: touches READY once connected (Python starts slowly in the guest), waits
      for the node to track (0x2200:1), then: the identity, the name (a segmented upload), and
      three refusals: a value out of range, a read-only object, and an object that cannot
      change while the robot moves;
  set OUT: once the node is stopped (SafeStop), the whole set read as the DOMAIN 0x2100 (a
      segmented upload), tuning.velocity.tau_max halved in it (CRC-32C made again), written
      back by segmented download, and saved with 0x1010 ("save");
  read OUT: after a restart, the value and where the set came from (0x2101:1, 1 = stored).

Writes OUT (JSON) with what it saw, or the error. Usage: commission.py PHASE EDS OUT [READY]"""
import configparser
import json
import re
import struct
import sys
import time

import canopen
from codecs_ssmr import crc32c

NODE, KEY = 5, "tuning.velocity.tau_max"
TRACKING, SAFE_STOP = 4, 6  # ControllerState's numbers (0x2200:1)


def varint(data, at):
    value, shift = 0, 0
    while True:
        b = data[at]
        at += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, at


def stored_rows(eds):
    """The parameters a record carries, in its order: every writable one of 0x2000-0x20FF,
    by index and sub-index (the table's order)."""
    raw = configparser.ConfigParser(interpolation=None)
    raw.optionxform = str
    raw.read(eds)
    rows = []
    for section in raw.sections():
        m = re.fullmatch(r"(20[0-9A-F]{2})sub([0-9A-F]+)", section)
        if m and int(m[1], 16) < 0x2100 and int(m[2], 16) > 0 and raw[section]["AccessType"] == "rw":
            rows.append((int(m[1], 16), int(m[2], 16), raw[section]["ParameterName"]))
    return sorted(rows)


def abort_code(f):
    try:
        f()
    except canopen.SdoAbortedError as e:
        return e.code
    return None


def wait_for(node, state, seconds):
    deadline = time.time() + seconds
    while (now := node.sdo.upload(0x2200, 1)[0]) != state:
        if time.time() > deadline:
            raise RuntimeError(f"the node is not in state {state} after {seconds} s: state {now}")
        time.sleep(0.1)


def main(phase, eds, out, ready=None):
    seen = {"phase": phase}
    net = canopen.Network()
    try:
        # the kernel hands over the node's SDO answers alone: while the robot tracks, vcan0
        # carries thousands of frames a second, more than Python in this guest reads, and a
        # full socket queue drops answers with the rest
        net.connect(interface="socketcan", channel="vcan0",
                    can_filters=[{"can_id": 0x580 + NODE, "can_mask": 0x7FF}])
        node = net.add_node(NODE, eds)
        node.sdo.RESPONSE_TIMEOUT = 2.0
        rows = stored_rows(eds)
        index, sub = next((i, s) for i, s, name in rows if name == KEY)
        seen["object"] = f"{index:04X}:{sub}"
        if phase == "tracking":
            if ready:
                open(ready, "w").close()
            wait_for(node, TRACKING, 120)
            seen["product_code"] = struct.unpack("<I", node.sdo.upload(0x1018, 2))[0]
            seen["name"] = node.sdo.upload(0x1008, 0).decode()
            rho = next((i, s) for i, s, name in rows if name == "tuning.smc.rho_v")
            mass = next((i, s) for i, s, name in rows if name == "vehicle.m")
            seen["state"] = node.sdo.upload(0x2200, 1)[0]
            seen["out_of_range"] = abort_code(
                lambda: node.sdo.download(*rho, struct.pack("<f", -1.0)))
            seen["read_only"] = abort_code(
                lambda: node.sdo.download(0x1018, 2, struct.pack("<I", 1)))
            seen["while_tracking"] = abort_code(
                lambda: node.sdo.download(*mass, struct.pack("<f", 160.0)))
            seen["rho_v_after"] = struct.unpack("<f", node.sdo.upload(*rho))[0]
            seen["mass_after"] = struct.unpack("<f", node.sdo.upload(*mass))[0]
        elif phase == "set":
            wait_for(node, SAFE_STOP, 60)
            record = bytearray(node.sdo.upload(0x2100, 0))
            seen["record_bytes"] = len(record)
            layout, at = varint(record, 0)
            n, at = varint(record, at)
            if n != len(rows) or at + 4 * n + 4 != len(record):
                raise RuntimeError(f"record of {n} values, {len(record)} bytes; the EDS has {len(rows)} rows")
            if crc32c(record[:-4]) != struct.unpack("<I", record[-4:])[0]:
                raise RuntimeError("the record's CRC-32C does not match")
            k = [name for _, _, name in rows].index(KEY)
            old = struct.unpack_from("<f", record, at + 4 * k)[0]
            struct.pack_into("<f", record, at + 4 * k, old / 2)
            record[-4:] = struct.pack("<I", crc32c(record[:-4]))
            node.sdo.download(0x2100, 0, bytes(record))
            seen["layout"] = layout
            seen["old"], seen["written"] = old, old / 2
            seen["readback"] = struct.unpack("<f", node.sdo.upload(index, sub))[0]
            node.store()  # 0x1010 sub 1 = "save"
            seen["store_writes"] = struct.unpack("<I", node.sdo.upload(0x2101, 3))[0]
        else:
            seen["value"] = struct.unpack("<f", node.sdo.upload(index, sub))[0]
            seen["source"] = node.sdo.upload(0x2101, 1)[0]
    except Exception as e:  # noqa: BLE001 - the check reports it
        seen["error"] = f"{type(e).__name__}: {e}"
    finally:
        net.disconnect()
    with open(out, "w") as f:
        json.dump(seen, f)


if __name__ == "__main__":
    main(*sys.argv[1:])
