#!/usr/bin/env bash
# A device call brings back files of at most 16 MiB each (at most 8 files): each FILE larger than
# 15 MiB is replaced by FILE.part-00, FILE.part-01, ... of 15 MiB, so that it still comes back
# (an accuracy map's state outgrew 16 MiB once and its call's runs were lost). Here, before
# unpacking: cat FILE.part-* > FILE.
# Usage: bash bench/device/split_for_return.sh FILE...
set -eu
for f in "$@"; do
  [ -f "$f" ] || continue
  [ "$(stat -c %s "$f")" -gt $((15 * 1024 * 1024)) ] || continue
  split -b 15M -d -a 2 "$f" "$f.part-" && rm -f "$f"
  echo "split $f into $(ls "$f".part-* | wc -l) parts (cat $(basename "$f").part-* > $(basename "$f"))" >&2
done
