#!/usr/bin/env bash
# The full accuracy map (bench/accuracy.py --full --backend cuda: 13 state points at the paper's
# size, 517 runs with the replicas of five points, the dearest point's shorter list and the
# further starts' shorter list at phi = 0.56, tau/sigma_r = 30) on one GPU, continued from the
# committed state bench/data/accuracy_full_cuda.tar.xz:
# the run folders that `accuracy.py --full --backend cuda --export` wrote (each run's scene; the
# sheared starts, summaries and series.npz of finished runs; checkpoints and trajectories of
# unfinished ones). The preshear runs first, then every setting whose start has finished, 16 at
# once in one densus sweep, for at most LIMIT seconds in all (SIGTERM then checkpoints the runs
# still going, and the same command continues them; CHUNK: seconds per round, default 300);
# with the time left, each finished setting's cost alone on the card (cost_gpu.txt). OUT/MAP.tar.xz brings the
# folders back, with the trajectories of the runs finished in this call. Then, here:
#   rm -rf runs/accuracy_full_cuda && tar xJf OUT/accuracy_full_cuda.tar.xz -C runs
#   (over 15 MiB it comes back in parts: cat OUT/accuracy_full_cuda.tar.xz.part-* > it first)
#   /usr/bin/python3 bench/accuracy.py --full --backend cuda --compact      # series.npz
#   bash bench/device/accuracy_map.sh --pack                                 # the state to commit
#   /usr/bin/python3 bench/accuracy.py --full --backend cuda --analyse-only --no-velocity
# Usage (device): bash bench/device/accuracy_map.sh OUT LIMIT   (binaries in .device, or the exported BUNDLE)
#   MAP=NAME: another exported map (runs/NAME, bench/data/NAME.tar.xz), e.g. a small CPU one.
#   POOL_WITH=FILE: other run folders (one per line, e.g. paper_size_sweeps.sh's PHASE=list) that
#   run first in the same pool: one densus sweep per card (two processes time-slice it).
#   COST_ONLY=1: no sweep, only the cost alone on the card of the finished settings that have
#   none yet (5-10 s each, the log says): the runs' own wall times are those of a shared card. A point's
#   costs are all of one kind of card (below).
set -u
map=${MAP:-accuracy_full_cuda}
work=runs/$map
saved=bench/data/$map.tar.xz
# What a finished run no longer needs: its checkpoint, its final configuration unless it is a
# point's start (the settings start from it), and its trajectory once series.npz holds the
# observables (written after the call by accuracy.py --compact, where the analysis runs).
finished_run_leftovers() {
  for s in "$work"/*/*/summary.json; do
    [ -f "$s" ] && grep -qE '"status": *"completed"' "$s" || continue
    d=${s%/summary.json}
    echo "${d#runs/}/checkpoint.bin"
    [ "${d##*/}" = start ] || echo "${d#runs/}/final.conf"
    [ -f "$d/series.npz" ] && echo "${d#runs/}/trajectory.h5"
  done
  return 0
}
# The folders without those: what is committed, what a call carries and what comes back.
pack_state() {
  local list; list=$(mktemp)
  finished_run_leftovers > "$list"
  tar cJf "$1" --exclude-from="$list" --exclude='*.tmp' -C runs "$map"
  rm -f "$list"
}
if [ "${1:-}" = --pack ]; then pack_state "$saved"; ls -l "$saved"; exit 0; fi
out=${1:?out dir}; limit=${2:?seconds}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
mkdir -p runs && continue_or_unpack "$saved" runs "$map" >> "$out/map.log"
[ -f "$work/run_dirs_start.txt" ] || { echo "no $work/run_dirs_start.txt: accuracy.py --export first" >&2; exit 2; }
# A start runs once the configuration its scene names (a further replica's: the previous
# replica's start) is there; a point's first start names none.
start_ready() {
  local conf; conf=$(sed -n 's/^configuration = "\(.*\)"$/\1/p' "$1/scene.toml")
  [ -z "$conf" ] || [ -f "$1/$conf" ]
}
# ROUND_PACK_TO=DIR: after each round the state so far in DIR (where the call's files come back
# from), so that a call cut short by its time limit still brings back its last round: written
# beside, then put in place of the last round's (whole or in parts).
round_pack() {
  XZ_OPT=-T0 pack_state "$1/$map.tar.xz.tmp" || return 0
  rm -f "$1/$map.tar.xz" "$1/$map.tar.xz".part-*
  mv "$1/$map.tar.xz.tmp" "$1/$map.tar.xz"
  bash "$(dirname "$0")/split_for_return.sh" "$1/$map.tar.xz"
}
t0=$SECONDS
left() { echo $(( limit - (SECONDS - t0) )); }
# In rounds of at most CHUNK seconds, so that the settings of a point whose start has finished
# join the pool while a slower point's start still runs (a round's stop checkpoints its runs,
# the next resumes them): the unfinished starts and the ready settings, starts first.
# COST_RESERVE: seconds kept for the costs alone after the pool (default 60).
while [ -z "${COST_ONLY:-}" ] && [ "$(left)" -gt "${COST_RESERVE:-60}" ]; do
  mapfile -t todo < <([ -n "${POOL_WITH:-}" ] && while read -r d; do finished "$d" || echo "$d"; done < "$POOL_WITH"
    while read -r d; do finished "$d" || ! start_ready "$d" || echo "$d"; done < "$work/run_dirs_start.txt"
    while read -r d; do [ -f "$d/../start/final.conf" ] && ! finished "$d" && echo "$d"; done < "$work/run_dirs_settings.txt")
  [ ${#todo[@]} -gt 0 ] || break
  round=$(( $(left) - ${COST_RESERVE:-60} + 60 )); [ "$round" -gt "${CHUNK:-300}" ] && round=${CHUNK:-300}
  { echo "## ${#todo[@]} runs, at most $round s"; date -u; } >> "$out/map.log"
  timeout -s TERM -k 60 "$round" "$B/densus" sweep --run-dirs "${todo[@]}" --runs-per-gpu "${RUNS_PER_GPU:-16}" >> "$out/map.log" 2>&1
  echo "rc=$?" >> "$out/map.log"
  [ -z "${ROUND_PACK_TO:-}" ] || round_pack "$ROUND_PACK_TO"
done
# The cost of each finished setting on a card of its own (the runs above share it): ms per step
# of bench_throughput from the run's own scene and start, alone, into cost_gpu.txt; accuracy.py
# multiplies it by the run's steps per strain unit. A setting's cost is compared with its point's
# (baseline, other settings), so each point's costs are of one kind of card: the one its first
# cost names (a cost without a card name is of the map's first card, an H200), else this one; on
# another card its costs wait (the runs go on: their observables do not depend on the card).
# COST_CARD=NAME: measure only on a card whose name contains NAME. The card's name follows the
# figure on the line (accuracy.py reads the first word).
card=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
point_card() {  # the card of a point's costs so far, empty if none
  local f w
  for f in "$1"/*/cost_gpu.txt; do
    [ -f "$f" ] || continue
    w=$(cut -s -d' ' -f2- "$f"); echo "${w:-NVIDIA H200}"; return 0
  done
  return 0
}
cost_here=1
case "$card" in "") cost_here= ;; *"${COST_CARD:-}"*) ;; *) cost_here= ;; esac
[ -n "$cost_here" ] || echo "# costs alone not measured: card '$card', COST_CARD='${COST_CARD:-}'" >> "$out/map.log"
# the spheres' points first: their defaults are chosen first (bench/ACCURACY.md)
for s in "$work"/sphere*/*/summary.json "$work"/[!s]*/*/summary.json; do
  [ -n "$cost_here" ] || break
  d=${s%/summary.json}
  # a setting's cost is its first start's (accuracy.py's merge_replicas): none for replicas
  pt=${d%/*}; case "${pt##*/}" in *_r[0-9]*) continue ;; esac
  [ "${d##*/}" != start ] && finished "$d" && [ ! -f "$d/cost_gpu.txt" ] || continue
  pc=$(point_card "${d%/*}")
  [ -z "$pc" ] || [ "$pc" = "$card" ] || continue
  [ "$(left)" -gt 30 ] || break
  t_cost=$SECONDS
  ms=$(timeout 60 "$B/bench_throughput" "$d/scene.toml" --threads 1 --warmup 20 --steps 200 \
       --no-phase-timing 2>/dev/null | awk -F'|' '/^\| *[0-9]/ {gsub(/ /, "", $3); print $3; exit}')
  [ -n "$ms" ] && echo "$ms $card" > "$d/cost_gpu.txt"
  echo "# cost alone ${d#"$work"/}: ${ms:-none} ms per step, $((SECONDS - t_cost)) s to measure" >> "$out/map.log"
done
pack_state "$out/$map.tar.xz"
bash "$(dirname "$0")/split_for_return.sh" "$out/$map.tar.xz"
echo done > "$out/finished"
