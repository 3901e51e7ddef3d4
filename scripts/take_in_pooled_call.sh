#!/usr/bin/env bash
# After a pooled device call (bench/device/pooled_sweeps.sh, or accuracy_map.sh alone): takes in
# what came back in DIR (the call's files_at): archives split by bench/device/split_for_return.sh
# are joined; each paper-size sweep's archive replaces bench/data/paper_size/NAME.tar.xz (its
# runs/paper_size/NAME is removed, so that the report unpacks the new one); the accuracy map's
# state is unpacked into runs/, its finished runs compacted to series.npz, packed back into
# bench/data and analysed into bench/ACCURACY.md; then scripts/paper_size_report.sh --pack.
# The hand-written parts (bench/ACCURACY.md "Where it stands" and "Calls since", docs/paper.md
# "Where it stands") are left to the person who made the call.
# Usage: scripts/take_in_pooled_call.sh DIR
set -euo pipefail
in=${1:?usage: scripts/take_in_pooled_call.sh DIR (what a pooled device call brought back)}
[ -d "$in" ] || { echo "take_in_pooled_call: $in: not a directory" >&2; exit 2; }
cd "$(dirname "$0")/.."
# Archives set aside for the call (scripts/set_aside_for_call.sh) come back first: the take-in
# reads and replaces them, and one missing would leave the call's archive untaken.
[ -z "$(git ls-files --deleted -- bench/data)" ] || scripts/set_aside_for_call.sh --restore
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# Whole archives as they are, split ones joined (NAME.tar.xz.part-00, -01, ...).
for f in "$in"/*.tar.xz; do [ -e "$f" ] && cp "$f" "$work/"; done
for first in "$in"/*.tar.xz.part-00; do
  [ -e "$first" ] || continue
  whole=$(basename "${first%.part-00}")
  [ ! -e "$in/$whole" ] || continue  # cut while splitting: the whole one is still there
  cat "${first%-00}"-* > "$work/$whole"
done
paper=0
for f in "$work"/*.tar.xz; do
  [ -e "$f" ] || continue
  name=$(basename "$f" .tar.xz)
  xz -t "$f" || { echo "take_in_pooled_call: $f is not a whole xz archive" >&2; exit 1; }
  if [ -f "bench/data/paper_size/$name.tar.xz" ]; then
    cp "$f" "bench/data/paper_size/$name.tar.xz"
    rm -rf "runs/paper_size/$name"
    paper=1
    echo "# paper-size sweep $name taken in"
  elif [ -f "bench/data/$name.tar.xz" ]; then
    mkdir -p runs
    rm -rf "runs/$name" && tar xJf "$f" -C runs
    if [ "$name" = accuracy_full_cuda ]; then
      /usr/bin/python3 bench/accuracy.py --full --backend cuda --compact
      bash bench/device/accuracy_map.sh --pack
      OMP_NUM_THREADS=1 /usr/bin/python3 bench/accuracy.py --full --backend cuda --analyse-only --no-velocity
    else  # another exported map: packed, its analysis left to accuracy.py's own options
      MAP=$name bash bench/device/accuracy_map.sh --pack
    fi
    echo "# accuracy map $name taken in"
  else
    echo "take_in_pooled_call: $name.tar.xz matches neither bench/data/paper_size/ nor bench/data/: left alone" >&2
  fi
done
[ "$paper" = 0 ] || OMP_NUM_THREADS=1 scripts/paper_size_report.sh --pack
# The next call carries the grown archives: is there room? (not an error here: a lever is needed)
[ ! -e .device_pool.tar.xz ] || scripts/carry_size.sh .device_pool.tar.xz || true
echo "# now: the hand-written text of bench/ACCURACY.md and docs/paper.md, then commit"
