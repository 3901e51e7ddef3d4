#!/usr/bin/env python3
"""The points of the GPU paper-size sweeps that another committed run has already made.

A GPU sweep of examples/paper_size (spheres.toml, dimers_jamming.toml, ...) covers its whole grid,
so that one command reproduces the set; many of its points were run on the CPU first, with the
same physics and the same seed, so from the same start: one realisation, which the findings count
once (python/densus_analysis/findings.py). Running them again on the GPU spends the card's time on
nothing new. This script lists, for each point of the named GPU sweeps, the finished run (completed
or jammed) under RUNS whose resolved scene (`densus check`) is the same in everything but the
backend, the output and the end strain, and that reached at least the GPU point's end strain.
bench/device/paper_size_sweeps.sh leaves the listed points out.

Usage: /usr/bin/python3 bench/paper_size_repeats.py [--densus build/densus] [--runs runs/paper_size]
           [--out bench/device/paper_size_run_elsewhere.txt] NAME...
"""
import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

# What may differ between two runs of one realisation: where it runs and what it writes.
IGNORED_TABLES = ("backend", "output")
IGNORED_FIELDS = (("integrator", "end_strain"),)


def resolved(densus: str, scene: pathlib.Path) -> dict:
    """{(table, field): text} of `densus check SCENE` (every field resolved)."""
    done = subprocess.run([densus, "check", str(scene)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"paper_size_repeats: `{densus} check {scene}` failed (exit {done.returncode}): "
                         f"{done.stderr.strip()[-300:]}")
    return parse_resolved(done.stdout)


def parse_resolved(text: str) -> dict:
    fields, table = {}, ""
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            table = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        fields[(table, key.strip())] = value.strip()
    return fields


def identity(fields: dict) -> tuple:
    """The fields that make a realisation: the physics, the seed, the integrator's knobs."""
    return tuple(sorted((k, v) for k, v in fields.items()
                        if k[0] not in IGNORED_TABLES and k not in IGNORED_FIELDS))


def finished_runs(runs: pathlib.Path, names: set) -> list:
    """Run folders under RUNS (outside the named sweeps) whose summary says completed or jammed."""
    found = []
    for summary in sorted(runs.glob("*/*/summary.json")):
        if summary.parent.parent.name in names:
            continue
        try:
            status = json.loads(summary.read_text()).get("info", {}).get("status")
        except (OSError, json.JSONDecodeError):
            continue
        if status in ("completed", "jammed") and (summary.parent / "scene.toml").is_file():
            found.append((summary.parent, status))
    return found


def reached_strain(run: pathlib.Path) -> float:
    strain = json.loads((run / "summary.json").read_text()).get("values", {}).get("strain")
    return float(strain) if isinstance(strain, (int, float)) else float("nan")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="+", help="GPU sweeps of examples/paper_size (without .toml)")
    p.add_argument("--densus", default="build/densus")
    p.add_argument("--runs", default="runs/paper_size")
    p.add_argument("--out", default="bench/device/paper_size_run_elsewhere.txt")
    args = p.parse_args(argv)
    if not pathlib.Path(args.densus).is_file():
        print(f"paper_size_repeats: --densus {args.densus}: no such file (build densus first)", file=sys.stderr)
        return 2
    runs = pathlib.Path(args.runs)
    others = {}
    for run, status in finished_runs(runs, set(args.names)):
        fields = resolved(args.densus, run / "scene.toml")
        strain = reached_strain(run)
        others.setdefault(identity(fields), []).append((run, status, strain))
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.names:
            sweep = pathlib.Path("examples/paper_size") / f"{name}.toml"
            if not sweep.is_file():
                print(f"paper_size_repeats: no sweep file {sweep}", file=sys.stderr)
                return 2
            # --slurm writes the point folders without running them.
            done = subprocess.run([args.densus, "sweep", str(sweep), "--out", tmp, "--slurm"],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                print(f"paper_size_repeats: `densus sweep {sweep} --slurm` failed: {done.stderr.strip()[-300:]}",
                      file=sys.stderr)
                return 2
            for point in json.loads((pathlib.Path(tmp) / name / "sweep.json").read_text())["points"]:
                scene = pathlib.Path(tmp) / name / point["directory"] / "scene.toml"
                fields = resolved(args.densus, scene)
                end = float(fields[("integrator", "end_strain")])
                # A jammed run is a finished answer whatever strain it stopped at.
                match = [(r, s, e) for r, s, e in others.get(identity(fields), [])
                         if s == "jammed" or not e < end - 1e-6]
                if match:
                    run, status, strain = match[0]
                    lines.append(f"{name}/{point['directory']}  {run.relative_to(runs)} "
                                 f"({status} at strain {strain:g})")
    header = ("# Points of the GPU paper-size sweeps that a committed run has already made (same resolved\n"
              "# scene but backend and output, same seed, at least the end strain), left out by\n"
              "# bench/device/paper_size_sweeps.sh. Written by bench/paper_size_repeats.py (from\n"
              f"# scripts/paper_size_report.sh); sweeps: {' '.join(args.names)}.\n")
    pathlib.Path(args.out).write_text(header + "".join(line + "\n" for line in lines))
    print(f"{len(lines)} point(s) already run elsewhere -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
