#!/usr/bin/env bash
# The short GPU benchmark set, default backend settings only: the CUDA tests, N = 1000 from the
# steady state with phase times, 1, 8 and 16 runs in threads of one process, N = 1e5 and 1e6 with
# phase times (part.tgz holds everything before the 1e6 run).
# Usage on the GPU host: bash bench/device/gpu_benchmarks_short.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
TEST_LIMIT=100 cuda_tests
TP_LIMIT=100
for mode in ""; do
  echo "## cuda N=1000 $mode" >> "$out/n1000.log"
  tp "${conf[@]}" --set backend.name=\"cuda\" --threads 4 --warmup 30 --steps 200 --repeat 2 --phases $mode >> "$out/n1000.log" 2>&1
done
echo "## concurrent in one process" >> "$out/concurrent.log"
tp "${conf[@]}" --set backend.name=\"cuda\" --threads 1 --warmup 30 --steps 400 --no-phase-timing --concurrent 1,8,16 >> "$out/concurrent.log" 2>&1
echo "## cuda N=100000" >> "$out/large.log"
tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=100000 --threads 16 --warmup 10 --steps 30 --repeat 1 --phases >> "$out/large.log" 2>&1
tar czf "$out/part.tgz" -C "$out" --exclude part.tgz . 2>/dev/null
echo "## cuda N=1000000" >> "$out/large.log"
tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=1000000 --threads 16 --warmup 2 --steps 6 --repeat 1 --phases >> "$out/large.log" 2>&1
echo done > "$out/finished"
