"""bench/device/accuracy_map.sh COST_ONLY=1 with stand-ins for the card and the binaries: which
finished settings get a cost alone (none for a start, an unfinished run or a replica; a point's
costs on one kind of card, a cost without a card name counting as an H200's), the spheres'
points before the dimers', the card named in cost_gpu.txt. No GPU, no densus: the loop alone.
Usage (ctest): python3 tests/bench_scripts/accuracy_map_costs_test.py"""
import json
import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from script_checks import check, exit_code  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "bench" / "device" / "accuracy_map.sh"
MAP = "costs_map"


def executable(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/usr/bin/env bash\n" + text)
    path.chmod(path.stat().st_mode | stat.S_IEXEC)


def run_folder(work: Path, point: str, setting: str, status="completed", cost=None) -> Path:
    d = work / point / setting
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({"info": {"status": status}, "values": {}}))
    (d / "scene.toml").write_text(f"# {point} {setting}\n")
    if cost is not None:
        (d / "cost_gpu.txt").write_text(cost + "\n")
    return d


def cost_of(d: Path) -> str:
    f = d / "cost_gpu.txt"
    return f.read_text().strip() if f.exists() else ""


def call(tmp: Path, card: str) -> tuple:
    bin_dir = tmp / "path"
    executable(bin_dir / "nvidia-smi", f'echo "{card}"\n')
    out = tmp / f"out_{card.split()[1]}"
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "BUNDLE": "bundle", "COST_ONLY": "1",
           "MAP": MAP}
    done = subprocess.run(["bash", str(SCRIPT), str(out), "120"], cwd=tmp, env=env, capture_output=True, text=True)
    log = (out / "map.log").read_text() if (out / "map.log").exists() else ""
    return done, log


with tempfile.TemporaryDirectory() as name:
    tmp = Path(name)
    # bench_throughput's table: the time per step is the third column
    executable(tmp / "bundle" / "bin" / "bench_throughput", 'echo "| 1 | 2.50 | 30.0 | 1000 | 2.5 | 1.0 | 3.0 |"\n')
    executable(tmp / "bundle" / "bin" / "densus", "exit 0\n")
    work = tmp / "runs" / MAP
    legacy = run_folder(work, "sphere_a", "baseline", cost="1.48")  # measured before cards were named
    legacy_next = run_folder(work, "sphere_a", "tol_1e-03")
    fresh = run_folder(work, "sphere_b", "baseline")
    start = run_folder(work, "sphere_b", "start")
    running = run_folder(work, "sphere_b", "eps_0.005", status="interrupted")
    replica = run_folder(work, "sphere_b_r2", "baseline")
    dimer = run_folder(work, "dimer_c", "baseline")
    (work / "run_dirs_start.txt").write_text("")
    (work / "run_dirs_settings.txt").write_text("")

    done, log = call(tmp, "NVIDIA H100 80GB HBM3")
    check(done.returncode == 0, f"a cost-only call on an H100 runs (exit {done.returncode}: {done.stderr[-300:]})")
    check(not (legacy_next / "cost_gpu.txt").exists(),
          "a point costed on an H200 (a cost without a card name) waits for an H200")
    check(cost_of(fresh) == "2.50 NVIDIA H100 80GB HBM3",
          "a point without costs is costed on this card, the card named after the figure")
    check((dimer / "cost_gpu.txt").exists(), "the dimers' points are costed too")
    check(not any((d / "cost_gpu.txt").exists() for d in (start, running, replica)),
          "no cost for a start, an unfinished run or a replica's setting")
    order = [line.split()[3].rstrip(":") for line in log.splitlines() if line.startswith("# cost alone")]
    check(order == ["sphere_b/baseline", "dimer_c/baseline"], f"the spheres' points first ({order})")
    check((tmp / "out_H100" / f"{MAP}.tar.xz").exists(), "the map's state comes back packed")

    done, _ = call(tmp, "NVIDIA H200")
    check(done.returncode == 0, "a cost-only call on an H200 runs")
    check(cost_of(legacy_next) == "2.50 NVIDIA H200",
          "on an H200 the H200 point's other settings are costed")
    check(cost_of(legacy) == "1.48", "a cost already there is kept")

sys.exit(exit_code())
