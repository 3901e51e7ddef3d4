"""Figures: the time series of one run, and flow curves from a summary CSV. Agg backend only."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the backend)
import numpy as np  # noqa: E402

from .reader import Run, normal_stress_ratio  # noqa: E402
from .statistics import DEFAULT_TRANSIENT, describe, steady_mask  # noqa: E402


def save_figure(fig, out) -> list:
    """Save as PNG; a name ending in .pdf gives the PDF and a PNG beside it. Returns the paths."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix == ".png":
        paths = [out]
    elif suffix == ".pdf":
        paths = [out, out.with_suffix(".png")]
    else:
        raise ValueError(f"{out}: the output name must end in .png or .pdf")
    out.parent.mkdir(parents=True, exist_ok=True)
    for path in paths:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return paths


def state_point_label(scene_get) -> str:
    """A one-line description of the state point; scene_get("table.key") returns a value."""
    parts = []
    phi = scene_get("particles.phi")
    if phi is not None:
        parts.append(f"φ = {phi:g}")
    mode, value = scene_get("control.mode"), scene_get("control.value")
    if value is not None:
        if mode == "rate":
            parts.append(f"$\\dot\\gamma\\,t_0$ = {value:g}")
        else:
            parts.append(f"$\\tau/\\sigma_r$ = {value:g}")
    friction = scene_get("contact.friction")
    if friction is not None:
        parts.append(f"$\\mu_p$ = {friction:g}")
    count = scene_get("particles.count")
    if count is not None:
        parts.append(f"N = {count}")
    return ", ".join(parts)


def plot_series(run: Run, out, transient: float = DEFAULT_TRANSIENT) -> list:
    """eta_r, N1/(eta_f gdot) and N2/(eta_f gdot) against strain, the transient shaded,
    with the steady-state mean as a dashed line."""
    if run.n_records == 0:
        raise ValueError(f"{run.path}: no records yet, nothing to plot")
    strain = np.asarray(run.strain, dtype=float)
    panels = [
        (np.asarray(run.observables["eta_r"], dtype=float), r"$\eta_r$"),
        (normal_stress_ratio(run, "N1"), r"$N_1/(\eta_f\dot\gamma)$"),
        (normal_stress_ratio(run, "N2"), r"$N_2/(\eta_f\dot\gamma)$"),
    ]
    steady = steady_mask(strain, transient)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.4, 7.2))
    lo = -transient if strain.min() < 0 else 0.0
    hi = transient if strain.max() > 0 else 0.0
    for ax, (values, label) in zip(axes, panels):
        ax.plot(strain, values, lw=0.8, color="C0")
        if transient > 0:
            ax.axvspan(lo, hi, color="0.88", zorder=0, label="transient (discarded)")
        stats = describe(values[steady])
        if stats.n > 0:
            ax.hlines(stats.mean, strain[steady].min(), strain[steady].max(), colors="C3",
                      linestyles="--", label=f"steady mean {stats.mean:.4g} ± {stats.err:.2g}")
        ax.set_ylabel(label)
        ax.legend(loc="best", fontsize="small", frameon=False)
    if strain.size > 1:
        axes[-1].set_xlim(strain.min(), strain.max())
    axes[-1].set_xlabel(r"strain $\gamma$")
    axes[0].set_title(state_point_label(run.scene_value), fontsize="medium")
    fig.align_ylabels(axes)
    return save_figure(fig, out)


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def plot_flow_curve(rows, out) -> list:
    """<eta_r> against <gdot t0> with error bars, log-log, one curve per phi.

    rows: dicts as read from the `summarize` CSV. Within a curve the points are joined in
    order of the imposed control value, so an S-shaped (DST) curve shows as such. When the
    CSV mixes friction coefficients, curves are split by (phi, mu_p).
    """
    rows = list(rows)
    needed = ("particles.phi", "shear_rate_mean", "eta_r_mean")
    if not rows or any(key not in rows[0] for key in needed):
        raise ValueError(f"the CSV needs the columns {', '.join(needed)} (from `summarize`)")
    frictions = {row.get("contact.friction") for row in rows}
    split_friction = len(frictions) > 1
    curves = {}
    for row in rows:
        phi = _number(row["particles.phi"])
        key = (phi, _number(row.get("contact.friction"))) if split_friction else (phi,)
        curves.setdefault(key, []).append(row)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    plotted = 0
    for key in sorted(curves):
        group = curves[key]
        order = np.argsort([_number(r.get("control.value")) for r in group], kind="stable")
        group = [group[i] for i in order]
        x = np.array([_number(r["shear_rate_mean"]) for r in group])
        y = np.array([_number(r["eta_r_mean"]) for r in group])
        xerr = np.nan_to_num([_number(r.get("shear_rate_err")) for r in group])
        yerr = np.nan_to_num([_number(r.get("eta_r_err")) for r in group])
        ok = (x > 0) & (y > 0)  # log axes
        if not ok.any():
            continue
        label = f"φ = {key[0]:.3g}" + (f", $\\mu_p$ = {key[1]:g}" if split_friction else "")
        ax.errorbar(x[ok], y[ok], xerr=xerr[ok], yerr=yerr[ok], marker="o", ms=4,
                    capsize=3, lw=1, label=label)
        plotted += 1
    if plotted == 0:
        plt.close(fig)
        raise ValueError("no row has a positive mean shear rate and viscosity to plot")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"shear rate $\dot\gamma\,t_0$")
    ax.set_ylabel(r"relative viscosity $\eta_r$")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    return save_figure(fig, out)
