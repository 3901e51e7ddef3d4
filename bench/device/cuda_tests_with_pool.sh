#!/usr/bin/env bash
# The CUDA tests (common.sh's cuda_tests: every test body's cuda instance and the CudaBackend
# cases, the *Long.* suites left out) with the test binary carried alone beside the map's pool
# bundle, whose libraries and densus it uses: the two together are what fits in a call
# (.device_tests.tar.xz, the bare test binary, 2.8 MB, against 9.2 MB as a bundle of its own).
# Here, first:
#   mkdir -p .device_tests && cp build/tests/densus_tests .device_tests/ \
#     && tar -cJf .device_tests.tar.xz .device_tests
# With the map's archive in the tree the two no longer fit (scripts/carry_size.sh says so): the
# tests read neither it nor the paper-size archives, so set them aside for this call (committed
# first) and put them back after:
#   scripts/set_aside_for_call.sh bench/data/accuracy_full_cuda.tar.xz bench/data/paper_size
#   ...call...   scripts/set_aside_for_call.sh --restore
# Usage (device): bash bench/device/cuda_tests_with_pool.sh OUT [GTEST_FILTER]
#   carry [".device_pool.tar.xz", ".device_tests.tar.xz"]; OUT/cuda_tests.log ends with rc=N.
set -u
out=${1:?out dir}
export BUNDLE=${BUNDLE:-.device_pool}
here=$(dirname "$0")
[ -d .device_tests ] || tar -xJf .device_tests.tar.xz || { echo "no .device_tests.tar.xz carried" >&2; exit 2; }
[ -d "$BUNDLE" ] || tar -xJf "$BUNDLE.tar.xz" || { echo "no $BUNDLE.tar.xz carried" >&2; exit 2; }
cp .device_tests/densus_tests "$BUNDLE/bin/"
# shellcheck source=common.sh
source "$here/common.sh"
cuda_tests "${2:-}"
tail -4 "$out/cuda_tests.log"
grep -q '^rc=0$' "$out/cuda_tests.log"
