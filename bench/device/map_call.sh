#!/usr/bin/env bash
# One device call of the accuracy map, the whole command in one place (a call's command line is
# easy to get wrong: a BUNDLE that is set but not exported leaves the scripts without binaries).
# Runs the map's pool for LIMIT seconds (pooled_sweeps.sh, no paper-size sweep) or, with
# COST_ONLY=1, only the costs alone of the finished settings (accuracy_map.sh: each point's on one
# kind of card);
# then packs the card's description and the logs into OUT/small.tgz, beside the map's archive,
# so that at most 8 files come back. Then, here, on the last call of a row:
#   scripts/take_in_pooled_call.sh FILES_AT/pool
# COST_RESERVE=SECONDS: of LIMIT, kept for the costs alone after the pool (accuracy_map.sh, default 60).
# The call reads the map's archive, not the paper-size ones: with the map's growing archive the
# tree fits beside the bundle only without them (here, committed first):
#   scripts/set_aside_for_call.sh bench/data/paper_size   ...calls...   scripts/set_aside_for_call.sh --restore
# Usage (device): bash bench/device/map_call.sh OUT LIMIT
#   carry [".device_pool.tar.xz"] (scripts/bundle_binaries.sh build .device_pool densus
#   bench_throughput), or [".device.tar.xz"] with BUNDLE=.device exported.
set -u
out=${1:?out dir}; limit=${2:?seconds}
export BUNDLE=${BUNDLE:-.device_pool}
here=$(dirname "$0")
mkdir -p "$out/pool"
# shellcheck source=common.sh
source "$here/common.sh"  # stops the call (exit 2) without the bundle's programs
if [ "${COST_ONLY:-0}" = 1 ]; then
  COST_ONLY=1 bash "$here/accuracy_map.sh" "$out/pool" "$limit"
else
  RUNS_PER_GPU=${RUNS_PER_GPU:-16} CHUNK=${CHUNK:-120} bash "$here/pooled_sweeps.sh" "$out/pool" "$limit"
fi
rc=$?
( cd "$out" && tar czf small.tgz gpu.txt $( [ -f pool/logs.tar ] && echo pool/logs.tar ) \
    && rm -f gpu.txt pool/logs.tar )
exit $rc
