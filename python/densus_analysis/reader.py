"""Read a densus run directory: trajectory.h5 (docs/output.md), its scene and summary.json.

The file may still be being written: the simulator flushes after every record and does not
lock the file. Records are appended to one observable after another, so for an instant the
datasets can differ in length by one; `load_run` keeps the first T records, T the shortest
length, so that every array of the record set has the same number of records.

The record set is the scalar observables of docs/output.md (`RECORD_OBSERVABLES`) and the
stress tensors, all appended together. Any other element under /observables (for example a
nested "order/lambda1") may have its own cadence: it is returned as a `Series` with its own
step and time, and does not shorten the record set.
"""

from __future__ import annotations

import json
import os
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The writer does not lock the file; without this, opening a file that is being written can
# fail. Must be set before the HDF5 library is loaded (older h5py lack File(locking=...)).
os.environ.setdefault("HDF5_USE_FILE_LOCKING", "FALSE")

import h5py  # noqa: E402  (after the environment variable on purpose)

TRAJECTORY = "trajectory.h5"
SUMMARY = "summary.json"
STRESS_COMPONENTS = ("xx", "yy", "zz", "xy", "xz", "yz")
# Scalar observables appended together, one record each (docs/output.md).
RECORD_OBSERVABLES = (
    "strain", "time", "shear_rate", "dt", "eta_r", "N1", "N2", "N1_eta", "N2_eta", "N1_tau",
    "N2_tau", "pressure", "mu_M", "J", "contacts", "frictional_contacts", "sliding_contacts",
    "lubricated_pairs", "min_gap", "cg_iterations", "cg_residual",
)  # fmt: skip

# Code units (PHYSICS.md §1.1): a = 1, t0 = 1, so the solvent viscosity is 1/(6 pi).
ETA_F = 1.0 / (6.0 * np.pi)


@dataclass
class Series:
    """An element outside the record set: its own step [S], time [S] and value [S, ...]."""

    step: np.ndarray
    time: np.ndarray
    value: np.ndarray
    unit: str | None = None


@dataclass
class Run:
    """One run, its records aligned: record i of every array is the same simulation step.

    observables: name -> [T] array (strain, time, shear_rate, eta_r, N1, ..., contacts),
    stress: effect (total, solvent, hydrodynamic, contact, repulsion, bond, cohesion; files
    written before cohesion existed lack it) -> [T, 6] array in
    the order xx yy zz xy xz yz, units: dataset path -> `unit` attribute, scene: the resolved
    scene as a dict ({} if the file has none yet), summary: summary.json as a dict, or None
    while the run has not written one. series: name -> `Series` for any other element under
    /observables (own cadence, not cut to T).
    """

    path: Path
    step: np.ndarray
    time: np.ndarray
    observables: dict = field(default_factory=dict)
    stress: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)
    scene_toml: str = ""
    summary: dict | None = None
    series: dict = field(default_factory=dict)

    @property
    def n_records(self) -> int:
        return int(self.step.shape[0])

    @property
    def strain(self) -> np.ndarray:
        return self.observables["strain"]

    @property
    def status(self) -> str:
        """summary.json's info.status ("completed", ...), or "unknown" without a summary."""
        if not self.summary:
            return "unknown"
        return str(self.summary.get("info", {}).get("status", "unknown"))

    def scene_value(self, dotted: str, default=None):
        """A scene field by its dotted name, e.g. "particles.phi"."""
        return scene_value(self.scene, dotted, default)

    def stress_component(self, effect: str, component: str) -> np.ndarray:
        """One component ("xy", ...) of a stress tensor series, e.g. ("total", "xy")."""
        return self.stress[effect][:, STRESS_COMPONENTS.index(component)]


