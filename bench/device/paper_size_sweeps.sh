#!/usr/bin/env bash
# The paper-size sweeps (examples/paper_size) on one GPU, continued from the committed state in
# bench/data/paper_size/NAME.tar.xz, each sweep for at most its share of LIMIT seconds; SIGTERM
# then stops its points with a checkpoint. Each sweep's folder comes back as OUT/NAME.tar.xz:
# copy it over bench/data/paper_size/ and commit; the same command continues next time.
# Usage on the GPU host: bash bench/device/paper_size_sweeps.sh OUT LIMIT NAME...   (binaries in .device)
#   NAME: spheres, dimers_phi050, dimers_jamming, dimers_phi045_seeds
set -u
out=${1:?out dir}; limit=${2:?seconds}; shift 2
mkdir -p "$out"
source "$(dirname "$0")/common.sh"
share=$(( limit / $# ))
work=$PWD/.paper_size; mkdir -p "$work"
for name in "$@"; do
  saved=bench/data/paper_size/$name.tar.xz
  [ -f "$saved" ] && tar xJf "$saved" -C "$work"
  { echo "## $name, at most $share s"; date -u; } >> "$out/sweeps.log"
  timeout -s TERM -k 60 "$share" "$B/densus" sweep "examples/paper_size/$name.toml" --jobs 16 \
    --out "$work" >> "$out/sweeps.log" 2>&1
  echo "rc=$?" >> "$out/sweeps.log"
  # Checkpoints of finished points are not needed to continue; run.log and the outputs are kept.
  for ckpt in "$work/$name"/*/checkpoint.bin; do
    grep -q '"completed"' "$(dirname "$ckpt")/summary.json" 2>/dev/null && rm -f "$ckpt"
  done
  tar cJf "$out/$name.tar.xz" -C "$work" "$name"
done
echo done > "$out/finished"
