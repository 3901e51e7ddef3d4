#!/usr/bin/env bash
# Where a paper-size point's GPU step goes: each NAME/POINT's checkpoint (from
# bench/data/paper_size/NAME.tar.xz) resumed alone on the card with its phases timed
# (`densus run --resume DIR --backend cuda --time-phases`) for SECONDS, then its steps per
# second, CG iterations per solve and the phases by time from summary.json, one block per point,
# into OUT/point_phases.log (the summaries beside it): where a slow point's step goes, alone on
# the card, without the 15 other runs of a pooled call.
# Usage (device): bash bench/device/point_phases.sh OUT SECONDS NAME/POINT...   (binaries in .device)
set -u
out=${1:?out dir}; seconds=${2:?seconds}; shift 2; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
log=$out/point_phases.log
: > "$log"
for point in "$@"; do
  name=${point%%/*}
  work=$(mktemp -d)
  tar xJf "bench/data/paper_size/$name.tar.xz" -C "$work" "$point" || { echo "## $point: not in $name.tar.xz" >> "$log"; continue; }
  cp "$work/$point/summary.json" "$work/before.json"  # a stopped run's totals so far
  timeout -s TERM -k 60 "$seconds" "$B/densus" run --resume "$work/$point" --backend cuda --time-phases \
    > "$out/${point##*/}.stdout.txt" 2>&1
  cp "$work/$point/summary.json" "$out/${point##*/}.summary.json"
  python3 - "$work/before.json" "$work/$point/summary.json" "$point" >> "$log" <<'PY'
import json, sys
# summary.json holds a run's totals over all its segments: this segment is the difference.
a, b = (json.load(open(f)) for f in sys.argv[1:3])
d = {k: b["values"].get(k, 0) - a["values"].get(k, 0) for k in ("steps", "wall_seconds", "strain", "cg_iterations", "cg_solves")}
print(f"## {sys.argv[3]}: {d['steps']:.0f} steps in {d['wall_seconds']:.1f} s alone, {d['steps'] / max(d['wall_seconds'], 1e-9):.1f} steps/s, "
      f"strain {d['strain']:.4f}, CG {d['cg_iterations'] / max(d['cg_solves'], 1):.1f} iterations per solve")
zero = {"calls": 0, "seconds": 0.0}
phases = {n: {"calls": p["calls"] - a["phases"].get(n, zero)["calls"],
              "seconds": p["seconds"] - a["phases"].get(n, zero)["seconds"]} for n, p in b["phases"].items()}
total = sum(p["seconds"] for p in phases.values()) or 1.0
print("| phase | calls | seconds | share |\n|---|---|---|---|")
for name, p in sorted(phases.items(), key=lambda kv: -kv[1]["seconds"]):
    print(f"| {name} | {p['calls']} | {p['seconds']:.2f} | {100 * p['seconds'] / total:.1f} % |")
PY
  rm -rf "$work"
done
cat "$log"
