"""The emulated CiA 402 drive's EDS (hil-sim/cia402-drive.eds, written by `hil-sim eds` from the
drive's object dictionary) read by a parser we did not write: the Python `canopen` package's.
Every object and sub-index the file has must come out of canopen.import_od with its data type,
access and default (node ID resolved) as the file gives them, for each of our four node IDs.
Usage: eds-check.py EDS. Prints one line; exits 1 on a difference."""
import configparser
import re
import sys

import canopen


def variables(path, od, problems):
    """Every variable section of the EDS at `path` (an object, or a record's sub-index), with
    its keys as the file has them and canopen's object for it; a section canopen lacks is a
    problem."""
    raw = configparser.ConfigParser(interpolation=None)
    raw.optionxform = str
    raw.read(path)
    for section in raw.sections():
        m = re.fullmatch(r"([0-9A-F]{4})(?:sub([0-9A-F]+))?", section)
        if not m or raw[section].get("ObjectType") != "0x7":
            continue
        index, sub = int(m[1], 16), int(m[2], 16) if m[2] else None
        try:
            obj = od[index] if sub is None else od[index][sub]
        except KeyError:
            problems.append(f"{section}: not in canopen's dictionary")
            continue
        yield section, raw[section], obj


def main(path):
    problems, checked = [], 0
    for node in (1, 2, 3, 4):
        od = canopen.import_od(path, node_id=node)
        for section, s, obj in variables(path, od, problems):
            # "0x181", or "$NODEID+0x180" with the node ID put in
            terms = s["DefaultValue"].replace("$NODEID", str(node)).split("+")
            want = sum(int(t, 0) for t in terms)
            if (obj.data_type, obj.access_type, obj.default, obj.pdo_mappable) != (
                int(s["DataType"], 16),
                s["AccessType"],
                want,
                s["PDOMapping"] == "1",
            ):
                problems.append(
                    f"node {node} {section}: canopen reads type {obj.data_type:#x} {obj.access_type} "
                    f"default {obj.default} mappable {obj.pdo_mappable}, the file says {dict(s)}"
                )
            checked += 1
    print(f"EDS check: {checked} entries over 4 node IDs read by canopen {canopen.__version__}, "
          f"{len(problems)} differences {problems[:3]}")
    return 1 if problems or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