def scene_value(scene: dict, dotted: str, default=None):
    """Look up "table.key" in a nested scene dict; `default` if any part is missing."""
    node = scene
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def _open(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r", locking=False)
    except TypeError:  # h5py < 3.5: the environment variable above does the job
        return h5py.File(path, "r")


def _elements(group: h5py.Group, prefix: str) -> dict:
    """Time-dependent elements (groups holding step, time, value) below `group`, by path.

    A group holding only some of the three (an element being created) is skipped.
    """
    found = {}
    for name, item in group.items():
        if not isinstance(item, h5py.Group):
            continue
        if "value" in item or "step" in item:
            if all(key in item for key in ("step", "time", "value")):
                found[f"{prefix}{name}"] = item
        else:
            found.update(_elements(item, f"{prefix}{name}/"))
    return found


def _as_text(value) -> str:
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def _in_record_set(name: str) -> bool:
    return name in RECORD_OBSERVABLES or name.startswith("stress/")


def _check_components(path: Path, name: str, dataset) -> None:
    components = dataset.attrs.get("components")
    if components is not None and _as_text(components).split() != list(STRESS_COMPONENTS):
        raise ValueError(
            f"{path}: /observables/{name} has components {_as_text(components)!r}; "
            f"expected {' '.join(STRESS_COMPONENTS)!r}"
        )


def _read(path: Path) -> Run:
    with _open(path) as f:
        if "h5md" not in f:  # densus creates it with the file (docs/output.md)
            raise OSError("no /h5md group: not an H5MD trajectory written by densus")
        elements = _elements(f["observables"], "") if "observables" in f else {}
        record_set = {k: e for k, e in elements.items() if _in_record_set(k)}
        lengths = [
            min(e["value"].shape[0], e["step"].shape[0], e["time"].shape[0])
            for e in record_set.values()
        ]
        # Datasets only grow, so slicing to the T read here is safe while the writer appends.
        n = min(lengths) if lengths else 0
        step = np.zeros(0, dtype=np.int64)
        times = np.zeros(0)
        observables, stress, units, series = {}, {}, {}, {}
        for name, element in elements.items():
            unit = element["value"].attrs.get("unit")
            unit = None if unit is None else _as_text(unit)
            if unit is not None:
                units[name] = unit
            if name not in record_set:
                m = min(element["value"].shape[0], element["step"].shape[0],
                        element["time"].shape[0])
                series[name] = Series(element["step"][:m], element["time"][:m],
                                      element["value"][:m], unit)
                continue
            value = element["value"][:n]
            if name.startswith("stress/"):
                _check_components(path, name, element["value"])
                stress[name[len("stress/") :]] = np.asarray(value, dtype=float)
            else:
                observables[name] = np.asarray(value)
            element_step = element["step"][:n]
            if step.size == 0 and n:
                step, times = element_step, element["time"][:n]
            elif not np.array_equal(element_step, step):
                raise ValueError(
                    f"{path}: /observables/{name}/step differs from the other observables; "
                    "docs/output.md requires all observables to be appended together"
                )
        scene_toml = ""
        if "parameters" in f and "scene_toml" in f["parameters"].attrs:
            scene_toml = _as_text(f["parameters"].attrs["scene_toml"])
    try:
        scene = tomllib.loads(scene_toml) if scene_toml else {}
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: /parameters scene_toml is not valid TOML: {error}") from None
    return Run(path.parent, step, times, observables, stress, units, scene, scene_toml,
               series=series)


def load_run(run_dir, retries: int = 3, retry_delay: float = 0.5) -> Run:
    """Load a run directory (or a trajectory.h5 path) into a `Run`.

    Reads whatever records are there, so it works on a run in progress. An HDF5 read that
    races the writer (OSError) is retried `retries` times, `retry_delay` seconds apart.
    """
    path = Path(run_dir)
    if path.is_dir():
        path = path / TRAJECTORY
    elif path.is_file() and path.name != TRAJECTORY:
        # A run is its directory: its summary, and what other readers open beside the file.
        raise ValueError(f"{path}: not a run directory (expected a directory holding {TRAJECTORY}, "
                         "or that file)")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (expected a run directory with {TRAJECTORY})")
    for attempt in range(retries + 1):
        try:
            run = _read(path)
            break
        except OSError as error:
            if attempt == retries:  # h5py's message does not name the file
                raise OSError(f"{path}: not a readable densus trajectory ({error})") from None
            time.sleep(retry_delay)
    summary_path = path.parent / SUMMARY
    if summary_path.is_file():
        try:
            run.summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise ValueError(f"{summary_path}: not valid JSON: {error}") from None
    return run


def normal_stress_ratio(run: Run, name: str) -> np.ndarray:
    """N1/(eta_f gdot) or N2/(eta_f gdot) ("N1" or "N2"): the stored N1_eta, N2_eta if present,
    else computed from N and shear_rate."""
    stored = run.observables.get(f"{name}_eta")
    if stored is not None:
        return np.asarray(stored, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return run.observables[name] / (ETA_F * run.observables["shear_rate"])
