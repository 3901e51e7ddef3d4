#!/usr/bin/env python3
"""What accuracy costs in time: one knob at a time against a tight reference.

For each state point (shape, phi, tau/sigma_r) the driver

1. shears a random start at the baseline settings for `preshear` strain units (one run,
   `<out>/<point>/start`) and takes its final configuration as the common start of all runs
   of that point, so that every setting starts from the same sheared state;
2. runs the tight reference setting, the baseline (the scene files' defaults) and, around the
   baseline, one knob changed at a time (`densus run SCENE --set ... --out DIR --threads N`,
   one directory per run, restartable: a completed run is not run again);
3. reads summary.json (wall seconds, steps, CG iterations per solve) and trajectory.h5 (eta_r,
   N1/(eta_f gamma_dot), N2/(eta_f gamma_dot), lambda1 for dimers), discards `transient`
   strain units, and takes the mean with the correlation-corrected error bar of
   python/densus_analysis (`ERROR_METHOD`: blocking where it finds its plateau, else the larger
   of blocking and Sokal's integrated correlation time);
4. reports each setting's difference from the reference with the combined error bar
   sqrt(err_setting^2 + err_reference^2); |difference| <= 2 x combined is called noise. The
   paired error (the same estimator on the record-by-record difference, both runs start from the same
   configuration) is given as well;
5. runs bench_velocity_error (per-step velocity error of the solver settings against a cold
   1e-12 solve at the same configuration);
6. writes the CSV, the Pareto plots (error against wall time per strain unit, one panel per
   observable) and a Markdown report.

`--scaling` measures time per step against N with bench_throughput instead.

Usage (from the repository root, system interpreter for h5py/matplotlib):

    /usr/bin/python3 bench/accuracy.py --reduced                 # 2 CPU cores, < 20 min
    /usr/bin/python3 bench/accuracy.py --full --backend cuda      # the H100 version
    /usr/bin/python3 bench/accuracy.py --reduced --dry-run        # print the runs only
    /usr/bin/python3 bench/accuracy.py --scaling --sizes 1000,10000,100000
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

import numpy as np  # noqa: E402

# --------------------------------------------------------------------------------------------
# State points and settings


@dataclass(frozen=True)
class Point:
    shape: str  # "sphere" or "dimer"
    phi: float
    tau: float
    alpha: float = 1.5  # dimers: the aspect ratio

    @property
    def name(self) -> str:
        shape = self.shape if self.shape == "sphere" or self.alpha == 1.5 else f"dimer{self.alpha:g}"
        return f"{shape}_phi{self.phi:.2f}_tau{self.tau:g}"

    @property
    def scene(self) -> str:
        return "scenes/default.toml" if self.shape == "sphere" else "scenes/dimers_alpha15_phi050.toml"


ALL_POINTS = [Point(s, p, t) for s in ("sphere", "dimer") for p in (0.45, 0.56) for t in (0.2, 1, 10, 100)]
# The full map at the paper's size: spheres on both branches and across thickening, dimers of the
# paper's two largest aspect ratios below and above thickening.
FULL_POINTS = ([Point("sphere", p, t) for p in (0.45, 0.50, 0.56) for t in (0.3, 3, 30)]
               + [Point("dimer", 0.50, t, a) for a in (1.5, 2.0) for t in (1, 100)])

# Baseline: the defaults of the scene files (scenes/default.toml, scenes/dimers_alpha15_phi050.toml).
BASELINE = {
    "solver.tolerance": 1e-7,
    "solver.warm_start": True,
    "integrator.epsilon": 1e-3,
    "lubrication.range": 0.2,
    "lubrication.roughness": 0.01,
    "contact.kn": 5000.0,
    "contact.kt": 2500.0,
    "dimer.stiffness": 1e4,
    "dimer.bond": "spring",
    "dimer.relaxation_time": 0.0,
    "solver.resistance": "stored",
    "solver.preconditioner": "block_jacobi",
}
DIMER_KEYS = ("dimer.stiffness", "dimer.bond", "dimer.relaxation_time")


@dataclass
class Setting:
    knob: str  # family: reference, baseline, tolerance, warm_start, epsilon, ...
    label: str  # short unique label within a point
    overrides: dict  # scene key -> value, on top of the baseline
    cuda_only: bool = False
    dimer_only: bool = False
    sphere_only: bool = False


@dataclass
class Plan:
    mode: str
    count_spheres: int  # particles.count for spheres
    count_dimers: int  # particles.count for dimers (number of dimers)
    preshear: float
    strain: float  # strain of every measured run
    transient: float  # discarded at the start of each measured run
    interval: float  # output.interval
    reference: dict
    tolerances: list
    epsilons: list
    ranges: list
    roughness: list
    stiffness_factors: list
    points: list
    velocity_tolerances: list
    velocity_samples: int
    # Independent starts per point (point name -> count; 1 where absent): replica k preshears on
    # from replica k-1's start, and every setting runs again from it. Where one start's strain
    # does not resolve what the map is to resolve ("What the map resolves").
    replicas: dict = field(default_factory=dict)
    # Where a point's further starts run a shorter list (point name -> labels besides the
    # reference, the baseline and the candidate): the settings a default may be chosen from,
    # where resolving every knob would take many more starts than the defaults need.
    replica_settings: dict = field(default_factory=dict)
    # Spring dimers' bond dashpot relaxation times t_D (dimer.relaxation_time, t0): the paper's way
    # to keep a stiff bond from setting the step (its springs' explicit stable step, ACCURACY.md).
    dashpots: list = field(default_factory=list)
    # A point where the whole list costs more than it can tell (point name -> DearPoint): only
    # the settings that could become a cheaper default, for a strain of its own.
    dear: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DearPoint:
    settings: tuple  # the labels run here besides the reference and the baseline
    why: str  # one line for the report
    strain: float | None = None  # of every measured run here, in place of Plan.strain


# The settings that could become a cheaper default: those that cost less than the baseline (the
# CG tolerances above it, the larger epsilons, mixed precision, the softer stiffnesses: every
# point measured so far, bench/ACCURACY.md) and the bond model a user of dimers picks.
CHEAPER_SETTINGS = ("tol=1e-03", "tol=1e-04", "tol=1e-05", "tol=1e-06", "eps=0.005", "eps=0.002",
                    "k_contact x0.5", "k_dimer x0.5", "t_D=0.001", "t_D=0.01", "bond=rigid",
                    "precision=mixed")


# The dimers' further starts: of those, the ones that can still become a dimer default at the first
# dimer point (alpha = 1.5, tau/sigma_r = 1, whole): epsilon buys spring dimers no steps (the bonds
# set the step), the softer contacts and bonds moved eta_r there, so they are left out.
DIMER_REPLICA_SETTINGS = ("tol=1e-03", "tol=1e-04", "tol=1e-05", "tol=1e-06", "t_D=0.001", "t_D=0.01",
                          "bond=rigid", "precision=mixed")


def make_plan(mode: str) -> Plan:
    if mode == "full":
        return Plan(
            mode="full",
            count_spheres=1000,
            count_dimers=500,
            preshear=3.0,
            strain=10.0,
            transient=1.0,
            interval=0.02,
            reference={"solver.tolerance": 1e-10, "integrator.epsilon": 2.5e-4},
            tolerances=[1e-3, 1e-4, 1e-5, 1e-6, 1e-8],
            epsilons=[5e-3, 2e-3, 5e-4],
            ranges=[0.05, 0.5],
            roughness=[0.005, 0.02],
            stiffness_factors=[0.5, 2.0],
            # 2-6x fewer steps than t_D = 0 at alpha = 1.5, tau/sigma_r = 1 and alpha = 2,
            # tau/sigma_r = 100 in short CPU runs, eta_r unchanged there (ACCURACY.md).
            dashpots=[1e-3, 1e-2],
            points=list(FULL_POINTS),
            velocity_tolerances=[1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10],
            velocity_samples=10,
            # From "What the map resolves" after one start: where 2 combined error bars of eta_r
            # exceeded 3 % (bench/ACCURACY.md), the replicas that bring them under it.
            # The alpha = 1.5 dimers resolve 4.9 % (tau/sigma_r = 1) and 5.1 % (100) from one start
            # (2.7 % and 4.5 % by the paired error): three starts bring the combined error under 3 %
            # (at tau/sigma_r = 1 they did: 2.6 %, 4.0 % with the error bars revised, 1.4 % paired).
            # The alpha = 2 dimers at tau/sigma_r = 1 resolve 6.9 % (4.8 % paired) from one start:
            # four starts for 3 % by the paired error.
            replicas={"sphere_phi0.45_tau30": 2, "sphere_phi0.50_tau3": 2, "sphere_phi0.50_tau30": 3,
                      "sphere_phi0.56_tau3": 4, "sphere_phi0.56_tau30": 9, "dimer_phi0.50_tau1": 3,
                      "dimer_phi0.50_tau100": 3, "dimer2_phi0.50_tau1": 4},
            # phi = 0.56, tau/sigma_r = 30 (eta_r = 230, thickened) resolves 8.9 % in eta_r per start:
            # nine starts of the whole list would be 3.3 card-hours, so its further starts run only the
            # settings a default may be chosen from (1.0 card-hour); so do the dimers' (0.4
            # card-hours for two starts at each of the two alpha = 1.5 points, about 0.3 for three
            # at alpha = 2, tau/sigma_r = 1).
            replica_settings={"sphere_phi0.56_tau30": CHEAPER_SETTINGS, "dimer_phi0.50_tau1": DIMER_REPLICA_SETTINGS,
                              "dimer_phi0.50_tau100": DIMER_REPLICA_SETTINGS,
                              "dimer2_phi0.50_tau1": DIMER_REPLICA_SETTINGS},
            # 168 000 steps per strain unit at the baseline (4-5 times the next point), 60 % of the
            # map's card time, and 2 combined error bars of about 15 % in eta_r from one start of 10
            # strain units (22 % from 5): here the map only checks that no cheaper default breaks
            # the hardest case, for which 5 strain units do (the paired error, of the same start,
            # is smallest early).
            dear={"dimer2_phi0.50_tau100": DearPoint(
                settings=CHEAPER_SETTINGS, strain=5.0,
                why="the dearest point (168 000 steps per strain unit at the baseline; about 22 % in "
                    "eta_r resolved per start of 5 strain units) runs 5 strain units of the reference, "
                    "the baseline and the settings cheaper than the baseline")},
        )
    if mode == "reduced":
        return Plan(
            mode="reduced",
            count_spheres=100,
            count_dimers=50,
            preshear=1.0,
            strain=1.2,
            transient=0.2,
            interval=0.01,
            reference={"solver.tolerance": 1e-10, "integrator.epsilon": 2.5e-4},
            tolerances=[1e-4, 1e-5, 1e-6, 1e-8],
            epsilons=[5e-3, 2e-3, 5e-4],
            ranges=[0.05, 0.5],
            roughness=[0.005, 0.02],
            stiffness_factors=[0.5, 2.0],
            points=[Point("sphere", 0.45, 1), Point("sphere", 0.56, 10), Point("dimer", 0.45, 1)],
            velocity_tolerances=[1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10],
            velocity_samples=5,
        )
    raise ValueError(mode)


def strain_at(plan: Plan, point: str) -> float:
    """The strain of a measured run at the point (a dear point's own, else the plan's)."""
    dear = plan.dear.get(point)
    return dear.strain if dear is not None and dear.strain is not None else plan.strain


def settings_of(plan: Plan, candidate: dict | None = None, point: str | None = None, replica: int = 1) -> list:
    """The settings of a point (of every point where `point` is None or not one of plan.dear),
    in its start `replica` (a further start of a point in plan.replica_settings: that list);
    `candidate`: the overrides of the chosen defaults together (candidate_defaults, saved as
    CANDIDATE_FILE), run once per point as the setting 'candidate'."""
    s = all_settings(plan, candidate)
    for keep in (getattr(plan.dear.get(point), "settings", None),
                 plan.replica_settings.get(point) if replica > 1 else None):
        if keep is not None:
            s = [x for x in s if x.label in keep or x.knob in ("reference", "baseline", "candidate")]
    return s


def all_settings(plan: Plan, candidate: dict | None) -> list:
    s = [Setting("reference", "reference", dict(plan.reference)), Setting("baseline", "baseline", {})]
    for t in plan.tolerances:
        s.append(Setting("tolerance", f"tol={t:.0e}", {"solver.tolerance": t}))
    s.append(Setting("warm_start", "warm_start=off", {"solver.warm_start": False}))
    for e in plan.epsilons:
        s.append(Setting("epsilon", f"eps={e:g}", {"integrator.epsilon": e}))
    for h in plan.ranges:
        s.append(Setting("h_lub", f"h_lub={h:g}", {"lubrication.range": h}))
    for d in plan.roughness:
        s.append(Setting("delta", f"delta={d:g}", {"lubrication.roughness": d}))
    for f in plan.stiffness_factors:
        s.append(Setting("contact_stiffness", f"k_contact x{f:g}",
                         {"contact.kn": BASELINE["contact.kn"] * f, "contact.kt": BASELINE["contact.kt"] * f}))
    for f in plan.stiffness_factors:
        s.append(Setting("dimer_stiffness", f"k_dimer x{f:g}", {"dimer.stiffness": BASELINE["dimer.stiffness"] * f},
                         dimer_only=True))
    for t in plan.dashpots:
        s.append(Setting("dimer_dashpot", f"t_D={t:g}", {"dimer.relaxation_time": t}, dimer_only=True))
    s.append(Setting("resistance", "resistance=recompute", {"solver.resistance": "recompute"}))
    s.append(Setting("preconditioner", "preconditioner=jacobi", {"solver.preconditioner": "jacobi"}))
    s.append(Setting("bond", "bond=rigid", {"dimer.bond": "rigid"}, dimer_only=True))
    s.append(Setting("precision", "precision=mixed", {"solver.precision": "mixed"}, cuda_only=True))
    # The presets whose knobs no other setting moves together: their own run, so that the map
    # gives each preset's cost and largest error (docs/scenes.md). Never a default (not in
    # CHOSEN_KNOBS). The spheres' standard is tol=1e-03 and precise the reference.
    for label, overrides in MAPPED_PRESETS["sphere"].items():
        s.append(Setting("preset", f"preset {label}", dict(overrides), sphere_only=True))
    if candidate:
        s.append(Setting("candidate", "candidate", dict(candidate),
                         cuda_only="solver.precision" in candidate))
    return s


# The presets of src/core/accuracy_presets.cpp that the map runs as settings of their own, per
# shape (a ctest checks them against `densus check` of a scene naming the preset).
MAPPED_PRESETS = {"sphere": {"draft": {"solver.tolerance": 1e-3, "integrator.epsilon": 5e-3}}}


# In the map's run folder: the chosen defaults' overrides, one set per shape ({"sphere":
# {"overrides": ..., "choices": ...}, "dimer": ...}), since each shape's scene has its own.
CANDIDATE_FILE = "candidate.json"
SHAPES = ("sphere", "dimer")


def saved_candidates(out: Path) -> dict:
    """{shape: {"overrides": ..., "choices": ...}} of CANDIDATE_FILE, {} without one; a file of
    one set for every shape ({"overrides": ...}, the first format) gives it to both."""
    f = Path(out) / CANDIDATE_FILE
    saved = json.loads(f.read_text()) if f.exists() else {}
    return {shape: saved for shape in SHAPES} if "overrides" in saved else saved


def saved_candidate(out: Path) -> dict | None:
    """{shape: overrides} of the saved candidate, None without one."""
    saved = saved_candidates(out)
    return {shape: v["overrides"] for shape, v in saved.items()} if saved else None


# --------------------------------------------------------------------------------------------
# Command lines


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


@dataclass
class Job:
    point: Point
    setting: Setting | None  # None: the preshear run
    out: Path
    argv: list
    after: list = field(default_factory=list)  # jobs that must finish first
    replica: int = 1  # which of the point's independent starts it runs from


def common_sets(plan: Plan, point: Point, backend: str) -> dict:
    count = plan.count_spheres if point.shape == "sphere" else plan.count_dimers
    sets = {
        "particles.count": count,
        "particles.phi": point.phi,
        "control.mode": "stress",
        "control.value": float(point.tau),
        "output.interval": plan.interval,
        "output.particles_interval": 0.0,
        "output.log_interval": 1e9 if plan.mode == "reduced" else 1.0,
    }
    if point.shape == "dimer":
        sets["particles.aspect_ratio"] = point.alpha
    if backend != "cpu":
        sets["backend.name"] = backend
    return sets


def baseline_sets(plan: Plan, point: Point, backend: str) -> dict:
    """The point's fields and the baseline knobs (the dimer knobs for dimers only)."""
    base = {**common_sets(plan, point, backend), **BASELINE}
    if point.shape == "sphere":
        for k in DIMER_KEYS:
            base.pop(k)
    return base


