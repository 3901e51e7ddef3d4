#!/usr/bin/env bash
# docs/paper.md from the paper-size sweeps: each sweep folder under RUNS (default runs/paper_size,
# or unpacked from bench/data/paper_size/NAME.tar.xz where RUNS lacks it) is summarized (averages
# after strain 3) into bench/data/paper_size/NAME.csv, and so are the committed spring seeds of
# bench/data/spring_tau100_seeds; the findings table of docs/paper.md is
# rewritten from all those CSVs (`densus_analysis findings`), and the figures that the points
# allow are drawn into docs/figures/paper_size_*.png; bench/RESULTS.md gets the measured steps per
# strain of every finished point and the projected GPU cost of the paper (bench/paper_cost.py);
# bench/device/paper_size_run_elsewhere.txt the GPU points that a committed run already made.
# Usage: scripts/paper_size_report.sh [--pack]   (--pack: also write NAME.tar.xz of each sweep
#        for committing: finished points without their checkpoint, stopped ones with it)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-runs/paper_size}
DATA=bench/data/paper_size
FIG=docs/figures
TRANSIENT=3
A="/usr/bin/python3 -m densus_analysis"
export PYTHONPATH=$PWD/python MPLBACKEND=Agg
mkdir -p "$RUNS" "$DATA"
for saved in "$DATA"/*.tar.xz; do
  [ -e "$saved" ] || continue
  name=$(basename "$saved" .tar.xz)
  [ -d "$RUNS/$name" ] || tar xJf "$saved" -C "$RUNS"
done
# The points of a sweep that have finished (completed, or jammed): a running or stopped point's
# averages are not final, and it is left out of the CSV.
finished() {
  for d in "$1"/*/; do
    grep -qsE '"status": *"(completed|jammed)"' "$d/summary.json" && echo "${d%/}"
  done
  return 0
}
csvs=()
for sweep in "$RUNS"/*/; do
  sweep=${sweep%/}; name=$(basename "$sweep")
  [ -f "$sweep/sweep.json" ] || continue
  mapfile -t dirs < <(finished "$sweep")
  [ ${#dirs[@]} -gt 0 ] || { rm -f "$DATA/$name.csv"; continue; }
  $A summarize --force "${dirs[@]}" --transient $TRANSIENT --csv "$DATA/$name.csv"
  csvs+=("$DATA/$name.csv")
  if [ "${1:-}" = --pack ]; then
    # A finished point needs no checkpoint; a stopped one keeps its own, to continue from.
    excludes=$(mktemp)
    for d in "${dirs[@]}"; do echo "$name/$(basename "$d")/checkpoint.bin"; done > "$excludes"
    tar cJf "$DATA/$name.tar.xz" --exclude-from="$excludes" --exclude='*.tmp' -C "$RUNS" "$name"
    rm -f "$excludes"
  fi
done
# Committed paper-size runs made for other questions: the spring seeds at alpha = 1.5,
# tau/sigma_r = 100 (bench/RESULTS.md, the two bond models).
for sweep in bench/data/spring_tau100_seeds; do
  $A summarize --force "$sweep" --transient $TRANSIENT --csv "$DATA/$(basename "$sweep").csv"
  csvs+=("$DATA/$(basename "$sweep").csv")
done
[ ${#csvs[@]} -gt 0 ] || { echo "no paper-size sweep with runs under $RUNS" >&2; exit 2; }

# The findings table replaces the block between the two markers of docs/paper.md, the measured
# steps and the projected cost of the paper the block of bench/RESULTS.md.
splice() {  # FILE MARKER CONTENT_FILE SOURCE...: replace what lies between "<!-- MARKER: begin/end -->"
  /usr/bin/python3 - "$@" <<'EOF'
import sys
from pathlib import Path
doc, marker, content = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
text = doc.read_text(encoding="utf-8")
begin, end = f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->"
head, rest = text.split(begin, 1)
_, tail = rest.split(end, 1)
sources = ", ".join(f"`{c}`" for c in sys.argv[4:])
block = (f"{begin}\n_Written by `scripts/paper_size_report.sh` from {sources}._\n\n"
         + content.read_text(encoding="utf-8") + end)
doc.write_text(head + block + tail, encoding="utf-8")
EOF
}
table=$(mktemp); trap 'rm -f "$table"' EXIT
$A findings "${csvs[@]}" > "$table"
splice docs/paper.md findings "$table" "${csvs[@]}"
# The same statements for densus's rigid bond model, where rigid points have run.
if grep -qs ',rigid,' "${csvs[@]}"; then
  $A findings "${csvs[@]}" --bond rigid > "$table"
  splice docs/paper.md "findings rigid" "$table" "${csvs[@]}"
fi
/usr/bin/python3 bench/paper_cost.py "$RUNS" bench/data/spring_tau100_seeds > "$table"
splice bench/RESULTS.md "paper cost" "$table" "the summary.json of the finished points under $RUNS" \
  bench/data/spring_tau100_seeds

# Figures, each where its points exist (one that cannot be drawn says why and is skipped), of the
# paper's model only: the reference's double-counted bond stress is left out, as in the findings.
draw() {
  local why
  why=$("$@" 2>&1 > /dev/null) || echo "skipped ${*: -1}: ${why##*$'\n'}" >&2
}
paper=(--where compat.dimer_stress_double_count=0 --where dimer.bond=spring)
draw $A plot-flow-curve --force "${csvs[@]}" "${paper[@]}" --out $FIG/paper_size_fig1_flow_curves.png
# The jamming fits and mu_M(J) on the two branches of the findings (tau/sigma_r = 0.2 and 100):
# the dense fractions ran at the low stress only, and must not stand in for an eta_max.
draw $A plot-jamming --force "${csvs[@]}" "${paper[@]}" --low-max 0.2 --high-min 100 --out $FIG/paper_size_fig2_jamming.png
draw $A plot-normal-stress-alpha --force "${csvs[@]}" "${paper[@]}" --phi 0.5 --tau 0.2 --tau 100 --out $FIG/paper_size_fig4_N_alpha.png
draw $A plot-mu-stress --force "${csvs[@]}" "${paper[@]}" --out $FIG/paper_size_fig6_mu_stress.png
draw $A plot-mu-J --force "${csvs[@]}" "${paper[@]}" --low-max 0.2 --high-min 100 --out $FIG/paper_size_fig7_mu_J.png
draw $A plot-order --force "${csvs[@]}" "${paper[@]}" --out $FIG/paper_size_fig8_lambda1.png
draw $A plot-director --force "${csvs[@]}" "${paper[@]}" --phi 0.5 --theta axial --out $FIG/paper_size_fig9_director.png
echo "docs/paper.md: findings rewritten from ${csvs[*]}" >&2
# The GPU sweeps' points that a committed run has already made, which the device script leaves
# out (bench/device/paper_size_run_elsewhere.txt; needs the build's densus to resolve scenes).
if [ -x build/densus ]; then
  /usr/bin/python3 bench/paper_size_repeats.py --runs "$RUNS" spheres dimers_jamming dimers_phi045_seeds dimers_phi050 >&2
fi
