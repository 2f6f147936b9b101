#!/usr/bin/env python3
"""Checks that the sweep's Slurm script and Kubernetes manifest run one sweep alike: an array
of N tasks and an Indexed Job of N completions, each task running `hil-sim sweep` on the same
spec with `--shard INDEX/N`. Prints N.

    python3 tests/sweep-check.py examples/sweep/slurm.sh examples/sweep/k8s-job.yaml
"""
import re
import shlex
import sys

import yaml


def fail(msg):
    sys.exit(f"sweep-check.py: {msg}")


def sweep_args(line, index_var, count):
    """The hil-sim sweep arguments of a command line, with the index and count variables
    replaced and --out, --jobs (machine-specific) dropped."""
    words = shlex.split(line)
    if words[:2] != ["hil-sim", "sweep"]:
        fail(f"not a hil-sim sweep command: {line}")
    out, prev = [], None
    for w in words[2:]:
        if w not in ("--out", "--jobs") and prev not in ("--out", "--jobs"):
            out.append(f"I/{w.split('/')[1].replace(count, 'N')}" if prev == "--shard" and w.startswith(index_var + "/") else w)
        prev = w
    return out


def main(slurm_path, k8s_path):
    slurm = open(slurm_path).read()
    m = re.search(r"^#SBATCH --array=0-(\d+)$", slurm, re.M)
    if not m:
        fail(f"{slurm_path}: no #SBATCH --array=0-N line")
    n = int(m.group(1)) + 1
    lines = [l for l in slurm.splitlines() if l.startswith("hil-sim sweep")]
    if len(lines) != 1:
        fail(f"{slurm_path}: {len(lines)} hil-sim sweep lines, expected one")
    slurm_args = sweep_args(lines[0], "$task", "$shards")

    docs = list(yaml.safe_load_all(open(k8s_path)))
    if len(docs) != 1:
        fail(f"{k8s_path}: {len(docs)} documents, expected one Job")
    job = docs[0]
    want = {("apiVersion",): "batch/v1", ("kind",): "Job", ("spec", "completionMode"): "Indexed"}
    for path, value in want.items():
        got = job
        for p in path:
            got = got.get(p, {}) if isinstance(got, dict) else {}
        if got != value:
            fail(f"{k8s_path}: {'.'.join(path)} is {got!r}, expected {value!r}")
    spec = job["spec"]
    if spec.get("completions") != n:
        fail(f"{k8s_path}: completions {spec.get('completions')}, the Slurm array has {n} tasks")
    if not 1 <= spec.get("parallelism", 0) <= n:
        fail(f"{k8s_path}: parallelism must be 1 to {n}")
    pod = spec["template"]["spec"]
    if pod.get("restartPolicy") not in ("Never", "OnFailure"):
        fail(f"{k8s_path}: a Job's pods need restartPolicy Never or OnFailure")
    containers = pod["containers"]
    if len(containers) != 1:
        fail(f"{k8s_path}: one container expected")
    c = containers[0]
    if c.get("command") != ["/bin/sh", "-c"] or len(c.get("args", [])) != 1:
        fail(f"{k8s_path}: command must be /bin/sh -c with one args line")
    k8s_args = sweep_args(c["args"][0], "$JOB_COMPLETION_INDEX", str(n))
    if k8s_args != slurm_args:
        fail(f"the two run different sweeps:\n  slurm {slurm_args}\n  k8s   {k8s_args}")
    mounts = {m["name"] for m in c.get("volumeMounts", [])}
    volumes = {v["name"] for v in pod.get("volumes", [])}
    if not mounts <= volumes:
        fail(f"{k8s_path}: mounts {mounts - volumes} name no volume")
    print(n)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
