#!/usr/bin/env bash
# The GPU's work queues: 8 and 16 runs in threads of one process at N = 1000 (steady start,
# cluster CG) with CUDA_DEVICE_MAX_CONNECTIONS unset (the backend then sets 32 at load), 8 and 32,
# two rounds, in one call.
# Usage on the GPU host: bash bench/device/concurrent_runs_work_queues.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
gpu=(--set backend.name=\"cuda\")
for round in 1 2; do
  for q in unset 8 32; do
    echo "## round $round, CUDA_DEVICE_MAX_CONNECTIONS $q" >> "$out/concurrent.log"
    if [ "$q" = unset ]; then unset CUDA_DEVICE_MAX_CONNECTIONS; else export CUDA_DEVICE_MAX_CONNECTIONS=$q; fi
    tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing --concurrent 8,16 >> "$out/concurrent.log" 2>&1
  done
done
pack
