#!/usr/bin/env bash
# Issue 4: runs in threads of one process at N = 1000 (steady start) with the default number of
# hardware work queues (CUDA_DEVICE_MAX_CONNECTIONS unset: 8) and with 32, cluster CG and kernel loop.
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
gpu=(--set backend.name=\"cuda\")
for connections in default 32; do
  for mode in "" "--cg-cluster-limit 0"; do
    echo "## connections $connections $mode" >> "$out/concurrent.log"
    if [ "$connections" = default ]; then unset CUDA_DEVICE_MAX_CONNECTIONS; else export CUDA_DEVICE_MAX_CONNECTIONS=$connections; fi
    tp "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing $mode --concurrent 1,8,16,32 >> "$out/concurrent.log" 2>&1
    pack
  done
done
unset CUDA_DEVICE_MAX_CONNECTIONS
echo done > "$out/finished"
pack
