"""bench/spring_dimer_step.py on 30 spring dimers: the table has a run per --run with the fields
it names, and it shows what bench/ACCURACY.md reports at the paper's size: without a dashpot ε
does not change the step (the bonds' explicit stable step sets it, so v_max = ε/dt doubles with
ε), a small bond dashpot lifts that limit, and the stable step is ∝ 1/k_D. Bad input and an
existing OUT are refused with exit 2 and nothing written.
Usage (ctest): python3 tests/bench_scripts/spring_dimer_step_test.py DENSUS_BINARY"""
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
script = [sys.executable, str(ROOT / "bench" / "spring_dimer_step.py"),
          str(ROOT / "scenes" / "dimers_alpha15_phi050.toml")]
tiny = ["--strain", "0.05", "--threads", "1", "--set", "particles.count=30", "--densus", densus]
env = {**os.environ, "OMP_NUM_THREADS": "1"}


with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "steps"
    runs = ["--run", "2e-3", "--run", "1e-3", "--run", "2e-3,1e-3", "--run", "2e-3,0,5e3"]
    done = subprocess.run(script + [str(out)] + tiny + runs, capture_output=True, text=True, env=env)
    check(done.returncode == 0, f"runs (exit {done.returncode}: {done.stderr[-400:]})")
    rows = [line.split("|")[1:-1] for line in (out / "table.md").read_text().splitlines()
            if line.startswith("| 0.")]
    check(len(rows) == 4, "a row per --run")
    steps = [float(r[3]) for r in rows]
    vmax = [float(r[6]) for r in rows]
    dashpot = load_run(out / "eps0.002_tD0.001")
    check(dashpot.scene_value("dimer.relaxation_time") == 1e-3 and dashpot.scene_value("integrator.epsilon") == 2e-3,
          "a run's scene has the fields its --run names")
    check(load_run(out / "eps0.002_tD0_k5000").scene_value("dimer.stiffness") == 5000.0, "and the stiffness")
    # Bond-limited without a dashpot: the same step at both epsilons, so v_max doubles with ε.
    check(abs(steps[0] / steps[1] - 1) < 0.1, f"ε 2e-3 and 1e-3 take the same steps ({steps[:2]})")
    check(abs(vmax[0] / vmax[1] - 2) < 0.2, f"and v_max doubles with ε ({vmax[:2]})")
    check(steps[2] < steps[0] / 2, f"a bond dashpot t_D = 1e-3 lifts the limit ({steps[2]} against {steps[0]})")
    check(abs(steps[3] / steps[0] - 0.5) < 0.1, f"half the stiffness, half the steps ({steps[3]} against {steps[0]})")
    again = subprocess.run(script + [str(out)] + tiny, capture_output=True, text=True, env=env)
    check(again.returncode == 2 and "--force" in again.stderr, "an existing OUT is not overwritten")
    for bad, says in ((["--run", "abc"], "not a number"), (["--run", "1e-3,-1"], "relaxation_time"),
                      (["--run", "1e-3,1,2,3"], "EPS[,T_D[,STIFFNESS]]")):
        other = Path(tmp) / "other"
        refused = subprocess.run(script + [str(other)] + tiny + bad, capture_output=True, text=True, env=env)
        check(refused.returncode == 2 and says in refused.stderr, f"{bad[1]} refused, naming {says}")
        check(not other.exists(), f"{bad[1]}: nothing written")

sys.exit(exit_code())
