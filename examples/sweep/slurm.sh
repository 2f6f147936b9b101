#!/usr/bin/env bash
# The sweep of spec.toml as a Slurm job array: one shard per array task, then one merge.
# tests/sweep-check.sh submits it with the two lines below to a single-node Slurm 22.05 cluster
# that it starts, and checks the merge against the unsharded sweep. From the repository's root,
# with hil-sim on PATH (cargo install --path hil-sim):
#
#   jobid=$(sbatch --parsable examples/sweep/slurm.sh)
#   sbatch --dependency=afterok:"$jobid" --wrap "hil-sim sweep merge out/sweep-$jobid/shard-* --out out/sweep-$jobid"
#
#SBATCH --job-name=ssmr-sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --time=00:30:00
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
shards=${SLURM_ARRAY_TASK_COUNT:?submit with sbatch: SLURM_ARRAY_TASK_COUNT is unset}
task=${SLURM_ARRAY_TASK_ID:?submit with sbatch: SLURM_ARRAY_TASK_ID is unset}
out=out/sweep-${SLURM_ARRAY_JOB_ID:?submit with sbatch}/shard-$task
hil-sim sweep --spec examples/sweep/spec.toml --out "$out" --shard "$task/$shards" --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-plots
