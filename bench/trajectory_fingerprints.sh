#!/usr/bin/env bash
# Usage: bench/trajectory_fingerprints.sh BINARY OUTDIR: the trajectories that a change of the code
# must leave bitwise unchanged (compare two builds' OUTDIRs with cmp), on the CPU backend.
# FP_THREADS (default 2): the OpenMP threads of each run.
set -e
B=$1; O=$2; mkdir -p $O
S=$(cd "$(dirname "$0")/.." && pwd)/scenes
run() { name=$1; shift; sc=$1; st=$2; shift 2; OMP_NUM_THREADS=${FP_THREADS:-2} $B $sc $st $O/$name.bin "$@" | sed "s/^/$name: /"; }
run default        $S/default.toml 300
run spring         $S/dimers_alpha15_phi050.toml 300
run spring_dash    $S/dimers_alpha15_phi050.toml 200 --set dimer.relaxation_time=0.001
run rigid          $S/dimers_alpha15_phi050.toml 200 --set 'dimer.bond="rigid"'
run recompute_jac  $S/default.toml 200 --set 'solver.resistance="recompute"' --set 'solver.preconditioner="jacobi"'
run frictionless   $S/default.toml 200 --set contact.friction=0 --set control.value=1
run compat         $S/default.toml 200 --set compat.dashpot_torque_from_force=true --set contact.normal_relaxation_time=0.01
