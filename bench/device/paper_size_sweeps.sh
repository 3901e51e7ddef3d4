#!/usr/bin/env bash
# The paper-size sweeps (examples/paper_size) on one GPU, continued from the committed state in
# bench/data/paper_size/NAME.tar.xz: the unfinished points of all the NAMEs in one densus sweep
# (16 at once, so that a sweep's last long points share the card with the next sweep's, not
# with nobody), the points already started first (they are the long ones), for at most LIMIT
# seconds; SIGTERM then stops the running points with a checkpoint. Points that a committed run
# has already made (the same scene and seed, on the CPU: bench/device/paper_size_run_elsewhere.txt,
# written by bench/paper_size_repeats.py) are left out, and so are the points parked in
# bench/device/paper_size_parked.txt. Each sweep's folder comes
# back as OUT/NAME.tar.xz: copy it over bench/data/paper_size/ and commit; the same command
# continues next time.
# Usage on the GPU host: bash bench/device/paper_size_sweeps.sh OUT LIMIT NAME...   (binaries in .device)
#   NAME: spheres, dimers_phi050, dimers_jamming, dimers_phi045_seeds
# One densus sweep per card: two processes time-slice it (measured: 6x less in all). To share the
# card with the accuracy map, PHASE=list writes the points to run into OUT/run_dirs.txt and stops;
# accuracy_map.sh runs them in its own pool (POOL_WITH=OUT/run_dirs.txt); PHASE=pack then packs:
#   (bench/device/pooled_sweeps.sh does the three steps)
#   PHASE=list bash bench/device/paper_size_sweeps.sh OUT 0 NAME...
#   POOL_WITH=OUT/run_dirs.txt bash bench/device/accuracy_map.sh OUT2 LIMIT
#   PHASE=pack bash bench/device/paper_size_sweeps.sh OUT 0 NAME...
set -u
out=${1:?out dir}; limit=${2:?seconds}; shift 2
mkdir -p "$out"
source "$(dirname "$0")/common.sh"
work=$PWD/.paper_size; mkdir -p "$work"
phase=${PHASE:-all}
case $phase in all|list|pack) ;; *) echo "PHASE=$phase: expected all, list or pack" >&2; exit 2 ;; esac
[ "$phase" = pack ] || for name in "$@"; do
  saved=bench/data/paper_size/$name.tar.xz
  # On a machine still warm from an earlier call that started from the same carried archive,
  # that call's state is newer than the archive: continue it (bench/device/carried_state.sh).
  continue_or_unpack "$saved" "$work" "$name" >> "$out/sweeps.log"
  # --slurm writes the sweep's point folders (and sweep.json) without running them; it keeps
  # the points that exist.
  "$B/densus" sweep "examples/paper_size/$name.toml" --out "$work" --slurm >> "$out/sweeps.log" 2>&1
done
elsewhere=bench/device/paper_size_run_elsewhere.txt
# Points parked by hand (bench/device/paper_size_parked.txt, one NAME/POINT per line with the
# reason after it): kept with their checkpoints, not run, so that their slots go to points that
# can finish.
parked_list=bench/device/paper_size_parked.txt
listed() { [ -f "$2" ] && awk -v p="${1#"$work"/}" '$1 == p {f = 1} END {exit !f}' "$2"; }
run_elsewhere() { listed "$1" "$elsewhere"; }
parked() { listed "$1" "$parked_list"; }
mapfile -t started < <(for name in "$@"; do for d in "$work/$name"/*/; do
  d=${d%/}; [ -f "$d/checkpoint.bin" ] && ! finished "$d" && ! parked "$d" && echo "$d"; done; done)
mapfile -t fresh < <(for name in "$@"; do for d in "$work/$name"/*/; do
  d=${d%/}; [ -f "$d/scene.toml" ] && [ ! -f "$d/checkpoint.bin" ] && ! finished "$d" && ! run_elsewhere "$d" && ! parked "$d" && echo "$d"; done; done)
{ echo "## $*: ${#started[@]} started and ${#fresh[@]} fresh points, at most $limit s ($(grep -vc '^#' "$elsewhere" 2>/dev/null || echo 0) run elsewhere, $(grep -vc '^#' "$parked_list" 2>/dev/null || echo 0) parked, left out)"; date -u; } >> "$out/sweeps.log"
if [ "$phase" = list ]; then
  printf '%s\n' "${started[@]}" "${fresh[@]}" | grep -v '^$' > "$out/run_dirs.txt"
  exit 0
fi
if [ "$phase" = all ] && [ $(( ${#started[@]} + ${#fresh[@]} )) -gt 0 ]; then
  timeout -s TERM -k 60 "$limit" "$B/densus" sweep --run-dirs "${started[@]}" "${fresh[@]}" \
    --runs-per-gpu "${RUNS_PER_GPU:-16}" >> "$out/sweeps.log" 2>&1
  echo "rc=$?" >> "$out/sweeps.log"
fi
for name in "$@"; do
  # Checkpoints of finished points are not needed to continue; run.log and the outputs are kept.
  for d in "$work/$name"/*/; do finished "${d%/}" && rm -f "$d/checkpoint.bin"; done
  tar cJf "$out/$name.tar.xz" --exclude='*.tmp' --exclude='*.slurm' --exclude=gpu_tasks.txt --exclude=cpu_tasks.txt -C "$work" "$name"
done
echo done > "$out/finished"
