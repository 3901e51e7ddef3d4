#!/usr/bin/env bash
# Folds a paper-size point that was continued outside its sweep (`densus run --resume DIR
# --backend cpu`, e.g. on a development machine while the card runs the rest) back into the
# committed sweep: runs/paper_size/NAME (unpacked from bench/data/paper_size/NAME.tar.xz where
# missing) gets the continued folder in place of its POINT, with the sweep copy's run.log kept and
# the continuation's "densus:" lines appended (marked as continued by hand), and without the
# checkpoint once the run has finished. Then run scripts/paper_size_report.sh --pack to rewrite
# the CSVs and archives.
# Refused, with exit 2 and nothing changed: a DIR that a live densus run still holds, a POINT the
# sweep does not have, a DIR whose scene.toml differs from the point's (another point), or a DIR
# behind the sweep's own copy (less strain: it would replace a newer state).
# Usage: scripts/fold_in_continued_point.sh DIR NAME/POINT [STDOUT...]
#   STDOUT: the files the continuation's densus run wrote its output to, oldest first.
set -euo pipefail
refuse() { echo "fold_in_continued_point: $*" >&2; exit 2; }
[ $# -ge 2 ] || refuse "usage: scripts/fold_in_continued_point.sh DIR NAME/POINT [STDOUT...]"
src=${1%/}; point=${2%/}; shift 2
[ -d "$src" ] || refuse "DIR = $src: no such folder"
src=$(cd "$src" && pwd)
stdouts=()
for f in "$@"; do [ -f "$f" ] || refuse "STDOUT = $f: no such file"; stdouts+=("$(cd "$(dirname "$f")" && pwd)/$(basename "$f")"); done
cd "$(dirname "$0")/.."
runs=${RUNS:-runs/paper_size}
name=${point%%/*}
[ "$name" != "$point" ] || refuse "NAME/POINT = $point: expected a sweep's name and a point's folder, e.g. dimers_jamming/005_aspect_ratio=1.2_phi=0.56_value=100"
[ -f "$src/summary.json" ] && [ -f "$src/scene.toml" ] || refuse "DIR = $src: not a run folder (no summary.json and scene.toml)"
if [ -e "$src/.densus.lock" ] && ! flock -n "$src/.densus.lock" true; then
  refuse "DIR = $src: a densus run still holds it (stop it first: SIGTERM writes its checkpoint)"
fi
if [ ! -d "$runs/$name" ]; then
  [ -f "bench/data/paper_size/$name.tar.xz" ] || refuse "NAME = $name: no $runs/$name and no bench/data/paper_size/$name.tar.xz"
  mkdir -p "$runs" && tar xJf "bench/data/paper_size/$name.tar.xz" -C "$runs"
fi
dst=$runs/$point
[ -d "$dst" ] || refuse "POINT = $point: the sweep $name has no such point (under $runs/$name)"
cmp -s "$src/scene.toml" "$dst/scene.toml" || refuse "DIR = $src: its scene.toml differs from $dst/scene.toml (another point?)"
# The strain each copy has reached, from its summary.json.
strain_of() { /usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["values"]["strain"])' "$1/summary.json"; }
status_of() { /usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["info"]["status"])' "$1/summary.json"; }
src_strain=$(strain_of "$src"); dst_strain=$(strain_of "$dst")
/usr/bin/python3 -c 'import sys; sys.exit(0 if abs(float(sys.argv[1])) + 1e-9 >= abs(float(sys.argv[2])) else 1)' \
  "$src_strain" "$dst_strain" || refuse "DIR = $src: at strain $src_strain, behind the sweep's copy at $dst_strain"
status=$(status_of "$src")
log=$(mktemp); trap 'rm -f "$log"' EXIT
cp "$dst/run.log" "$log" 2>/dev/null || : > "$log"
rm -rf "$dst"
cp -r "$src" "$dst"
rm -f "$dst/.densus.lock"
cp "$log" "$dst/run.log"
for f in ${stdouts[@]+"${stdouts[@]}"}; do
  grep '^densus:' "$f" | sed 's/^/(continued by hand: densus run --resume DIR) /' >> "$dst/run.log" || true
done
case $status in completed|jammed) rm -f "$dst/checkpoint.bin" ;; esac
echo "# $point: folded in from $src (strain $dst_strain -> $src_strain, $status); now scripts/paper_size_report.sh --pack"
