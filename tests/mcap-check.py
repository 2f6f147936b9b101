#!/usr/bin/env python3
"""Reads a run's run.mcap back with the mcap package (what Foxglove's own tools use) and checks
it against the run's other files: the channel list and schemas, one /tf, pose and /signals
message per log.csv row, one CAN message per bus.log line on its ID's channel, one /events
message per event of summary.json; the poses and signals equal log.csv's numbers.

    python3 tests/mcap-check.py RUN_DIR
"""
import csv
import json
import math
import struct
import sys
from collections import Counter

from mcap.reader import make_reader

PER_TICK = {
    "/tf": "foxglove.FrameTransforms",
    "/robot/pose": "foxglove.PoseInFrame",
    "/reference/pose": "foxglove.PoseInFrame",
    "/signals": "ssmr.Tick",
}


def fail(msg):
    sys.exit(f"mcap-check: {msg}")


def f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def same(got, text):
    """A JSON number against log.csv's text: equal, or equal as f32 (log.csv writes the f32
    columns in f32's shortest form, JSON the same value as an f64)."""
    x = float(text)
    if got is None:
        return math.isnan(x)
    return got == x or (abs(x) < 3.4e38 and f32(got) == f32(x))


def yaw(q):
    return 2.0 * math.atan2(q["z"], q["w"])


def close_angle(a, b):
    return abs(math.remainder(a - b, 2 * math.pi)) < 1e-9


def main(run):
    rows = list(csv.DictReader(open(f"{run}/log.csv")))
    bus = [l.split()[2].split("#")[0] for l in open(f"{run}/bus.log") if l.strip()]
    events = json.load(open(f"{run}/summary.json"))["bus"]["events"]
    with open(f"{run}/run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.id: c for c in summary.channels.values()}
        schemas = {s.id: s.name for s in summary.schemas.values()}
        topics = {c.topic: schemas.get(c.schema_id, "") for c in channels.values()}
        for topic, schema in {**PER_TICK, "/events": "ssmr.Event"}.items():
            if topics.get(topic) != schema:
                fail(f"channel {topic}: schema {topics.get(topic)!r}, expected {schema!r}")
        can = {t for t in topics if t.startswith("/can/")}
        if not can or any(topics[t] != "ssmr.CanFrame" for t in can):
            fail(f"CAN channels {sorted(can)} (schema ssmr.CanFrame)")
        counts = Counter()
        per_id = Counter()
        poses, refs, ticks = [], [], []
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] += 1
            if channel.topic == "/robot/pose":
                poses.append(json.loads(message.data))
            elif channel.topic == "/reference/pose":
                refs.append(json.loads(message.data))
            elif channel.topic == "/signals":
                ticks.append(json.loads(message.data))
            elif channel.topic.startswith("/can/"):
                per_id[json.loads(message.data)["id"]] += 1
    for topic in PER_TICK:
        if counts[topic] != len(rows):
            fail(f"{topic}: {counts[topic]} messages, log.csv has {len(rows)} rows")
    if sum(counts[t] for t in can) != len(bus):
        fail(f"{sum(counts[t] for t in can)} CAN messages, bus.log has {len(bus)} frames")
    want = Counter(int(i, 16) for i in bus)
    if per_id != want:
        fail(f"CAN messages per ID differ from bus.log: {sorted((per_id - want).items())[:5]} {sorted((want - per_id).items())[:5]}")
    if counts["/events"] != len(events):
        fail(f"/events: {counts['/events']} messages, summary.json has {len(events)} events")
    for k, (row, pose, ref, tick) in enumerate(zip(rows, poses, refs, ticks)):
        p = pose["pose"]
        if (p["position"]["x"], p["position"]["y"]) != (float(row["x_m"]), float(row["y_m"])) or not close_angle(yaw(p["orientation"]), float(row["theta_rad"])):
            fail(f"row {k}: robot pose {p} but log.csv x_m {row['x_m']} y_m {row['y_m']} theta_rad {row['theta_rad']}")
        r = ref["pose"]
        if not (same(r["position"]["x"], row["x_d"]) and same(r["position"]["y"], row["y_d"])):
            fail(f"row {k}: reference pose {r} but log.csv x_d {row['x_d']} y_d {row['y_d']}")
        for name, value in row.items():
            got = tick.get(name)
            if not same(got, value):
                fail(f"row {k}: /signals {name} = {got}, log.csv {value}")
    print(f"mcap-check: {len(topics)} channels ({len(can)} CAN), {len(rows)} ticks, {len(bus)} frames, {len(events)} events: poses and signals equal log.csv, frames per ID equal bus.log")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
