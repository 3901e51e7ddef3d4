#!/usr/bin/env bash
# Rigid dimers on the GPU against spring dimers on the GPU and rigid dimers on the CPU backend:
# 500 dimers, alpha = 1.5, phi = 0.5 (scenes/dimers_alpha15_phi050.toml), at tau/sigma_r = 1 and
# 100, strain units per hour for 1 and 16 runs at once (threads of one process), rigid on 2 CPU
# cores; then `densus run` of the rigid scene on cuda and on cpu to strain 1 from the same seed
# (the trajectories come back for a record-by-record comparison).
# Usage (device): bash bench/device/rigid_dimers_gpu.sh $OUT   (binaries in .device; ~7 minutes)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
scene=scenes/dimers_alpha15_phi050.toml
gpu=(--set backend.name=\"cuda\")
for tau in 1 100; do
  for bond in rigid spring; do
    log="$out/dimers_tau${tau}.log"
    echo "## $bond tau=$tau cuda 1 and 16 runs" >> "$log"
    tp $scene "${gpu[@]}" --set control.value=$tau --set dimer.bond=\"$bond\" --threads 1 --warmup 30 \
      --steps 200 --no-phase-timing --concurrent 1,16 >> "$log" 2>&1
  done
  echo "## rigid tau=$tau cpu 2 threads" >> "$log"
  tp $scene --set control.value=$tau --set dimer.bond=\"rigid\" --threads 2 --warmup 10 --steps 60 \
    --repeat 3 >> "$log" 2>&1
  pack
done
for backend in cuda cpu; do
  start=$SECONDS
  timeout 200 "$B/densus" run $scene --set 'dimer.bond="rigid"' --set integrator.end_strain=1.0 \
    --set output.interval=0.02 --backend $backend --threads 16 --out "$out/run_$backend" \
    > "$out/run_$backend.log" 2>&1
  echo "rc=$? wall seconds $((SECONDS - start))" >> "$out/run_$backend.log"
done
echo done > "$out/finished"
pack
