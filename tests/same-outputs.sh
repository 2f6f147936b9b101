#!/usr/bin/env bash
# Compares what hil-sim writes at two revisions, file by file, on deterministic runs (the paper
# circle in-process with plots, the figure-eight direct, an emergency stop on the line, the
# babbling node, a short results table). For restructuring commits, which must not change a
# byte: `bash tests/same-outputs.sh REV [REV2]` (REV2 defaults to the working tree).
# Exits 1 when a file differs. Builds each revision in its own worktree and target folder.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
old=${1:?usage: same-outputs.sh REV [REV2]}
new=${2:-}
work=$(mktemp -d)
trap 'git -C "$here" worktree remove --force "$work/old" >/dev/null 2>&1 || true; [ -z "$new" ] || git -C "$here" worktree remove --force "$work/new" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
build() { # REV or "" (the working tree) -> path of its hil-sim binary
  local rev=$1 name=$2 dir
  if [ -z "$rev" ]; then dir=$here; else
    dir=$work/$name; git -C "$here" worktree add -q --detach "$dir" "$rev"; fi
  (cd "$dir" && CARGO_TARGET_DIR=${CARGO_TARGET_DIR_BASE:-$here/target}/same-outputs-$name \
    cargo build --release -q -p hil-sim) >&2
  echo "${CARGO_TARGET_DIR_BASE:-$here/target}/same-outputs-$name/release/hil-sim"
}
old_bin=$(build "$old" old)
new_bin=$(build "$new" new)
printf 'duration_s = 6.0\n[faults]\nemergency_stop = true\nemergency_stop_at_s = 3.0\n' > "$work/estop.toml"
cases=(
  "circle|run --out OUT"
  "figure-eight-direct|run --preset figure-eight --transport direct --duration 20 --out OUT"
  "line-estop|run --preset line --scenario $work/estop.toml --out OUT"
  "babbling|run --scenario $here/hil-sim/scenarios/faults/babbling-node.toml --no-plots --out OUT"
  "table|table --duration 4 --out OUT"
)
differ=0
for c in "${cases[@]}"; do
  name=${c%%|*}; args=${c#*|}
  (cd "$here" && "$old_bin" ${args//OUT/$work/old-$name} >/dev/null 2>&1) || true
  (cd "$here" && "$new_bin" ${args//OUT/$work/new-$name} >/dev/null 2>&1) || true
  for f in $(ls "$work/old-$name"); do
    if cmp -s "$work/old-$name/$f" "$work/new-$name/$f"; then echo "same     $name/$f"
    else echo "DIFFERS  $name/$f"; differ=1; fi
  done
done
exit $differ
