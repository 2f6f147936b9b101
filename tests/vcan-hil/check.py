"""Checks, on the host, what tests/vcan-hil/guest.sh left in the VM's /out: one line per
check and a closing `vcan HIL: N passed, N failed`. Usage: check.py OUT_DIR DBC"""
import json
import os
import sys

import can
import cantools

# The CRC from its definition, shared with the DBC cross-check.
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "can-protocol", "tests"))
from cross_decode import crc8_sae_j1850  # noqa: E402


def load(out, case, name, default=None):
    path = os.path.join(out, case, name)
    if not os.path.exists(path):
        return default
    with open(path) as f:
        text = f.read()
    return json.loads(text) if name.endswith(".json") else text.strip()


def frames(out, case):
    path = os.path.join(out, case, "candump.log")
    return list(can.LogReader(path)) if os.path.exists(path) else []


def commands(db, msgs, start=0):
    """The torque commands (four floats) in the log from index `start` on."""
    out = []
    for m in msgs[start:]:
        if not m.is_extended_id and m.arbitration_id == 0x010 and len(m.data) == 8:
            s = db.decode_message(0x010, bytes(m.data))
            out.append([s["Torque_FL"], s["Torque_RL"], s["Torque_FR"], s["Torque_RR"]])
    return out


def main(out, dbc_path):
    db = cantools.database.load_file(dbc_path)
    results = []

    def check(name, ok, detail):
        results.append(ok)
        print(f"vcan HIL: {name}: {'ok' if ok else 'FAILED'} ({detail})")

    def ran(case):
        return load(out, case, "sim.rc") == "0" and load(out, case, "fw.rc") == "0"

    def steady(case):
        s = load(out, case, "summary.json")
        if s is None:
            return float("inf"), float("inf"), f"no summary.json: {load(out, case, 'sim.log', '')[-200:]!r}"
        pos, head = s["steady_rms_pos_err_m"], s["steady_rms_heading_err_rad"]
        return pos, head, f"steady RMS {pos:.4f} m, {head:.4f} rad"

    for case in ["nominal", "perturbed"]:
        pos, head, text = steady(case)
        check(f"{case} circle converges", ran(case) and pos <= 0.02 and head <= 0.02, text)

    msgs = frames(out, "drive-silent")
    fr = [i for i, m in enumerate(msgs) if not m.is_extended_id and m.arbitration_id == 0x022]
    fw = load(out, "drive-silent", "fw.json", {})
    after = commands(db, msgs, fr[-1] + 1) if fr else []
    zero = next((i for i, c in enumerate(after) if all(t == 0 for t in c)), None)
    # The first command answers FR's last feedback; then at most 3 periods without it.
    check("silent drive -> zero torque within 3 periods", ran("drive-silent") and zero is not None
          and zero <= 4 and "FeedbackTimeout(Fr)" in str(fw.get("cause")),
          f"{zero} non-zero commands after FR's last feedback, firmware {fw.get('state')} {fw.get('cause')}")

    msgs = frames(out, "estop")
    stops = [i for i, m in enumerate(msgs) if not m.is_extended_id and m.arbitration_id == 0x000]
    nxt = commands(db, msgs, stops[0] + 1)[:1] if stops else []
    fw = load(out, "estop", "fw.json", {})
    check("cansend emergency stop -> zero torque on the next cycle",
          ran("estop") and nxt == [[0.0] * 4] and fw.get("cause") == "EmergencyStop",
          f"next command {nxt}, firmware {fw.get('state')} {fw.get('cause')}")

    msgs = frames(out, "garbage")
    garbage = sum(1 for m in msgs if m.is_extended_id or m.is_remote_frame)
    fw = load(out, "garbage", "fw.json", {})
    pos, _, text = steady("garbage")
    rejected = fw.get("unknown_id", 0) + fw.get("remote", 0)
    check("cangen garbage rejected and counted, tracking within bound",
          ran("garbage") and garbage > 1000 and rejected >= garbage and pos <= 0.02
          and fw.get("accepted", 0) > 10000,
          f"{garbage} garbage frames on the bus, {rejected} rejected by the firmware, {text}")

    msgs = frames(out, "nominal")
    bad, decoded = [], 0
    for m in msgs:
        data = bytes(m.data)
        try:
            msg = db.get_message_by_frame_id(m.arbitration_id)
            if m.is_extended_id or len(data) != msg.length:
                raise ValueError(f"length {len(data)}")
            db.decode_message(m.arbitration_id, data)
            if any(sig.name == "E2E_CRC" for sig in msg.signals):
                if crc8_sae_j1850(m.arbitration_id.to_bytes(2, "little") + data[1:]) != data[0]:
                    raise ValueError("CRC")
            decoded += 1
        except Exception as e:  # noqa: BLE001 - every way a frame can fail the DBC counts
            bad.append(f"{m.arbitration_id:#x}#{data.hex()}: {e}")
    check("candump of a whole run matches the DBC", decoded > 10000 and not bad,
          f"{decoded} frames decoded with CRCs checked, {len(bad)} bad {bad[:3]}")

    passed = sum(results)
    print(f"vcan HIL: {passed} passed, {len(results) - passed} failed")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
