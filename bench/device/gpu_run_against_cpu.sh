#!/usr/bin/env bash
# densus run of the default scene (1000 spheres, phi = 0.5, tau/sigma_r = 10) on the GPU
# (cluster CG) and on 16 CPU threads of the host, same seed, to strain 1; the trajectories come
# back for a record-by-record comparison.
# Usage on the GPU host: bash bench/device/gpu_run_against_cpu.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
for backend in cuda cpu; do
  start=$SECONDS
  timeout 200 "$B/densus" run scenes/default.toml --backend $backend --threads 16 --set integrator.end_strain=1.0 --out "$out/$backend" > "$out/$backend.log" 2>&1
  echo "rc=$? wall $((SECONDS - start)) s" >> "$out/$backend.log"
  pack
done
