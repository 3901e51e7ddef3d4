#!/usr/bin/env bash
# Rigid against spring dimers on the GPU in the sheared steady state (500 dimers, alpha = 1.5,
# phi = 0.5): each model started from a configuration at strain 10 of a paper-size run
# (bench/data/dimers_N500_alpha15_phi050_*_strain10.conf; at tau/sigma_r = 1 both from the spring
# run, where the two models give the same rheology, at 100 each from its own), strain units per
# hour for 1 and 16 runs at once, and rigid dimers on 2 CPU threads from the same start. From the
# scene's start (refactor_and_rigid_check.sh) the steps per strain are not the steady ones: at
# tau/sigma_r = 100 a spring run needs 2.4x the rigid steps per strain at the start and 3.4x in
# the steady state, at 1 about 2x at the start and 1.4x in the steady state (bench/RESULTS.md,
# "Rigid dimers on the GPU with their CG on the device").
# Where .device/base holds another build's bench_throughput, its rigid runs are measured too,
# right after this build's (a before/after of a change to the rigid CG).
# Usage (device): bash bench/device/rigid_against_spring_steady.sh $OUT   (binaries in .device; ~3-5 minutes,
#   LONG=1 ~3 more; LONG=only: the 3000-step window alone)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
scene=scenes/dimers_alpha15_phi050.toml
gpu=(--set backend.name=\"cuda\")
start() { echo "bench/data/dimers_N500_alpha15_phi050_tau${1}_${2}_strain10.conf"; }
taus="1 100"; [ "${LONG:-0}" = only ] && taus=""
for tau in $taus; do
  for bond in rigid spring; do
    from=spring; [ "$tau" = 100 ] && from=$bond
    echo "## $bond tau=$tau from $(start $tau $from), cuda 1 and 16 runs" >> "$out/steady.log"
    args=($scene "${gpu[@]}" --set control.value=$tau --set dimer.bond=\"$bond\"
      --configuration "$(start $tau $from)" --threads 1 --warmup 30 --steps 300 --no-phase-timing
      --concurrent 1,16)
    TP_LIMIT=90 tp "${args[@]}" >> "$out/steady.log" 2>&1
    if [ "$bond" = rigid ] && [ -x .device/base/bin/bench_throughput ]; then
      echo "## rigid tau=$tau, the base build (.device/base)" >> "$out/steady.log"
      timeout 90 .device/base/bin/bench_throughput "${args[@]}" >> "$out/steady.log" 2>&1
    fi
  done
  from=spring; [ "$tau" = 100 ] && from=rigid
  echo "## rigid tau=$tau from $(start $tau $from), cpu 2 threads" >> "$out/steady.log"
  TP_LIMIT=60 tp $scene --set control.value=$tau --set dimer.bond=\"rigid\" \
    --configuration "$(start $tau $from)" --threads 2 --warmup 10 --steps 60 --repeat 3 >> "$out/steady.log" 2>&1
  pack
done
# LONG=1: the same configuration at tau/sigma_r = 1 over 3000 timed steps with 16 runs, both
# models (and the base build's rigid): the longer window has list rebuilds, which once cost a
# device allocation each (1.96x over 300 steps and 1.65x over 3000 before that was removed,
# 2.20x and 2.24x after, bench/RESULTS.md "No device allocation in a steady step").
if [ "${LONG:-0}" = 1 ] || [ "${LONG:-0}" = only ]; then
  for run in rigid:new spring:new rigid:base; do
    bond=${run%%:*} build=${run##*:}
    dir=$PWD/.device; [ "$build" = base ] && dir=$PWD/.device/base
    [ -x "$dir/bin/bench_throughput" ] || continue
    echo "## $bond tau=1 from $(start 1 spring), 3000 steps, 16 runs, $build build" >> "$out/steady.log"
    timeout 240 "$dir/bin/bench_throughput" $scene "${gpu[@]}" --set control.value=1 \
      --set dimer.bond=\"$bond\" --configuration "$(start 1 spring)" --threads 1 --warmup 30 \
      --steps 3000 --no-phase-timing --concurrent 16 >> "$out/steady.log" 2>&1
    pack
  done
fi
echo done > "$out/finished"
pack
