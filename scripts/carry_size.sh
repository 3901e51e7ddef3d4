#!/usr/bin/env bash
# What a device call would carry, before it is made: the working tree as the call copies it
# (tracked files and untracked ones git does not ignore) plus the ignored paths named, against
# the 64 MiB a call carries. A call over it is refused, so the accuracy map's growing archive is
# watched here (scripts/take_in_pooled_call.sh prints it after each take-in). Sizes are the disk
# space files take (whole 4 KiB blocks), not their bytes, which is how the calls' refusals read
# (63.8 MiB of bytes, 64.9 of blocks, was refused; 61.1 of bytes, 62.3 of blocks, went).
# Usage: scripts/carry_size.sh [CARRIED_PATH ...]   (default: .device_pool.tar.xz)
# Prints one line; exit 0 when it fits, 1 when it does not, 2 for a named path that is missing.
set -euo pipefail
repo=${CARRY_REPO:-$(cd "$(dirname "$0")/.." && pwd)}
limit=$((64 * 1024 * 1024))
cd "$repo"
[ $# -gt 0 ] || set -- .device_pool.tar.xz
# Each file's bytes rounded up to whole 4 KiB blocks.
blocks() { awk '{s += int(($1 + 4095) / 4096) * 4096} END {printf "%d", s}'; }
tree=$(git ls-files -z --cached --others --exclude-standard | while IFS= read -r -d '' f; do
         [ -f "$f" ] && stat -c %s -- "$f"; done | blocks)
carried=0
for path in "$@"; do
  [ -e "$path" ] || { echo "carry_size: $path: no such file or folder (build it first)" >&2; exit 2; }
  carried=$((carried + $(find "$path" -type f -printf '%s\n' | blocks)))
done
total=$((tree + carried))
mib() { awk -v b="$1" 'BEGIN {printf "%.1f MiB", b / 1048576}'; }
if [ "$total" -le "$limit" ]; then
  echo "carry: tree $(mib "$tree") + $* $(mib "$carried") = $(mib "$total") of 64 MiB ($(mib $((limit - total))) left)"
else
  echo "carry: tree $(mib "$tree") + $* $(mib "$carried") = $(mib "$total"): over the 64 MiB a call carries by $(mib $((total - limit)))" >&2
  exit 1
fi
