#!/usr/bin/env python3
"""The default scene before and after new defaults: one run with the defaults the accuracy map
started from (bench/accuracy.py BASELINE, given explicitly, so that the run means the same once
the scene files have moved), one with the scene as it is plus the new values not yet in it
(--after), on one backend; then their cost per strain unit and their rheology side by side, each
difference against its combined error bar (blocking, python/densus_analysis).

Usage: /usr/bin/python3 bench/defaults_before_after.py OUT [--backend cpu|cuda] [--threads 2]
         [--scene scenes/default.toml] [--set KEY=VALUE ...] [--after KEY=VALUE ...]
         [--transient 1] [--densus build/densus] [--force] [--run-only | --analyse-only]
Writes OUT/before, OUT/after (the runs) and OUT/before_after.md (the table, also printed).
--run-only runs both and writes no table (a GPU host without h5py: bench/device/
default_scene_before_after.sh); --analyse-only then writes the table here from OUT/before and
OUT/after, running nothing (the same --set, --after and --scene name the runs in its header).
Exit 0 once both runs have finished and the table is written (its last line says whether the
rheology agrees), 2 for bad input (every field checked by `densus check` first; nothing run),
1 if a run failed.
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))
sys.path.insert(0, str(ROOT / "bench"))

import accuracy  # noqa: E402  (the map's baseline, observables, significance and run analysis)

SIGNIFICANCE = accuracy.SIGNIFICANCE


def key_values(items, field: str) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{field}: '{item}' is not KEY=VALUE (e.g. solver.tolerance=1e-4)")
        out[key] = value
    return out


def before_sets(shape: str) -> dict:
    """The map's baseline as explicit fields (dimer fields only for a dimer scene)."""
    return {k: accuracy.toml_value(v) for k, v in accuracy.BASELINE.items()
            if shape == "dimer" or k not in accuracy.DIMER_KEYS}


def scene_shape(scene: Path) -> str:
    import tomllib

    with scene.open("rb") as f:
        return tomllib.load(f).get("particles", {}).get("shape", "sphere")


def set_args(sets: dict) -> list:
    return [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]


def check(args, name: str, sets: dict) -> None:
    """`densus check` of a run's fields before anything runs: a bad field fails with densus's
    own message (naming it) and nothing written."""
    done = subprocess.run([args.densus, "check", str(args.scene), "--set", f"backend.name={args.backend}"]
                          + set_args(sets), capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"the {name} run's fields: {done.stderr.strip()}")


def run(args, name: str, sets: dict) -> Path:
    out = Path(args.out) / name
    argv = [args.densus, "run", str(args.scene), "--out", str(out), "--backend", args.backend,
            "--threads", str(args.threads)] + set_args(sets)
    if args.force:
        argv.append("--force")
    print("#", " ".join(argv), flush=True)
    done = subprocess.run(argv)
    if done.returncode != 0:
        raise RuntimeError(f"the {name} run ended with exit code {done.returncode} (its log: {out}/run.log)")
    return out


def measure(run_dir: Path, transient: float) -> dict:
    """The driver's analysis of one run (accuracy.analyse_run): cost columns and, per observable
    the run has, (mean, error bar)."""
    r = accuracy.analyse_run(run_dir, transient)
    if r is None:
        raise RuntimeError(f"{run_dir}: not a completed run")
    row = {k: r[k] for k in ("seconds_per_strain", "steps_per_strain", "cg_iterations_per_solve")}
    for name, _ in accuracy.OBSERVABLES:
        if f"{name}_mean" in r:
            row[name] = (r[f"{name}_mean"], r[f"{name}_err"])
    return row


def where_it_ran(run_dir: Path) -> str:
    """The backend, its host threads and the card of a run, from its own summary.json (a table
    written here of runs made on a GPU host says where they ran)."""
    import json

    summary = json.loads((run_dir / "summary.json").read_text())
    info, threads = summary.get("info", {}), summary.get("values", {}).get("threads", "?")
    backend = info.get("backend", "?")
    card = f", {info['gpu_name']}" if backend == "cuda" and info.get("gpu_name") else ""
    threads = f"{threads:g}" if isinstance(threads, (int, float)) else threads
    return f"backend {backend} ({threads} thread(s){card})"


