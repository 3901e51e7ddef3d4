#!/usr/bin/env bash
# Time per step and per CG iteration against N on the GPU (1e3..1e6) and the CPU backend on 2 and
# 16 host cores (1e3..1e5), double against mixed precision, spring dimers GPU against CPU.
# Freshly relaxed random states, phi = 0.5, tau/sigma_r = 10 (scenes/default.toml).
# Usage on the GPU host: bash bench/device/scaling_with_n.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
tp() { local t=$1; shift; timeout "$t" "$B/bench_throughput" "$@"; }
S=scenes/default.toml
for n in 1000 10000 100000; do
  echo "## cuda N=$n" >> "$out/scaling.log"
  tp 120 $S --set backend.name=\"cuda\" --set particles.count=$n --threads 16 --warmup 10 --steps 60 --repeat 3 --phases >> "$out/scaling.log" 2>&1
done
echo "## cuda N=1000000" >> "$out/scaling.log"
tp 240 $S --set backend.name=\"cuda\" --set particles.count=1000000 --threads 16 --warmup 3 --steps 10 --repeat 1 --phases >> "$out/scaling.log" 2>&1
echo "## cuda N=1000000 mixed" >> "$out/precision.log"
tp 200 $S --set backend.name=\"cuda\" --set solver.precision=\"mixed\" --set particles.count=1000000 --threads 16 --warmup 3 --steps 10 --repeat 1 --phases >> "$out/precision.log" 2>&1
for n in 10000 100000; do
  echo "## cuda N=$n mixed" >> "$out/precision.log"
  tp 120 $S --set backend.name=\"cuda\" --set solver.precision=\"mixed\" --set particles.count=$n --threads 16 --warmup 10 --steps 60 --repeat 3 >> "$out/precision.log" 2>&1
done
for n in 1000 10000; do
  echo "## cpu N=$n" >> "$out/scaling.log"
  tp 120 $S --set particles.count=$n --threads 2,16 --warmup 5 --steps 30 --repeat 3 >> "$out/scaling.log" 2>&1
done
echo "## cpu N=100000" >> "$out/scaling.log"
tp 200 $S --set particles.count=100000 --threads 2,16 --warmup 2 --steps 5 --repeat 1 >> "$out/scaling.log" 2>&1
for be in cuda cpu; do
  echo "## dimers $be" >> "$out/dimers.log"
  tp 150 scenes/dimers_alpha15_phi050.toml --set control.value=100 --set backend.name=\"$be\" --threads 16 --warmup 20 --steps 200 --repeat 3 --phases >> "$out/dimers.log" 2>&1
done
echo done > "$out/finished"
