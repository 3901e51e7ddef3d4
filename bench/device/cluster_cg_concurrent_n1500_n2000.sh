#!/usr/bin/env bash
# Does the cluster CG pay for runs sharing the GPU past its single-run crossover?
# N = 1500 and 2000 (random relaxed start, tau/sigma_r = 10), 1, 8 and 16 runs in threads of one
# process, cluster CG (limit raised to N) against the kernel loop, one call.
# Usage on the GPU host: bash bench/device/cluster_cg_concurrent_n1500_n2000.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
gpu=(--set backend.name=\"cuda\")
for n in 1500 2000; do
  for limit in $n 0; do
    echo "## N=$n cluster limit $limit" >> "$out/concurrent.log"
    tp scenes/default.toml "${gpu[@]}" --set particles.count=$n --threads 1 --warmup 20 --steps 150 --no-phase-timing --cg-cluster-limit $limit --concurrent 1,8,16 >> "$out/concurrent.log" 2>&1
    pack
  done
done