def densus_argv(densus: str, point: Point, sets: dict, out: Path, threads: int) -> list:
    argv = [densus, "run", point.scene]
    for k, v in sets.items():
        argv += ["--set", f"{k}={toml_value(v)}"]
    argv += ["--out", str(out), "--threads", str(threads), "--force"]
    return argv


def plan_jobs(plan: Plan, args, backend_keys: set) -> tuple:
    jobs, skipped = [], []
    out = Path(args.out)
    for point, replica, previous in ((p, k, None if k == 1 else replica_dir(p, k - 1))
                                     for p in plan.points for k in range(1, plan.replicas.get(p.name, 1) + 1)):
        pdir = out / replica_dir(point, replica)
        start = pdir / "start"
        base = baseline_sets(plan, point, args.backend)
        pre_sets = {**base, "integrator.end_strain": plan.preshear}
        after = []
        if previous is not None:  # sheared on from the previous replica's start
            pre_sets["particles.configuration"] = str(out / previous / "start" / "final.conf")
            after = [next(j for j in jobs if j.out == out / previous / "start")]
        pre = Job(point, None, start, densus_argv(args.densus, point, pre_sets, start, args.threads), after,
                  replica)
        jobs.append(pre)
        settings = settings_of(plan, (saved_candidate(out) or {}).get(point.shape), point.name, replica)
        for s in settings:
            if s.knob == "candidate" and point.shape != "dimer":  # the dimer keys are the dimers' only
                s = Setting(s.knob, s.label, {k: v for k, v in s.overrides.items() if k not in DIMER_KEYS},
                            s.cuda_only)
            if s.knob == "candidate" and same_as_candidate(settings, s.overrides) is not None:
                continue  # one mapped setting (the baseline, or one knob moved): its runs are the check
            if s.cuda_only and args.backend != "cuda":
                if replica == 1:  # said once per point, not per replica
                    skipped.append((point, s, "CUDA backend only"))
                continue
            if (s.dimer_only and point.shape != "dimer") or (s.sphere_only and point.shape == "dimer"):
                continue
            missing = [k for k in s.overrides if k not in backend_keys]
            if missing:
                if replica == 1:
                    skipped.append((point, s, f"scene key {', '.join(missing)} not in this densus build"))
                continue
            sets = {**base, **s.overrides, "integrator.end_strain": strain_at(plan, point.name),
                    "particles.configuration": str(start / "final.conf")}
            d = pdir / slug(s.label)
            jobs.append(Job(point, s, d, densus_argv(args.densus, point, sets, d, args.threads), [pre], replica))
    return jobs, skipped


def same_as_candidate(settings: list, overrides: dict):
    """The mapped setting (not the reference) whose overrides are the candidate's, else None: a
    candidate that moves no knob is the baseline, one that moves a single knob is that knob's
    setting, and their runs are then the combined check (a second run would repeat them)."""
    return next((x for x in settings if x.knob not in ("reference", "candidate") and x.overrides == overrides),
                None)


def parse_replicas(text: str, points: list) -> dict:
    """'NAME=K,NAME=K' -> {NAME: K} for points of the plan, K >= 1; ValueError naming what is wrong."""
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, sep, count = item.partition("=")
        if not sep:
            raise ValueError(f"'{item}' is not NAME=K (e.g. {points[0] if points else 'sphere_phi0.45_tau1'}=2)")
        if name not in points:
            raise ValueError(f"'{name}' is not a point of this plan ({', '.join(points)})")
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"{name}={count}: the number of starts is a whole number of at least 1")
        out[name] = int(count)
    return out


def replica_dir(point: Point, replica: int) -> str:
    """A replica's folder beside the point's own (two levels, as the device scripts expect)."""
    return point.name if replica == 1 else f"{point.name}_r{replica}"


def slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", label).strip("_")


def scene_keys(densus: str) -> set:
    """Every `table.key` that this densus build accepts (from `densus check` of an empty scene)."""
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        path = f.name
    try:
        text = subprocess.run([densus, "check", path], capture_output=True, text=True, check=True).stdout
    finally:
        os.unlink(path)
    keys, table = set(), None
    for line in text.splitlines():
        m = re.match(r"^\s*\[([A-Za-z_.]+)\]\s*$", line)
        if m:
            table = m.group(1)
            continue
        m = re.match(r"^\s*([A-Za-z_]+)\s*=", line)
        if m and table:
            keys.add(f"{table}.{m.group(1)}")
    return keys


# --------------------------------------------------------------------------------------------
# Running


def completed(out: Path) -> bool:
    try:
        return json.loads((out / "summary.json").read_text())["info"]["status"] == "completed"
    except (OSError, ValueError, KeyError):
        return False


def run_jobs(jobs: list, parallel: int, log) -> None:
    """Runs the jobs, at most `parallel` at a time, preshear runs first (replica by replica);
    completed ones are kept."""
    done = {id(j): completed(j.out) for j in jobs}

    def run(job: Job) -> None:
        if done[id(job)]:
            log(f"  kept {job.out}")
            return
        if any(not completed(a.out) for a in job.after):
            log(f"  skip {job.out}: its start run did not complete")
            return
        job.out.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        with open(str(job.out) + ".log", "w") as f:
            proc = subprocess.Popen(job.argv, stdout=f, stderr=subprocess.STDOUT)
            _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
        rc, wall = proc.returncode, time.time() - t0
        if rc == 0:
            # CPU time of the process (user + system): what the run costs on an idle core,
            # whatever else the machine was doing.
            (job.out / "cost.json").write_text(json.dumps(
                {"cpu_seconds": usage.ru_utime + usage.ru_stime, "wall_seconds": wall,
                 "max_rss_kib": usage.ru_maxrss}))
        log(f"  {'done' if rc == 0 else f'FAILED (rc {rc})'} {job.out} in {wall:.0f} s")

    first = [j for j in jobs if j.setting is None]
    rest = [j for j in jobs if j.setting is not None]
    # Longest first (the reference and the small-epsilon runs), so that the pool drains evenly.
    rest.sort(key=lambda j: -cost_weight(j.setting))
    for replica in sorted({j.replica for j in first}):  # a further replica's start shears on from the one before
        with ThreadPoolExecutor(max_workers=parallel) as pool:
            list(pool.map(run, [j for j in first if j.replica == replica]))
    with ThreadPoolExecutor(max_workers=parallel) as pool:
        list(pool.map(run, rest))


def export_run_dirs(jobs: list, out: Path, log) -> None:
    """Writes each run's scene, resolved by `densus check`, into its directory, for `densus sweep
    --run-dirs` (on a GPU host: one process runs 16 at once, checkpoints them on SIGTERM, and the
    same command continues them). The start configuration is written relative to the scene
    (../start/final.conf: it need not exist yet, and the folder can move between machines).
    The directories not yet completed are listed, relative to the repository root, in
    run_dirs_start.txt (the preshear runs, first) and run_dirs_settings.txt under `out` (in
    pool_order)."""
    lists = {"start": [], "settings": []}
    scenes = []
    for job in jobs:
        if completed(job.out):
            continue
        densus, _, scene, *rest = job.argv
        check = [densus, "check", scene]
        k = 0
        while k < len(rest):
            if rest[k] == "--set" and not rest[k + 1].startswith("particles.configuration="):
                check += rest[k:k + 2]
            k += 2 if rest[k] in ("--set", "--out", "--threads") else 1
        check += ["--set", "output.checkpoint_interval=1.0"]
        checked = subprocess.run(check, capture_output=True, text=True)
        if checked.returncode != 0:
            raise SystemExit(f"{job.out}: densus check refused the run's scene: {checked.stderr.strip()}")
        text = checked.stdout
        conf = next((a.split("=", 1)[1].strip('"') for a in rest if a.startswith("particles.configuration=")), None)
        if conf is not None:  # relative to the scene: ../start/final.conf for a setting
            empty = 'configuration = ""\n'
            if text.count(empty) != 1:
                raise RuntimeError(f"{job.out}: densus check printed no single empty configuration line")
            text = text.replace(empty, f'configuration = "{os.path.relpath(conf, job.out)}"\n')
        refuse_changed_scene_of_started_run(job.out, text)
        scenes.append((job, text))
    for job, text in scenes:  # every scene checked first: a refusal leaves nothing rewritten
        job.out.mkdir(parents=True, exist_ok=True)
        (job.out / "scene.toml").write_text(text)
        lists["start" if job.setting is None else "settings"].append(job)
    remove_unplanned_run_dirs(jobs, log)
    rate = {j.point: run_progress(j.out)[2] or 0.0 for j in jobs if j.setting is None and j.replica == 1}
    lists["settings"] = pool_order(lists["settings"], lambda j: rate.get(j.point, 0.0) * cost_weight(j.setting))
    lists = {name: [str(j.out) for j in js] for name, js in lists.items()}
    for name, dirs in lists.items():
        (out / f"run_dirs_{name}.txt").write_text("".join(d + "\n" for d in dirs))
    log(f"# wrote the scenes of {sum(map(len, lists.values()))} runs not yet completed "
        f"({len(lists['start'])} preshear) and {out}/run_dirs_{{start,settings}}.txt")


