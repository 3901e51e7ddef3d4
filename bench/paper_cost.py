#!/usr/bin/env python3
"""What the paper's data sets (examples/paper) cost on one H100, from the points that have run.

Steps per strain unit are a property of the physics (state point, bond model, time-step rule),
not of the hardware, so the finished points of any backend measure them; the GPU time per step
comes from the GPU throughput measurements of bench/RESULTS.md (given as arguments). For each
run of a data set, steps per strain = the measured value at the nearest measured aspect ratio
of the same bond model, interpolated linearly in log τ between measured stresses (constant
beyond them; an α measured at one stress takes the stress dependence of the nearest α measured
at several, scaled to its own value), times a volume-fraction factor measured at the lowest
measured stress (φ ratio to φ = 0.5, interpolated linearly in φ, extrapolated from the last two
measured fractions, at least 1; that of spheres for a bond model measured at one φ only). Give
it runs at the paper's sizes (1000 spheres, 500 dimers): the size is not looked at.

    /usr/bin/python3 bench/paper_cost.py RUN_DIR_OR_SWEEP_DIR ... \\
        [--gpu-ms-spheres 0.384] [--gpu-ms-dimers 0.40] [--gpu-ms-rigid 0.35] [--strain 20]

Prints the measured points and the projection as Markdown tables (bench/RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from itertools import product
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DATA_SETS = ("spheres", "dimers", "frictionless")


def scene_value(text: str, table: str, key: str, default=None):
    data = tomllib.loads(text)
    return data.get(table, {}).get(key, default)


def measured_points(paths) -> list:
    """One dict per finished run: shape, bond, alpha, phi, tau, friction, steps per strain,
    CG iterations per solve, seconds per strain, backend and threads."""
    out = []
    for path in paths:
        path = Path(path)
        for summary in sorted(path.glob("**/summary.json")):
            info = json.loads(summary.read_text(encoding="utf-8"))
            if info.get("info", {}).get("status") != "completed":
                continue
            scene = (summary.parent / "scene.toml").read_text(encoding="utf-8")
            if scene_value(scene, "compat", "dimer_stress_double_count", False):
                continue  # the reference's bond stress: another model, not one of the paper's sets
            dimer = scene_value(scene, "particles", "shape", "sphere") == "dimer"
            values = info["values"]
            out.append({
                "run": str(summary.parent.relative_to(REPO) if summary.is_relative_to(REPO)
                           else summary.parent),
                "bond": scene_value(scene, "dimer", "bond", "spring") if dimer else "sphere",
                "alpha": float(scene_value(scene, "particles", "aspect_ratio", 1.5)) if dimer else 1.0,
                "phi": float(scene_value(scene, "particles", "phi")),
                "tau": float(scene_value(scene, "control", "value")),
                "friction": float(scene_value(scene, "contact", "friction", 0.5)),
                "steps_per_strain": float(values["steps_per_strain"]),
                "cg_per_solve": float(values.get("cg_iterations_per_solve", math.nan)),
                "seconds_per_strain": float(values["seconds_per_strain"]),
                "backend": info["info"].get("backend", "?"),
                "threads": int(values.get("threads", 0)),
            })
    return out


def _interp(x: float, xs: list, ys: list) -> float:
    """Linear interpolation, constant beyond the ends."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    for (x0, y0), (x1, y1) in zip(zip(xs, ys), zip(xs[1:], ys[1:])):
        if x0 <= x <= x1:
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return ys[-1]


class StepModel:
    """Steps per strain unit at any (bond, α, φ, τ) from the measured points (module docstring)."""

    def __init__(self, points: list):
        self.points = points

    def _mean(self, rows) -> float:
        return sum(r["steps_per_strain"] for r in rows) / len(rows)

    def _curve(self, rows) -> tuple:
        taus = sorted({p["tau"] for p in rows})
        return [math.log(t) for t in taus], [self._mean([p for p in rows if p["tau"] == t]) for t in taus]

    def at_phi_ref(self, bond: str, alpha: float, tau: float) -> float:
        """At φ = 0.5: the nearest measured α's own value at its lowest stress, carried to τ by
        the stress dependence of the nearest α measured at several stresses."""
        rows = [p for p in self.points if p["bond"] == bond and math.isclose(p["phi"], 0.5)]
        if not rows:
            raise ValueError(f"no measured {bond} point at phi = 0.5")
        def nearest(alphas):
            return min(alphas, key=lambda a: (abs(a - alpha), -a))
        own = [p for p in rows if p["alpha"] == nearest({p["alpha"] for p in rows})]
        shaped = {p["alpha"] for p in rows if len({q["tau"] for q in rows if q["alpha"] == p["alpha"]}) >= 2}
        xs, ys = self._curve(own)
        if not shaped or len(xs) >= 2:
            return _interp(math.log(tau), xs, ys)
        rx, ry = self._curve([p for p in rows if p["alpha"] == nearest(shaped)])
        return ys[0] * _interp(math.log(tau), rx, ry) / _interp(xs[0], rx, ry)

    def phi_source(self, bond: str) -> str:
        """The bond model whose φ dependence is used: its own where two fractions are measured
        at its lowest stress, else that of spheres."""
        rows = [p for p in self.points if p["bond"] == bond]
        low = min((p["tau"] for p in rows), default=None)
        return bond if len({p["phi"] for p in rows if p["tau"] == low}) >= 2 else "sphere"

    def phi_factor(self, bond: str, phi: float) -> float:
        rows = [p for p in self.points if p["bond"] == self.phi_source(bond)]
        low = min((p["tau"] for p in rows), default=None)
        rows = [p for p in rows if p["tau"] == low]
        ref = [p for p in rows if math.isclose(p["phi"], 0.5)]
        if not ref:
            return 1.0
        base = self._mean(ref)
        phis = sorted({p["phi"] for p in rows})
        ratios = [self._mean([p for p in rows if p["phi"] == f]) / base for f in phis]
        if len(phis) >= 2 and phi > phis[-1]:  # beyond the densest measured: the last slope
            slope = (ratios[-1] - ratios[-2]) / (phis[-1] - phis[-2])
            return max(1.0, ratios[-1] + slope * (phi - phis[-1]))
        return max(1.0, _interp(phi, phis, ratios))

    def steps(self, bond: str, alpha: float, phi: float, tau: float) -> float:
        return self.at_phi_ref(bond, alpha, tau) * self.phi_factor(bond, phi)


