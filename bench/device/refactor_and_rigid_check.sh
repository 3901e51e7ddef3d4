#!/usr/bin/env bash
# A lean device call when device time is short, most needed first (a call cut short still brings
# back what it finished, packed in OUT/all.tgz): the CUDA tests (comparison oracle and the
# parameterised instances); densus run of the rigid scene on cuda and cpu to strain 0.5
# (trajectories back for a record-by-record comparison); rigid against spring dimers on the GPU at
# tau/sigma_r = 1 and 100 (1 and 16 runs) and rigid on 2 CPU threads; the GPU before/after
# throughput at N = 1000 (one run, 16 at once) and N = 1e5.
# Usage (device): bash bench/device/refactor_and_rigid_check.sh $OUT   (~7 minutes; LARGE=0: no N = 1e5;
#   RUNS=0: no densus run comparison; ROUNDS=k: the before/after k times)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
TEST_LIMIT=${TEST_LIMIT:-200} cuda_tests ${CUDA_FILTER:+"$CUDA_FILTER"}
pack
gpu=(--set backend.name=\"cuda\")
scene=scenes/dimers_alpha15_phi050.toml
for backend in $([ "${RUNS:-1}" = 1 ] && echo cuda cpu); do
  timeout 60 "$B/densus" run $scene --set 'dimer.bond="rigid"' --set integrator.end_strain=0.5 \
    --set output.interval=0.02 --set output.particles_interval=0 --backend $backend --threads 16 \
    --out "$out/run_$backend" > "$out/run_$backend.log" 2>&1
  echo "rc=$?" >> "$out/run_$backend.log"
done
pack
for tau in 1 100; do
  for bond in rigid spring; do
    echo "## $bond tau=$tau cuda 1 and 16 runs" >> "$out/dimers.log"
    TP_LIMIT=60 tp $scene "${gpu[@]}" --set control.value=$tau --set dimer.bond=\"$bond\" --threads 1 \
      --warmup 20 --steps 150 --no-phase-timing --concurrent 1,16 >> "$out/dimers.log" 2>&1
  done
  echo "## rigid tau=$tau cpu 2 threads" >> "$out/dimers.log"
  TP_LIMIT=40 tp $scene --set control.value=$tau --set dimer.bond=\"rigid\" --threads 2 --warmup 10 \
    --steps 40 --repeat 3 >> "$out/dimers.log" 2>&1
done
pack
source "$(dirname "$0")/throughput_before_after.sh" "$out"
echo done > "$out/finished"
pack