def refuse_changed_scene_of_started_run(out: Path, text: str) -> None:
    """A run that has started (a checkpoint or a summary beside its scene) continues from its
    checkpoint: a plan that has changed its scene since must not rewrite it under the run."""
    scene = out / "scene.toml"
    started = (out / "checkpoint.bin").exists() or (out / "summary.json").exists()
    if started and scene.exists() and scene.read_text() != text:
        raise SystemExit(f"{out}: started with another scene than the plan's now; remove the folder to "
                         "run it again from its start with the plan's")


def unplanned_run_dirs(jobs: list) -> list:
    """Run folders beside the planned ones (in the points' and replicas' folders) that no job
    names: settings a plan has dropped since an earlier export."""
    planned = {j.out for j in jobs}
    return sorted(d for parent in {j.out.parent for j in jobs} if parent.is_dir()
                  for d in parent.iterdir() if d.is_dir() and d not in planned)


def remove_unplanned_run_dirs(jobs: list, log) -> None:
    """Removes what an earlier export wrote for a setting the plan no longer has, if it never
    started (nothing but its scene.toml); one that has run is kept and said."""
    for stale in unplanned_run_dirs(jobs):
        if [f.name for f in stale.iterdir()] == ["scene.toml"]:
            shutil.rmtree(stale)
            log(f"# removed {stale}: no longer planned, never started")
        else:
            log(f"# kept {stale}: no longer planned, but it has run (the analysis leaves it out)")


def pool_order(jobs: list, steps, critical: float = 1.5) -> list:
    """The order in which a pool of concurrent runs takes the settings (`steps(job)`: its
    expected steps per strain unit). First the map's critical path: runs longer than `critical`
    times the longest point's median run (the tight reference of the dearest point runs for
    days of a shared card and must start at once), longest first; then the points by what they
    need in all, cheapest first, so that calls deliver whole points (and their resolution)
    early instead of a share of every point; the spheres' points before the dimers' (the
    defaults are chosen per shape, and the default scene is of spheres: its choice comes first);
    within a point, longest first."""
    by_point = {}
    for j in jobs:
        by_point.setdefault(j.point, []).append(j)
    if not jobs:
        return []
    median = max(float(np.median([steps(j) for j in js])) for js in by_point.values())
    first = sorted((j for j in jobs if steps(j) > critical * median), key=lambda j: -steps(j))
    total = {p: sum(steps(j) for j in js if j not in first) for p, js in by_point.items()}
    rest = sorted((j for j in jobs if j not in first),
                  key=lambda j: (j.point.shape != "sphere", total[j.point], -steps(j)))
    return first + rest


def cost_weight(s: Setting) -> float:
    eps = s.overrides.get("integrator.epsilon", BASELINE["integrator.epsilon"])
    return BASELINE["integrator.epsilon"] / eps


# --------------------------------------------------------------------------------------------
# Analysis

OBSERVABLES = [("eta_r", "η_r"), ("N1_eta", "N1/(η_f γ̇)"), ("N2_eta", "N2/(η_f γ̇)"), ("mu_M", "μ_M"),
               ("lambda1", "λ1"), ("aspect_dev", "aspect-ratio deviation")]
# Dimer observables, of their own elements: the order parameter and (spring bonds) the largest
# relative deviation of a dimer's aspect ratio from its rest value, per record.
DIMER_SERIES = {"lambda1": "dimers/lambda1", "aspect_dev": "dimers/aspect_ratio_max_relative_deviation"}
SIGNIFICANCE = 2.0  # |difference| > 2 combined error bars: an effect; otherwise noise
# Over a setting's comparisons at every point (13 points x 4-6 observables), one at two error bars
# is expected by chance in about 1 of 22: a knob's verdict counts only the differences that
# Holm's step-down test keeps at this family-wise error rate (valid however the observables
# correlate), so that "keep the default" rests on an effect, not on the number of comparisons.
FAMILY_ALPHA = 0.05


def series_of(run, name):
    """(strain, values) of an observable, None where the run has none (the dimer series of a
    sphere run; mu_M of a run without a particle pressure record)."""
    if name in DIMER_SERIES:
        s = run.series.get(DIMER_SERIES[name])
        if s is None:
            return None
        strain = np.interp(s.step, run.step, run.strain)
        return strain, np.asarray(s.value, dtype=float)
    if name not in run.observables:
        return None
    return run.strain, np.asarray(run.observables[name], dtype=float)


SERIES_FILE = "series.npz"  # a run's observables without its trajectory.h5 (write_compact_series)


def run_series(out: Path) -> dict:
    """{observable: (strain, values)} of a completed run, from its trajectory.h5 or, where only the
    compact copy was kept, from its series.npz."""
    if not (out / "trajectory.h5").exists() and (out / SERIES_FILE).exists():
        with np.load(out / SERIES_FILE) as z:
            return {name: (z[f"{name}_strain"], z[f"{name}_value"]) for name, _ in OBSERVABLES
                    if f"{name}_strain" in z}
    from densus_analysis.reader import load_run

    run = load_run(out)
    return {name: s for name, _ in OBSERVABLES if (s := series_of(run, name)) is not None}


def write_compact_series(jobs: list, log) -> None:
    """series.npz beside each completed run's trajectory.h5: the observables this driver reads,
    a few kilobytes, so that a long map can keep its finished runs without their trajectories
    (the starts' too: the settings need only a start's final configuration; its series still
    shows the preshear reaching the steady state)."""
    written = 0
    for job in jobs:
        if not completed(job.out) or not (job.out / "trajectory.h5").exists():
            continue
        arrays = {}
        for name, (strain, values) in run_series(job.out).items():
            arrays[f"{name}_strain"], arrays[f"{name}_value"] = strain, values
        np.savez_compressed(job.out / SERIES_FILE, **arrays)
        written += 1
    log(f"# wrote {SERIES_FILE} of {written} completed runs")


def finished_elsewhere(out: Path, summary: dict) -> str:
    """The backend a run's last part ran on where it is not the one its scene names (a run
    resumed with --backend, e.g. a map run finished on the CPU from its GPU checkpoint while no
    card was lent: its observables count, its wall time is not the card's), else ''."""
    ran = summary.get("info", {}).get("backend", "")
    try:
        named = re.search(r'^\[backend\]\s*\nname = "(\w+)"', (out / "scene.toml").read_text(), re.M)
    except OSError:
        return ""
    return ran if named and ran and ran != named.group(1) else ""


# A run's 9 strain units past the transient are 451 records: blocking with at least 16 blocks
# stops at blocks of 16 records and finds its plateau in 1 of about 1000 series, reading low
# where the correlation is long (a dimer's order: 1.5-2.7x below Sokal's estimate); Sokal's
# window is found in nearly all. The starts' scatter decides between them ("The error bars
# against the scatter between starts").
ERROR_METHOD = "auto"


def analyse_run(out: Path, transient: float) -> dict | None:
    from densus_analysis.statistics import describe

    if not completed(out):
        return None
    summary = json.loads((out / "summary.json").read_text())
    values = summary["values"]
    series = run_series(out)
    row = {
        "finished_on": finished_elsewhere(out, summary),
        "wall_seconds": values["wall_seconds"],
        "strain": values["strain"],
        "seconds_per_strain": values["seconds_per_strain"],
        "steps_per_strain": values["steps_per_strain"],
        "cg_iterations_per_solve": values["cg_iterations_per_solve"],
        "threads": values.get("threads", float("nan")),
        "_series": {},
        "_blocking_err": {},
    }
    try:
        cost = json.loads((out / "cost.json").read_text())
        row["cpu_seconds_per_strain"] = cost["cpu_seconds"] / abs(values["strain"])
    except (OSError, ValueError, KeyError):
        row["cpu_seconds_per_strain"] = float("nan")
    try:  # ms per step of the setting alone on the GPU, then the card (bench/device/accuracy_map.sh)
        words = (out / "cost_gpu.txt").read_text().split()
        row["gpu_seconds_per_strain"] = 1e-3 * float(words[0]) * values["steps_per_strain"]
        row["gpu_card"] = " ".join(words[1:])  # empty: measured before the card was written down
    except (OSError, ValueError, IndexError):
        row["gpu_seconds_per_strain"] = float("nan")
    for name, _ in OBSERVABLES:
        s = series.get(name)
        if s is None:
            continue
        strain, x = s
        mask = np.abs(strain) >= transient
        st = describe(x[mask], method=ERROR_METHOD)
        row[f"{name}_mean"] = st.mean
        row[f"{name}_err"] = st.err
        row[f"{name}_converged"] = int(st.converged)
        row["_blocking_err"][name] = st.err_blocking  # for the estimators' check against the starts
        row["_series"][name] = (strain[mask], x[mask])
    return row


def paired_error(a, b) -> float:
    """Error of mean(a) - mean(b) from the record-by-record difference (b interpolated on a)."""
    from densus_analysis.statistics import describe

    (sa, xa), (sb, xb) = a, b
    lo, hi = max(sa.min(), sb.min()), min(sa.max(), sb.max())
    m = (sa >= lo) & (sa <= hi)
    if m.sum() < 8:
        return float("nan")
    d = xa[m] - np.interp(sa[m], sb, xb)
    return describe(d, method=ERROR_METHOD).err


def merge_replicas(reps: dict, keep=None) -> dict | None:
    """One setting's row from its replicas' rows (replica -> analyse_run's row, None where not
    finished), over the finished replicas in `keep` (all when None): each observable's mean
    weighted by the replica's records past the transient (its measured strain), its error bar
    from the replicas' independent ones; the cost columns are the first replica's (a property
    of the setting). `replicas` counts them; `_replicas` keeps the rows for paired errors."""
    done = {k: r for k, r in sorted(reps.items()) if r is not None and (keep is None or k in keep)}
    if not done:
        return None
    first = next(iter(done.values()))
    row = {k: v for k, v in first.items() if not k.endswith(("_mean", "_err", "_converged"))}
    for name, _ in OBSERVABLES:
        # over the replicas that recorded it (mu_M and the aspect-ratio deviation were added to
        # the compact series after some runs had finished)
        have = [r for r in done.values() if f"{name}_mean" in r]
        if len(have) == 1:
            for key in ("mean", "err", "converged"):
                row[f"{name}_{key}"] = have[0][f"{name}_{key}"]
        elif have:
            w = np.array([len(r["_series"][name][0]) for r in have], dtype=float)
            w /= w.sum()
            row[f"{name}_mean"] = float(sum(wk * r[f"{name}_mean"] for wk, r in zip(w, have)))
            row[f"{name}_err"] = float(math.sqrt(sum((wk * r[f"{name}_err"]) ** 2 for wk, r in zip(w, have))))
            row[f"{name}_converged"] = int(all(r[f"{name}_converged"] for r in have))
    row["replicas"] = len(done)
    row["_replicas"] = done
    return row


def _start_pair_error(rep: dict, ref_rep: dict, name: str) -> float:
    """The paired error of one start's setting against that start's reference."""
    a, b = rep.get("_series", {}).get(name), ref_rep.get("_series", {}).get(name)
    return paired_error(a, b) if a is not None and b is not None else float("nan")


def paired_error_over_replicas(r: dict, ref: dict, name: str) -> float:
    """The paired error of a setting against the reference, replica by replica (each pair of
    runs shares its start), combined as the merged means are."""
    common = [k for k in r["_replicas"] if k in ref["_replicas"] and name in r["_replicas"][k]["_series"]
              and name in ref["_replicas"][k]["_series"]]
    if not common:
        return float("nan")
    errors = [_start_pair_error(r["_replicas"][k], ref["_replicas"][k], name) for k in common]
    if len(common) == 1:
        return errors[0]
    w = np.array([len(r["_replicas"][k]["_series"][name][0]) for k in common], dtype=float)
    w /= w.sum()
    return float(math.sqrt(sum((wk * e) ** 2 for wk, e in zip(w, errors))))


