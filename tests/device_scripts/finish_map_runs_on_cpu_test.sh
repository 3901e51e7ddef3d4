#!/usr/bin/env bash
# scripts/finish_map_runs_on_cpu.sh resumes only stopped runs (a checkpoint and a summary not
# completed), the fewest steps left first, on the CPU; a run still going at the deadline gets
# SIGTERM (so it writes its checkpoint) and the runs after it are left; a run the CPU backend
# refuses (`densus check` exit 2) is left for a card and named; bad input exits 2.
# densus is stood in for by a script that records how it was called.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: got '$2', expected '$3'"; fail=1; fi; }

# A run stopped at STRAIN after STEPS of END_STRAIN (or completed, with "done").
run_dir() {
  local dir=$1 steps=$2 strain=$3 state=$4
  mkdir -p "$dir"
  printf '[integrator]\nend_strain = 10.0\n' > "$dir/scene.toml"
  echo "densus: $steps steps to strain $strain in 1.0 s; output in $dir (stopped, checkpoint written)" > "$dir/run.log"
  if [ "$state" = done ]; then
    echo '{"info": {"status": "completed"}}' > "$dir/summary.json"
  else
    echo '{"info": {"status": "interrupted"}}' > "$dir/summary.json"
  fi
  [ "$state" = nocheckpoint ] || : > "$dir/checkpoint.bin"
}
map=$t/map
run_dir "$map/p1/far" 1000 1.0 stopped       # 9000 steps left
run_dir "$map/p1/near" 9000 9.0 stopped      # 1000 left
run_dir "$map/p1/finished" 1000 10 done      # completed: not resumed
run_dir "$map/p2/middle" 5000 5.0 stopped    # 5000 left
run_dir "$map/p2/fresh" 0 0 nocheckpoint     # never started: the map driver's, not this script's
run_dir "$map/p3/signalled" 1000 1.0 stopped  # then stopped at a deadline at strain 8: 2000 left
run_dir "$map/p2/mixed" 9500 9.5 stopped     # 500 left, but the CPU refuses its scene
echo 'precision = "mixed"' >> "$map/p2/mixed/scene.toml"
echo "densus: stopped by a signal at step 8000, strain 8.0; checkpoint $map/p3/signalled/checkpoint.bin; continue with: densus run --resume $map/p3/signalled" >> "$map/p3/signalled/run.log"

cat > "$t/densus" <<'EOF'
#!/usr/bin/env bash
# check SCENE --set backend.name=cpu: refuses a scene asking for mixed precision
if [ "$1" = check ]; then
  grep -q mixed "$2" && { echo 'densus: error: solver.precision = "mixed": not available' >&2; exit 2; }
  exit 0
fi
# run --resume DIR --backend B --threads N
echo "$*" >> "$CALLS"
trap 'echo terminated >> "$CALLS"; exit 130' TERM
[ -n "${SLEEP:-}" ] && { sleep "$SLEEP" & wait $!; }
[ -n "${FAIL:-}" ] && exit 3
echo '{"info": {"status": "completed"}}' > "$3/summary.json"
EOF
chmod +x "$t/densus"
finish() { DENSUS="$t/densus" THREADS=2 CALLS="$t/calls" bash "$here/scripts/finish_map_runs_on_cpu.sh" "$@"; }

check "list: stopped runs, fewest steps left first" \
  "$(finish --list "$map" 100 2>/dev/null | awk '{print $1, $2}' | sed "s|$map/||")" \
  "$(printf '1000 p1/near\n2000 p3/signalled\n5000 p2/middle\n9000 p1/far')"
check "list of one point" "$(finish --list "$map" 100 p2 2>/dev/null | sed "s|$map/||")" "5000 p2/middle"
check "a run the CPU refuses is named, not listed" \
  "$(finish --list "$map" 100 p2 2>&1 >/dev/null | sed "s|$map/||")" \
  '# needs a card: p2/mixed: solver.precision = "mixed": not available'
check "list runs nothing" "$(cat "$t/calls" 2>/dev/null)" ""

finish "$map" 100 p1 > /dev/null; check "runs: exit 0" "$?" 0
check "the point's stopped runs resumed on the CPU in order" "$(sed "s|$map/||" "$t/calls")" \
  "$(printf 'run --resume p1/near --backend cpu --threads 2\nrun --resume p1/far --backend cpu --threads 2')"
check "the other point untouched" "$(grep -c completed "$map/p2/middle/summary.json")" 0

rm -f "$t/calls"
out=$(SLEEP=30 finish "$map" 1 p2 2>/dev/null); check "deadline: exit 0" "$?" 0
check "the running run got SIGTERM" "$(tail -1 "$t/calls")" "terminated"
check "the deadline said" "$(grep -c 'checkpoint written' <<<"$out")" 1

rm -f "$t/calls"
FAIL=1 finish "$map" 100 p2 > /dev/null 2>&1; check "a failing run: exit 1" "$?" 1
finish "$map" 1h > /dev/null 2>&1; check "SECONDS not a number: exit 2" "$?" 2
finish "$map" 100 p9 > /dev/null 2>&1; check "unknown point: exit 2" "$?" 2
finish "$t/none" 100 > /dev/null 2>&1; check "no map: exit 2" "$?" 2
check "nothing ran on bad input" "$(grep -c . "$t/calls")" 1
exit $fail
