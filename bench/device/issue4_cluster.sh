#!/usr/bin/env bash
# Issue 4, the one-launch cluster CG: the CUDA tests, N = 1000 from the steady state with and
# without it (one run, then runs in threads of one process), the crossover in N, and the CPU
# backend on 2 of the host's cores for the ratio, all in one call.
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
timeout 200 "$B/densus_tests" --gtest_filter='Cuda*' > "$out/cuda_tests.log" 2>&1; echo "rc=$?" >> "$out/cuda_tests.log"
pack
gpu=(--set backend.name=\"cuda\")
for mode in "" "--cg-cluster-limit 0"; do
  echo "## cuda N=1000 $mode" >> "$out/n1000.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 300 --repeat 3 --no-phase-timing $mode >> "$out/n1000.log" 2>&1
  tp "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 200 --repeat 1 --phases $mode >> "$out/n1000.log" 2>&1
done
pack
echo "## concurrent, cluster CG" >> "$out/concurrent.log"
tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 400 --no-phase-timing --concurrent 1,4,8,16,32 >> "$out/concurrent.log" 2>&1
echo "## concurrent, kernel loop" >> "$out/concurrent.log"
tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 400 --no-phase-timing --cg-cluster-limit 0 --concurrent 8,16 >> "$out/concurrent.log" 2>&1
pack
echo "## cpu 2 threads N=1000" >> "$out/cpu.log"
tp "${conf[@]}" --threads 2 --warmup 20 --steps 200 --repeat 3 >> "$out/cpu.log" 2>&1
pack
for n in 3000 10000 30000; do
  for limit in $((n + 1)) 0; do
    echo "## cuda N=$n cluster limit $limit" >> "$out/crossover.log"
    tp scenes/default.toml "${gpu[@]}" --set particles.count=$n --threads 4 --warmup 10 --steps 60 --repeat 3 --no-phase-timing --cg-cluster-limit $limit >> "$out/crossover.log" 2>&1
  done
done
echo done > "$out/finished"
pack