def compare_to_reference(r: dict, ref_reps: dict, is_reference: bool = False) -> dict:
    """A setting's row (merge_replicas) against the reference over the starts both have
    finished: the reference merged over the setting's own starts, so that a setting of one start
    meets the reference of that start, as its paired error does (against the reference of every
    start the difference would carry the starts' spread, which that pair's error does not). Per
    observable: diff, rel_diff, comb_err (the two error bars in quadrature), paired_err (0 for
    the reference itself) and the verdicts against SIGNIFICANCE times each."""
    ref = merge_replicas(ref_reps, set(r["_replicas"]))
    out = {}
    if ref is None:
        return out
    for name, _ in OBSERVABLES:
        if f"{name}_mean" not in r or f"{name}_mean" not in ref:
            continue
        diff = r[f"{name}_mean"] - ref[f"{name}_mean"]
        comb = math.hypot(r[f"{name}_err"], ref[f"{name}_err"])
        pe = 0.0 if is_reference else paired_error_over_replicas(r, ref, name)
        out[f"{name}_diff"] = diff
        out[f"{name}_comb_err"] = comb
        out[f"{name}_rel_diff"] = diff / abs(ref[f"{name}_mean"]) if ref[f"{name}_mean"] else float("nan")
        out[f"{name}_paired_err"] = pe
        out[f"{name}_paired_verdict"] = (
            "reference" if is_reference else ("effect" if pe == pe and abs(diff) > SIGNIFICANCE * pe else "noise"))
        out[f"{name}_verdict"] = (
            "reference" if is_reference else ("effect" if abs(diff) > SIGNIFICANCE * comb else "noise"))
    return out


def analyse(plan: Plan, jobs: list, velocity: dict, cost_key: str) -> list:
    """One row per point and setting, over its replicas (merge_replicas; a setting is compared
    with the reference over the replicas both have finished). `cost` is the time per strain
    unit the comparison uses: `cost_key` (cpu_seconds_per_strain on the CPU backend,
    gpu_seconds_per_strain on the GPU; where that is missing, the wall seconds_per_strain)."""
    rows = []
    by_point = {}
    for j in jobs:
        if j.setting is not None:
            by_point.setdefault(j.point, {}).setdefault(j.setting.label, []).append(j)
    for point, by_label in by_point.items():
        reps = {label: {j.replica: analyse_run(j.out, plan.transient) for j in pj} for label, pj in by_label.items()}
        ref = merge_replicas(reps.get("reference", {}))
        for label, pj in by_label.items():
            setting = pj[0].setting
            r = ref if label == "reference" else merge_replicas(reps[label], set(ref["_replicas"]) if ref else None)
            row = {
                "mode": plan.mode,
                "point": point.name,
                "shape": point.shape,
                "phi": point.phi,
                "tau": point.tau,
                "knob": setting.knob,
                "setting": setting.label,
                "overrides": " ".join(f"{k}={toml_value(v)}" for k, v in setting.overrides.items()),
                "status": "completed" if r else "missing",
                "replicas_planned": len(reps[label]),
            }
            if r:
                row.update({k: v for k, v in r.items() if not k.startswith("_")})
                row["_replicas"] = r["_replicas"]  # the starts' own rows (start_scatter), not for the CSV
                if ref:
                    row.update(compare_to_reference(r, reps["reference"], label == "reference"))
            v = velocity.get((point.name, label))
            if v:
                row["velocity_error_median"], row["velocity_error_max"] = v
            if r:
                c = row.get(cost_key, float("nan"))
                row["cost_measured"] = c == c
                # The stand-in for an unmeasured cost is the run's wall time on a shared card; a
                # run finished on another backend has none until its cost alone is measured.
                stand_in = float("nan") if row.get("finished_on") else row["seconds_per_strain"]
                row["cost"] = c if c == c else stand_in
            rows.append(row)
    cards = one_cost_card(rows)
    for r in rows:
        r["cost_card"] = cards.get(r["point"], "")
    for point in by_point:
        mark_dominated([r for r in rows if r["point"] == point.name and r["status"] == "completed"])
    return rows


# The card of the costs alone written before cost_gpu.txt named its card (all on H200s).
LEGACY_COST_CARD = "NVIDIA H200"


def one_cost_card(rows) -> dict:
    """Costs alone on the GPU compare only when they are of one kind of card, and they are compared
    within a point (a setting against its point's baseline and settings): a point's card is the one
    most of its costs name (a cost written before cards were named was of the map's first card,
    LEGACY_COST_CARD); a cost on another card is demoted to a stand-in (`cost_measured` false),
    said on stderr. Returns point -> card, for the points with a cost alone."""
    cards = {}
    for point in sorted({r["point"] for r in rows}):
        pr = [r for r in rows if r["point"] == point and r.get("cost_measured")]
        named = [r.get("gpu_card") or LEGACY_COST_CARD for r in pr]
        if not named:
            continue
        card = cards[point] = max(sorted(set(named)), key=named.count)
        for r in pr:
            other = r.get("gpu_card") or LEGACY_COST_CARD
            if other != card:
                r["cost_measured"] = False
                r["cost"] = float("nan") if r.get("finished_on") else r["seconds_per_strain"]
                print(f"# {point} {r['setting']}: its cost alone was measured on '{other}', the point's "
                      f"other costs on '{card}': used as a stand-in", file=sys.stderr)
    return cards


def error_score(row, name):
    """|difference| if it is an effect, 0 within the noise, None if not measured."""
    v = row.get(f"{name}_verdict")
    if v is None:
        return None
    if v in ("reference", "noise"):
        return 0.0
    return abs(row[f"{name}_diff"])


def mark_dominated(rows) -> None:
    """A setting is dominated if another one is at least 10 % cheaper per strain unit and no
    worse in any observable (errors within the noise count as zero) nor in the per-step
    velocity error where both have one, or equally cheap (within 10 %) and strictly better in
    one. The reference is never compared (it is the yardstick), nor a setting whose cost is a
    stand-in (`cost_measured` false: its wall time on a card shared with other runs, which
    depends on what else ran beside it, not on the setting)."""
    names = [n for n, _ in OBSERVABLES]

    def scores(row):
        out = [error_score(row, n) for n in names]
        return out + [row.get("velocity_error_median")]

    def comparable(row):
        return row["setting"] != "reference" and row.get("cost_measured", True)

    for r in rows:
        r["dominated_by"] = ""
        if not comparable(r):
            continue
        sr = scores(r)
        for o in rows:
            if o is r or not comparable(o):
                continue
            so = scores(o)
            pairs = [(a, b) for a, b in zip(so, sr) if a is not None and b is not None]
            if not pairs:
                continue
            no_worse = all(a <= b for a, b in pairs)
            better = any(a < b for a, b in pairs)
            cheaper = o["cost"] < 0.9 * r["cost"]
            similar = o["cost"] < 1.1 * r["cost"]
            if no_worse and (cheaper or (similar and better)):
                r["dominated_by"] = o["setting"]
                break


CSV_COLUMNS = (
    ["mode", "point", "shape", "phi", "tau", "knob", "setting", "overrides", "status", "threads", "strain",
     "wall_seconds", "seconds_per_strain", "cpu_seconds_per_strain", "gpu_seconds_per_strain", "gpu_card",
     "steps_per_strain", "replicas",
     "cg_iterations_per_solve"]
    + [f"{n}_{s}" for n, _ in OBSERVABLES
       for s in ("mean", "err", "converged", "diff", "rel_diff", "comb_err", "verdict", "paired_err",
                 "paired_verdict")]
    + ["velocity_error_median", "velocity_error_max", "dominated_by"]
)


def fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.6g}"
    return str(v)


