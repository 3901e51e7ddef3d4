"""Rows of a `summarize` CSV: reading, filtering and grouping them into panels and curves.

Every table figure of docs/analysis.md follows the paper's layout: one panel per aspect ratio
α (spheres are α = 1), one curve per volume fraction φ, points in order of the imposed stress
τ/σ_r (`control.value`). Friction coefficients are kept apart: when the rows mix several μ_p,
curves are split by (φ, μ_p) as well.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np


def number(text) -> float:
    """float(text), NaN for an empty or non-numeric cell."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def read_rows(path) -> list:
    """The rows of a CSV written by `summarize --csv`, as dicts of strings."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: a directory, not a CSV from `summarize --csv` (summarize it first)")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a CSV from `summarize --csv`)")
    try:
        with open(path, newline="", encoding="utf-8") as stream:
            rows = list(csv.DictReader(stream))
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a CSV from `summarize --csv` (not UTF-8 text)") from None
    if not rows:  # an empty file, or a single line: no run in it (it read as "no rows to plot")
        raise ValueError(f"{path}: no rows (a CSV from `summarize --csv` has a header line and a line per run)")
    return rows


def require(rows, columns, what: str = "this figure") -> None:
    """Raise ValueError unless the rows are non-empty and have every column."""
    if not rows:
        raise ValueError(f"no rows to plot for {what}")
    missing = [c for c in columns if c not in rows[0]]
    if missing:
        raise ValueError(
            f"{what} needs the columns {', '.join(missing)} (write the CSV with `summarize`)"
        )


def alpha(row) -> float:
    """Aspect ratio of a row: the `alpha` column, else 1 for spheres and
    particles.aspect_ratio for dimers (the resolved scene of a sphere run still carries the
    default aspect_ratio, which does not apply to it)."""
    value = number(row.get("alpha"))
    if math.isfinite(value):
        return value
    if row.get("particles.shape", "sphere") != "dimer":
        return 1.0
    return number(row.get("particles.aspect_ratio"))


def jammed(row) -> bool:
    """A row of a run that jammed (status "jammed"): the flow stopped under its applied stress,
    and its statistics are empty (docs/physics/jamming_detection.md)."""
    return row.get("status") == "jammed"


def parse_where(conditions) -> list:
    """["key=value", ...] -> [(key, value)]; ValueError on a malformed condition."""
    parsed = []
    for condition in conditions or ():
        key, sep, value = condition.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--where {condition!r}: expected COLUMN=VALUE")
        parsed.append((key.strip(), value.strip()))
    return parsed


def _matches(cell, wanted: str) -> bool:
    a, b = number(cell), number(wanted)
    if math.isfinite(a) and math.isfinite(b):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return str(cell) == wanted


def select(rows, where) -> list:
    """Rows whose columns equal every (key, value) of `where` (numbers compared as numbers;
    the key `alpha` uses `alpha(row)`)."""
    where = parse_where(where) if where and isinstance(where[0], str) else list(where or ())
    if rows and where:
        for key, _ in where:
            if key != "alpha" and key not in rows[0]:
                raise ValueError(f"--where {key}=...: the CSV has no column {key!r}")
    out = []
    for row in rows:
        if all(_matches(alpha(row) if key == "alpha" else row.get(key), value)
               for key, value in where):
            out.append(row)
    if rows and where and not out:
        shown = " ".join(f"--where {key}={value}" for key, value in where)
        raise ValueError(f"{shown}: no row of the {len(rows)} matches")
    return out


def near(value: float, target: float, rel: float = 1e-6) -> bool:
    return math.isfinite(value) and math.isclose(value, target, rel_tol=rel, abs_tol=1e-12)


def mixed_friction(rows) -> bool:
    return len({number(r.get("contact.friction")) for r in rows}) > 1


def panels(rows) -> dict:
    """{alpha: [rows]} in increasing α."""
    out = {}
    for row in rows:
        out.setdefault(alpha(row), []).append(row)
    return dict(sorted(out.items()))


def curves(rows, split_friction: bool | None = None) -> dict:
    """{(phi,) or (phi, mu_p): [rows sorted by control.value]} in increasing φ."""
    if split_friction is None:
        split_friction = mixed_friction(rows)
    out = {}
    for row in rows:
        phi = number(row.get("particles.phi"))
        key = (phi, number(row.get("contact.friction"))) if split_friction else (phi,)
        out.setdefault(key, []).append(row)
    for key, group in out.items():
        order = np.argsort([number(r.get("control.value")) for r in group], kind="stable")
        out[key] = [group[i] for i in order]
    return dict(sorted(out.items()))


def curve_label(key) -> str:
    label = f"φ = {key[0]:.3g}"
    if len(key) > 1:
        label += f", $\\mu_p$ = {key[1]:g}"
    return label


def alpha_label(value: float) -> str:
    return "spheres (α = 1)" if value == 1.0 else f"α = {value:g}"


def column(rows, name: str) -> np.ndarray:
    return np.array([number(r.get(name)) for r in rows], dtype=float)


def error_column(rows, observable: str, errorbar: str) -> np.ndarray | None:
    """The error bars of `observable` per row: its `_std` (the paper's convention: the
    standard deviation of the steady-state series), its `_err` (the correlation-corrected
    standard error of the mean) or None ("none"). Missing cells count as 0."""
    if errorbar == "none":
        return None
    if errorbar not in ("std", "err"):
        raise ValueError(f"--errorbar {errorbar!r}: expected std, err or none")
    return np.nan_to_num(column(rows, f"{observable}_{errorbar}"))
