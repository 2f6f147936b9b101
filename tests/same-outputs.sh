#!/usr/bin/env bash
# Compares what hil-sim writes at two revisions, file by file, on deterministic runs (the paper
# circle in-process with plots, the figure-eight direct, an emergency stop on the line, the
# babbling node, a short results table, the fault table, a disturbance step recovered from and
# one not), log.csv by its rows (its header may change). Each revision runs its own scenario files. For restructuring commits, which must not change a
# byte: `bash tests/same-outputs.sh REV [REV2]` (REV2 defaults to the working tree).
# Exits 1 when a file differs. Builds each revision in its own worktree and target folder.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
old=${1:?usage: same-outputs.sh REV [REV2]}
new=${2:-}
work=$(mktemp -d)
trap 'git -C "$here" worktree remove --force "$work/old" >/dev/null 2>&1 || true; [ -z "$new" ] || git -C "$here" worktree remove --force "$work/new" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
build() { # REV or "" (the working tree) -> its hil-sim binary, then its source folder
  local rev=$1 name=$2 dir
  if [ -z "$rev" ]; then dir=$here; else
    dir=$work/$name; git -C "$here" worktree add -q --detach "$dir" "$rev"; fi
  (cd "$dir" && CARGO_TARGET_DIR=${CARGO_TARGET_DIR_BASE:-$here/target}/same-outputs-$name \
    cargo build --release -q -p hil-sim) >&2
  echo "${CARGO_TARGET_DIR_BASE:-$here/target}/same-outputs-$name/release/hil-sim $dir"
}
read -r old_bin old_dir <<<"$(build "$old" old)"
read -r new_bin new_dir <<<"$(build "$new" new)"
for bin in "$old_bin" "$new_bin"; do
  [ -x "$bin" ] || { echo "same-outputs: no binary at $bin (the build failed)" >&2; exit 1; }
done
cases=(
  "circle|run --out OUT"
  "figure-eight-direct|run --preset figure-eight --transport direct --duration 20 --out OUT"
  "line-estop|run --preset line --scenario SRC/hil-sim/scenarios/faults/emergency-stop.toml --out OUT"
  "babbling|run --scenario SRC/hil-sim/scenarios/faults/babbling-node.toml --no-plots --out OUT"
  "table|table --duration 4 --out OUT"
  "faults|faults --scenarios SRC/hil-sim/scenarios/faults --out OUT"
  "step|run --scenario WORK/step40.toml --no-plots --out OUT"
  "step-strong|run --scenario WORK/step400.toml --no-plots --out OUT"
)
# a disturbance step the run recovers from, and one it does not (recovery_s null, its reason)
for f in 40 400; do
  printf '[disturbance]\nforce_y_n = %s\nstart_s = 10.0\nend_s = 39.9\n' "$f" >"$work/step$f.toml"
done
differ=0
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  args=${args//WORK/$work}
  a=${args//OUT/$work/old-$name}; (cd "$old_dir" && "$old_bin" ${a//SRC/$old_dir} >/dev/null 2>&1) || true
  a=${args//OUT/$work/new-$name}; (cd "$new_dir" && "$new_bin" ${a//SRC/$new_dir} >/dev/null 2>&1) || true
  if [ ! -d "$work/old-$name" ] || [ ! -d "$work/new-$name" ]; then
    echo "MISSING  $name (a run wrote no folder)"; differ=1; continue; fi
  for f in $(ls "$work/old-$name"); do
    if cmp -s "$work/old-$name/$f" "$work/new-$name/$f"; then echo "same     $name/$f"
    # log.csv's header may change (its columns gained their units); its rows may not
    elif [ "$f" = log.csv ] && cmp -s <(tail -n +2 "$work/old-$name/$f") <(tail -n +2 "$work/new-$name/$f"); then
      echo "same     $name/$f (its rows; the header differs)"
    else echo "DIFFERS  $name/$f"; differ=1; fi
  done
done
exit $differ