def write_csv(rows, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            w.writerow([fmt(r.get(c, "")) for c in CSV_COLUMNS])


# --------------------------------------------------------------------------------------------
# Velocity error (bench_velocity_error)


def velocity_jobs(plan: Plan, args, backend_keys: set) -> list:
    """(point, label, argv) per solver setting and state point: production solves against a
    cold 1e-12 solve at the same configuration, from the point's sheared start."""
    out = []
    for point in plan.points:
        start = Path(args.out) / point.name / "start" / "final.conf"
        base = baseline_sets(plan, point, args.backend)
        base.pop("solver.tolerance")
        base["particles.configuration"] = str(start)
        variants = [("warm", {}), ("warm_start=off", {"solver.warm_start": False}),
                    ("resistance=recompute", {"solver.resistance": "recompute"})]
        if args.backend == "cuda" and "solver.precision" in backend_keys:
            variants.append(("precision=mixed", {"solver.precision": "mixed"}))
        for tag, extra in variants:
            argv = [args.bench_velocity, point.scene]
            for k, v in {**base, **extra}.items():
                argv += ["--set", f"{k}={toml_value(v)}"]
            if "solver.precision" in backend_keys:
                argv += ["--reference-set", 'solver.precision="double"']
            argv += ["--tolerances", ",".join(f"{t:.0e}" for t in plan.velocity_tolerances),
                     "--samples", str(plan.velocity_samples), "--threads", str(args.threads), "--csv"]
            out.append((point, tag, argv))
    return out


def run_velocity(plan: Plan, args, backend_keys: set, log) -> tuple:
    """Returns ({(point, setting label): (median, max)}, [table rows])."""
    table, lookup = [], {}
    if not Path(args.bench_velocity).exists():
        log(f"  {args.bench_velocity} not built: no velocity errors")
        return lookup, table
    jobs = velocity_jobs(plan, args, backend_keys)

    def one(job):
        point, tag, argv = job
        if not Path(argv[argv.index("--set") + 1].split("=", 1)[0]).exists():
            pass
        cache = Path(args.out) / point.name / f"velocity_{slug(tag)}.csv"
        if not cache.exists():
            if not (Path(args.out) / point.name / "start" / "final.conf").exists():
                return []
            p = subprocess.run(argv, capture_output=True, text=True)
            if p.returncode != 0:
                log(f"  velocity error {point.name} {tag} FAILED: {p.stderr.strip()[-300:]}")
                return []
            cache.write_text(p.stdout)
        rows = []
        for line in cache.read_text().splitlines():
            if line.startswith("#") or line.startswith("tolerance"):
                continue
            tol, it, vmed, vmax = line.split(",")[:4]
            rows.append({"point": point.name, "variant": tag, "tolerance": float(tol),
                         "cg_iterations_per_solve": float(it), "median": float(vmed), "max": float(vmax)})
        return rows

    with ThreadPoolExecutor(max_workers=args.parallel) as pool:
        for rows in pool.map(one, jobs):
            table += rows
    for r in table:
        if r["variant"] == "warm":
            label = "baseline" if abs(r["tolerance"] - BASELINE["solver.tolerance"]) < 1e-20 else f"tol={r['tolerance']:.0e}"
            lookup[(r["point"], label)] = (r["median"], r["max"])
            if abs(r["tolerance"] - 1e-10) < 1e-24:
                lookup[(r["point"], "reference")] = (r["median"], r["max"])
        elif abs(r["tolerance"] - BASELINE["solver.tolerance"]) < 1e-20:
            lookup[(r["point"], r["variant"])] = (r["median"], r["max"])
    return lookup, table


# --------------------------------------------------------------------------------------------
# Plots and Markdown

KNOB_STYLE = {
    "reference": ("black", "*"), "baseline": ("black", "o"), "tolerance": ("tab:blue", "v"),
    "warm_start": ("tab:cyan", "X"), "epsilon": ("tab:red", "s"), "h_lub": ("tab:green", "^"),
    "delta": ("tab:olive", "D"), "contact_stiffness": ("tab:purple", "P"),
    "dimer_stiffness": ("tab:pink", "h"), "dimer_dashpot": ("tab:gray", "d"), "resistance": ("tab:orange", "<"), "precision": ("tab:brown", ">"),
    "preset": ("gold", "p"),
}


def spread_labels(ax, items, fontsize: float = 5.5, tries: int = 12) -> None:
    """Each (x, y, text) labelled to the right of its point, moved up or down by whole label
    heights just enough not to cover a label placed before it (greedy, from the top; the
    labels' extents as the renderer draws them); a thin line joins a moved label to its point.
    Settings of one point crowd at similar cost and error, where labels at a fixed offset are
    unreadable."""
    renderer = ax.figure.canvas.get_renderer()
    step = 1.3 * fontsize  # points
    placed = []
    order = sorted(items, key=lambda i: tuple(-v for v in ax.transData.transform((i[0], i[1]))[::-1]))
    for x, y, text in order:
        note = ax.annotate(text, (x, y), xytext=(3, 0), textcoords="offset points", fontsize=fontsize,
                           va="center")
        for dy in [0.0] + [sign * k * step for k in range(1, tries + 1) for sign in (1, -1)]:
            note.xyann = (3, dy)
            box = note.get_window_extent(renderer)
            if not any(box.overlaps(b) for b in placed):
                break
        else:
            dy = 0.0  # nowhere free within reach: beside the point
            note.xyann = (3, 0)
            box = note.get_window_extent(renderer)
        placed.append(box)
        if dy:  # drawn again with its leader line (an annotation takes its arrow when made)
            note.remove()
            ax.annotate(text, (x, y), xytext=(3, dy), textcoords="offset points", fontsize=fontsize,
                        va="center", arrowprops=dict(arrowstyle="-", lw=0.3, color="0.55", shrinkA=0, shrinkB=2))


def plot_pareto(rows, figures: Path, mode: str, cost_label: str) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures.mkdir(parents=True, exist_ok=True)
    written = []
    for point in sorted({r["point"] for r in rows}):
        pr = [r for r in rows if r["point"] == point and r["status"] == "completed"]
        names = [(n, t) for n, t in OBSERVABLES if any(f"{n}_diff" in r for r in pr)]
        if not names:
            continue
        # Panels in rows of at most three (two for four), so that a page shows them at a size
        # whose labels can be read.
        cols = len(names) if len(names) <= 3 else (2 if len(names) == 4 else 3)
        rows_of_panels = math.ceil(len(names) / cols)
        height = 4.4 * rows_of_panels + 0.8
        fig, axes = plt.subplots(rows_of_panels, cols, figsize=(5.6 * cols, height), squeeze=False)
        panels = list(axes.flat)
        for ax in panels[len(names):]:
            ax.set_visible(False)
        labels = {}
        for ax, (n, title) in zip(panels, names):
            ref = next((r for r in pr if r["setting"] == "reference"), None)
            # A log axis from a floor of a tenth of the reference's error bar: |differences|
            # below it sit on the floor, error bars stop there (no negative side to draw).
            floor = 0.1 * ref[f"{n}_err"] if ref and ref.get(f"{n}_err", 0) > 0 else 1e-4
            for r in pr:
                if f"{n}_diff" not in r or r["setting"] == "reference" or r["cost"] != r["cost"]:
                    continue
                color, marker = KNOB_STYLE.get(r["knob"], ("gray", "o"))
                rel = max(abs(r[f"{n}_diff"]), floor)
                err = r[f"{n}_comb_err"]
                ax.errorbar(r["cost"], rel, yerr=[[min(err, rel - floor)], [err]], fmt=marker, color=color,
                            mfc=color if r[f"{n}_verdict"] == "effect" else "white", ms=6, capsize=2, lw=0.8)
                label = r["setting"] if r.get("cost_measured", True) else f"({r['setting']})"
                labels.setdefault(ax, []).append((r["cost"], rel, label))
            # Pareto front over (time, |difference|), non-dominated settings.
            pts = sorted((r["cost"], max(abs(r[f"{n}_diff"]), floor)) for r in pr
                         if f"{n}_diff" in r and r["setting"] != "reference" and r["cost"] == r["cost"])
            front, best = [], float("inf")
            for t, e in pts:
                if e < best:
                    front.append((t, e))
                    best = e
            if front:
                ax.step([t for t, _ in front], [e for _, e in front], where="post", color="gray", lw=0.8, alpha=0.6)
            if ref:
                ax.axhline(SIGNIFICANCE * math.hypot(ref[f"{n}_err"], ref[f"{n}_err"]), color="gray", ls=":", lw=0.8)
                if not ref.get("finished_on"):  # a time partly on another backend is no card's cost
                    ax.axvline(ref["cost"], color="black", ls="--", lw=0.6)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.margins(x=0.12)  # room for the labels of the dearest settings
            ax.set_ylim(bottom=0.7 * floor)
            ax.set_xlabel(cost_label)
            ax.set_ylabel(f"|⟨{title}⟩ − reference|")
            ax.set_title(title, fontsize=9)
        handles = [plt.Line2D([], [], color=c, marker=m, ls="", label=k) for k, (c, m) in KNOB_STYLE.items()
                   if any(r["knob"] == k for r in pr)]
        fig.legend(handles=handles, loc="lower center", ncol=min(7, len(handles)), fontsize=8, frameon=False)
        fig.suptitle(f"{point} ({mode}): filled = effect (> {SIGNIFICANCE:g} combined error bars), "
                     f"open = noise; dotted: {SIGNIFICANCE:g}σ noise level of two reference-like runs;\n"
                     "dashed: reference cost; |differences| below a tenth of the reference's error bar "
                     "on the axis' floor", fontsize=9)
        fig.tight_layout(rect=(0, 0.55 / height, 1, 1 - 0.5 / height))
        for ax, items in labels.items():  # after the layout: the axes' final size places them
            spread_labels(ax, items)
        path = figures / f"accuracy_{mode}_{point}.png"
        fig.savefig(path, dpi=130)
        plt.close(fig)
        written.append(path)
    return written


def cell(r, n) -> str:
    if f"{n}_mean" not in r:
        return "–"
    if r["setting"] == "reference":
        return f"{r[f'{n}_mean']:.3g} ± {r[f'{n}_err']:.2g}"
    if f"{n}_diff" not in r:  # the point's reference has not finished (a map still running)
        return f"{r[f'{n}_mean']:.3g} ± {r[f'{n}_err']:.2g}, no reference yet"
    d, c, p = r[f"{n}_diff"], r[f"{n}_comb_err"], r[f"{n}_paired_err"]
    if r[f"{n}_verdict"] == "effect":
        tag = "**effect**"
    else:
        tag = "noise" + ("†" if r.get(f"{n}_paired_verdict") == "effect" else "")
    return f"{d:+.2g} ± {c:.2g} ({p:.2g}) {tag}"


# Knobs that set the model, not the numerics: the map reports what they change, but no default
# is chosen from them (the lubrication range and the roughness are part of the physics).
MODEL_KNOBS = ("h_lub", "delta")


def _ratio_range(values) -> str:
    values = [v for v in values if v == v]
    if not values:
        return "–"
    lo, hi = f"{min(values):.2f}", f"{max(values):.2f}"
    return lo if lo == hi else f"{lo}–{hi}"


def two_sided_p(z: float) -> float:
    """P(|Z| > z) for a standard normal Z."""
    return math.erfc(abs(z) / math.sqrt(2.0))


def holm_rejected(p_values, alpha=FAMILY_ALPHA) -> list:
    """Which of the hypotheses Holm's step-down test rejects at family-wise error rate alpha: the
    k-th smallest p (k = 0, 1, ...) is compared with alpha / (m - k) until one is not below it."""
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    rejected = [False] * m
    for k, i in enumerate(order):
        if p_values[i] > alpha / (m - k):
            break
        rejected[i] = True
    return rejected


def knob_summary(rows) -> list:
    """One entry per setting (not the reference or the baseline), over every point of the map:
    the points planned and those compared so far (completed, with their reference, in every
    planned start; 'partly': those compared over the starts finished so far), each effect
    (point, observable, difference ± combined error) that Holm's test keeps over all of the
    setting's comparisons (FAMILY_ALPHA), the number of comparisons and of those beyond two
    combined error bars taken one by one ('flagged'), and the setting's steps per strain, CG
    iterations per solve and cost against the baseline of the same point (cost only where both
    were measured alone). verdict: 'effect' if any effect is kept; 'noise' once no effect is kept
    and every planned point has been compared; 'noise so far' while points are missing; 'not run'.
    A candidate default is what a verdict of 'noise' allows; 'noise so far' allows nothing yet."""
    baseline = {r["point"]: r for r in rows if r["setting"] == "baseline" and r["status"] == "completed"}
    names = [n for n, _ in OBSERVABLES]
    entries = {}
    for r in rows:
        if r["setting"] in ("reference", "baseline"):
            continue
        e = entries.setdefault(r["setting"], {"knob": r["knob"], "setting": r["setting"], "planned": 0,
                                              "compared": 0, "comparisons": [], "flagged": 0, "effects": [],
                                              "steps": [], "cg": [], "cost": []})
        e["planned"] += 1
        if r["status"] != "completed" or not any(f"{n}_verdict" in r for n in names):
            continue
        # over the starts finished so far; the point counts as compared once all of them have
        if r.get("replicas", 1) < r.get("replicas_planned", 1):
            e["partly"] = e.get("partly", 0) + 1
        else:
            e["compared"] += 1
        for n in names:
            if f"{n}_verdict" not in r:
                continue
            d, c = r[f"{n}_diff"], r[f"{n}_comb_err"]
            e["comparisons"].append((r["point"], n, d, c))
            e["flagged"] += r[f"{n}_verdict"] == "effect"
        b = baseline.get(r["point"])
        if b is not None:
            e["steps"].append(r["steps_per_strain"] / b["steps_per_strain"])
            e["cg"].append(r["cg_iterations_per_solve"] / b["cg_iterations_per_solve"])
            if r.get("cost_measured", True) and b.get("cost_measured", True):
                e["cost"].append(r["cost"] / b["cost"])
    out = []
    for e in entries.values():
        # A zero error bar (identical runs) gives p = 1 when the difference is 0 as well.
        p = [two_sided_p(d / c) if c > 0 else (0.0 if d != 0 else 1.0) for _, _, d, c in e["comparisons"]]
        e["effects"] = [cmp for cmp, kept in zip(e["comparisons"], holm_rejected(p)) if kept]
        if e["effects"]:
            e["verdict"] = "effect"
        elif e["compared"] == 0 and not e.get("partly"):
            e["verdict"] = "not run"
        else:
            e["verdict"] = "noise" if e["compared"] == e["planned"] else "noise so far"
        out.append(e)
    return out


def knob_markdown(rows) -> list:
    titles = dict(OBSERVABLES)
    entries = knob_summary(rows)
    if not entries:
        return []
    out = ["#### Knobs over all points (conclusions so far)", "",
           "Each setting against the reference at every point where both have finished (over the starts "
           "both have finished; a point counts as compared once all its planned starts have); against the "
           "baseline (today's defaults) of the same point for its steps per strain unit, CG iterations "
           "per solve and cost (cost only where both were measured alone on the card). Effects are the "
           f"differences that Holm's test keeps over all of a setting's comparisons at a family-wise "
           f"error rate of {FAMILY_ALPHA:g}; '2σ flags' counts those beyond two combined error bars one "
           "by one (about 1 in 22 by chance alone), which the per-point tables mark **effect**. A "
           "default may move to a setting only once it is noise at every point it is planned for; "
           "h_lub and δ are model parameters, reported, not chosen.", "",
           "| knob | setting | points compared (of planned) | steps / baseline | CG it. / baseline | "
           "cost / baseline | 2σ flags (of comparisons) | effects (point: observable Δ ± combined error) | verdict |",
           "|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        by_point = {}
        for p, n, d, c in e["effects"]:
            by_point.setdefault(p, []).append(f"{titles[n]} {d:+.2g} ± {c:.2g}")
        effects = "; ".join(f"{p}: " + ", ".join(v) for p, v in by_point.items()) or "–"
        verdict = e["verdict"] + (" (model parameter)" if e["knob"] in MODEL_KNOBS else "")
        partly = f" (+{e['partly']} with starts still running)" if e.get("partly") else ""
        out.append(f"| {e['knob']} | {e['setting']} | {e['compared']} of {e['planned']}{partly} | "
                   f"{_ratio_range(e['steps'])} | {_ratio_range(e['cg'])} | {_ratio_range(e['cost'])} | "
                   f"{e['flagged']} of {len(e['comparisons'])} | {effects} | {verdict} |")
    return out + [""]


def reference_offsets(rows, min_settings: int = 5) -> list:
    """Each point's reference against the consensus of its numerical settings (the baseline and
    every setting of CHOSEN_KNOBS, model knobs left out): every comparison carries the
    reference's own sampling error, so when nearly all settings differ from it the same way the
    reference's segment is what sits off. Per point and observable with at least min_settings
    compared settings: the median difference, the reference's own error bar and whether the
    median is beyond SIGNIFICANCE of those error bars ('offset': a longer or second reference run
    would remove it; the knobs' Holm verdicts, which test each setting, are not changed by it).
    Only the settings of as many starts as the reference count: each is compared with the
    reference over its own starts (compare_to_reference), and the reference's error bar here is
    that of all of them."""
    ref = {r["point"]: r for r in rows if r["setting"] == "reference" and r["status"] == "completed"}
    out = []
    for point, rr in ref.items():
        for n, _ in OBSERVABLES:
            err = rr.get(f"{n}_err")
            diffs = [r[f"{n}_diff"] for r in rows
                     if r["point"] == point and r["status"] == "completed" and f"{n}_diff" in r
                     and (r["setting"] == "baseline" or r["knob"] in CHOSEN_KNOBS)
                     and r.get("replicas", 1) == rr.get("replicas", 1)]
            if err is None or len(diffs) < min_settings:
                continue
            median = float(np.median(diffs))
            same_sign = max(sum(d > 0 for d in diffs), sum(d < 0 for d in diffs))
            out.append({"point": point, "observable": n, "median": median, "reference_err": err,
                        "settings": len(diffs), "same_sign": same_sign,
                        "offset": err > 0 and abs(median) > SIGNIFICANCE * err})
    return out


# What the map is to resolve (the issue it answers): an effect of 3 % in eta_r and of 0.02 in lambda1.
RESOLVE = {"eta_r": ("relative", 0.03), "lambda1": ("absolute", 0.02)}


def resolution(rows, strain: float, transient: float, strain_of: dict | None = None) -> list:
    """Per point and RESOLVE observable: the smallest difference the map calls an effect,
    SIGNIFICANCE times the median over the compared settings of the combined error bar and of
    the paired one, against the target; and the strain per run at which the combined error
    would reach it (the measured strain, past `transient`, grows by (error / target)^2: error
    bars shrink as 1/sqrt(strain) once past the correlation strain; every setting and the
    reference alike). strain_of: a point's own strain where it is not `strain`."""
    ref = {r["point"]: r for r in rows if r["setting"] == "reference" and r["status"] == "completed"}
    out = []
    for point, rr in ref.items():
        here = (strain_of or {}).get(point, strain)
        for n, (kind, target) in RESOLVE.items():
            if f"{n}_mean" not in rr:
                continue
            pr = [r for r in rows if r["point"] == point and r["setting"] != "reference"
                  and r["status"] == "completed" and f"{n}_comb_err" in r]
            # where only some settings run in the further starts (Plan.replica_settings), those
            most = max((r.get("replicas", 1) for r in pr), default=1)
            pr = [r for r in pr if r.get("replicas", 1) == most]
            if not pr:
                continue
            scale = abs(rr[f"{n}_mean"]) if kind == "relative" else 1.0
            comb = SIGNIFICANCE * float(np.median([r[f"{n}_comb_err"] for r in pr])) / scale
            paired = [r[f"{n}_paired_err"] for r in pr if r[f"{n}_paired_err"] == r[f"{n}_paired_err"]]
            pair = SIGNIFICANCE * float(np.median(paired)) / scale if paired else float("nan")
            out.append({"point": point, "observable": n, "kind": kind, "target": target, "settings": len(pr),
                        "combined": comb, "paired": pair, "by_combined": comb <= target,
                        "by_paired": pair <= target,
                        "strain_for_target": transient + (here - transient) * (comb / target) ** 2,
                        "replicas": rr.get("replicas", 1),
                        "replicas_for_target": math.ceil(rr.get("replicas", 1) * (comb / target) ** 2 - 1e-9)})
    return out


def resolution_markdown(rows, strain: float, transient: float, strain_of: dict | None = None) -> list:
    res = resolution(rows, strain, transient, strain_of)
    if not res:
        return []
    titles = dict(OBSERVABLES)

    def size(r, v):
        return f"{100 * v:.2g} %" if r["kind"] == "relative" else f"{v:.2g}"

    out = ["#### What the map resolves", "",
           f"The smallest difference called an effect at each point: {SIGNIFICANCE:g} × the median over the "
           "compared settings of the combined error bar (and of the paired one), against what the map is "
           "to resolve (3 % of ⟨η_r⟩, 0.02 in ⟨λ1⟩); and the strain per run (every setting and the "
           f"reference; now {strain:g}"
           + "".join(f", {p}: {v:g}" for p, v in (strain_of or {}).items() if v != strain)
           + f", the first {transient:g} discarded) at which the combined error bar "
           "would reach it, error bars shrinking as 1/√(measured strain), or the number of independent "
           "starts (replicas, `Plan.replicas`) of the plan's strain that would.", "",
           "| point | observable | settings | replicas | smallest effect (combined) | (paired) | target | resolved by | "
           "strain per run for the target (combined) | or replicas of the plan's strain |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res:
        by = ("combined" if r["by_combined"] else "paired only" if r["by_paired"] else "**neither**")
        out.append(f"| {r['point']} | {titles[r['observable']]} | {r['settings']} | {r['replicas']} | "
                   f"{size(r, r['combined'])} | {size(r, r['paired']) if r['paired'] == r['paired'] else '–'} | "
                   f"{size(r, r['target'])} | {by} | {r['strain_for_target']:.3g} | {r['replicas_for_target']} |")
    return out + [""]


def reference_offsets_markdown(rows) -> list:
    titles = dict(OBSERVABLES)
    flagged = [o for o in reference_offsets(rows) if o["offset"]]
    out = ["#### The references against their settings' consensus", "",
           "Every comparison of a point carries its reference's own sampling error. Where the median "
           "difference of the point's numerical settings (the baseline and the knobs a default may be "
           f"chosen from) is beyond {SIGNIFICANCE:g} of the reference's own error bars, the reference's "
           "segment is what sits off: a longer or second reference run would remove the offset; the "
           "knobs' verdicts above, Holm's test of each setting, are not changed by it.", ""]
    if not flagged:
        return out + ["No reference sits off its settings' consensus.", ""]
    out += ["| point | observable | median Δ of the settings | reference's error bar | settings with Δ of one sign |",
            "|---|---|---|---|---|"]
    out += [f"| {o['point']} | {titles[o['observable']]} | {o['median']:+.3g} | {o['reference_err']:.3g} | "
            f"{o['same_sign']} of {o['settings']} |" for o in flagged]
    return out + [""]


def _chi2_about_weighted_mean(m, err) -> float:
    w = 1 / err ** 2
    return float(np.sum(w * (m - np.sum(w * m) / np.sum(w)) ** 2))


def _difference_scatter(setting: dict, ref: dict, name: str, min_starts: int, pair_error) -> tuple:
    """chi^2 and dof of one setting's start-by-start differences from the reference about their
    weighted mean, with the paired error bars and with the combined ones; (0, 0, 0) with fewer
    than min_starts starts shared with the reference or an error bar missing."""
    common = [k for k in setting["_replicas"] if k in ref["_replicas"]
              and f"{name}_mean" in setting["_replicas"][k] and f"{name}_mean" in ref["_replicas"][k]]
    if len(common) < min_starts:
        return 0.0, 0.0, 0
    s, r = setting["_replicas"], ref["_replicas"]
    d = np.array([s[k][f"{name}_mean"] - r[k][f"{name}_mean"] for k in common])
    paired = np.array([pair_error(s[k], r[k], name) for k in common], dtype=float)
    comb = np.array([math.hypot(s[k][f"{name}_err"], r[k][f"{name}_err"]) for k in common])
    if not (np.all(paired > 0) and np.all(comb > 0)):
        return 0.0, 0.0, 0
    return _chi2_about_weighted_mean(d, paired), _chi2_about_weighted_mean(d, comb), len(common) - 1


def start_scatter(rows, min_starts: int = 3, pair_error=_start_pair_error) -> list:
    """The error bars against the scatter between independent starts: per point with settings of
    at least min_starts starts and per observable, chi^2 / dof of each setting's start means
    about their weighted mean, sum_k (m_k - m)^2 / err_k^2 over dof = starts - 1, summed over
    the settings, with the error bars the map uses (ERROR_METHOD) and with blocking's alone.
    About 1 where the error bars are right, above where they read low. The settings of one start
    share its segment, so the settings' sums are not independent: the ratio's own noise is that
    of about (starts - 1) degrees of freedom, not of the sum.
    The verdicts rest on differences, so the same is done for each setting's start-by-start
    differences from the reference, with the paired error bars (chi2_paired) and the combined ones
    (chi2_combined): a start's memory that both runs of a pair share cancels in the difference,
    so these can be right where the means' error bars read low."""
    out = []
    for point in dict.fromkeys(r["point"] for r in rows):
        have = [r for r in rows if r["point"] == point and r["status"] == "completed"
                and len(r.get("_replicas", {})) >= min_starts]
        if not have:
            continue
        ref = next((r for r in have if r["setting"] == "reference"), None)
        for n, _ in OBSERVABLES:
            chi, chi_blocking, dof = 0.0, 0.0, 0
            chi_paired, chi_combined, dof_diff = 0.0, 0.0, 0
            for r in have:
                reps = [x for x in r["_replicas"].values() if f"{n}_mean" in x]
                if len(reps) < min_starts:
                    continue
                m = np.array([x[f"{n}_mean"] for x in reps])
                used = np.array([x[f"{n}_err"] for x in reps])
                blocking = np.array([x.get("_blocking_err", {}).get(n, np.nan) for x in reps])
                if not (np.all(used > 0) and np.all(blocking > 0)):
                    continue
                chi += _chi2_about_weighted_mean(m, used)
                chi_blocking += _chi2_about_weighted_mean(m, blocking)
                dof += len(m) - 1
                if ref is not None and r is not ref:
                    cp, cc, dd = _difference_scatter(r, ref, n, min_starts, pair_error)
                    chi_paired, chi_combined, dof_diff = chi_paired + cp, chi_combined + cc, dof_diff + dd
            if dof:
                out.append({"point": point, "observable": n, "settings": len(have), "dof": dof,
                            "starts": max(len(r["_replicas"]) for r in have),
                            "chi2_used": chi / dof, "chi2_blocking": chi_blocking / dof,
                            "dof_diff": dof_diff,
                            "chi2_paired": chi_paired / dof_diff if dof_diff else float("nan"),
                            "chi2_combined": chi_combined / dof_diff if dof_diff else float("nan")})
    return out


def _ratio_or_dash(v: float) -> str:
    return f"{v:.2f}" if v == v else "–"


def start_scatter_markdown(rows) -> list:
    res = start_scatter(rows)
    if not res:
        return []
    titles = dict(OBSERVABLES)
    out = ["#### The error bars against the scatter between starts", "",
           "Where a setting ran from three or more independent starts, its start means scatter as "
           "their error bars say if χ²/dof (each setting's means about their weighted mean, summed over "
           "the settings) is about 1; above 1 the error bars read low by about its square root. With "
           f"the map's error bars (`ERROR_METHOD = \"{ERROR_METHOD}\"`: blocking where it finds its "
           "plateau, else the larger of blocking and Sokal's integrated correlation time) and with "
           "blocking's alone, which at "
           "451 records a run stops at blocks of 16 records, short of a plateau. The settings of one "
           "start share its segment, so each ratio is about as noisy as a χ² of (starts − 1) degrees "
           "of freedom.", "",
           "The last two columns ask the same of the differences the verdicts rest on: each setting's "
           "start-by-start difference from the reference about its weighted mean, with the paired "
           "error bars and with the combined ones (the settings of one start share its reference, so "
           "these too are about as noisy as (starts − 1) degrees of freedom). Below 1 with the combined "
           "error bars: a start's memory, shared by the two runs of a pair, cancels in the difference.", "",
           "| point | observable | starts | settings | χ²/dof, map's error bars | χ²/dof, blocking alone "
           "| differences: χ²/dof, paired | differences: χ²/dof, combined |",
           "|---|---|---|---|---|---|---|---|"]
    out += [f"| {r['point']} | {titles[r['observable']]} | {r['starts']} | {r['settings']} | "
            f"{r['chi2_used']:.2f} | {r['chi2_blocking']:.2f} | {_ratio_or_dash(r['chi2_paired'])} | "
            f"{_ratio_or_dash(r['chi2_combined'])} |" for r in res]
    return out + [""]


# The numerical knobs a default may be chosen from (the model's h_lub, δ and bond are reported).
CHOSEN_KNOBS = ("tolerance", "warm_start", "epsilon", "contact_stiffness", "dimer_stiffness", "dimer_dashpot",
                "resistance", "preconditioner", "precision")


def candidate_defaults(rows, shape: str | None = None) -> dict:
    """The defaults the map allows: for each knob of CHOSEN_KNOBS, the cheapest setting that is
    noise at every point it is planned for and cheaper than the baseline at every one of them
    (cost measured alone at each), else the baseline's value. A knob is undecided while one of
    its settings is not compared at every planned point or lacks a cost there, unless that
    setting already costs at least the baseline's at a point (then it is out). `shape`: over
    that shape's points alone (its scene's defaults: a knob cheap for spheres may not be for
    dimers). Returns {"overrides": the chosen settings' overrides together, "choices": [(knob,
    label or None, why)], "undecided": [(knob, why)]}."""
    if shape is not None:
        rows = [r for r in rows if r.get("shape") == shape]
    overrides_of = {r["setting"]: r.get("overrides", "") for r in rows}
    by_knob = {}
    for e in knob_summary(rows):
        by_knob.setdefault(e["knob"], []).append(e)
    out = {"overrides": {}, "choices": [], "undecided": []}
    for knob in CHOSEN_KNOBS:
        entries = by_knob.get(knob)
        if not entries:
            continue
        # A setting already dearer than the baseline at one point (its cost alone is measured
        # once) can never be chosen, whatever its runs still to come show: it waits for nothing.
        waiting = [e["setting"] for e in entries
                   if not (e["cost"] and max(e["cost"]) >= 1.0)
                   and (e["verdict"] in ("noise so far", "not run")
                        or (e["verdict"] == "noise" and len(e["cost"]) < e["planned"]))]
        if waiting:
            out["undecided"].append((knob, "not every planned point has run or been costed alone: "
                                     + ", ".join(waiting)))
            continue
        cheaper = [e for e in entries if e["verdict"] == "noise" and max(e["cost"]) < 1.0]
        if not cheaper:
            forbidden = [f"{e['setting']} ({'effect' if e['verdict'] == 'effect' else 'not cheaper'})"
                         for e in entries]
            out["choices"].append((knob, None, "keep the baseline: " + ", ".join(forbidden)))
            continue
        best = min(cheaper, key=lambda e: max(e["cost"]))
        out["choices"].append((knob, best["setting"], f"noise at all {best['planned']} points, cost "
                               f"{_ratio_range(best['cost'])} of the baseline"))
        out["overrides"].update(overrides_dict(overrides_of.get(best["setting"], "")))
    return out


def overrides_dict(text: str) -> dict:
    """A row's overrides (toml_value's key=value pairs, space-separated) as {key: value}."""
    out = {}
    for item in text.split():
        key, value = item.split("=", 1)
        out[key] = value == "true" if value in ("true", "false") else json.loads(value)
    return out


def combined_check_line(rows, shape: str, overrides: dict) -> str | None:
    """Where the saved candidate is one mapped setting (no candidate runs of its own, `export`'s
    same_as_candidate), the line saying that setting's verdict is the combined check's."""
    if shape != "dimer":
        overrides = {k: v for k, v in overrides.items() if k not in DIMER_KEYS}
    same = {r["setting"] for r in rows if r.get("shape") == shape and r["setting"] not in ("reference", "candidate")
            and overrides_dict(r.get("overrides", "")) == overrides}
    if not same or any(r["setting"] == "candidate" and r.get("shape") == shape for r in rows):
        return None
    label = same.pop()
    if label == "baseline":
        return "Combined check: the candidate moves no knob: it is the baseline."
    e = next((e for e in knob_summary([r for r in rows if r.get("shape") == shape]) if e["setting"] == label), None)
    if e is None:
        return None
    return (f"Combined check: the candidate moves one knob, so its runs at every point are those of {label} "
            f"(no second run of the same scene): {e['verdict']}, {e['compared']} of {e['planned']} points "
            f"compared, {e['flagged']} of {len(e['comparisons'])} comparisons beyond two combined error bars.")


def candidate_markdown(rows, saved: dict | None) -> list:
    out = ["#### Candidate defaults", "",
           "From the knobs' verdicts above, per shape, since the spheres' and the dimers' scenes have "
           "their own defaults (`accuracy.py --choose-candidate` saves a shape's once none of its knobs "
           f"is undecided, as `{CANDIDATE_FILE}` in the map's folder; the next `--export` adds one run of "
           "them together, 'candidate', at every point of the shape, unless they move a single knob: that "
           "knob's setting is then the combined run).", ""]
    for shape in SHAPES:
        c = candidate_defaults(rows, shape)
        if not c["choices"] and not c["undecided"]:
            continue
        out += [f"{shape.capitalize()}s:", "", "| knob | choice | why |", "|---|---|---|"]
        out += [f"| {k} | {label or 'baseline'} | {why} |" for k, label, why in c["choices"]]
        out += [f"| {k} | undecided | {why} |" for k, why in c["undecided"]]
        mine = (saved or {}).get(shape)
        out += ["", "Saved candidate: " + (", ".join(f"{k} = {v}" for k, v in mine.items()) if mine
                                           else "none yet") + ".", ""]
        check = combined_check_line(rows, shape, mine) if mine else None
        if check:
            out += [check, ""]
    return out


def choose_candidates(rows, out: Path, log) -> int:
    """Saves each shape's candidate once none of its knobs is undecided and one of them moves;
    a shape already saved is kept (its candidate runs may have started: to choose again, remove
    its entry from CANDIDATE_FILE and its 'candidate' runs). Returns 0 if a shape's candidate
    is saved (now or before), else 1."""
    f = Path(out) / CANDIDATE_FILE
    saved = saved_candidates(out)
    for shape in SHAPES:
        c = candidate_defaults(rows, shape)
        if not c["choices"] and not c["undecided"]:
            continue
        for knob, why in c["undecided"]:
            log(f"# {shape}: undecided: {knob}: {why}")
        if shape in saved:
            if saved[shape]["overrides"] != c["overrides"] and not c["undecided"]:
                log(f"# {shape}: kept the saved candidate {saved[shape]['overrides']}; the map now allows "
                    f"{c['overrides']} (remove the entry and the '{shape}' candidate runs to choose again)")
            continue
        if c["undecided"] or not c["overrides"]:
            log(f"# {shape}: no candidate saved: " + ("knobs are undecided" if c["undecided"] else
                                                      "every knob keeps the baseline"))
            continue
        saved[shape] = {"overrides": c["overrides"], "choices": c["choices"]}
        log(f"# {shape}: saved {f}: {c['overrides']}")
    if not saved:
        return 1
    tmp = f.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(saved, indent=1) + "\n")
    tmp.replace(f)
    return 0


# What the map still needs, per point, in card time: each unfinished run's strain left at its own
# steps per strain unit (its partial summary's, else its point's start's: the ε settings scale that
# by 0.2–2×, about cancelling over the three) times the card's time per step of one run among 16.
CARD_MS_PER_STEP = 0.25  # 16 runs of 1000 spheres or 500 dimers at 3.3–4.7 ms per step each, H100 (bench/RESULTS.md)


def run_progress(out: Path) -> tuple:
    """(finished, strain reached, steps per strain unit) of a run folder; (False, 0, None) before it ran."""
    try:
        d = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return False, 0.0, None
    values = d.get("values", {})
    finished = d.get("info", {}).get("status") in ("completed", "jammed")
    sps = values.get("steps_per_strain")
    return finished, float(values.get("strain", 0.0)), (float(sps) if sps else None)


def work_left(plan: Plan, jobs: list, card_ms_per_step: float = CARD_MS_PER_STEP) -> list:
    """Per point (plan order): runs planned and finished, strain units and steps left, and the card
    hours those take with 16 runs sharing it (None where no run of the point has a step rate yet)."""
    out = []
    for point in plan.points:
        pj = [j for j in jobs if j.point.name == point.name]
        start = next((j for j in pj if j.setting is None), None)
        start_rate = run_progress(start.out)[2] if start is not None else None
        progress = {id(j): run_progress(j.out) for j in pj}
        # A further replica's run not begun goes at its setting's rate in another replica.
        own = {getattr(j.setting, "label", j.setting): progress[id(j)][2] for j in pj if progress[id(j)][2]}
        done, strain, steps, unknown = 0, 0.0, 0.0, False
        for j in pj:
            finished, reached, rate = progress[id(j)]
            if finished:
                done += 1
                continue
            left = max(0.0, (plan.preshear if j.setting is None else strain_at(plan, j.point.name)) - reached)
            strain += left
            weight = cost_weight(j.setting) if isinstance(j.setting, Setting) else 1.0  # epsilon's steps
            rate = rate or own.get(getattr(j.setting, "label", j.setting)) or (start_rate and start_rate * weight)
            if rate is None:
                unknown = True
            else:
                steps += left * rate
        hours = None if unknown else steps * card_ms_per_step / 1000 / 3600
        out.append({"point": point.name, "planned": len(pj), "finished": done, "strain_left": strain,
                    "steps_left": None if unknown else steps, "card_hours": hours})
    return out


def work_left_markdown(left: list, card_ms_per_step: float = CARD_MS_PER_STEP) -> list:
    known = [r["card_hours"] for r in left if r["card_hours"] is not None]
    lines = ["#### What the map still needs", "",
             f"Unfinished runs' strain units left at their steps per strain unit (a run's own rate, else "
             f"its setting's in another replica, else its point's start's times the setting's ε ratio), in hours of one card shared by 16 runs ({card_ms_per_step:g} ms of card "
             f"per step of one run, `CARD_MS_PER_STEP`).", "",
             "| point | runs finished (of planned) | strain units left | steps left (10⁶) | card hours |",
             "|---|---|---|---|---|"]
    for r in left:
        steps = "–" if r["steps_left"] is None else f"{r['steps_left'] / 1e6:.2f}"
        hours = "– (no step rate yet)" if r["card_hours"] is None else f"{r['card_hours']:.2f}"
        lines.append(f"| {r['point']} | {r['finished']} of {r['planned']} | {r['strain_left']:.1f} | {steps} | {hours} |")
    lines += [f"| **all** | {sum(r['finished'] for r in left)} of {sum(r['planned'] for r in left)} | "
              f"{sum(r['strain_left'] for r in left):.1f} | | **{sum(known):.2f}**"
              + (" + points without a rate" if len(known) < len(left) else "") + " |", ""]
    return lines


def markdown(rows, vel_table, plan: Plan, header: str, left: list | None = None,
             candidate: dict | None = None) -> str:
    out = [header, ""]
    out += knob_markdown(rows)
    if any(r["knob"] in CHOSEN_KNOBS for r in rows):
        out += resolution_markdown(rows, plan.strain, plan.transient,
                                   {name: strain_at(plan, name) for name in plan.dear})
        out += reference_offsets_markdown(rows)
        out += start_scatter_markdown(rows)
        out += candidate_markdown(rows, candidate)
    if left:
        out += work_left_markdown(left)
    for point in sorted({r["point"] for r in rows}, key=lambda s: [p.name for p in plan.points].index(s)):
        pr = [r for r in rows if r["point"] == point]
        names = [n for n, _ in OBSERVABLES if any(f"{n}_mean" in r for r in pr)]
        titles = dict(OBSERVABLES)
        out += [f"#### {point}", ""]
        if pr[0].get("cost_card"):
            out += [f"Costs alone on an {pr[0]['cost_card']}.", ""]
        out.append("| setting | wall s per strain | cost s per strain | steps per strain | CG it. per solve | "
                   "velocity error (median) | " + " | ".join(f"Δ⟨{titles[n]}⟩" for n in names) + " | dominated by |")
        out.append("|---|---|---|---|---|---|" + "---|" * len(names) + "---|")
        for r in pr:
            if r["status"] != "completed":
                out.append(f"| {r['setting']} | missing |" + " |" * (len(names) + 5))
                continue
            ve = r.get("velocity_error_median")
            cost = (f"{r['cost']:.3g}" if r.get("cost_measured", True) else
                    "– (not yet alone on a card)" if r["cost"] != r["cost"] else f"({r['cost']:.3g})")
            wall = f"{r['seconds_per_strain']:.3g}" + (f" (finished on {r['finished_on']})" if r.get("finished_on") else "")
            out.append(f"| {r['setting']} | {wall} | {cost} | "
                       f"{r['steps_per_strain']:.0f} | "
                       f"{r['cg_iterations_per_solve']:.1f} | {'–' if ve is None else f'{ve:.1e}'} | "
                       + " | ".join(cell(r, n) for n in names) + f" | {r.get('dominated_by', '')} |")
        out.append("")
    if vel_table:
        out += ["#### Per-step velocity error against a cold 1e-12 solve (bench_velocity_error)", "",
                "‖V − V_1e-12‖/‖V_1e-12‖ of the production solve at the same configuration; "
                "median (max) over the samples.", ""]
        variants = sorted({r["variant"] for r in vel_table}, key=lambda v: (v != "warm", v))
        tols = sorted({r["tolerance"] for r in vel_table}, reverse=True)
        for point in [p.name for p in plan.points]:
            pts = [r for r in vel_table if r["point"] == point]
            if not pts:
                continue
            out.append(f"{point}:")
            out.append("")
            out.append("| CG tolerance | " + " | ".join(f"{v}: CG it. | {v}: error" for v in variants) + " |")
            out.append("|---|" + "---|---|" * len(variants))
            for t in tols:
                cells = []
                for v in variants:
                    r = next((x for x in pts if x["variant"] == v and x["tolerance"] == t), None)
                    cells += ["–", "–"] if r is None else [f"{r['cg_iterations_per_solve']:.1f}",
                                                           f"{r['median']:.1e} ({r['max']:.1e})"]
                out.append(f"| {t:.0e} | " + " | ".join(cells) + " |")
            out.append("")
    return "\n".join(out)


def replace_section(path: Path, tag: str, text: str) -> None:
    begin, end = f"<!-- BEGIN {tag} (bench/accuracy.py writes this part) -->", f"<!-- END {tag} -->"
    old = path.read_text() if path.exists() else ""
    block = f"{begin}\n{text}\n{end}"
    if begin in old and end in old:
        new = old[: old.index(begin)] + block + old[old.index(end) + len(end):]
    else:
        new = old.rstrip() + ("\n\n" if old else "") + block + "\n"
    path.write_text(new)


def machine() -> str:
    model = platform.processor() or "unknown CPU"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


# --------------------------------------------------------------------------------------------
# Throughput scaling (bench_throughput)


def scaling(args, log) -> None:
    """Time per step against N with bench_scaling (one process, all sizes in turn)."""
    argv = [args.bench_scaling, "scenes/default.toml", "--set", "control.value=1.0", "--sizes", args.sizes,
            "--threads", str(args.threads), "--particle-steps", str(args.particle_steps), "--csv"]
    if args.backend != "cpu":
        argv += ["--set", f'backend.name="{args.backend}"']
    log("  " + shlex.join(argv))
    if args.dry_run:
        return
    p = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        log(f"  FAILED: {p.stderr.strip()[-500:]}")
    rows = list(csv.DictReader(p.stdout.splitlines()))
    for r in rows:
        for k in r:
            r[k] = float(r[k])
        log(f"  N = {r['N']:.0f}: wall {r['wall_ms_per_step']:.4g} ms/step, CPU {r['cpu_ms_per_step']:.4g} ms/step, "
            f"{r['cg_iterations_per_solve']:.1f} CG it./solve")
    if len(rows) < 2:
        return
    N = np.array([r["N"] for r in rows])
    time_key = "cpu_ms_per_step" if args.backend == "cpu" else "wall_ms_per_step"
    t = np.array([r[time_key] for r in rows])
    s = t * np.array([r["steps_per_strain"] for r in rows]) / 1e3
    it = np.array([r["cg_iterations_per_solve"] for r in rows])
    fit_step = np.polyfit(np.log(N), np.log(t), 1)[0]
    fit_strain = np.polyfit(np.log(N), np.log(s), 1)[0]
    fit_iter = np.polyfit(np.log(N), np.log(t / it), 1)[0]
    tag = args.tag or f"{args.backend}_threads{args.threads}"
    data = ROOT / "bench" / "data" / f"accuracy_scaling_{tag}.csv"
    data.write_text(p.stdout)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    label = "CPU" if args.backend == "cpu" else "wall"
    ax.loglog(N, t, "o-", label=f"{label} ms per step ∝ N^{fit_step:.2f}")
    ax.loglog(N, t / it, "s--", label=f"{label} ms per step per CG iteration ∝ N^{fit_iter:.2f}")
    ax.loglog(N, t[0] * N / N[0], ":", color="gray", label="∝ N")
    ax.set_xlabel("N (spheres)")
    ax.set_ylabel("ms")
    ax.legend(fontsize=7)
    ax.set_title(f"{args.backend}, {args.threads} thread(s), φ = 0.5, τ/σ_r = 1, ε = 1e-3", fontsize=8)
    fig.tight_layout()
    figures = ROOT / "bench" / "figures"
    figures.mkdir(exist_ok=True)
    fig_path = figures / f"accuracy_scaling_{tag}.png"
    fig.savefig(fig_path, dpi=110)
    plt.close(fig)
    cmd = "/usr/bin/python3 bench/accuracy.py " + " ".join(shlex.quote(a) for a in args.argv)
    lines = [f"Machine: {machine()}; {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC. "
             f"Command: `{cmd}`, which runs `{shlex.join(argv)}` (a freshly relaxed random start per N, "
             f"stress control; steps per strain are those of the first steps after the start, not of the "
             f"steady state).", "",
             "| N | warm-up + timed steps | wall ms per step | CPU ms per step | CG it. per solve | "
             "steps per strain | s per strain (" + label + ") |", "|---|---|---|---|---|---|---|"]
    for r, sps in zip(rows, s):
        lines.append(f"| {r['N']:.0f} | {r['warmup']:.0f} + {r['steps']:.0f} | {r['wall_ms_per_step']:.4g} | "
                     f"{r['cpu_ms_per_step']:.4g} | {r['cg_iterations_per_solve']:.1f} | {r['steps_per_strain']:.0f} | "
                     f"{sps:.4g} |")
    lines += ["", f"Least-squares fit in log–log over all N ({label} time): time per step ∝ N^{fit_step:.2f}, per "
              f"CG iteration ∝ N^{fit_iter:.2f}, per strain unit ∝ N^{fit_strain:.2f}. Data "
              f"`{data.relative_to(ROOT)}`, figure `{fig_path.relative_to(ROOT)}`."]
    replace_section(ROOT / "bench" / "ACCURACY.md", f"scaling {tag}", "\n".join(lines))
    log("\n".join(lines))


# --------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--reduced", action="store_const", const="reduced", dest="mode",
                   help="small N, short strains, 3 state points (2 CPU cores, < 20 min)")
    g.add_argument("--full", action="store_const", const="full", dest="mode",
                   help="1000 spheres / 500 dimers, 20 strain units, all 16 state points")
    g.add_argument("--scaling", action="store_const", const="scaling", dest="mode",
                   help="time per step against N (bench_throughput)")
    p.add_argument("--backend", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--dry-run", action="store_true", help="print the runs, run nothing")
    p.add_argument("--analyse-only", action="store_true", help="no runs, analyse what is there")
    p.add_argument("--compact", action="store_true", help="run nothing: write series.npz beside each "
                   "completed run's trajectory.h5 (what the analysis reads, without the trajectory)")
    p.add_argument("--choose-candidate", action="store_true", help="analyse what is there, then save the "
                   f"defaults the verdicts allow as {CANDIDATE_FILE} in the run folder (refused while a knob is "
                   "undecided); the next --export adds their run at every point")
    p.add_argument("--export", action="store_true", help="run nothing: write each run's scene.toml "
                   "and the lists of runs to do, for `densus sweep --run-dirs` (bench/device/accuracy_map.sh)")
    p.add_argument("--parallel", type=int, default=None, help="runs at a time (default 2 on the CPU, "
                   "1 with --backend cuda: processes sharing one GPU time-slice it, bench/RESULTS.md)")
    p.add_argument("--threads", type=int, default=1, help="threads per run")
    p.add_argument("--build", default=None, help="build directory with densus and the bench programs "
                   "(default build-accuracy if it exists, else build)")
    p.add_argument("--out", default=None, help="run directories (default runs/accuracy_<mode>_<backend>)")
    p.add_argument("--points", default=None, help="comma-separated state point names to keep (e.g. "
                   "sphere_phi0.45_tau1)")
    p.add_argument("--replicas", default=None, help="independent starts per point, replacing the plan's: "
                   "comma-separated NAME=K (e.g. sphere_phi0.45_tau1=2); '' for one start everywhere")
    p.add_argument("--count", type=int, default=None, help="override the number of particles "
                   "(spheres; dimers get half)")
    p.add_argument("--strain", type=float, default=None, help="override the strain of the measured runs")
    p.add_argument("--preshear", type=float, default=None, help="override the preshear strain")
    p.add_argument("--transient", type=float, default=None, help="override the discarded strain")
    p.add_argument("--no-velocity", action="store_true", help="skip bench_velocity_error")
    p.add_argument("--sizes", default="1000,10000,100000", help="--scaling: particle numbers")
    p.add_argument("--particle-steps", type=int, default=50000, help="--scaling: timed steps = "
                   "max(3, particle-steps / N), warm-up a third of that")
    p.add_argument("--tag", default=None, help="name of the CSV/figures/Markdown section (default mode_backend)")
    args = p.parse_args(argv)
    args.mode = args.mode or "reduced"
    if args.parallel is None:
        args.parallel = 2 if args.backend == "cpu" else 1
    build = Path(args.build) if args.build else (ROOT / "build-accuracy" if (ROOT / "build-accuracy").exists()
                                                 else ROOT / "build")
    build = build.relative_to(ROOT) if build.is_absolute() and ROOT in build.parents else build
    args.densus = str(build / "densus")
    args.bench_velocity = str(build / "bench_velocity_error")
    args.bench_scaling = str(build / "bench_scaling")
    args.argv = argv if argv is not None else sys.argv[1:]
    os.chdir(ROOT)

    def log(msg):
        print(msg, flush=True)

    if args.mode == "scaling":
        scaling(args, log)
        return 0

    plan = make_plan(args.mode)
    if args.points:
        keep = args.points.split(",")
        known = {q.name: q for q in ALL_POINTS + FULL_POINTS}
        unknown = [name for name in keep if name not in known]
        if unknown:
            print(f"accuracy.py: error: --points: no state point {', '.join(unknown)} (known: "
                  f"{', '.join(sorted(known))})", file=sys.stderr)
            return 2
        plan.points = [known[name] for name in keep]
    if args.replicas is not None:
        try:
            plan.replicas = parse_replicas(args.replicas, [q.name for q in plan.points])
        except ValueError as e:
            print(f"accuracy.py: error: --replicas: {e}", file=sys.stderr)
            return 2
    if args.count:
        plan.count_spheres, plan.count_dimers = args.count, max(1, args.count // 2)
    for name in ("strain", "preshear", "transient"):
        if getattr(args, name) is not None:
            setattr(plan, name, getattr(args, name))
    tag = args.tag or f"{plan.mode}_{args.backend}"
    args.out = args.out or f"runs/accuracy_{tag}"
    try:
        keys = scene_keys(args.densus)
    except (OSError, subprocess.CalledProcessError) as e:
        if not args.dry_run:
            raise
        log(f"# (could not ask {args.densus} for its scene keys: {e}; assuming all)")
        keys = set(BASELINE) | {"solver.precision"}
    jobs, skipped = plan_jobs(plan, args, keys)
    log(f"# {plan.mode}: {len(plan.points)} state points, {len(jobs)} runs, {args.parallel} at a time, "
        f"{args.threads} thread(s) each, out {args.out}")
    for point, s, why in skipped:
        log(f"# skipped {point.name} {s.label}: {why}")
    if args.compact:
        write_compact_series(jobs, log)
        return 0
    if args.export:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        export_run_dirs(jobs, Path(args.out), log)
        return 0
    if args.dry_run:
        for j in jobs:
            log(shlex.join(j.argv))
        if not args.no_velocity:
            for _, _, argv in velocity_jobs(plan, args, keys):
                log(shlex.join(argv))
        return 0
    t0 = time.time()
    if args.choose_candidate:
        args.analyse_only = True
    if not args.analyse_only:
        run_jobs(jobs, args.parallel, log)
    t_runs = time.time() - t0
    velocity, vel_table = ({}, []) if args.no_velocity else run_velocity(plan, args, keys, log)
    t_all = time.time() - t0
    cost_key = "cpu_seconds_per_strain" if args.backend == "cpu" else "gpu_seconds_per_strain"
    cost_label = ("CPU time per strain unit (s, 1 thread)" if args.backend == "cpu"
                  else "GPU time per strain unit of one run alone on the card (s; a point's costs are of one "
                       "kind of card, named with its table; in brackets where not "
                       "measured yet: the run's wall time among up to 15 others, left out of 'dominated by')")
    rows = analyse(plan, jobs, velocity, cost_key)
    data = ROOT / "bench" / "data" / f"accuracy_{tag}.csv"
    write_csv(rows, data)
    axis_label = ("CPU s per strain unit (1 thread)" if args.backend == "cpu"
                  else "GPU s per strain unit, alone\n(bracketed: shared-card wall time)")
    figs = plot_pareto(rows, ROOT / "bench" / "figures", tag, axis_label)
    cmd = "/usr/bin/python3 bench/accuracy.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    header = (
        f"Machine: {machine()}; {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; "
        f"backend {args.backend}, {args.parallel} runs at a time, {args.threads} thread(s) each. "
        f"Command: `{cmd}`" + (f"; runs {t_runs / 60:.1f} min, velocity errors {(t_all - t_runs) / 60:.1f} min."
                               if not args.analyse_only else ".")
        + f"\n\nN = {plan.count_spheres} spheres / {plan.count_dimers} dimers; each point sheared "
        f"{plan.preshear:g} strain units at the baseline, then every setting runs {plan.strain:g} strain units "
        + "".join(f"({name}: {strain_at(plan, name):g}) " for name in plan.dear if strain_at(plan, name) != plan.strain)
        + f"from that configuration; the first {plan.transient:g} are discarded; records every {plan.interval:g}. "
        f"Reference: {', '.join(f'{k} = {v:g}' for k, v in plan.reference.items())}"
        + "".join(f" ({name}: {d.why})" for name, d in plan.dear.items()) + ". Cells: difference from the "
        f"reference ± combined error bar (paired error in brackets); **effect** if |Δ| > {SIGNIFICANCE:g} × "
        f"combined, else noise († noise by the combined error bar but resolved by the paired one: a real "
        f"change of this trajectory segment). Cost for the Pareto plots and 'dominated by': {cost_label}. CSV `{data.relative_to(ROOT)}`, figures "
        + ", ".join(f"`{f.relative_to(ROOT)}`" for f in figs) + "."
    )
    left = work_left(plan, jobs) if args.backend == "cuda" else None
    chosen = choose_candidates(rows, Path(args.out), log) if args.choose_candidate else 0
    replace_section(ROOT / "bench" / "ACCURACY.md", f"accuracy {tag}",
                    markdown(rows, vel_table, plan, header, left, saved_candidate(Path(args.out))))
    log(f"# wrote {data.relative_to(ROOT)}, {len(figs)} figures, bench/ACCURACY.md section 'accuracy {tag}'")
    return chosen


if __name__ == "__main__":
    sys.exit(main())