def data_set_runs(name: str) -> list:
    """[(alpha, phi, tau)] of one examples/paper sweep file."""
    path = REPO / "examples" / "paper" / f"{name}.toml"
    spec = tomllib.loads(path.read_text())
    vary, fixed = spec["sweep"]["vary"], spec["sweep"].get("set", {})
    base = tomllib.loads((path.parent / spec["sweep"]["base"]).read_text())

    def values(key: str, default):
        table, field_ = key.split(".")
        return vary.get(key, [fixed.get(key, base.get(table, {}).get(field_, default))])

    dimer = base.get("particles", {}).get("shape", "sphere") == "dimer"
    alphas = values("particles.aspect_ratio", 1.5) if dimer else [1.0]
    phis, taus = values("particles.phi", 0.5), values("control.value", 1.0)
    return list(product(alphas, phis, taus))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="run or sweep directories with finished points")
    parser.add_argument("--gpu-ms-spheres", type=float, default=0.384,
                        help="GPU ms per step of 1000 spheres, 16 runs sharing the H100")
    # Measured in the GPU sweep of examples/paper_size/dimers_phi050.toml: 2.79 M steps of its 16
    # spring points in 1130 s of one H100, 16 at once (before a rebuild stopped allocating and
    # production runs stopped timing phases, so an upper bound for the current build).
    parser.add_argument("--gpu-ms-dimers", type=float, default=0.40,
                        help="GPU ms per step of 500 spring dimers, 16 runs sharing the H100")
    # The spring step times the rigid/spring ratio of ms per step with 16 runs on an H100:
    # 0.85-0.90 (median 0.87), bench/RESULTS.md "No device allocation in a steady step".
    parser.add_argument("--gpu-ms-rigid", type=float, default=0.35,
                        help="GPU ms per step of 500 rigid dimers, 16 runs sharing the H100")
    parser.add_argument("--strain", type=float, default=20.0, help="strain units per run")
    args = parser.parse_args(argv)
    points = measured_points(args.paths)
    if not points:
        print("paper_cost: no finished run under the paths given", file=sys.stderr)
        return 2
    print("| bond | α | φ | τ/σ_r | steps per strain | CG iterations per solve | s per strain | backend, threads | run |")
    print("|---|---|---|---|---|---|---|---|---|")
    for p in sorted(points, key=lambda p: (p["bond"], p["alpha"], p["phi"], p["tau"])):
        print(f"| {p['bond']} | {p['alpha']:g} | {p['phi']:g} | {p['tau']:g} | {p['steps_per_strain']:.0f} "
              f"| {p['cg_per_solve']:.1f} | {p['seconds_per_strain']:.0f} | {p['backend']}, {p['threads']} "
              f"| `{p['run']}` |")
    model = StepModel([p for p in points if p["friction"] > 0])
    print()
    print("| data set (examples/paper) | bond | runs | mean steps per strain | steps in all | H100 hours | GPU ms per step (16 runs) | φ dependence from |")
    print("|---|---|---|---|---|---|---|---|")
    hours_of = {}
    for name in DATA_SETS:
        runs = data_set_runs(name)
        for bond in (("sphere",) if name == "spheres" else ("spring",) if name == "frictionless"
                     else ("spring", "rigid")):
            try:
                steps = [model.steps(bond, a, phi, tau) for a, phi, tau in runs]
            except ValueError as error:
                print(f"| {name}.toml | {bond} | {len(runs)} | — | — | — ({error}) | | |")
                continue
            ms = {"sphere": args.gpu_ms_spheres, "rigid": args.gpu_ms_rigid}.get(bond, args.gpu_ms_dimers)
            all_steps = sum(steps) * args.strain
            hours_of[name, bond] = all_steps * ms / 1e3 / 3600
            print(f"| {name}.toml | {bond} | {len(runs)} | {sum(steps) / len(steps):.0f} "
                  f"| {all_steps / 1e6:.1f} M | {hours_of[name, bond]:.1f} | {ms:g} | {model.phi_source(bond)} |")
    rest = hours_of.get(("spheres", "sphere"), 0.0) + hours_of.get(("frictionless", "spring"), 0.0)
    for bond in ("spring", "rigid"):
        if ("dimers", bond) in hours_of:
            print(f"\nThe whole paper with {bond} bonds for dimers.toml (spheres and the "
                  f"frictionless set as above): {rest + hours_of['dimers', bond]:.1f} H100-hours")
    return 0


if __name__ == "__main__":
    sys.exit(main())
