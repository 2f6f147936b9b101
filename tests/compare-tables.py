#!/usr/bin/env python3
"""Compares two `hil-sim table` outputs (table.json) number by number, for a change of the
simulator that should not change results: a number passes when it is within 2 % of the old one,
or within the absolute floor of its unit (0.2 mm for metres, 0.001 rad, 0.001 rad/s or m/s,
0.1 N or N m, 0.01 s, 0.5 % of the time saturated, and any change of a count of cycles). Prints
every row that moved more, and exits 1 when any did.

    python3 tests/compare-tables.py OLD/table.json NEW/table.json
"""
import json
import sys

REL = 0.02
FLOORS = [  # (suffix or name, absolute floor)
    ("_m", 2e-4),
    ("_rad", 1e-3),
    ("_radps", 1e-3),
    ("_mps", 1e-3),
    ("_nm", 0.1),
    ("_n", 0.1),
    ("chattering_index", 0.1),
    ("_s", 0.01),
    ("frac_time_saturated", 0.005),
    ("_cycles", 0),
]


def floor(key):
    for suffix, value in FLOORS:
        if key.endswith(suffix):
            return value
    return None


def key_of(row):
    # `case` is absent from nominal rows (and from tables older than the noise and step rows)
    return (row["preset"], row["controller"], row["perturbation"], row["plant"], row.get("case", "nominal"))


def main(old_path, new_path):
    old_rows, new_rows = json.load(open(old_path))["rows"], json.load(open(new_path))["rows"]
    old = {key_of(r): r for r in old_rows}
    new = {key_of(r): r for r in new_rows}
    if len(old) != len(old_rows) or len(new) != len(new_rows):
        print("two rows share a key (preset, controller, perturbation, plant, case)")
        return 1
    if old.keys() != new.keys():
        print(f"rows differ: only old {sorted(old.keys() - new.keys())}, only new {sorted(new.keys() - old.keys())}")
        return 1
    moved = 0
    for k in old:
        for field, a in old[k].items():
            b = new[k][field]
            if not isinstance(a, (int, float)) or isinstance(a, bool) or a is None or b is None:
                if a != b and field != "null_reasons":
                    print(f"{k} {field}: {a} -> {b}")
                    moved += 1
                continue
            fl = floor(field)
            if fl is None:
                continue
            if abs(b - a) > max(REL * abs(a), fl):
                print(f"{' '.join(map(str, k))} {field}: {a:.6g} -> {b:.6g} ({(b - a) / a * 100 if a else float('inf'):+.1f} %)")
                moved += 1
    print(f"{len(old)} rows compared: {moved} numbers moved past 2 % and their floor")
    return 1 if moved else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
