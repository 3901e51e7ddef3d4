#!/usr/bin/env bash
# Accuracy of the GPU solver settings in one device call: at 1000 spheres, phi = 0.56,
# tau/sigma_r = 10, the baseline, solver.precision = "mixed", the recomputed operator and a 1e-10
# CG tolerance, all from the same sheared start (the commands are accuracy.py's own, from
#   accuracy.py --full --backend cuda --dry-run --points sphere_phi0.56_tau10 --strain 4 --preshear 1 --transient 1 --no-velocity --out runs/accuracy_gpu_precision).
# The run directories come back under OUT and are analysed here with accuracy.py --analyse-only.
# Usage on the GPU host: bash bench/device/gpu_solver_accuracy.sh OUT_DIR   (binaries in .device)
set -u
out=${1:?out dir}; mkdir -p "$out"
export LD_LIBRARY_PATH=$PWD/.device/lib
while read -r line; do
  echo "$line" >> "$out/commands.log"
  eval "timeout 200 $line" >> "$out/runs.log" 2>&1
done < bench/device/gpu_solver_accuracy.cmds
mkdir -p "$out/runs" && cp -r runs/accuracy_gpu_precision "$out/runs/"
find "$out/runs" -name final.conf -path '*start*' -prune -o -name final.conf -delete
