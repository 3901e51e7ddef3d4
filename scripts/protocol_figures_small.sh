#!/usr/bin/env bash
# The flow-protocol figures at a small, cheap size (docs/analysis.md, "Flow protocols"):
#   docs/figures/reversal_small.png             a shear reversal transient (scenes/shear_reversal_spheres.toml)
#   docs/figures/oscillation_amplitude_small.png G', G'' against the strain amplitude
#                                               (scenes/oscillatory_shear_spheres.toml, amplitudes below)
#   docs/figures/oscillation_small.png          G', G'' per cycle and the Lissajous curves at gamma_0 = 1
# Runs go to runs/protocols_small; a completed run is reused, a stopped one resumed.
# Usage: scripts/protocol_figures_small.sh [BUILD_DIR] [COUNT]   (defaults: build, 200 spheres)
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}/densus; N=${2:-200}; R=runs/protocols_small; F=docs/figures
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MPLBACKEND=Agg
AMPLITUDES=${AMPLITUDES:-"0.01 0.03 0.1 0.3 1.0"}
CYCLES=${CYCLES:-4}
run() {  # run OUT SCENE [--set ...]
  local out=$1; shift
  if [ -f "$out/summary.json" ] && grep -q '"status": "completed"' "$out/summary.json"; then return; fi
  if [ -f "$out/checkpoint.bin" ]; then "$B" run --resume "$out"; else "$B" run "$@" --out "$out"; fi
}
run $R/reversal scenes/shear_reversal_spheres.toml --set particles.count=$N
osc=()
for a in $AMPLITUDES; do
  run $R/oscillation_g$a scenes/oscillatory_shear_spheres.toml --set particles.count=$N \
      --set oscillation.amplitude=$a --set oscillation.cycles=$CYCLES
  osc+=($R/oscillation_g$a)
done
A="/usr/bin/python3 -m densus_analysis"
(cd python && $A plot-reversal --force ../$R/reversal --out ../$F/reversal_small.png)
(cd python && $A plot-oscillation-amplitude --force "${osc[@]/#/../}" --out ../$F/oscillation_amplitude_small.png)
(cd python && $A oscillation --force "${osc[@]/#/../}" --csv ../$R/oscillation_cycles.csv)
[ -d $R/oscillation_g1.0 ] && (cd python && $A plot-oscillation --force ../$R/oscillation_g1.0 --out ../$F/oscillation_small.png)
