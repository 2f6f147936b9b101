#!/usr/bin/env bash
# The campaign of examples/sweep/: its 200 runs on this machine, then the same spec as 4 shards
# through examples/sweep/slurm.sh (with the variables sbatch would set) and `hil-sim sweep
# merge`, which must give the same runs.csv and summary.json byte for byte; a merge with a shard
# missing or given twice must fail. The Slurm script goes through shellcheck (apt-get), the
# Kubernetes manifest through tests/sweep-check.py (PyYAML): an Indexed Job of as many shards
# as the Slurm array, running the Slurm script's command, in the image examples/sweep/Containerfile
# builds (its structure checked there too). Neither is tried on a live cluster.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
source tests/lib.sh
need_packages shellcheck:shellcheck
python=$(pyenv)

shellcheck examples/sweep/slurm.sh
shards=$("$python" tests/sweep-check.py examples/sweep/slurm.sh examples/sweep/k8s-job.yaml examples/sweep/Containerfile)

bin=$(dirname "$(workspace_bin hil-sim)")
[ -x "$bin/hil-sim" ] || { echo "sweep-check: no hil-sim binary (the build failed)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
ln -s "$here/examples" "$work/examples"
cd "$work"

start=$SECONDS
PATH=$bin:$PATH hil-sim sweep --spec examples/sweep/spec.toml --out all
echo "sweep-check: 200 runs unsharded in $((SECONDS - start)) s"
for png in cdf.png error-vs-perturbation.png; do
    [ -s "all/$png" ] || { echo "sweep-check: no all/$png" >&2; exit 1; }
done

start=$SECONDS
pids=()
for ((task = 0; task < shards; task++)); do
    SLURM_ARRAY_TASK_COUNT=$shards SLURM_ARRAY_TASK_ID=$task SLURM_ARRAY_JOB_ID=check \
        SLURM_CPUS_PER_TASK=1 PATH=$bin:$PATH bash examples/sweep/slurm.sh > "shard-$task.log" 2>&1 &
    pids+=($!)
    # two at a time: one per core of the CI machine
    if (( ${#pids[@]} == 2 )); then wait "${pids[@]}"; pids=(); fi
done
[ ${#pids[@]} -eq 0 ] || wait "${pids[@]}"
echo "sweep-check: $shards shards in $((SECONDS - start)) s"
"$bin/hil-sim" sweep merge out/sweep-check/shard-* --out merged > /dev/null
for f in runs.csv summary.json summary.md; do
    cmp "all/$f" "merged/$f" || { echo "sweep-check: merged $f differs from the unsharded one" >&2; exit 1; }
done
echo "sweep-check: $shards shards merged = the unsharded sweep (runs.csv, summary.json, summary.md)"

fails() { # the merge must fail, saying $1
    local msg
    if msg=$("$bin/hil-sim" sweep merge "${@:2}" --out bad 2>&1); then
        echo "sweep-check: merge of ${*:2} succeeded" >&2; exit 1; fi
    grep -q "$1" <<<"$msg" || { echo "sweep-check: merge said: $msg" >&2; exit 1; }
}
fails "a shard is missing" out/sweep-check/shard-0 out/sweep-check/shard-1
fails "in two of the folders" out/sweep-check/shard-* out/sweep-check/shard-0
echo "sweep-check: a shard missing or given twice fails the merge"
cat all/summary.md
