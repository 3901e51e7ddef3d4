#!/usr/bin/env bash
# Finishes stopped runs of the accuracy map on this machine's CPU, from the checkpoints a device
# call left, while no card is lent: one run at a time on all threads (two at once on two cores
# run many times slower), the nearest to its end first, until SECONDS have passed. A run still
# going at the deadline gets SIGTERM and writes its checkpoint, so a device call or a later
# call of this script continues it. The map's tables then say "finished on cpu" and give it no
# cost until its cost alone is measured on its point's card (COST_ONLY=1 bench/device/map_call.sh).
# A run whose scene the CPU backend refuses (mixed precision) is left for a card, and said so.
# Usage: scripts/finish_map_runs_on_cpu.sh [--list] MAP_DIR SECONDS [POINT...]
#   MAP_DIR  e.g. runs/accuracy_full_cuda; POINT: only these points' runs (default: all)
#   --list   print the stopped runs in the order they would run, with the steps left, and exit
# Then: /usr/bin/python3 bench/accuracy.py --full --backend cuda --compact and
#   bash bench/device/accuracy_map.sh --pack (never while a run of the map is going).
set -uo pipefail
list=0
[ "${1:-}" = --list ] && { list=1; shift; }
map=${1:?usage: scripts/finish_map_runs_on_cpu.sh [--list] MAP_DIR SECONDS [POINT...]}
budget=${2:?usage: scripts/finish_map_runs_on_cpu.sh [--list] MAP_DIR SECONDS [POINT...]}
shift 2
[ -d "$map" ] || { echo "finish_map_runs_on_cpu: MAP_DIR $map: not a directory" >&2; exit 2; }
[[ "$budget" =~ ^[0-9]+$ ]] || { echo "finish_map_runs_on_cpu: SECONDS '$budget': a whole number of seconds is allowed" >&2; exit 2; }
here=$(cd "$(dirname "$0")/.." && pwd)
densus=${DENSUS:-$here/build/densus}
[ -x "$densus" ] || { echo "finish_map_runs_on_cpu: $densus: not built (scripts/setup.sh)" >&2; exit 2; }
threads=${THREADS:-$(nproc)}

# Steps left of one stopped run: where its log last says it stopped ("N steps to strain S" at a
# call's end, "stopped by a signal at step N, strain S" at a deadline) and the scene's end_strain,
# at the run's own steps per strain unit so far.
steps_left() {
  local dir=$1 line steps strain end
  line=$(awk '/^densus: [0-9]+ steps to strain / { n = $2; s = $6 }
              /^densus: stopped by a signal at step / { n = $8; s = $10; sub(/;$/, "", s); sub(/,$/, "", n) }
              END { if (n != "") print n, s }' "$dir/run.log" 2>/dev/null)
  [ -n "$line" ] || { echo 0; return; }
  read -r steps strain <<<"$line"
  end=$(awk -F= '/^[[:space:]]*end_strain[[:space:]]*=/{gsub(/[[:space:]]/, "", $2); print $2; exit}' "$dir/scene.toml")
  awk -v n="$steps" -v s="$strain" -v e="${end:-0}" 'BEGIN { if (s > 0 && e > s) printf "%d\n", n * (e / s - 1); else print 0 }'
}

# Stopped: a checkpoint, and a summary that does not say completed (the map driver's test).
stopped() {
  [ -f "$1/checkpoint.bin" ] || return 1
  ! grep -q '"status": *"completed"' "$1/summary.json" 2>/dev/null
}

# Whether the CPU backend takes the run's scene (`densus check`, as `run --backend cpu` would
# see it); a run it refuses waits for a card, and the reason goes to stderr.
runs_on_cpu() {
  local why
  why=$("$densus" check "$1/scene.toml" --set backend.name=cpu 2>&1 >/dev/null) && return 0
  echo "# needs a card: $1: ${why#densus: error: }" >&2
  return 1
}

points=("$@")
[ ${#points[@]} -gt 0 ] || mapfile -t points < <(cd "$map" && ls -d */ | tr -d /)
for p in "${points[@]}"; do
  [ -d "$map/$p" ] || { echo "finish_map_runs_on_cpu: POINT $p: not a point of $map (its folders are the points)" >&2; exit 2; }
done
queue=$(for p in "${points[@]}"; do
  for d in "$map/$p"/*/; do
    d=${d%/}
    if stopped "$d" && runs_on_cpu "$d"; then echo "$(steps_left "$d") $d"; fi
  done
done | sort -n)
[ -n "$queue" ] || { echo "finish_map_runs_on_cpu: no stopped run under $map"; exit 0; }
if [ $list = 1 ]; then echo "$queue"; exit 0; fi

deadline=$(( $(date +%s) + budget ))
while read -r left dir; do
  now=$(date +%s)
  [ "$now" -lt "$deadline" ] || { echo "# deadline: $dir and the runs after it left stopped"; break; }
  echo "# $(date -u +%H:%M:%S) $dir: about $left steps left"
  timeout --signal=TERM --kill-after=120 $(( deadline - now )) \
    "$densus" run --resume "$dir" --backend cpu --threads "$threads" >> "$dir/run.log" 2>&1
  rc=$?
  echo "# $(date -u +%H:%M:%S) $dir: exit $rc$( [ $rc = 124 ] && echo ' (deadline: checkpoint written)')"
  [ $rc = 0 ] || [ $rc = 124 ] || { echo "finish_map_runs_on_cpu: $dir failed (exit $rc), see its run.log" >&2; exit 1; }
done <<<"$queue"
