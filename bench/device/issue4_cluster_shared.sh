#!/usr/bin/env bash
# Issue 4: the cluster CG with block-private vectors in shared memory and read-only loads. The
# CUDA tests; N = 1000 from the steady state: CPU backend on 2 of the host's cores, GPU runs in
# threads of one process (cluster CG and kernel loop); the single-run crossover in N.
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
timeout 200 "$B/densus_tests" --gtest_filter='Cuda*' > "$out/cuda_tests.log" 2>&1; echo "rc=$?" >> "$out/cuda_tests.log"
pack
gpu=(--set backend.name=\"cuda\")
for mode in "" "--cg-cluster-limit 0"; do
  echo "## concurrent $mode" >> "$out/concurrent.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing $mode --concurrent 1,4,8,16 >> "$out/concurrent.log" 2>&1
  pack
done
echo "## phases N=1000" >> "$out/n1000.log"
tp "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 200 --repeat 1 --phases >> "$out/n1000.log" 2>&1
echo "## cpu 2 threads N=1000" >> "$out/cpu.log"
tp "${conf[@]}" --threads 2 --warmup 20 --steps 200 --repeat 3 >> "$out/cpu.log" 2>&1
pack
for n in 1000 2000 4000; do
  for limit in $((n + 1)) 0; do
    echo "## cuda N=$n cluster limit $limit" >> "$out/crossover.log"
    tp scenes/default.toml "${gpu[@]}" --set particles.count=$n --threads 4 --warmup 10 --steps 60 --repeat 3 --no-phase-timing --cg-cluster-limit $limit >> "$out/crossover.log" 2>&1
  done
done
echo done > "$out/finished"
pack
