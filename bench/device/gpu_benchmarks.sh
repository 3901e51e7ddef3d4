#!/usr/bin/env bash
# The GPU benchmark set (about 3 minutes): CUDA tests; N = 1000 from the steady state: CPU
# backend on 2 of the host's cores, one GPU run (cluster CG, kernel loop), runs in threads of one
# process (32 work queues, the backend's setting; 8, the driver's default, for comparison);
# N = 1e5 and 1e6 with phases; a 16-point densus sweep of 1000 spheres on the GPU.
# Usage on the GPU host: bash bench/device/gpu_benchmarks.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
cuda_tests
pack
echo "## cpu 2 threads N=1000" >> "$out/cpu.log"
tp "${conf[@]}" --threads 2 --warmup 20 --steps 200 --repeat 3 >> "$out/cpu.log" 2>&1
gpu=(--set backend.name=\"cuda\")
for mode in "" "--cg-cluster-limit 0"; do
  echo "## cuda N=1000 $mode" >> "$out/n1000.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 300 --repeat 3 --no-phase-timing $mode >> "$out/n1000.log" 2>&1
  tp "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 200 --repeat 1 --phases $mode >> "$out/n1000.log" 2>&1
done
pack
for mode in "" "--cg-cluster-limit 0"; do
  echo "## concurrent $mode" >> "$out/concurrent.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing $mode --concurrent 1,4,8,16,24 >> "$out/concurrent.log" 2>&1
  pack
done
echo "## concurrent, CUDA_DEVICE_MAX_CONNECTIONS=8" >> "$out/concurrent.log"
CUDA_DEVICE_MAX_CONNECTIONS=8 tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing --concurrent 8,16 >> "$out/concurrent.log" 2>&1
pack
echo "## cuda N=100000" >> "$out/large.log"
tp scenes/default.toml "${gpu[@]}" --set particles.count=100000 --threads 16 --warmup 10 --steps 30 --repeat 1 --phases >> "$out/large.log" 2>&1
echo "## cuda N=1000000" >> "$out/large.log"
tp scenes/default.toml "${gpu[@]}" --set particles.count=1000000 --threads 16 --warmup 2 --steps 6 --repeat 1 --phases >> "$out/large.log" 2>&1
pack
start=$SECONDS
timeout 200 "$B/densus" sweep examples/sweep_gpu_n1000.toml --jobs 16 --out "$out/sweep" > "$out/sweep.log" 2>&1; echo "rc=$?" >> "$out/sweep.log"
echo "wall seconds $((SECONDS - start))" >> "$out/sweep.log"
find "$out/sweep" -name "*.h5" -delete
echo done > "$out/finished"
pack
