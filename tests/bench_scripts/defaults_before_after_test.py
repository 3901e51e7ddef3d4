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

    # In two stages, as on a GPU host whose python has numpy but not h5py: --run-only runs both
    # and writes no table, needing no h5py; --analyse-only writes the table from the runs.
    staged = Path(tmp) / "staged"
    no_h5py = Path(tmp) / "no_h5py"
    no_h5py.mkdir()
    (no_h5py / "h5py.py").write_text("raise ImportError('no h5py on this host')\n")
    first = subprocess.run(script + [str(staged), "--densus", densus, "--threads", "1", "--run-only"] + tiny
                           + ["--after", "solver.tolerance=1e-4"], capture_output=True, text=True,
                           env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(no_h5py)})
    check(first.returncode == 0, f"--run-only runs without h5py (exit {first.returncode}: {first.stderr[-400:]})")
    check((staged / "before" / "summary.json").is_file() and (staged / "after" / "summary.json").is_file(),
          "--run-only: both runs finished")
    check(not (staged / "before_after.md").exists(), "--run-only writes no table")
    second = subprocess.run(script + [str(staged), "--analyse-only", "--transient", "0.05"] + tiny
                            + ["--after", "solver.tolerance=1e-4"], capture_output=True, text=True)
    check(second.returncode == 0, f"--analyse-only writes the table (exit {second.returncode}: {second.stderr[-400:]})")
    staged_table = (staged / "before_after.md").read_text() if (staged / "before_after.md").exists() else ""
    check("backend cpu (1 thread(s))" in staged_table, "the table says where the runs ran, from the runs")
    check("Rheology:" in staged_table, "the staged table closes with its verdict")
    empty = subprocess.run(script + [str(Path(tmp) / "none"), "--analyse-only"], capture_output=True, text=True)
    check(empty.returncode == 2 and "summary.json" in empty.stderr, f"--analyse-only without runs is named ({empty.stderr[-200:]})")
    both = subprocess.run(script + [str(Path(tmp) / "none"), "--run-only", "--analyse-only"], capture_output=True,
                          text=True)
    check(both.returncode == 2 and not (Path(tmp) / "none").exists(), "--run-only and --analyse-only together refused")

sys.exit(exit_code())
