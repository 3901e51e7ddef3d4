#!/usr/bin/env python3
"""What sets a spring dimer's time step: short runs of one scene from one start, each with its
own ε, bond dashpot t_D or bond stiffness, on one backend; per run its steps per strain unit, CG
iterations per solve, median time step, v_max = ε / dt (the velocity bound the step came from)
and the means of η_r, λ1 and the largest aspect-ratio deviation. When ε stops changing the steps
and v_max grows with ε, the bonds' explicit stable step, not ε, sets the step (bench/ACCURACY.md).

Usage: /usr/bin/python3 bench/spring_dimer_step.py SCENE OUT --strain S
         [--run EPS[,T_D[,STIFFNESS]] ...] [--set KEY=VALUE ...] [--backend cpu] [--threads 2]
         [--interval I] [--densus build/densus] [--force]
SCENE: a resolved dimer scene whose particles.configuration names its start (e.g. an exported
accuracy-map run, runs/accuracy_full_cuda/dimer_phi0.50_tau1/baseline/scene.toml, unpacked from
bench/data/accuracy_full_cuda.tar.xz). Writes OUT/<run>/ and OUT/table.md (also printed); exit 2
for bad input (nothing run), 1 if a run failed.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def parse_run(text: str) -> dict:
    """'EPS[,T_D[,STIFFNESS]]' -> the scene fields it sets; ValueError naming what is wrong."""
    parts = text.split(",")
    if not 1 <= len(parts) <= 3:
        raise ValueError(f"--run {text}: expected EPS[,T_D[,STIFFNESS]]")
    keys = ("integrator.epsilon", "dimer.relaxation_time", "dimer.stiffness")
    out = {}
    for key, value in zip(keys, parts):
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"--run {text}: {key} = '{value}' is not a number") from None
        out[key] = v
    return out


def run_name(fields: dict) -> str:
    short = {"integrator.epsilon": "eps", "dimer.relaxation_time": "tD", "dimer.stiffness": "k"}
    return "_".join(f"{short[k]}{v:g}" for k, v in fields.items())


def summarise(out: Path) -> dict:
    values = json.loads((out / "summary.json").read_text())["values"]
    with h5py.File(out / "trajectory.h5", "r") as h:
        o = h["observables"]
        dt = o["dt/value"][1:]  # the first record is the start's
        row = {"steps_per_strain": values["steps_per_strain"],
               "cg": values.get("cg_iterations_per_solve", float("nan")),
               "dt": float(np.median(dt)), "eta_r": float(o["eta_r/value"][1:].mean())}
        for name, key in (("lambda1", "dimers/lambda1"), ("aspect", "dimers/aspect_ratio_max_relative_deviation")):
            row[name] = float(o[key + "/value"][1:].mean()) if key in o else float("nan")
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scene")
    p.add_argument("out")
    p.add_argument("--strain", type=float, required=True, help="strain of every run")
    p.add_argument("--run", action="append", default=None, help="EPS[,T_D[,STIFFNESS]] (repeatable)")
    p.add_argument("--set", action="append", default=[], help="a further scene field for every run")
    p.add_argument("--backend", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--interval", type=float, default=None, help="output.interval (default strain / 20)")
    p.add_argument("--densus", default=str(ROOT / "build" / "densus"))
    p.add_argument("--force", action="store_true", help="overwrite OUT's runs")
    args = p.parse_args(argv)
    try:
        if not args.strain > 0:
            raise ValueError(f"--strain {args.strain}: must be > 0")
        runs = [parse_run(r) for r in (args.run or ["2e-3", "1e-3", "5e-4", "2.5e-4"])]
    except ValueError as e:
        print(f"spring_dimer_step: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.force:
        print(f"spring_dimer_step: {out} is not empty (--force to overwrite)", file=sys.stderr)
        return 2
    common = ["--set", f"integrator.end_strain={args.strain!r}",
              "--set", f"output.interval={args.interval or args.strain / 20!r}"]
    for item in args.set:
        common += ["--set", item]
    sets = [(fields, common + [a for k, v in fields.items() for a in ("--set", f"{k}={v!r}")]) for fields in runs]
    # Every run's fields checked before any runs (densus check: exit 2 with its message).
    for _, fields_args in sets:
        done = subprocess.run([args.densus, "check", args.scene] + fields_args, capture_output=True, text=True)
        if done.returncode != 0:
            print(done.stderr.strip(), file=sys.stderr)
            return 2
    argvs = [(fields, [args.densus, "run", args.scene, "--backend", args.backend, "--threads", str(args.threads)]
              + fields_args) for fields, fields_args in sets]
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"Scene `{args.scene}`, {args.strain:g} strain units from its start, backend {args.backend}, "
             f"{args.threads} thread(s); command: `/usr/bin/python3 bench/spring_dimer_step.py "
             + " ".join(sys.argv[1:] if argv is None else argv) + "`", "",
             "| ε | t_D | k_dimer | steps per strain unit | CG it. per solve | median dt (t0) | ε / dt = v_max | ⟨η_r⟩ | ⟨λ1⟩ | ⟨aspect deviation⟩ |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for fields, argv in argvs:
        d = out / run_name(fields)
        rc = subprocess.run(argv + ["--out", str(d), "--force"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
        if rc.returncode != 0:
            print(f"spring_dimer_step: {d} failed: {rc.stderr.strip()}", file=sys.stderr)
            return 1
        r = summarise(d)
        eps = fields["integrator.epsilon"]
        lines.append(f"| {eps:g} | {fields.get('dimer.relaxation_time', '–')} | {fields.get('dimer.stiffness', '–')} | "
                     f"{r['steps_per_strain']:.0f} | {r['cg']:.1f} | {r['dt']:.3g} | {eps / r['dt']:.3g} | "
                     f"{r['eta_r']:.4g} | {r['lambda1']:.5g} | {r['aspect']:.4g} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
