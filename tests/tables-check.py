#!/usr/bin/env python3
"""The documentation's generated tables against what the code prints now:

- docs/results.md's results table (`hil-sim table`) and fault table (`hil-sim faults`), each
  verbatim;
- docs/results.md's reduced-plant table: the circle on the `reduced` plant, direct, 40 s, each
  VFO controller at each perturbation, from each run's summary.json;
- docs/choices.md's table of the paper's SMC gains (sigma saturated at rho), from its runs;
- docs/robust-laws.md's table of vfo-pid-smc / vfo-sta / vfo-eso, from the `hil-sim table`
  run's table.json;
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


HEADER = [
    "| controller | p | steady RMS pos [m] | steady RMS heading [rad] | chattering [N] | saturated |",
    "|---|---|---|---|---|---|",
]


def runs_table(binary, tmp, name, args, controllers, perturbations):
    """A table of `HEADER`'s columns: each controller at each perturbation, `args` given (the
    runs in `tmp`, under `name`)."""
    lines = list(HEADER)
    for c in controllers:
        for p in perturbations:
            out = tmp / f"{name}-{c}-{p}"
            run(binary, "run", *args, "--controller", c, "--perturbation", p, "--no-plots", "--out", str(out))
            s = json.loads((out / "summary.json").read_text())
            lines.append(
                f"| {c} | {p} | {s['steady_rms_pos_err_m']:.4f} | {s['steady_rms_heading_err_rad']:.4f} "
                f"| {s['chattering_index']:.1f} | {100 * s['frac_time_saturated']:.1f} % |"
            )
    return "\n".join(lines) + "\n"


def robust_table(table_json):
    """docs/robust-laws.md's table: each preset and p of the full plant's nominal runs, each
    cell the smc / sta / eso values."""
    laws = ["vfo-pid-smc", "vfo-sta", "vfo-eso"]
    columns = [
        ("steady_rms_pos_err_m", lambda x: f"{1000 * x:.1f}"),
        ("steady_rms_heading_err_rad", lambda x: f"{x:.4f}"),
        ("chattering_index", lambda x: f"{x:.1f}"),
        ("chattering_centred_n", lambda x: f"{x:.1f}"),
        ("steady_v_ripple_mps", lambda x: f"{x:.4f}"),
        ("steady_yaw_ripple_radps", lambda x: f"{x:.4f}"),
        ("steady_yaw_ripple_fast_radps", lambda x: f"{x:.4f}"),
    ]
    rows = {}
    for r in table_json["rows"]:
        if r["plant"] == "full" and "case" not in r and r["controller"] in laws:
            rows[(r["preset"], r["perturbation"], r["controller"])] = r
    lines = [
        "| preset | p | position [mm] | heading [rad] | chattering [N] | chattering, centred [N] | v ripple [m/s] | w ripple [rad/s] | w ripple > 1 Hz [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in ["paper-circle", "figure-eight", "line"]:
        for p in PERTURBATIONS:
            got = [rows[(preset, float(p), law)] for law in laws]
            cells = [" / ".join(show(g[key]) for g in got) for key, show in columns]
            lines.append(f"| {preset} | {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def check_in(page, text, name, saved, problems):
    """`text` (a table) must stand verbatim in `page`; else it is saved as `name` to paste."""
    if text not in (ROOT / page).read_text():
        (saved / name).write_text(text)
        problems.append(f"{page}'s table differs: paste {saved / name}")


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
        check_in("docs/robust-laws.md", robust_table(json.loads((tmp / "table" / "table.json").read_text())), "robust.md", saved, problems)
        reduced = runs_table(binary, tmp, "reduced", REDUCED, CONTROLLERS[1:], PERTURBATIONS)
        check_in("docs/results.md", reduced, "reduced.md", saved, problems)
        sigma_at_rho = ["--scenario", str(ROOT / "hil-sim/scenarios/paper-smc-sigma-at-rho.toml"), "--transport", "direct", "--duration", "40"]
        smc = runs_table(binary, tmp, "sigma-at-rho", sigma_at_rho, ["vfo-smc", "vfo-pid-smc"], ["0", "0.875"])
        check_in("docs/choices.md", smc, "sigma-at-rho.md", saved, problems)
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
    print(f"tables-check: docs/results.md's results, fault and reduced-plant tables, docs/choices.md's SMC-gains table, docs/robust-laws.md's table and the README's {len(rows)} headline rows are what the code prints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
