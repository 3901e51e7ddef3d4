#!/usr/bin/env bash
# scripts/fold_in_continued_point.sh on a made-up sweep: a continuation ahead of the sweep's copy
# replaces it (log kept and extended, checkpoint dropped once finished); a live run, another
# point's folder, a state behind the sweep's and an unknown point are refused with exit 2 and
# change nothing.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
fold=$here/scripts/fold_in_continued_point.sh
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
export RUNS=$t/runs
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: got '$2', expected '$3'"; fail=1; fi; }
point() {  # DIR STRAIN STATUS SCENE
  mkdir -p "$1"
  printf '{"info": {"status": "%s"}, "values": {"strain": %s}}\n' "$3" "$2" > "$1/summary.json"
  echo "$4" > "$1/scene.toml"; echo checkpoint > "$1/checkpoint.bin"; echo "$1" > "$1/trajectory.h5"
}
p=sweep_a/001_x
point "$RUNS/$p" 7.0 interrupted scene-1; echo "sweep log" > "$RUNS/$p/run.log"
point "$RUNS/sweep_a/002_y" 3.0 interrupted scene-2
point "$t/cont" 10.0 completed scene-1; echo "stale copy of the log" > "$t/cont/run.log"
printf 'strain 9.9/10\ndensus: 100 steps to strain 10 in 5 s; output in cont\n' > "$t/stdout.txt"

# Refusals first: each leaves the sweep's copy as it was.
( exec 9> "$t/cont/.densus.lock"; flock 9; bash "$fold" "$t/cont" "$p" "$t/stdout.txt" 2> /dev/null; echo $? > "$t/rc" )
check "a folder a live run holds is refused" "$(cat "$t/rc") $(cat "$RUNS/$p/trajectory.h5")" "2 $RUNS/$p"
bash "$fold" "$t/cont" sweep_a/002_y 2> /dev/null
check "another point's scene is refused" "$? $(cat "$RUNS/sweep_a/002_y/scene.toml")" "2 scene-2"
bash "$fold" "$t/cont" sweep_a/009_none 2> /dev/null
check "a point the sweep lacks is refused" "$?" 2
point "$t/behind" 5.0 interrupted scene-1
bash "$fold" "$t/behind" "$p" 2> /dev/null
check "a state behind the sweep's copy is refused" "$? $(cat "$RUNS/$p/trajectory.h5")" "2 $RUNS/$p"

# The fold: the continuation's outputs, the sweep's log plus the marked densus line, no checkpoint.
bash "$fold" "$t/cont" "$p" "$t/stdout.txt" > /dev/null
check "a continuation ahead replaces the point" "$? $(cat "$RUNS/$p/trajectory.h5")" "0 $t/cont"
check "the sweep's log is kept and the densus line appended" "$(head -1 "$RUNS/$p/run.log") | $(tail -1 "$RUNS/$p/run.log")" \
  "sweep log | (continued by hand: densus run --resume DIR) densus: 100 steps to strain 10 in 5 s; output in cont"
check "a finished run's checkpoint is dropped" "$([ -e "$RUNS/$p/checkpoint.bin" ] && echo kept || echo dropped)" dropped
check "its lock file is not copied" "$([ -e "$RUNS/$p/.densus.lock" ] && echo copied || echo absent)" absent
exit $fail
