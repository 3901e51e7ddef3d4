#!/usr/bin/env bash
# What a production sweep gains from not timing its CUDA phases (backend.time_phases, off by
# default): the same 16-point sweep of 500 spring dimers (alpha = 1.5, phi = 0.5, tau/sigma_r = 1
# and 100, eight copies of each from the steady start) twice, with the phases untimed and then
# timed, each for SECONDS of wall time on one card; the strain units all points advanced are
# summed from their summary.json, one line per sweep, into OUT/phase_timing.log.
# Usage (device): bash bench/device/sweep_phase_timing.sh OUT [SECONDS]   (binaries in .device)
set -u
out=${1:?out dir}; seconds=${2:-90}; mkdir -p "$out"
source "$(dirname "$0")/common.sh"
log=$out/phase_timing.log
: > "$log"
for timed in false true; do
  dir=$(mktemp -d)
  cat > "$dir/sweep.toml" <<TOML
[sweep]
base = "$PWD/scenes/dimers_alpha15_phi050.toml"
name = "phase_timing_$timed"

[sweep.vary]
"control.value" = [1.0, 100.0]
"particles.seed" = [1, 2, 3, 4, 5, 6, 7, 8]

[sweep.set]
"backend.name" = "cuda"
"backend.time_phases" = $timed
"particles.configuration" = "$PWD/bench/data/dimers_N500_alpha15_phi050_tau1_spring_strain10.conf"
"integrator.end_strain" = 1000.0
"output.checkpoint_interval" = 0.0
"output.particles_interval" = 0.0
TOML
  timeout -s TERM -k 60 "$seconds" "$B/densus" sweep "$dir/sweep.toml" --out "$dir/runs" --runs-per-gpu 16 \
    > "$out/sweep_time_phases_$timed.txt" 2>&1
  strain=$(cat "$dir"/runs/*/*/summary.json 2>/dev/null |
           python3 -c 'import json,sys
text=sys.stdin.read(); dec=json.JSONDecoder(); i=0; total=0.0; n=0
while i < len(text):
    text_i=text[i:].lstrip()
    if not text_i: break
    obj,end=dec.raw_decode(text_i); i=len(text)-len(text_i)+end
    total+=abs(obj["values"]["strain"]); n+=1
print(f"{n} points, {total:.4f} strain units")')
  echo "backend.time_phases = $timed, $seconds s: $strain" | tee -a "$log"
  rm -rf "$dir"
done
