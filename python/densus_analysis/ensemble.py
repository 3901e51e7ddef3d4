"""Averages over independent runs of one state point (different seeds).

A single run's blocking error bar is only as good as the run is long compared with the slowest
correlation time (λ1 of dimers wanders on several strain units). Independent seeds give an error
bar that needs no such assumption: the standard error of the per-run means, std / sqrt(n).
"""

from __future__ import annotations

import math

import numpy as np

# Columns that name a state point; runs that differ only in the rest (the seed) are grouped.
GROUP_COLUMNS = (
    "particles.phi",
    "particles.count",
    "control.mode",
    "control.value",
    "contact.friction",
    "particles.shape",
    "alpha",
    "dimer.bond",
    "compat.dimer_stress_double_count",
)


def group_key(row: dict, extra=()) -> tuple:
    return tuple(str(row.get(c, "")) for c in (*GROUP_COLUMNS, *extra))


def ensemble_rows(rows, observables, extra_group=()) -> list:
    """One row per state point: n_runs, n_jammed (runs that jammed: they have no means, so the
    averages are over the n_runs - n_jammed that flowed), and for each observable the mean of
    the per-run means, the standard error over runs (nan for a single run) and the largest
    single-run error bar."""
    groups: dict = {}
    for row in rows:
        groups.setdefault(group_key(row, extra_group), []).append(row)
    out = []
    for key, members in groups.items():
        result = dict(zip((*GROUP_COLUMNS, *extra_group), key))
        result["n_runs"] = len(members)
        result["n_jammed"] = sum(1 for m in members if m.get("status") == "jammed")
        result["runs"] = " ".join(str(m.get("run", "")) for m in members)
        for name in observables:
            means = np.array([float(m.get(f"{name}_mean", math.nan)) for m in members])
            errs = np.array([float(m.get(f"{name}_err", math.nan)) for m in members])
            means = means[np.isfinite(means)]
            result[f"{name}_mean"] = float(np.mean(means)) if means.size else math.nan
            result[f"{name}_seed_err"] = (
                float(np.std(means, ddof=1) / math.sqrt(means.size)) if means.size > 1 else math.nan
            )
            result[f"{name}_run_err_max"] = float(np.nanmax(errs)) if np.isfinite(errs).any() else math.nan
        out.append(result)
    return out


def ensemble_columns(observables, extra_group=()) -> list:
    columns = [*GROUP_COLUMNS, *extra_group, "n_runs", "n_jammed"]
    for name in observables:
        columns += [f"{name}_mean", f"{name}_seed_err", f"{name}_run_err_max"]
    return columns + ["runs"]


def difference(a: dict, b: dict, name: str) -> tuple:
    """(a − b, its standard error, the difference in units of that error) for one observable."""
    d = a[f"{name}_mean"] - b[f"{name}_mean"]
    e = math.hypot(a[f"{name}_seed_err"], b[f"{name}_seed_err"])
    return d, e, d / e if e > 0 else math.nan
