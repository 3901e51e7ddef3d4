#!/usr/bin/env bash
# Issue 4: quick check of one cluster-CG variant: its CUDA tests and N = 1000 runs, cluster and kernel loop.
set -u
out=${1:?}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
timeout 200 "$B/densus_tests" --gtest_filter='Cuda*Cluster*:Cuda*Trajectory*' > "$out/cuda_tests.log" 2>&1; echo "rc=$?" >> "$out/cuda_tests.log"
gpu=(--set backend.name=\"cuda\")
for shape in 512,8,128 256,8,128; do
  echo "## cluster $shape" >> "$out/concurrent.log"
  tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing --cg-cluster-shape $shape --concurrent 1,8,16 >> "$out/concurrent.log" 2>&1
done
echo "## kernel loop" >> "$out/concurrent.log"
tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing --cg-cluster-limit 0 --concurrent 1,8,16 >> "$out/concurrent.log" 2>&1
pack
