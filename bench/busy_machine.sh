#!/usr/bin/env bash
# The CPU backend beside other busy processes: ms per step of bench_throughput on 1 and 2 threads,
# alone and beside one and two CPU-bound processes (`yes > /dev/null`), N = 1000 and N = 10^4,
# for one or more builds, in one call. Rounds alternate the builds and thread counts, and the
# table gives the median of ROUNDS (default 3) with the range.
# Usage: bench/busy_machine.sh LABEL=BENCH_THROUGHPUT [LABEL=BENCH_THROUGHPUT ...]
#        (ROUNDS=5 LOADS="0 1 2" SIZES="1000 10000" THREADS="1 2" to change the grid)
set -u
cd "$(dirname "$0")/.."
rounds=${ROUNDS:-3}
conf1000="scenes/default.toml --set control.value=1.0 --configuration bench/data/spheres_N1000_phi050_tau1_strain10.conf --warmup 5 --steps 40"
conf10000="scenes/default.toml --set control.value=1.0 --set particles.count=10000 --warmup 3 --steps 8"
nproc_note="$(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo "# $nproc_note; median of $rounds rounds (range), ms per step"
echo
echo "| N | competing processes | build | threads | ms per step |"
echo "|---|---|---|---|---|"
for size in ${SIZES:-1000 10000}; do
  conf=conf$size
  for load in ${LOADS:-0 1 2}; do
    pids=()
    for _ in $(seq 1 "$load"); do yes > /dev/null & pids+=($!); done
    declare -A times=()
    for _ in $(seq 1 "$rounds"); do
      for spec in "$@"; do
        label=${spec%%=*}; binary=${spec#*=}
        for t in ${THREADS:-1 2}; do
          ms=$(OMP_NUM_THREADS=$t "$binary" ${!conf} --threads "$t" --repeat 1 --no-phase-timing 2>&1 |
               awk -F'|' '/^\| [0-9]+ \|/ {v=$3} END {gsub(/ /, "", v); print v}')
          times[$label,$t]="${times[$label,$t]:-} $ms"
        done
      done
    done
    [ ${#pids[@]} -gt 0 ] && kill "${pids[@]}"
    for spec in "$@"; do
      label=${spec%%=*}
      for t in ${THREADS:-1 2}; do
        summary=$(echo ${times[$label,$t]} | tr ' ' '\n' | sort -g |
                  awk '{a[NR]=$1} END {printf "%s (%s–%s)", a[int((NR+1)/2)], a[1], a[NR]}')
        echo "| $size | $load | $label | $t | $summary |"
      done
    done
    unset times
  done
done
