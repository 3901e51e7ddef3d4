#!/usr/bin/env bash
# The rigid step with the projected operator in one launch (rigid_body_kernels.cu,
# projectedRowsKernel: the right-hand side's Pi^T (B + R e), Pi^T R Pi x on the host-driven and
# kernel-loop paths, and the bodies' preconditioner in one kernel: 6 launches a step fewer)
# against the base build in .device/base (expand, apply, reduce). First this build's CUDA tests
# (cuda_tests.log); then ROUNDS rounds (default 3) alternating the builds, 500 dimers
# alpha = 1.5, phi = 0.5 from the steady starts of rigid_against_spring_steady.sh: rigid with 1 and
# 16 runs at once at tau/sigma_r = 1 and 100, and spring (this build; its path is unchanged) in
# the same round, for the ratio of one call; then this build's rigid kernels per step under
# Nsight Compute (ncu_rigid_{2,4}.csv, bench/kernels_per_step.py); and, with 16 runs, cluster CG
# blocks of 256 and 128 threads for both models.
# Usage (device): bash bench/device/rigid_projected_rows_before_after.sh $OUT   (~5 minutes)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
TEST_LIMIT=150 cuda_tests
pack
scene=scenes/dimers_alpha15_phi050.toml
start() { echo "bench/data/dimers_N500_alpha15_phi050_tau${1}_${2}_strain10.conf"; }
for round in $(seq 1 "${ROUNDS:-3}"); do
  for tau in 1 100; do
    for run in rigid:new rigid:base spring:new; do
      bond=${run%%:*} build=${run##*:}
      from=spring; [ "$tau" = 100 ] && from=$bond
      dir=$PWD/.device; [ "$build" = base ] && dir=$PWD/.device/base
      echo "## round $round $bond tau=$tau $build build" >> "$out/before_after.log"
      timeout 90 "$dir/bin/bench_throughput" $scene --set backend.name=\"cuda\" \
        --set control.value=$tau --set dimer.bond=\"$bond\" --configuration "$(start $tau $from)" \
        --threads 1 --warmup 30 --steps 300 --repeat 1 --no-phase-timing --concurrent 1,16 \
        >> "$out/before_after.log" 2>&1
    done
    pack
  done
done
# Smaller cluster blocks with 16 runs (this build): 512 threads of 128 registers fill an SM's
# register file, so a cluster's 8 blocks take 8 SMs whole; 256 or 128 threads leave room beside
# them for the other runs' short kernels.
for shape in 256,8,128 128,8,128; do
  for bond in rigid spring; do
    echo "## $bond tau=1 new build, 16 runs, --cg-cluster-shape $shape" >> "$out/before_after.log"
    timeout 60 "$B/bench_throughput" $scene --set backend.name=\"cuda\" --set control.value=1 \
      --set dimer.bond=\"$bond\" --configuration "$(start 1 spring)" --threads 1 --warmup 30 \
      --steps 300 --repeat 1 --no-phase-timing --concurrent 16 --cg-cluster-shape $shape \
      >> "$out/before_after.log" 2>&1
  done
done
pack
if command -v ncu > /dev/null; then
  for steps in 2 4; do
    timeout 90 ncu --clock-control none --csv --metrics gpu__time_duration.sum "$B/bench_throughput" \
      $scene --set backend.name=\"cuda\" --set control.value=1 --set dimer.bond=\"rigid\" \
      --configuration "$(start 1 spring)" --threads 1 --warmup 0 --steps $steps --repeat 1 \
      --no-phase-timing > "$out/ncu_rigid_${steps}.csv" 2> "$out/ncu_rigid_${steps}.err"
  done
fi
echo done > "$out/finished"
pack
