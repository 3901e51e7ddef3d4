#!/usr/bin/env python3
"""Markdown table comparing finished runs: steady-state means with correlation-corrected
error bars (python/densus_analysis, blocking), the dimer order parameter and the cost.

Usage: PYTHONPATH=python /usr/bin/python3 bench/compare_runs.py [--transient 5] RUN_DIR ...
"""
import argparse
import json
from pathlib import Path

import numpy as np

from densus_analysis.reader import load_run
from densus_analysis.statistics import describe, steady_mask


def cell(stats):
    return f"{stats.mean:.3g} ± {stats.err:.2g}"


def row(run_dir, transient):
    run = load_run(run_dir)
    mask = steady_mask(run.strain, transient)
    obs = {k: describe(run.observables[k][mask]) for k in ("eta_r", "N1_eta", "N2_eta", "mu_M")}
    lam = "–"
    dev = "–"
    if "dimers/lambda1" in run.series:
        s = run.series["dimers/lambda1"]
        strain = np.interp(s.step, run.step, run.strain)
        lam = cell(describe(s.value[np.abs(strain) >= transient]))
        d = run.series["dimers/aspect_ratio_max_relative_deviation"].value
        dev = f"{100 * np.max(d):.2f} %"
    summary = json.loads((Path(run_dir) / "summary.json").read_text())["values"]
    bond = run.scene_value("dimer.bond", "") if run.scene_value("particles.shape") == "dimer" else "sphere"
    return (f"| {Path(run_dir).name} | {bond} | {run.scene_value('control.value'):g} | "
            + " | ".join(cell(obs[k]) for k in ("eta_r", "N1_eta", "N2_eta", "mu_M"))
            + f" | {lam} | {dev} | {summary['steps_per_strain']:.0f} | {summary['seconds_per_strain']:.0f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--transient", type=float, default=5.0)
    args = parser.parse_args()
    print("| run | bond | τ/σ_r | ⟨η_r⟩ | ⟨N1/(η_f γ̇)⟩ | ⟨N2/(η_f γ̇)⟩ | ⟨μ_M⟩ | ⟨λ1⟩ | max aspect-ratio deviation "
          "| steps per strain | s per strain |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in args.runs:
        print(row(r, args.transient))


if __name__ == "__main__":
    main()
