#!/usr/bin/env bash
# Builds (if needed) and runs the test suite: GoogleTest through ctest, OpenMP on 2 threads.
# Usage: scripts/test.sh [extra ctest arguments]   e.g. scripts/test.sh -L long  (long cases),
#        scripts/test.sh -L slurm  (the job array on a local Slurm cluster: apt-get install slurm-wlm munge)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  scripts/setup.sh
else
  cmake --build "$BUILD_DIR" -j "$(nproc)"
fi
export OMP_NUM_THREADS=2
if [ $# -eq 0 ]; then set -- -LE "long|slurm"; fi
ctest --test-dir "$BUILD_DIR" --output-on-failure -j 2 "$@"
