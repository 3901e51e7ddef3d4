"""bench/defaults_before_after.py on a tiny default scene: the 'before' run has the map's
baseline fields, the 'after' run the scene plus --after; the table compares them; a second call
without --force and bad input are refused with exit 2 and nothing changed.
Usage (ctest): python3 tests/bench_scripts/defaults_before_after_test.py DENSUS_BINARY"""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))
from densus_analysis.reader import load_run  # noqa: E402
from script_checks import check, exit_code  # noqa: E402  (beside this file)

densus = sys.argv[1]
script = [sys.executable, str(ROOT / "bench" / "defaults_before_after.py")]
tiny = ["--set", "particles.count=60", "integrator.end_strain=0.3", "output.interval=0.01"]


with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "cmp"
    argv = script + [str(out), "--densus", densus, "--threads", "1", "--transient", "0.05"] + tiny
    done = subprocess.run(argv + ["--after", "solver.tolerance=1e-4", "--after", "integrator.epsilon=2e-3"],
                          capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    check(done.returncode == 0, f"runs and compares (exit {done.returncode}: {done.stderr[-400:]})")
    before, after = load_run(out / "before"), load_run(out / "after")
    check(before.scene_value("solver.tolerance") == 1e-7, "before: the baseline tolerance 1e-7")
    check(before.scene_value("integrator.epsilon") == 1e-3, "before: the baseline epsilon 1e-3")
    check(after.scene_value("solver.tolerance") == 1e-4, "after: the new tolerance")
    check(after.scene_value("integrator.epsilon") == 2e-3, "after: a second --after adds its field")
    check(after.scene_value("particles.count") == 60 and before.scene_value("particles.count") == 60,
          "--set reaches both runs")
    table = (out / "before_after.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| before") or line.startswith("| after")]
    check(len(rows) == 3, "a row per run and one of differences")
    cg = [float(r.split("|")[4]) for r in rows[:2]]
    check(cg[1] < cg[0], f"the looser tolerance needs fewer CG iterations per solve ({cg})")
    check("Rheology:" in table.splitlines()[-1], "the verdict closes the table")
    stamp = (out / "before_after.md").stat().st_mtime_ns
    again = subprocess.run(argv, capture_output=True, text=True)
    check(again.returncode == 2 and "--force" in again.stderr, "an existing comparison is not overwritten")
    bad = subprocess.run(script + [str(Path(tmp) / "other"), "--densus", densus, "--after", "solver.tolerance"],
                         capture_output=True, text=True)
    check(bad.returncode == 2 and "--after" in bad.stderr and "KEY=VALUE" in bad.stderr,
          "a field without a value is named")
    check(not (Path(tmp) / "other").exists(), "bad input writes nothing")
    unknown = subprocess.run(script + [str(Path(tmp) / "other"), "--densus", densus, "--after",
                                       "solver.tolerence=1e-4"], capture_output=True, text=True)
    check(unknown.returncode == 2 and "tolerence" in unknown.stderr, f"an unknown field is named ({unknown.stderr[-200:]})")
    outside = subprocess.run(script + [str(Path(tmp) / "other"), "--densus", densus, "--after",
                                       "solver.tolerance=-1"], capture_output=True, text=True)
    check(outside.returncode == 2 and "tolerance" in outside.stderr, "a value outside its range is named")
    check(not (Path(tmp) / "other").exists(), "neither ran the before run")
    check((out / "before_after.md").stat().st_mtime_ns == stamp, "the refused calls changed nothing")

sys.exit(exit_code())
