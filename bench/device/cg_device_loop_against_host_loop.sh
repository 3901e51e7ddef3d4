#!/usr/bin/env bash
# The device CG loop against the host-driven loop: the CUDA tests, then N = 1000 (the paper's
# size, launch-latency bound) from a sheared steady state: device CG loop against the host-driven
# loop, with and without phase timing; 1/4/8 concurrent runs as separate processes on the one GPU;
# the CPU backend on 2 and 16 host cores with the same configuration (so steps per strain are the
# same work); the per-step velocity error of double and mixed precision.
# Usage on the GPU host: bash bench/device/cg_device_loop_against_host_loop.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
cuda_tests
TP_LIMIT=120
for mode in "" "--host-cg-loop" "--no-phase-timing" "--host-cg-loop --no-phase-timing"; do
  echo "## cuda N=1000 $mode" >> "$out/n1000.log"
  tp "${conf[@]}" --set backend.name=\"cuda\" --threads 4 --warmup 50 --steps 300 --repeat 3 --phases $mode >> "$out/n1000.log" 2>&1
done
echo "## cpu N=1000" >> "$out/n1000.log"
tp "${conf[@]}" --threads 2,16 --warmup 50 --steps 300 --repeat 3 >> "$out/n1000.log" 2>&1
# Concurrent runs without MPS, device loop, no phase timing (a production run times no phases).
for k in 1 4 8; do
  for r in $(seq 1 $k); do
    tp "${conf[@]}" --set backend.name=\"cuda\" --threads 2 --warmup 50 --steps 600 --repeat 1 --no-phase-timing > "$out/concurrent_${k}_$r.log" 2>&1 &
  done
  wait
done
# Per-step velocity error of double and mixed precision against a cold double solve at
# 1e-12 (bench_velocity_error), N = 1000 at phi = 0.56, tau/sigma_r = 10.
for prec in double mixed; do
  echo "## velocity error, precision=$prec" >> "$out/velocity_error.log"
  timeout 100 "$B/bench_velocity_error" scenes/default.toml --set backend.name=\"cuda\" --set particles.phi=0.56 \
    --set solver.precision=\"$prec\" --reference-set solver.precision=\"double\" --tolerances 1e-4,1e-6,1e-7,1e-8,1e-10 \
    --threads 4 --warmup 50 --samples 5 --every 20 >> "$out/velocity_error.log" 2>&1
done
echo done > "$out/finished"
