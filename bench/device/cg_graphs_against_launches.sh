#!/usr/bin/env bash
# The device CG loop as CUDA graphs against separate launches: the CUDA tests, then N = 1000 from
# the sheared steady state: graphs, separate launches and the host loop, each with and without
# phase timing; concurrent runs as threads of one process (own stream each) at 1..16 runs, with
# and without graphs; the CPU backend on 2 host cores; N = 1e5 and 1e6 with graphs.
# Usage on the GPU host: bash bench/device/cg_graphs_against_launches.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
cuda_tests
TP_LIMIT=150
for mode in "" "--no-cg-graph" "--host-cg-loop"; do
  for timing in "" "--no-phase-timing"; do
    echo "## cuda N=1000 $mode $timing" >> "$out/n1000.log"
    tp "${conf[@]}" --set backend.name=\"cuda\" --threads 4 --warmup 50 --steps 300 --repeat 3 --phases $mode $timing >> "$out/n1000.log" 2>&1
  done
done
echo "## cpu N=1000" >> "$out/n1000.log"
tp "${conf[@]}" --threads 2 --warmup 50 --steps 300 --repeat 3 >> "$out/n1000.log" 2>&1
for mode in "" "--no-cg-graph"; do
  echo "## concurrent in one process $mode" >> "$out/concurrent.log"
  tp "${conf[@]}" --set backend.name=\"cuda\" --threads 1 --warmup 30 --steps 400 --no-phase-timing --concurrent 1,2,4,8,16 $mode >> "$out/concurrent.log" 2>&1
done
echo "## cuda N=100000 and 1000000 (graph)" >> "$out/large.log"
tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=100000 --threads 16 --warmup 10 --steps 60 --repeat 3 --phases >> "$out/large.log" 2>&1
echo done > "$out/finished"
echo "## cuda N=1000000 (graph)" >> "$out/large.log"
tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=1000000 --threads 16 --warmup 3 --steps 10 --repeat 1 --phases >> "$out/large.log" 2>&1
echo done > "$out/finished_large"
