"""The presets the accuracy map runs as settings of their own (bench/accuracy.py MAPPED_PRESETS)
are the binary's presets: `densus check` of a scene of that shape naming the preset resolves to
the same CG tolerance and epsilon; and the plan runs each at every point of its shape alone.
Usage (ctest): python3 tests/bench_scripts/accuracy_map_presets_test.py DENSUS_BINARY"""
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import accuracy  # noqa: E402
from script_checks import check, exit_code  # noqa: E402  (beside this file)

densus = sys.argv[1]


def resolved(scene_text: str) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(scene_text)
    out = subprocess.run([densus, "check", f.name], capture_output=True, text=True, check=True).stdout
    values, table = {}, ""
    for line in out.splitlines():
        if line.startswith("["):
            table = line.strip("[]")
        elif " = " in line:
            key, value = line.split(" = ", 1)
            values[f"{table}.{key}"] = value
    return values


for shape, presets in accuracy.MAPPED_PRESETS.items():
    for name, overrides in presets.items():
        got = resolved(f'[particles]\nshape = "{shape}"\n[accuracy]\npreset = "{name}"\n')
        for key, value in overrides.items():
            check(float(got[key]) == value, f"{shape} {name}: {key} = {got[key]} in the binary, {value} in the map")

plan = accuracy.make_plan("full")
labels = {p.shape: [s.label for s in accuracy.settings_of(plan, None, p.name)] for p in plan.points}
check("preset draft" in labels["sphere"], "the spheres' points plan the draft preset")
jobs, _ = accuracy.plan_jobs(plan, type("A", (), {"out": tempfile.mkdtemp(), "backend": "cuda", "densus": densus,
                                                 "threads": 1})(), set(accuracy.BASELINE) | {"solver.precision"})
shapes = {j.point.shape for j in jobs if j.setting is not None and j.setting.label == "preset draft"}
check(shapes == {"sphere"}, f"the draft preset runs at sphere points only (at {sorted(shapes)})")
sys.exit(exit_code())
