"""Checks, on the host, what tests/vcan-hil/guest.sh left in the VM's /out: one line per
check and a closing `vcan HIL: N passed, N failed`. Usage: check.py OUT_DIR DBC"""
import csv
import json
import os
import re
import sys

import can
import cantools

# The CRC from its definition, shared with the DBC cross-check and the VM's clients.
from codecs_ssmr import crc8_sae_j1850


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

    # (the circle at p = 0.875 is the cia402 case's, below)
    pos, head, text = steady("nominal")
    check("nominal circle converges", ran("nominal") and pos <= 0.02 and head <= 0.02, text)

    def stopped(case, k, max_turn, min_speed=0.3):
        """The simulator's stop report (from the plant's true motion, from the stop's first
        frame on): from min_speed m/s or more, standstill within k x (v^2 / (2 a_max) x 1.5 +
        0.05 m), turning less than max_turn rad, no wheel locked over 50 ms."""
        s = (load(out, case, "summary.json") or {}).get("bus", {}).get("stop")
        if not s or s["time_to_standstill_s"] is None:
            return False, f"no standstill: {s}"
        bound = k * (1.5 * s["floor_m"] + 0.05)
        ok = (s["distance_m"] <= bound and s["max_heading_change_rad"] < max_turn
              and s["longest_wheel_lock_s"] <= 0.05 and s["speed_mps"] > min_speed)
        return ok, (f"from {s['speed_mps']:.2f} m/s: standstill after {s['time_to_standstill_s']:.3f} s "
                    f"and {s['distance_m']:.3f} m (bound {bound:.3f} m), turned {s['max_heading_change_rad']:.3f} rad, "
                    f"longest wheel lock {s['longest_wheel_lock_s']:.3f} s")

    fw = load(out, "drive-silent", "fw.json", {})
    ok, text = stopped("drive-silent", 2.0, 0.5)
    check("silent drive -> the other drives brake to standstill", ran("drive-silent") and ok
          and "FeedbackTimeout(Fr)" in str(fw.get("cause")) and fw.get("state") == "SafeStop",
          f"{text}, firmware {fw.get('state')} {fw.get('cause')}")

    fw = load(out, "estop", "fw.json", {})
    ok, text = stopped("estop", 1.0, 0.2)
    check("cansend emergency stop -> braking to standstill",
          ran("estop") and ok and fw.get("cause") == "EmergencyStop" and fw.get("state") == "SafeStop",
          f"{text}, firmware {fw.get('state')} {fw.get('cause')}")

    # Velocity mode: every set-point cansend typed was taken (none refused, none outside the
    # mode), then the deadman's stop, braked within 1.5 v^2 / (2 a_brake) + 0.05 m from the
    # node's stop (the simulator's stop report, from the plant's true motion).
    fw = load(out, "teleop-deadman", "fw.json", {}) or {}
    sp = fw.get("setpoints", {})
    typed = sum(1 for m in frames(out, "teleop-deadman") if m.arbitration_id == 0x051)
    # (from 0.1 m/s: cansend's 50 set-points take the guest's wall clock, against which the
    # lockstep simulation runs faster or slower; the robot reached 0.29 to 0.37 of the 0.4 m/s
    # they ask for before the silence)
    ok, text = stopped("teleop-deadman", 1.0, 0.5, min_speed=0.1)
    check("cansend velocity set-points, then silence -> the deadman brakes to standstill",
          ran("teleop-deadman") and ok and fw.get("cause") == "Deadman" and fw.get("state") == "SafeStop"
          and typed == 50 and sp.get("taken") == typed and sp.get("out_of_range") == 0
          and sp.get("outside_mode") == 0,
          f"{typed} set-points typed, firmware took {sp}, {text}, firmware {fw.get('state')} {fw.get('cause')}")

    msgs = frames(out, "garbage")
    garbage = sum(1 for m in msgs if m.is_extended_id or m.is_remote_frame)
    fw = load(out, "garbage", "fw.json", {})
    pos, _, text = steady("garbage")
    rejected = fw.get("unknown_id", 0) + fw.get("remote", 0)
    check("cangen garbage rejected and counted, tracking within bound",
          ran("garbage") and garbage > 1000 and rejected >= garbage and pos <= 0.02
          and fw.get("accepted", 0) > 10000,
          f"{garbage} garbage frames on the bus, {rejected} rejected by the firmware, {text}")

    # 1 s of a transmit queue that refuses every frame (ENOBUFS), firmware-host alone at 1 kHz on
    # the realtime clock: no exit, every period stepped, each refused torque command counted (one a
    # period: about 1,000), and the frames flow again after it.
    fw = load(out, "tx-refused", "fw.json", {}) or {}
    link = fw.get("link", {})
    refused = link.get("tx_refused", {})
    torque = refused.get("torque_command", 0)
    ticks, overruns, sent = fw.get("ticks", 0), fw.get("overruns", 0), fw.get("sent", 0)
    # one torque command a period at 1 kHz is refused while the qdisc is there, in each period
    # the loop steps: at most the window's most (measured in the guest around the two tc runs).
    # A loop that waited on the full queue would step almost none of the window's periods. This
    # guest under TCG misses some of its deadlines anyway, spread over the run (32 to 287 in
    # 4,000 over the runs seen, 2,143 on 12-24 with the host busy), and a missed period is
    # skipped, not stepped: of the window's periods the loop steps about ticks / (ticks +
    # overruns). So it must have stepped and counted three quarters of that share of the
    # window's least (a 1 s stall in the window would miss 1,000 periods and count none), and
    # met at least half of its deadlines (else the guest is too starved to tell)
    window = load(out, "tx-refused", "window.json", {}) or {}
    least, most = window.get("least_s", 0.0), window.get("most_s", 0.0)
    check("a transmit queue refusing every frame for 1 s: counted, no stall, no exit",
          load(out, "tx-refused", "fw.rc") == "0" and ticks == 4000
          and least >= 0.9 and 0.75 * 1000 * least * ticks / (ticks + overruns) <= torque
          and torque <= 1000 * most + 20
          and refused.get("controller_status", 0) >= 8 and sent >= 2500 and overruns <= ticks,
          f"{ticks} periods, {overruns} deadline overruns, refused {refused} in a window of "
          f"{least:.2f} to {most:.2f} s, {sent} sent, tc {load(out, 'tx-refused', 'tc.log', '')!r}")

    # A route uploaded by ssmr-param to firmware-host: its segments (the count it printed) and
    # the commit, each request on 0x605 answered on 0x585 and none aborted: one begin, ten
    # exchanges a segment (the initiate and nine segments of 7 bytes), one commit, and a read
    # of the node's room (0x2301:1) whenever the streamer counted none left.
    up = load(out, "route-upload", "upload.log", "") or ""
    sent = re.search(r"all (\d+) segments sent", up)
    n = int(sent.group(1)) if sent else 0
    committed = re.search(r"(\d+) segments uploaded and committed", up)
    sdo = frames(out, "route-upload")
    requests = [m for m in sdo if m.arbitration_id == 0x605]
    answers = [m for m in sdo if m.arbitration_id == 0x585]
    aborts = [m for m in answers if m.data[0] == 0x80]
    rooms = [m for m in requests if bytes(m.data[:4]) == bytes([0x40, 0x01, 0x23, 0x01])]
    check("a route uploaded by ssmr-param over SDO, segment by segment, committed and streamed",
          load(out, "route-upload", "upload.rc") == "0" and n >= 30 and committed
          and len(requests) == 10 * n + 2 + len(rooms) == len(answers) and not aborts,
          f"{n} segments, {len(requests)} requests ({len(rooms)} room reads), {len(answers)} "
          f"answers, {len(aborts)} aborts; ssmr-param said {up[-160:]!r}")

    # A route hil-sim's host streamed to firmware-host over vcan0: the node arrived at its goal
    # (its state Arrived, as its 10 Hz status says) within 1 cm and 0.02 rad on the plant's true
    # motion; the whole route streamed, no SDO request refused, within the 30 answers a second.
    s = load(out, "route-bus", "summary.json") or {}
    bus = s.get("bus", {})
    arrival = bus.get("arrival") or {}
    sdo = bus.get("node_sdo") or {}
    streamed = [e for e in bus.get("events", []) if e.get("event") == "route_streamed"]
    logged = [m for m in frames(out, "route-bus") if m.arbitration_id == 0x605]
    check("a route streamed by hil-sim's host over SocketCAN, driven to its goal and held",
          load(out, "route-bus", "sim.rc") == "0" and bus.get("final_state") == "Arrived"
          and arrival.get("goal_error_m", 1) <= 0.01 and arrival.get("heading_error_rad", 1) <= 0.02
          and len(streamed) == 1 and sdo.get("aborts") == 0 and sdo.get("busiest_second_answers", 99) <= 30
          and len(logged) == sdo.get("requests"),
          f"final {bus.get('final_state')}, arrival {arrival}, sdo {sdo}, {len(logged)} requests in candump, "
          f"streamed {streamed}")

    # A route python canopen uploaded with its own encoder, committed and started: every
    # segment taken (the node counts them, 0x2301:3), none refused (no abort on 0x585), ten
    # exchanges a segment and the two of begin and commit among the requests; the robot drove
    # it to its goal and held it (hil-sim's summary, on the plant's true motion).
    client = load(out, "route-canopen", "client.json", {}) or {}
    s = load(out, "route-canopen", "summary.json") or {}
    bus = s.get("bus", {})
    arrival = bus.get("arrival") or {}
    sdo = frames(out, "route-canopen")
    requests = [m for m in sdo if m.arbitration_id == 0x605]
    aborts = [m for m in sdo if m.arbitration_id == 0x585 and m.data[0] == 0x80]
    n = client.get("segments", 0)
    check("a route uploaded by python canopen with its own encoder, started, driven to its goal",
          "error" not in client and n >= 8 and client.get("taken") == n and client.get("tracking")
          and client.get("start_refused") == 0 and not aborts and len(requests) >= 10 * n + 2
          and load(out, "route-canopen", "sim.rc") == "0" and bus.get("final_state") == "Arrived"
          and arrival.get("goal_error_m", 1) <= 0.01 and arrival.get("heading_error_rad", 1) <= 0.02,
          f"client {client}, {len(requests)} requests, {len(aborts)} aborts, final {bus.get('final_state')}, "
          f"arrival {arrival}")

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

    # The Python canopen package against our emulated CiA 402 drive, live on vcan0.
    seen = load(out, "canopen", "master.json", {}) or {}
    served = load(out, "canopen", "drive.json", {}) or {}
    drive_frames = frames(out, "canopen")
    tpdos = sum(1 for m in drive_frames if m.arbitration_id == 0x181)
    syncs = sum(1 for m in drive_frames if m.arbitration_id == 0x080)
    check("canopen 2.4.1 masters our CiA 402 drive: EDS, SDO reads, TPDO mapped, TPDOs on SYNC",
          "error" not in seen and seen.get("eds_objects", 0) > 20 and seen.get("device_type") == "92010200"
          and seen.get("vendor_id") == "524d5353" and seen.get("statusword", 0) & 0x4F == 0x40
          and seen.get("tpdo1_length") in (6, 48) and seen.get("tpdos", 0) >= 50 and tpdos >= 50
          and syncs >= 50 and served.get("nmt") == "Operational",
          f"{seen.get('steps')}, EDS {seen.get('eds_objects')} objects, 0x1000 {seen.get('device_type')}, "
          f"0x6041 {seen.get('statusword')}, {seen.get('tpdos')} TPDOs to the master ({tpdos} TPDO1 "
          f"and {syncs} SYNC frames in candump), drive {served}, error {str(seen.get('error'))[-300:]}")

    # CiA 402 drives on two buses: our master (firmware-host) and our emulated drives (hil-sim)
    # over vcan0 (FL node 1, RL node 2) and vcan1 (FR node 3, RR node 4).
    pos, head, text = steady("cia402")
    fw = load(out, "cia402", "fw.json", {})
    ticks = fw.get("ticks", 0)
    msgs = frames(out, "cia402")
    problems = []
    for bus, nodes in [("vcan0", (1, 2)), ("vcan1", (3, 4))]:
        on = [m for m in msgs if m.channel == bus and not m.is_extended_id]

        def n_of(cob, data=None):
            return sum(1 for m in on if m.arbitration_id == cob
                       and (data is None or bytes(m.data) == data))

        # SYNC every period from power-up; the controller's heartbeat every 20 ms
        if not ticks or not 0.95 * ticks <= n_of(0x080) <= ticks + 1:
            problems.append(f"{bus}: {n_of(0x080)} SYNCs in {ticks} periods")
        if n_of(0x705, b"\x05") < ticks // 20 - 1:
            problems.append(f"{bus}: {n_of(0x705)} controller heartbeats")
        for n in nodes:
            requests, answers = n_of(0x600 + n), n_of(0x580 + n)
            counts = {"NMT start": n_of(0x000, bytes([1, n])), "SDO requests": requests,
                      "TPDO1": n_of(0x180 + n), "RPDO1": n_of(0x200 + n),
                      "heartbeats": n_of(0x700 + n)}
            if (counts["NMT start"] != 1 or requests < 15 or answers != requests
                    or counts["TPDO1"] < 0.9 * ticks or counts["RPDO1"] < 0.9 * ticks
                    or counts["heartbeats"] < 5):
                problems.append(f"{bus} node {n}: {counts}, {answers} SDO answers")
    check("cia402 drives on vcan0 + vcan1: circle converges at p = 0.875; NMT start, SDO "
          "configuration, SYNC every period, RPDO1/TPDO1 and heartbeats on both buses",
          ran("cia402") and pos <= 0.02 and head <= 0.02 and fw.get("state") == "Tracking"
          and not problems,
          f"{text}, firmware {fw.get('state')} {fw.get('cause')} after {ticks} periods, "
          f"{len(msgs)} frames, {problems[:3]}")

    # NMT stop-all typed with cansend on both buses: the drives quick-stop on their own (0x6007)
    # and the firmware, which hears a frame on 0x000, stops as for any emergency stop.
    fw = load(out, "cia402-nmt-stop", "fw.json", {})
    ok, text = stopped("cia402-nmt-stop", 1.0, 0.2)
    stops = sum(1 for m in frames(out, "cia402-nmt-stop")
                if m.arbitration_id == 0 and bytes(m.data) == b"\x02\x00")
    check("cansend NMT stop-all on both buses -> the cia402 drives brake to standstill",
          ran("cia402-nmt-stop") and ok and stops == 2 and fw.get("cause") == "EmergencyStop"
          and fw.get("state") == "SafeStop",
          f"{stops} NMT stop-all frames, {text}, firmware {fw.get('state')} {fw.get('cause')}")

    # Our master against canopen's LocalNode: what each node holds once configured, as our
    # master must write it (firmware/README.md, "Setting up a real drive"), and the RPDO1s that
    # canopen decodes with the mapping our master wrote.
    drives = load(out, "canopen-drives", "drives.json", {}) or {}
    fw = load(out, "canopen-drives", "fw.json", {}) or {}
    want = {"6060:0": 10, "605A:0": 2, "6007:0": 3, "1029:1": 2, "1016:1": 5 << 16 | 60,
            "1017:0": 100, "1400:2": 1, "1400:5": 5, "1600:0": 2, "1600:1": 0x60400010,
            "1600:2": 0x60710010, "1800:2": 1, "1A00:0": 3, "1A00:1": 0x60410010,
            "1A00:2": 0x60770010, "1A00:3": 0x606C0020, "1801:2": 100, "1A01:0": 1,
            "1A01:1": 0x60640020}
    problems = []
    for n in (1, 2, 3, 4):
        got = (drives.get("nodes") or {}).get(str(n), {})
        objects = dict(got.get("objects", {}))
        node_want = dict(want, **{"1400:1": 0x200 + n, "1800:1": 0x180 + n, "1801:1": 0x280 + n})
        wrong = {k: (objects.get(k), v) for k, v in node_want.items() if objects.get(k) != v}
        if wrong or not objects.get("6072:0") or got.get("rpdos", 0) < 50 \
                or got.get("rpdo1_cob_id") != 0x200 + n or got.get("rpdo_values") != [[0, 0]]:
            problems.append(f"node {n}: wrong (got, want) {wrong}, 0x6072 {objects.get('6072:0')}, "
                            f"{got.get('rpdos')} RPDO1s {got.get('rpdo_values')}")
    check("our master configures and starts canopen 2.4.1's LocalNode drives on vcan0 + vcan1",
          "error" not in drives and drives.get("operational") == [1, 2, 3, 4] and not problems
          and load(out, "canopen-drives", "fw.rc") == "0" and "DriveConfig" not in str(fw.get("cause")),
          f"Operational {drives.get('operational')}, firmware {fw.get('state')} {fw.get('cause')}, "
          f"{problems[:2]}, error {str(drives.get('error'))[-300:]}")

    # Commissioning over SDO with python canopen as the client. The prediction, before the
    # runs: tuning.velocity.tau_max (the controller's torque limit, N m) halved from 150 to 75
    # caps every torque command in log.csv at 75 N m, where the default's run on the circle
    # goes past 75 on the right wheels (86.7 N m in-process, its start off the path).
    def tau_peak(run):
        path = os.path.join(out, "commission", run, "log.csv")
        if not os.path.exists(path):
            return None
        with open(path) as f:
            rows = list(csv.DictReader(f))
        values = [abs(float(r[c])) for r in rows for c in ("tau_fl", "tau_rl", "tau_fr", "tau_rr")
                  if r.get(c) not in (None, "", "nan")]
        return max(values) if values else None

    tracking = load(out, "commission", "tracking.json", {}) or {}
    setting = load(out, "commission", "set.json", {}) or {}
    reading = load(out, "commission", "read.json", {}) or {}
    before, after = tau_peak("before"), tau_peak("after")
    fw2 = load(out, "commission", "fw2.json", {}) or {}
    runs_ok = all(load(out, "commission", f) == "0" for f in ("before.rc", "after.rc", "fw1.rc", "fw2.rc"))
    check("python canopen commissions the node over SDO: identity, refusals while tracking "
          "(0x06090032 out of range, 0x06010002 read-only, 0x08000022 while moving), the whole set "
          "as a segmented DOMAIN, saved, kept over a restart",
          runs_ok and not any("error" in p for p in (tracking, setting, reading))
          and tracking.get("product_code") == 0x53534D52 and tracking.get("name") == "4WD SSMR controller"
          and tracking.get("state") == 4 and tracking.get("out_of_range") == 0x06090032
          and tracking.get("read_only") == 0x06010002 and tracking.get("while_tracking") == 0x08000022
          and tracking.get("mass_after") == 150.0
          and setting.get("old") == 150.0 and setting.get("readback") == 75.0
          and setting.get("store_writes") == 1 and reading.get("value") == 75.0
          and reading.get("source") == 1 and (fw2.get("params") or {}).get("source") == "Stored",
          f"tracking {tracking}, set {setting}, after the restart {reading}, firmware 2 {fw2.get('params')}")
    check("the saved torque limit shows in log.csv as predicted: a torque past 75 N m before, "
          "none after",
          before is not None and after is not None and before > 75.0 and after <= 75.0 + 1e-3,
          f"max |tau| {before} N m before, {after} N m after")

    passed = sum(results)
    print(f"vcan HIL: {passed} passed, {len(results) - passed} failed")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
