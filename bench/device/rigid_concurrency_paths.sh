#!/usr/bin/env bash
# Why a rigid dimer step loses its lead when 16 runs share the card: alone a rigid step costs
# 0.78x a spring step (2.01 against 2.57 ms; 26 against 42 CG iterations per solve), with 16
# runs at once 1.16x (4.71 against 4.06 ms per run), bench/RESULTS.md "Where a rigid step's
# time goes". 500 dimers alpha = 1.5, phi = 0.5, tau/sigma_r = 1, both models from the steady
# spring configuration at strain 10: (1) ms per step per run against the number of runs at once
# (1, 2, 4, 8, 12, 16) for both models; (2) with 16 runs, the CG on other paths: the kernel loop
# instead of the cluster CG (--cg-cluster-limit 0), and clusters of 4 blocks instead of 8 (twice
# as many clusters fit the card at once). A cost that grows with the runs faster for rigid than
# for spring on the cluster CG alone points at the cluster's residency; on every path, at the
# rigid step's kernels outside the CG. (3) The kernels of a step, one run, under Nsight Compute
# (duration only, clocks left alone): 2 and 4 timed steps from the same start, so that the
# difference is two steps' launches, each with its GPU time (ncu_BOND_STEPS.csv; summarised
# where the analysis runs).
# Usage (device): bash bench/device/rigid_concurrency_paths.sh $OUT   (binaries in .device; ~5 minutes)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
scene=scenes/dimers_alpha15_phi050.toml
start=bench/data/dimers_N500_alpha15_phi050_tau1_spring_strain10.conf
for bond in rigid spring; do
  args=($scene --set backend.name=\"cuda\" --set control.value=1 --set dimer.bond=\"$bond\"
    --configuration $start --threads 1 --warmup 30 --steps 300 --no-phase-timing)
  echo "## $bond: runs at once 1-16, default CG path" >> "$out/paths.log"
  TP_LIMIT=150 tp "${args[@]}" --concurrent 1,2,4,8,12,16 >> "$out/paths.log" 2>&1
  echo "## $bond: 16 runs, kernel loop (--cg-cluster-limit 0)" >> "$out/paths.log"
  TP_LIMIT=60 tp "${args[@]}" --concurrent 16 --cg-cluster-limit 0 >> "$out/paths.log" 2>&1
  echo "## $bond: 16 runs, clusters of 4 blocks (--cg-cluster-shape 512,4,128)" >> "$out/paths.log"
  TP_LIMIT=60 tp "${args[@]}" --concurrent 16 --cg-cluster-shape 512,4,128 >> "$out/paths.log" 2>&1
  pack
done
if command -v ncu > /dev/null; then
  for bond in rigid spring; do
    for steps in 2 4; do
      timeout 120 ncu --clock-control none --csv --metrics gpu__time_duration.sum "$B/bench_throughput" \
        $scene --set backend.name=\"cuda\" --set control.value=1 --set dimer.bond=\"$bond\" \
        --configuration $start --threads 1 --warmup 0 --steps $steps --repeat 1 --no-phase-timing \
        > "$out/ncu_${bond}_${steps}.csv" 2> "$out/ncu_${bond}_${steps}.err"
    done
  done
fi
echo done > "$out/finished"
pack
