#!/usr/bin/env bash
# The paper-size sweeps and the accuracy map in one pool on one card (one densus sweep: two
# processes time-slice the card, bench/RESULTS.md "Rigid against spring dimers from the steady
# state"): the paper-size points first (the long ones), then the map's starts and settings, for
# at most LIMIT seconds. Back come OUT/NAME.tar.xz for each sweep, OUT/accuracy_full_cuda.tar.xz and
# OUT/logs.tar (a call brings back at most 8 files of at most 16 MiB each: one archive of all
# of them outgrew that; one over 15 MiB comes back as FILE.part-NN, bench/device/split_for_return.sh). Then, here,
# `scripts/take_in_pooled_call.sh FILES_AT` does all of the following: copy each NAME.tar.xz over bench/data/paper_size/ and remove
# runs/paper_size/NAME before scripts/paper_size_report.sh --pack; the map's steps are in
# accuracy_map.sh's header. Calls in a row on a machine that stays warm (the next call sent
# within its idle time) need no taking in between: each continues the state the one before left
# there (continue_or_unpack, carried_state.sh); take in the last call's archives only.
# Usage (device): bash bench/device/pooled_sweeps.sh OUT LIMIT [NAME...]   (binaries in .device;
#   no NAME: the map alone, and the log says so)
#   RUNS_PER_GPU=K: at most K runs at once (default 16, the most strain units per hour in all;
#   fewer give each run more of the card: the long paper-size points, which go first, finish
#   sooner; 8 runs of 1000 spheres at once measured 1711 strain units per hour in all against
#   1941 for 16, bench/RESULTS.md).
set -u
out=${1:?out dir}; limit=${2:?seconds}; shift 2
here=$(dirname "$0")
logs=$(mktemp -d)
mkdir -p "$out" "$logs/paper_size" "$logs/map"
# No NAME: the map alone (said in the log, so that a forgotten name is seen).
if [ $# -eq 0 ]; then
  echo "# pooled_sweeps.sh: no paper-size sweep named: the accuracy map alone" | tee "$logs/paper_size/none.txt" >&2
  : > "$logs/paper_size/run_dirs.txt"
else
  PHASE=list bash "$here/paper_size_sweeps.sh" "$logs/paper_size" 0 "$@"
fi
# The map's state after each round comes back even from a call cut short (ROUND_PACK_TO).
POOL_WITH=$logs/paper_size/run_dirs.txt CHUNK=${CHUNK:-$limit} ROUND_PACK_TO=$out \
  bash "$here/accuracy_map.sh" "$logs/map" "$limit"
[ $# -eq 0 ] || PHASE=pack bash "$here/paper_size_sweeps.sh" "$logs/paper_size" 0 "$@"
rm -f "$out/${MAP:-accuracy_full_cuda}.tar.xz" "$out/${MAP:-accuracy_full_cuda}".tar.xz.part-*  # the last round's, replaced
mv "$logs"/paper_size/*.tar.xz "$logs"/map/*.tar.xz* "$out"/ 2>/dev/null
bash "$here/split_for_return.sh" "$out"/*.tar.xz
tar cf "$out/logs.tar" -C "$logs" paper_size map
