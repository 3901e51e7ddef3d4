#!/usr/bin/env bash
# Where a rigid dimer step spends its time on the GPU, against a spring step: 500 dimers, alpha =
# 1.5, phi = 0.5, tau/sigma_r = 1, both from the steady spring configuration at strain 10, one run
# with phase timing (a stream synchronisation per phase: `--phases`, calls and ms per step of
# each phase) and the CG iterations per solve. With 16 runs at once a rigid step costs 0.98-1.16x
# a spring step although it has half the unknowns and about 0.6x the CG iterations (bench/RESULTS.md,
# "Rigid against spring dimers from the steady state"): this says which phases hold the rest.
# Usage (device): bash bench/device/rigid_step_phases.sh $OUT   (binaries in .device; ~1 minute)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
for bond in rigid spring; do
  echo "## $bond tau=1 from the steady spring configuration, one run, phases" >> "$out/phases.log"
  TP_LIMIT=90 tp scenes/dimers_alpha15_phi050.toml --set backend.name=\"cuda\" --set control.value=1 \
    --set dimer.bond=\"$bond\" --configuration bench/data/dimers_N500_alpha15_phi050_tau1_spring_strain10.conf \
    --threads 1 --warmup 30 --steps 500 --phases >> "$out/phases.log" 2>&1
done
echo done > "$out/finished"
pack
