#!/usr/bin/env bash
# The campaign of examples/sweep/: its 200 runs on this machine, then the same spec on a real
# single-node Slurm cluster (Debian's slurm-wlm 22.05 and munge, started and stopped here):
# examples/sweep/slurm.sh's 4-task array and the dependent merge job, submitted with the lines
# of the script's header, must give the same runs.csv, summary.json and summary.md byte for
# byte; a merge with a shard missing or given twice must fail. The Slurm script is linted
# (shellcheck, apt-get), the Kubernetes manifest checked by tests/sweep-check.py (PyYAML): an
# Indexed Job of as many shards as the Slurm array, running the Slurm script's command, in the
# image examples/sweep/Containerfile builds (its structure checked there too; base images cannot
# be pulled here, and there is no Kubernetes to run it on).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
source tests/lib.sh
need_packages shellcheck:shellcheck sbatch:slurm-wlm munged:munge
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
# docs/campaigns.md quotes the campaign's summary.md: it must be the one the sweep writes now
python3 -c 'import sys; sys.exit(open(sys.argv[1]).read().strip() not in open(sys.argv[2]).read())' \
    all/summary.md "$here/docs/campaigns.md" \
    || { echo "sweep-check: docs/campaigns.md does not quote all/summary.md as it is now:" >&2; cat all/summary.md >&2; exit 1; }
echo "sweep-check: docs/campaigns.md quotes the sweep's summary.md"
for png in cdf.png error-vs-perturbation.png; do
    [ -s "all/$png" ] || { echo "sweep-check: no all/$png" >&2; exit 1; }
done

# A real single-node Slurm cluster (Debian's slurm-wlm and munge), its daemons started here as
# root on ports and files of their own and stopped on exit; then the script's own submit lines
# (its header's `jobid=$(sbatch ...)` and the dependent merge), as a new user types them.
slurm=$work/slurm
mkdir -p "$slurm/state" "$slurm/spool"
stop_slurm() { # and wait for each daemon to exit: slurmctld writes its state on the way out
    local daemon pid
    for daemon in slurmctld slurmd munged; do
        [ -f "$slurm/$daemon.pid" ] || continue
        pid=$(cat "$slurm/$daemon.pid")
        kill "$pid" 2>/dev/null || continue
        for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
    done
}
trap 'stop_slurm; rm -rf "$work"' EXIT
node=$(hostname -s)
dd if=/dev/urandom of="$slurm/munge.key" bs=128 count=1 status=none
chmod 400 "$slurm/munge.key"
munged --force --key-file="$slurm/munge.key" --socket="$slurm/munge.sock" \
    --pid-file="$slurm/munged.pid" --log-file="$slurm/munged.log" --seed-file="$slurm/munge.seed"
cat > "$slurm/slurm.conf" <<CONF
ClusterName=ssmrcheck
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$slurm/munge.sock
CredType=cred/munge
StateSaveLocation=$slurm/state
SlurmdSpoolDir=$slurm/spool
SlurmctldPidFile=$slurm/slurmctld.pid
SlurmdPidFile=$slurm/slurmd.pid
SlurmctldPort=16817
SlurmdPort=16818
SlurmctldLogFile=$slurm/slurmctld.log
SlurmdLogFile=$slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=check Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$slurm/slurm.conf
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF" -N "$node"
up() { sinfo -h -o %t 2>/dev/null | grep -q idle; }
for _ in $(seq 60); do up && break; sleep 1; done
up || { echo "sweep-check: the Slurm node did not come up" >&2; tail "$slurm"/*.log >&2; exit 1; }

start=$SECONDS
submit=$(sed -n 's/^#   \(jobid=.*\)$/\1/p' examples/sweep/slurm.sh)
merge=$(sed -n 's/^#   \(sbatch --dependency.*\)$/\1/p' examples/sweep/slurm.sh)
[ -n "$submit" ] && [ -n "$merge" ] || { echo "sweep-check: slurm.sh's header has no submit lines" >&2; exit 1; }
export PATH=$bin:$PATH
eval "$submit"
merge_job=$(eval "${merge/sbatch /sbatch --parsable }")
queued() { [ -n "$(squeue -h -j "$jobid,$merge_job" 2>/dev/null)" ]; }
for _ in $(seq 600); do queued || break; sleep 1; done
if queued; then echo "sweep-check: the Slurm jobs did not end in 600 s" >&2; squeue >&2; exit 1; fi
echo "sweep-check: Slurm ran the $shards-task array and the dependent merge in $((SECONDS - start)) s"
for f in runs.csv summary.json summary.md; do
    cmp "all/$f" "out/sweep-$jobid/$f" || { echo "sweep-check: Slurm's merged $f differs from the unsharded one" >&2; cat slurm-*.out >&2; exit 1; }
done
echo "sweep-check: $shards shards run and merged by Slurm = the unsharded sweep (runs.csv, summary.json, summary.md)"

fails() { # the merge must fail, saying $1
    local msg
    if msg=$("$bin/hil-sim" sweep merge "${@:2}" --out bad 2>&1); then
        echo "sweep-check: merge of ${*:2} succeeded" >&2; exit 1; fi
    grep -q "$1" <<<"$msg" || { echo "sweep-check: merge said: $msg" >&2; exit 1; }
}
fails "a shard is missing" "out/sweep-$jobid/shard-0" "out/sweep-$jobid/shard-1"
fails "in two of the folders" "out/sweep-$jobid"/shard-* "out/sweep-$jobid/shard-0"
echo "sweep-check: a shard missing or given twice fails the merge"
cat all/summary.md