def table(before: dict, after: dict, header: str) -> tuple[list, bool]:
    names = [(n, t) for n, t in accuracy.OBSERVABLES if n in before and n in after]
    lines = [header, "", "| | s per strain | steps per strain | CG it. per solve | "
             + " | ".join(f"⟨{t}⟩" for _, t in names) + " |", "|---" * (4 + len(names)) + "|"]
    for label, r in (("before", before), ("after", after)):
        lines.append(f"| {label} | {r['seconds_per_strain']:.4g} | {r['steps_per_strain']:.0f} | "
                     f"{r['cg_iterations_per_solve']:.1f} | "
                     + " | ".join(f"{r[n][0]:.4g} ± {r[n][1]:.2g}" for n, _ in names) + " |")
    agree = True
    cells = []
    for n, _ in names:
        d = after[n][0] - before[n][0]
        comb = math.hypot(after[n][1], before[n][1])
        within = abs(d) <= SIGNIFICANCE * comb
        agree = agree and within
        cells.append(f"{d:+.3g} ± {comb:.2g}" + ("" if within else " **differs**"))
    ratio = after["seconds_per_strain"] / before["seconds_per_strain"]
    lines.append(f"| after − before | ×{ratio:.3g} | ×{after['steps_per_strain'] / before['steps_per_strain']:.3g} | "
                 f"×{after['cg_iterations_per_solve'] / max(before['cg_iterations_per_solve'], 1e-300):.3g} | "
                 + " | ".join(cells) + " |")
    lines += ["", f"Cost after / before: {ratio:.3g} (wall time per strain unit, each run alone). Rheology: "
              + ("every difference within " if agree else "a difference beyond ")
              + f"{SIGNIFICANCE:g} combined error bars."]
    return lines, agree


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out")
    p.add_argument("--backend", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--scene", type=Path, default=ROOT / "scenes" / "default.toml")
    # extend, not store: a repeated flag adds its fields (`--after a=1 --after b=2` keeps both)
    p.add_argument("--set", nargs="+", action="extend", default=[], dest="common", help="fields of both runs")
    p.add_argument("--after", nargs="+", action="extend", default=[],
                   help="the new defaults not yet in the scene")
    p.add_argument("--transient", type=float, default=1.0, help="strain discarded at the start")
    p.add_argument("--densus", default=str(ROOT / "build" / "densus"))
    p.add_argument("--force", action="store_true", help="replace OUT/before and OUT/after")
    stage = p.add_mutually_exclusive_group()
    stage.add_argument("--run-only", action="store_true", help="run both, write no table")
    stage.add_argument("--analyse-only", action="store_true",
                       help="the table from OUT/before and OUT/after, run nothing")
    args = p.parse_args(argv)
    try:
        common = key_values(args.common, "--set")
        after = key_values(args.after, "--after")
        if not args.scene.is_file():
            raise ValueError(f"--scene: {args.scene}: no such file")
        if args.threads < 1:
            raise ValueError(f"--threads: {args.threads}: at least 1")
        if not args.transient >= 0:
            raise ValueError(f"--transient: {args.transient}: a strain of at least 0")
        written = ("before_after.md",) if args.analyse_only else ("before", "after", "before_after.md")
        for name in written:
            if (Path(args.out) / name).exists() and not args.force:
                raise ValueError(f"{Path(args.out) / name} exists (--force replaces it)")
        if args.analyse_only:
            for name in ("before", "after"):
                if not (Path(args.out) / name / "summary.json").is_file():
                    raise ValueError(f"--analyse-only: {Path(args.out) / name}: no finished run there "
                                     "(its summary.json is missing)")
    except ValueError as e:
        print(f"defaults_before_after.py: error: {e}", file=sys.stderr)
        return 2
    before = {**before_sets(scene_shape(args.scene)), **common}
    dirs = {name: Path(args.out) / name for name in ("before", "after")}
    if not args.analyse_only:
        try:
            check(args, "before", before)
            check(args, "after", {**common, **after})
        except ValueError as e:
            print(f"defaults_before_after.py: error: {e}", file=sys.stderr)
            return 2
        try:
            dirs = {"before": run(args, "before", before), "after": run(args, "after", {**common, **after})}
        except RuntimeError as e:
            print(f"defaults_before_after.py: {e}", file=sys.stderr)
            return 1
        if args.run_only:
            print(f"# both runs finished in {args.out}; the table: the same command with --analyse-only")
            return 0
    try:
        rows = {k: measure(d, args.transient) for k, d in dirs.items()}
    except RuntimeError as e:
        print(f"defaults_before_after.py: error: {e}", file=sys.stderr)
        return 2
    header = (f"Default scene `{args.scene.relative_to(ROOT) if args.scene.is_relative_to(ROOT) else args.scene}`, "
              f"{where_it_ran(dirs['before'])}, first {args.transient:g} strain units "
              f"discarded. Before: " + " ".join(f"{k}={v}" for k, v in before.items())
              + ". After: the scene" + (" with " + " ".join(f"{k}={v}" for k, v in {**common, **after}.items())
                                        if common or after else "") + ".")
    lines, _ = table(rows["before"], rows["after"], header)
    text = "\n".join(lines) + "\n"
    (Path(args.out) / "before_after.md").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
