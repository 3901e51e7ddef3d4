# Sourced by the device scripts: the carried binaries (.device or .device.tar.xz,
# scripts/bundle_binaries.sh), the card and the host, the steady N = 1000 start, and a
# bench_throughput with a time limit.
# The tree and the binaries together exceed what a call carries, so the binaries travel packed
# (.device.tar.xz, written by scripts/bundle_binaries.sh) and are unpacked here. An exported
# BUNDLE names another bundle (`export BUNDLE=.device_pool;` first in the call, so that the
# scripts that source this file again see it; a `BUNDLE=... source` prefix does not reach them):
# .device_pool holds densus and bench_throughput alone (8.3 against 12.8 MB packed), what the
# map's pooled calls and its costs need, and leaves the tree room to grow.
bundle=${BUNDLE:-.device}
[ -d "$bundle" ] || { [ -f "$bundle.tar.xz" ] && tar -xJf "$bundle.tar.xz"; }
# Without its programs nothing after this can run: the whole call stops here.
[ -x "$bundle/bin/densus" ] || { echo "no $bundle/bin/densus: carry $bundle.tar.xz (scripts/bundle_binaries.sh), and export BUNDLE if it is not .device" >&2; exit 2; }
export LD_LIBRARY_PATH=$PWD/$bundle/lib
B=$PWD/$bundle/bin
{ nvidia-smi -L; nvidia-smi --query-gpu=driver_version --format=csv,noheader; nproc; date -u; } > "$out/gpu.txt" 2>&1
conf=(scenes/default.toml --set control.value=1.0 --configuration bench/data/spheres_N1000_phi050_tau1_strain10.conf)
tp() { timeout "${TP_LIMIT:-120}" "$B/bench_throughput" "$@"; }
# Whether a run or sweep point's folder holds a finished run (completed, or jammed).
finished() { grep -qsE '"status": *"(completed|jammed)"' "$1/summary.json"; }
# Everything under $out in one archive (a device call brings back only a few files).
pack() { tar czf "$out/all.tgz" -C "$out" --exclude all.tgz . 2>/dev/null; }
# The CUDA tests (GoogleTest filter, default the CudaBackend cases and every test body's cuda
# instance, `*/cuda` and `*/cuda_*`; the minutes-long *Long.* suites left out) into cuda_tests.log, exit code last. The test binary has its build's paths compiled in (the
# reference values under SOURCE/tests/data, the densus binary SOURCE/build/densus): the checkout
# here is made to answer at those paths.
cuda_tests() {
  local source; source=$(grep -a -m1 -o '/[^[:space:]"]*/tests/data/PHYSICS_REFERENCE_VALUES.json' "$B/densus_tests" | head -1)
  source=${source%/tests/data/PHYSICS_REFERENCE_VALUES.json}
  if [ -n "$source" ] && [ "$source" != "$PWD" ] && [ ! -e "$source" ]; then
    mkdir -p "$(dirname "$source")" && ln -s "$PWD" "$source"
  fi
  # (a build of its own, on a development machine, is left alone)
  mkdir -p build && { [ -f build/densus ] && [ ! -L build/densus ] || ln -sf "$B/densus" build/densus; }
  { echo "source at $source -> $(readlink -f "${source:-.}")"; ls -l build/densus; } > "$out/test_paths.txt" 2>&1
  local filter=${1:-Cuda*:*/cuda:*/cuda_*}
  case $filter in *-*) ;; *) filter="$filter:-*Long.*" ;; esac
  timeout "${TEST_LIMIT:-200}" "$B/densus_tests" --gtest_filter="$filter" > "$out/cuda_tests.log" 2>&1
  echo "rc=$?" >> "$out/cuda_tests.log"
}
# continue_or_unpack SAVED DIR NAME: the carried state, or the newer one a call before left here.
source "$(dirname "${BASH_SOURCE[0]}")/carried_state.sh"
