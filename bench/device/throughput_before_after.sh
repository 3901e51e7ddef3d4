#!/usr/bin/env bash
# A change that must not slow anything down, measured in one call: the CUDA tests of the new
# build, then bench_throughput of the build before the change (.device/base/bin, the same libraries) and
# after it (.device/{bin,lib}), both from scripts/bundle_binaries.sh, alternated so that both
# see the same card and host state:
# N = 1000 from the steady state on the CPU backend (1 and 2 threads) and on the GPU (one run;
# 16 concurrent runs in threads of one process), and N = 1e5 on the GPU.
# Usage (device): bash bench/device/throughput_before_after.sh $OUT   (~6 minutes on an H100)
set -u
out=${1:?out dir}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
cuda_tests 'Cuda*:*/cuda:*/cuda_*'
pack
gpu=(--set backend.name=\"cuda\")
for round in $(seq "${ROUNDS:-1}"); do
  for build in base new; do
    dir=$PWD/.device; [ "$build" = base ] && dir=$PWD/.device/base
    bt() { LD_LIBRARY_PATH=$PWD/.device/lib timeout "${TP_LIMIT:-150}" "$dir/bin/bench_throughput" "$@"; }
    log="$out/throughput_$build.log"
    echo "## round $round cpu N=1000 threads 1,2" >> "$log"
    bt "${conf[@]}" --threads 1 2 --warmup 10 --steps 60 --repeat 3 >> "$log" 2>&1
    echo "## round $round cuda N=1000 one run" >> "$log"
    bt "${conf[@]}" "${gpu[@]}" --threads 4 --warmup 30 --steps 300 --repeat 3 --no-phase-timing >> "$log" 2>&1
    echo "## round $round cuda N=1000 16 concurrent" >> "$log"
    bt "${conf[@]}" "${gpu[@]}" --threads 1 --warmup 30 --steps 300 --no-phase-timing --concurrent 16 >> "$log" 2>&1
    echo "## round $round cuda N=100000" >> "$log"
    bt scenes/default.toml "${gpu[@]}" --set particles.count=100000 --threads 16 --warmup 10 --steps 30 --repeat 3 --no-phase-timing >> "$log" 2>&1
    pack
  done
done
echo done > "$out/finished"
pack
