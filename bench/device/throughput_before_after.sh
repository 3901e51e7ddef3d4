#!/usr/bin/env bash
# bench_throughput of the base build (.device/base) against this build (.device), alternated
# ROUNDS times in one call so that each figure is a median over rounds on the same card: N = 1000
# (one run, 16 at once) and, unless LARGE=0, N = 1e5 (first round only). Logs:
# OUT/throughput_{base,new}.log.
# Usage (device): bash bench/device/throughput_before_after.sh $OUT   (ROUNDS=1 by default)
# Sourced by refactor_and_rigid_check.sh after common.sh.
set -u
out=${1:?out dir}; mkdir -p "$out"
[ -n "${B:-}" ] || source "$(dirname "$0")/common.sh"
gpu=(--set backend.name=\"cuda\")
for round in $(seq 1 "${ROUNDS:-1}"); do
  for build in base new; do
    dir=$PWD/.device; [ "$build" = base ] && dir=$PWD/.device/base
    bt() { LD_LIBRARY_PATH=$PWD/.device/lib timeout "${BT_LIMIT:-60}" "$dir/bin/bench_throughput" "$@"; }
    log="$out/throughput_$build.log"
    echo "## round $round cuda N=1000 one run" >> "$log"
    bt "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 300 --repeat 3 --no-phase-timing >> "$log" 2>&1
    echo "## round $round cuda N=1000 16 concurrent" >> "$log"
    bt "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 200 --no-phase-timing --concurrent 16 >> "$log" 2>&1
    if [ "${LARGE:-1}" = 1 ] && [ "$round" = 1 ]; then
      echo "## round $round cuda N=100000" >> "$log"
      bt scenes/default.toml "${gpu[@]}" --set particles.count=100000 --threads 16 --warmup 5 --steps 20 --repeat 3 --no-phase-timing >> "$log" 2>&1
    fi
    pack
  done
done
