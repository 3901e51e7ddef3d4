#!/usr/bin/env bash
# Issue 4: the CUDA tests, then N = 1000 from the steady state with pinned read-backs: one run
# and runs in threads of one process, cluster CG (512, 8, 128) and kernel loop, in one call.
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
timeout 200 "$B/densus_tests" --gtest_filter='Cuda*' > "$out/cuda_tests.log" 2>&1; echo "rc=$?" >> "$out/cuda_tests.log"
pack
gpu=(--set backend.name=\"cuda\")
for mode in "--cg-cluster-shape 512,8,128" "--cg-cluster-limit 0" "--cg-cluster-shape 256,8,128"; do
  echo "## concurrent $mode" >> "$out/concurrent.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 200 --no-phase-timing $mode --concurrent 1,8,16,32 >> "$out/concurrent.log" 2>&1
  pack
done
echo done > "$out/finished"
pack
