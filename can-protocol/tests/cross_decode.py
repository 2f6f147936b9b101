"""Independent check of the DBC file against the Rust encoder.

python-can reads the candump log written by the Rust encoder, cantools decodes every frame
with can-protocol/ssmr.dbc, and each signal is compared with the value the encoder was given.
The E2E CRC is recomputed from its definition (CRC-8 SAE J1850 over the ID and data bytes
1..DLC-1: tests/vcan-hil/codecs_ssmr.py, which the VM's clients use too). Usage:
cross_decode.py DBC FRAMES.log EXPECTED.jsonl
"""
import json
import os
import sys

import can
import cantools

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "vcan-hil"))
from codecs_ssmr import crc8_sae_j1850  # noqa: E402


def main(dbc_path, log_path, expected_path):
    db = cantools.database.load_file(dbc_path)  # strict: overlapping signals are an error
    failures = []
    for m in db.messages:
        if m.length > 8:
            failures.append(f"{m.name}: {m.length} bytes is not a classic CAN frame")
    frames = list(can.LogReader(log_path))
    expected = [json.loads(line) for line in open(expected_path)]
    if len(frames) != len(expected) or not frames:
        failures.append(f"{len(frames)} frames in the log, {len(expected)} expected")
    seen = set()
    compared = 0
    for frame, exp in zip(frames, expected):
        data = bytes(frame.data)
        if frame.arbitration_id != exp["id"] or frame.is_extended_id:
            failures.append(f"frame {frame}: ID differs from {exp['id']:#x}")
            continue
        msg = db.get_message_by_frame_id(frame.arbitration_id)
        seen.add(msg.frame_id)
        if len(data) != msg.length:
            failures.append(f"{msg.name}: {len(data)} bytes, DBC says {msg.length}")
            continue
        raw = db.decode_message(msg.frame_id, data, decode_choices=False, scaling=False)
        phys = db.decode_message(msg.frame_id, data, decode_choices=False)
        wanted = dict(exp["signals"])
        if exp["counter"] is not None:
            wanted["E2E_Counter"] = {"raw": exp["counter"]}
            wanted["E2E_CRC"] = {"raw": crc8_sae_j1850(msg.frame_id.to_bytes(2, "little") + data[1:])}
        if set(wanted) != set(raw):
            failures.append(f"{msg.name}: signals {sorted(raw)} in the DBC, {sorted(wanted)} encoded")
            continue
        for name, w in wanted.items():
            compared += 1
            if "raw" in w:
                ok, got, want = raw[name] == w["raw"], raw[name], w["raw"]
            else:
                got, want = phys[name], w["value"]
                # The encoder's values are f32 on the signal's grid: a layout error is >= 1 LSB.
                ok = abs(got - want) <= 1e-3 * w["lsb"] + 1e-6 * abs(want)
            if not ok:
                failures.append(f"{msg.name}.{name}: DBC decodes {got}, encoder was given {want} ({data.hex()})")
    missing = {m.frame_id for m in db.messages} - seen
    if missing:
        failures.append(f"DBC messages never exercised: {sorted(hex(i) for i in missing)}")
    for f in failures[:20]:
        print("MISMATCH", f)
    print(f"DBC cross-check: {len(frames)} frames of {len(seen)} IDs, {compared} signal values "
          f"compared, {len(failures)} mismatches")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
