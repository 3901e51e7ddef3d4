#!/usr/bin/env bash
# The default scene before and after new defaults on the card (bench/defaults_before_after.py
# --run-only: the map's baseline fields against the scene plus --after, one run each, alone on
# the card, one after the other), the two runs packed into OUT/before_after.tgz. The GPU host's
# python has numpy but not h5py, so the table is written here, after the call:
#   tar xzf FILES_AT/before_after.tgz -C runs
#   /usr/bin/python3 bench/defaults_before_after.py runs/default_scene_cuda --analyse-only [--after ...]
# Usage (device): bash bench/device/default_scene_before_after.sh OUT [--after KEY=VALUE ...]
#   carry [".device_pool.tar.xz"] (the default bundle here), or [".device.tar.xz"] with
#   BUNDLE=.device exported.
set -u
out=${1:?out dir}; shift
export BUNDLE=${BUNDLE:-.device_pool}
here=$(dirname "$0")
# shellcheck source=common.sh
source "$here/common.sh"  # stops the call (exit 2) without the bundle's programs
work=runs/default_scene_cuda
python3 bench/defaults_before_after.py "$work" --backend cuda --threads 1 --densus "$B/densus" --run-only "$@" \
  > "$out/before_after.log" 2>&1
rc=$?
tail -3 "$out/before_after.log"
tar czf "$out/before_after.tgz" -C runs default_scene_cuda
exit $rc
