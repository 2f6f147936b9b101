"""The controller node's EDS (firmware/controller.eds, written by `ssmr-param eds` from the
node's parameter table) read by a parser we did not write: the Python `canopen` package's.
Every parameter of the file must come out of canopen.import_od with the data type, access,
default and range (LowLimit, HighLimit) the file gives; the store, restore, identity and the
whole set's DOMAIN must be there too. canopen 2.4.1 parses LowLimit and HighLimit as integers
only (eds.py, build_variable): a REAL32 parameter's limits, written as decimals as CiA 306 has
them, come out as None, and are checked here as the file gives them. Usage: node-eds-check.py EDS. Prints one line; exits 1 on
a difference."""
import importlib.util
import math
import os
import sys

import canopen

# the section walk of the drive's EDS check (a file name with a dash: loaded by path)
_spec = importlib.util.spec_from_file_location(
    "eds_check", os.path.join(os.path.dirname(__file__), "eds-check.py"))
_eds_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_eds_check)
variables = _eds_check.variables

REAL32, DOMAIN = 0x0008, 0x000F


def number(text, data_type):
    return float(text) if data_type == REAL32 else int(text, 0)


def same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-44)
    return a == b


def main(path):
    od = canopen.import_od(path, node_id=5)
    problems, params, checked = [], 0, 0
    real_limits = [0]
    for section, s, obj in variables(path, od, problems):
        data_type = int(s["DataType"], 16)
        want = [("data type", obj.data_type, data_type), ("access", obj.access_type, s["AccessType"])]
        if data_type not in (DOMAIN, 0x0009):
            want.append(("default", obj.default, number(s["DefaultValue"], data_type)))
        if "LowLimit" in s:
            params += 1
            low, high = number(s["LowLimit"], data_type), number(s["HighLimit"], data_type)
            if not low <= high:
                problems.append(f"{section}: LowLimit {low} over HighLimit {high}")
            if data_type == REAL32:
                real_limits[0] += 1
                if (obj.min, obj.max) != (None, None):
                    want += [("min", obj.min, low), ("max", obj.max, high)]
            else:
                want += [("min", obj.min, low), ("max", obj.max, high)]
        for what, got, expected in want:
            if not same(got, expected):
                problems.append(f"{section} ({s['ParameterName']}): canopen reads {what} {got!r}, the file says {expected!r}")
        checked += 1
    for index, sub in [(0x1010, 1), (0x1011, 1), (0x1018, 2), (0x2100, None), (0x2001, 1)]:
        try:
            obj = od[index] if sub is None else od[index][sub]
        except KeyError:
            problems.append(f"{index:#06x}:{sub}: missing")
    if od[0x2100].data_type != DOMAIN or od[0x2100].access_type != "rw":
        problems.append("0x2100 is no writable DOMAIN")
    print(f"node EDS check: {checked} entries ({params} parameters with their range; canopen "
          f"{canopen.__version__} reads the limits of {params - real_limits[0]}, the integer ones) "
          f"read by canopen, {len(problems)} differences {problems[:3]}")
    return 1 if problems or params < 50 else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
