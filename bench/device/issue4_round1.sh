#!/usr/bin/env bash
# One device call (issue 4): the CUDA tests, throughput with the device CG loop against the
# host-driven loop (same binary, same call), double against mixed precision, four concurrent runs, spring dimers CPU vs GPU.
# Usage on the GPU host: bash bench/device/issue4_round1.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
export LD_LIBRARY_PATH=$PWD/.device/lib
export DENSUS_CUDA_UNVALIDATED=1   # device CG loop and spring dimers (src/backends/cuda/cuda_backend.cu)
B=$PWD/.device/bin
nvidia-smi -L > "$out/gpu.txt" 2>&1; nproc >> "$out/gpu.txt"
timeout 200 "$B/densus_tests" --gtest_filter='Cuda*' > "$out/cuda_tests.log" 2>&1; echo "rc=$?" >> "$out/cuda_tests.log"
tp() { timeout 90 "$B/bench_throughput" "$@"; }
for n in 1000 10000; do
  for mode in "" "--host-cg-loop" "--no-phase-timing"; do
    echo "## N=$n $mode" >> "$out/throughput.log"
    tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=$n --threads 16 --warmup 10 --steps 100 --repeat 3 $mode >> "$out/throughput.log" 2>&1
  done
done
for n in 1000 10000 100000; do
  for prec in double mixed; do
    echo "## N=$n precision=$prec" >> "$out/precision.log"
    tp scenes/default.toml --set backend.name=\"cuda\" --set solver.precision=\"$prec\" --set particles.count=$n --threads 16 --warmup 5 --steps 40 --repeat 3 >> "$out/precision.log" 2>&1
  done
done
# Four concurrent N = 1000 runs (no MPS) against one alone, device loop.
for mode in "" "--no-phase-timing"; do
  for k in 1 2 3 4; do
    tp scenes/default.toml --set backend.name=\"cuda\" --set particles.count=1000 --threads 4 --warmup 10 --steps 100 --repeat 1 $mode > "$out/concurrent${mode}_$k.log" 2>&1 &
  done
  wait
done
# Spring dimers, alpha = 1.5, phi = 0.5, tau/sigma_r = 100: GPU against 16 CPU threads and 1.
for be in cuda cpu; do
  echo "## dimers $be" >> "$out/dimers.log"
  tp scenes/dimers_alpha15_phi050.toml --set control.value=100 --set backend.name=\"$be\" --threads 16 --warmup 20 --steps 300 --repeat 3 >> "$out/dimers.log" 2>&1
done
echo done > "$out/finished"
