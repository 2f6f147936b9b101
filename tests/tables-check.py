#!/usr/bin/env python3
"""The documentation's generated tables against what the code prints now:

- docs/results.md's results table (`hil-sim table`) and fault table (`hil-sim faults`), each
  verbatim;
- docs/results.md's reduced-plant table: the circle on the `reduced` plant, direct, 40 s, each
  VFO controller at each perturbation, from each run's summary.json;
- the README's headline rows: every controller on the main job (the paper circle at
  p = 0.875, 40 s, through the firmware on the in-process bus), from each run's summary.json.

    python3 tests/tables-check.py HIL_SIM_BINARY

On a difference, writes what the code prints now to target/docs-tables/ and exits 1 naming
the file to paste. (The parameter, bus-load, scenario-key and route tables are checked by the
crates' own tests.)
"""
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONTROLLERS = ["fl-ctm", "vfo-ctm", "vfo-smc", "vfo-pid-smc", "vfo-sta", "vfo-eso"]
MAIN_JOB = ["--preset", "paper-circle", "--perturbation", "0.875", "--duration", "40"]
REDUCED = ["--preset", "paper-circle", "--plant", "reduced", "--transport", "direct", "--duration", "40"]
PERTURBATIONS = ["0", "0.3", "0.875", "1.5"]


def run(binary, *args):
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"tables-check: `hil-sim {' '.join(args)}` exited {done.returncode}: {done.stderr}")


def headline_cells(summary):
    """The README's numbers of one run: position mm, heading rad, chattering N, speed ripple
    m/s, settling s."""
    settled = summary["settling_time_s"]
    return [
        f"{summary['steady_rms_pos_err_m'] * 1000:.1f}",
        f"{summary['steady_rms_heading_err_rad']:.4f}",
        f"{summary['chattering_index']:.1f}",
        f"{summary['steady_v_ripple_mps']:.4f}",
        "never" if settled is None else f"{settled:.2f}",
    ]


def reduced_table(binary, tmp):
    """docs/results.md's reduced-plant table, as the runs give it now."""
    lines = [
        "| controller | p | steady RMS pos [m] | steady RMS heading [rad] | chattering [N] | saturated |",
        "|---|---|---|---|---|---|",
    ]
    for c in CONTROLLERS[1:]:
        for p in PERTURBATIONS:
            out = tmp / f"reduced-{c}-{p}"
            run(binary, "run", *REDUCED, "--controller", c, "--perturbation", p, "--no-plots", "--out", str(out))
            s = json.loads((out / "summary.json").read_text())
            lines.append(
                f"| {c} | {p} | {s['steady_rms_pos_err_m']:.4f} | {s['steady_rms_heading_err_rad']:.4f} "
                f"| {s['chattering_index']:.1f} | {100 * s['frac_time_saturated']:.1f} % |"
            )
    return "\n".join(lines) + "\n"


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    binary = sys.argv[1]
    saved = ROOT / "target" / "docs-tables"
    saved.mkdir(parents=True, exist_ok=True)
    problems = []
    results = (ROOT / "docs" / "results.md").read_text()
    readme = (ROOT / "README.md").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for command, name in [("table", "table.md"), ("faults", "faults.md")]:
            run(binary, command, "--out", str(tmp / command))
            table = (tmp / command / name).read_text()
            if table.strip() not in results:
                (saved / name).write_text(table)
                problems.append(f"docs/results.md's `hil-sim {command}` table differs: paste {saved / name}")
        reduced = reduced_table(binary, tmp)
        if reduced not in results:
            (saved / "reduced.md").write_text(reduced)
            problems.append(f"docs/results.md's reduced-plant table differs: paste {saved / 'reduced.md'}")
        rows = []
        for c in CONTROLLERS:
            out = tmp / f"main-{c}"
            run(binary, "run", *MAIN_JOB, "--controller", c, "--no-plots", "--out", str(out))
            cells = headline_cells(json.loads((out / "summary.json").read_text()))
            rows.append((c, cells))
    lines = [line for line in readme.split("\n") if line.startswith("| ")]
    for c, cells in rows:
        label = re.compile(rf"(^|[^\w-]){re.escape(c)}([^\w-]|$)")
        found = [line for line in lines if label.search(line.split("|")[1])]
        want = " | ".join(cells) + " |"
        if not any(line.endswith(" | " + want) for line in found):
            problems.append(f"README.md's headline row of {c} is not `... | {want}` (found {found})")
    with open(saved / "headline.md", "w") as f:
        f.writelines(f"| {c} | {' | '.join(cells)} |\n" for c, cells in rows)
    for p in problems:
        print(p)
    if problems:
        return 1
    print(f"tables-check: docs/results.md's results, fault and reduced-plant tables and the README's {len(rows)} headline rows are what the code prints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
