#!/usr/bin/env python3
"""Checks that the sweep's Slurm script and Kubernetes manifest run one sweep alike: an array
of N tasks and an Indexed Job of N completions, each task running `hil-sim sweep` on the same
spec with `--shard INDEX/N`; and that the Containerfile builds the image the Job names (the
toolchain rust-toolchain.toml pins, hil-sim on PATH, the repository at the Job's working
folder, with the spec in it). Prints N.

    python3 tests/sweep-check.py examples/sweep/slurm.sh examples/sweep/k8s-job.yaml examples/sweep/Containerfile
"""
import pathlib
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


def main(slurm_path, k8s_path, containerfile):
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
    check_image(containerfile, c)
    print(n)


def check_image(path, container):
    """The Containerfile's stages against the Job's container: its image tag, working folder
    and command."""
    root = pathlib.Path(path).resolve().parents[2]
    text = open(path).read()
    lines = [l.strip() for l in text.splitlines() if l.strip() and not l.startswith("#")]
    stages = [l for l in lines if l.startswith("FROM ")]
    if len(stages) != 2:
        fail(f"{path}: {len(stages)} stages, expected a build and a run stage")
    m = re.match(r"FROM \S*rust:(\S+?)-\S* AS (\w+)$", stages[0])
    channel = re.search(r'^channel = "(.*)"$', (root / "rust-toolchain.toml").read_text(), re.M)
    if not m or not channel or m.group(1) != channel.group(1):
        fail(f"{path}: the build stage is `{stages[0]}`, not the rust image of rust-toolchain.toml's {channel and channel.group(1)}")
    build = m.group(2)
    run_stage = lines[lines.index(stages[1]):]
    build_stage = lines[lines.index(stages[0]):lines.index(stages[1])]
    if not any(l.startswith("RUN cargo build --release") and "-p hil-sim" in l for l in build_stage):
        fail(f"{path}: the build stage does not build hil-sim's release binary")
    workdir = [l.split()[1] for l in build_stage if l.startswith("WORKDIR ")]
    binary = f"{workdir[-1] if workdir else '/'}/target/release/hil-sim"
    if f"COPY --from={build} {binary} /usr/local/bin/hil-sim" not in run_stage:
        fail(f"{path}: the run stage does not copy {binary} to /usr/local/bin/hil-sim, on PATH")
    workdir = [l.split()[1] for l in run_stage if l.startswith("WORKDIR ")]
    if f"COPY . {container.get('workingDir')}" not in run_stage or workdir[-1:] != [container.get("workingDir")]:
        fail(f"{path}: the repository is not copied to the Job's workingDir {container.get('workingDir')} and made the working folder")
    tag = re.search(r"build -t (\S+) -f (\S+) \.$", text, re.M)
    if not tag or tag.group(1) != container.get("image"):
        fail(f"{path}: its build line tags {tag and tag.group(1)}, the Job runs {container.get('image')}")
    if (root / tag.group(2)).resolve() != pathlib.Path(path).resolve():
        fail(f"{path}: its build line names {tag.group(2)}")
    words = shlex.split(container["args"][0])
    spec = words[words.index("--spec") + 1]
    if words[0] != "hil-sim" or not (root / spec).is_file():
        fail(f"the Job runs {words[0]} on {spec}: not hil-sim on a file of the repository")
    ignored = [l.strip().rstrip("/") for l in (root / ".dockerignore").read_text().splitlines()
               if l.strip() and not l.startswith("#")]
    if any(spec.startswith(i.lstrip("*/")) for i in ignored):
        fail(f".dockerignore leaves {spec} out of the image")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3])
