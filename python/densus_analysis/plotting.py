"""Figures: the time series of one run, and flow curves from a summary CSV. Agg backend only."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the backend)
import numpy as np  # noqa: E402

from .reader import Run, normal_stress_ratio  # noqa: E402
from .statistics import DEFAULT_TRANSIENT, describe, steady_mask  # noqa: E402


MIN_LOG_DECADES = 1.5  # a log axis spans at least this much, so a power of ten is labelled


def readable_log_axes(fig) -> None:
    """A log axis whose data span less than MIN_LOG_DECADES (a panel of one or two points) gets
    matplotlib's labels on its minor ticks, which overlap into an unreadable row: widen it about
    the data's geometric centre and label the major ticks only."""
    from matplotlib.ticker import NullFormatter

    for ax in fig.axes:
        for axis, get, set_ in ((ax.xaxis, ax.get_xlim, ax.set_xlim),
                                (ax.yaxis, ax.get_ylim, ax.set_ylim)):
            if axis.get_scale() != "log":
                continue
            lo, hi = get()
            if not (0 < lo < hi) or np.log10(hi / lo) >= MIN_LOG_DECADES:
                continue
            centre, half = np.sqrt(lo * hi), 10 ** (MIN_LOG_DECADES / 2)
            set_(centre / half, centre * half)
            axis.set_minor_formatter(NullFormatter())


def save_figure(fig, out) -> list:
    """Save as PNG; a name ending in .pdf gives the PDF and a PNG beside it. Returns the paths.
    Narrow log axes are widened first (readable_log_axes)."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix == ".png":
        paths = [out]
    elif suffix == ".pdf":
        paths = [out, out.with_suffix(".png")]
    else:
        raise ValueError(f"{out}: the output name must end in .png or .pdf")
    out.parent.mkdir(parents=True, exist_ok=True)
    readable_log_axes(fig)
    for path in paths:  # whole or not at all: a temporary file of the same format, renamed
        temporary = path.with_name(f".{path.stem}.tmp{path.suffix}")
        try:
            fig.savefig(temporary, dpi=150, bbox_inches="tight")
            os.replace(temporary, path)
        finally:
            temporary.unlink(missing_ok=True)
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


def plot_flow_curve(rows, out, errorbar: str = "std", overlay_spheres: bool = False) -> list:
    """<eta_r> against <gdot t0> with error bars, log-log, one curve per phi (one panel per
    aspect ratio when the rows hold several): `figures.figure_flow_curve`, saved to `out`.

    rows: dicts as read from the `summarize` CSV. Within a curve the points are joined in
    order of the imposed control value, so an S-shaped (DST) curve shows as such. When the
    rows mix friction coefficients, curves are split by (phi, mu_p).
    """
    from .figures import figure_flow_curve

    fig, _ = figure_flow_curve(list(rows), errorbar, overlay_spheres)
    return save_figure(fig, out)
