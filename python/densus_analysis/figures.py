"""The paper's figures (docs/analysis.md, "Making the paper's figures").

Each `figure_*` function builds a matplotlib figure and returns `(fig, data)`, where `data`
holds the numbers drawn (and any fit), so that the tests can check them against constructed
inputs; the command line saves the figure with `save_figure`. Table figures take the rows of a
`summarize` CSV (see tables.py for the panel/curve layout: one panel per aspect ratio, one curve
per volume fraction); `figure_cos_beta` and `figure_switch` read runs directly.

Error bars (`errorbar`): "std" (default) is the standard deviation of the steady-state series,
as in the paper's figures; "err" is the correlation-corrected standard error of the mean;
"none" draws none.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import tables as T  # noqa: E402
from .fits import fit_jamming, fit_mu_J  # noqa: E402
from .reader import Run  # noqa: E402
from .statistics import DEFAULT_TRANSIENT, steady_mask  # noqa: E402

TAU_LABEL = r"$\tau/\sigma_r$"
MARKERS = "osD^v<>ph*"

# The cos(beta) histogram of docs/output.md: 40 bins on [-1, 1].
COS_BETA_RANGE = (-1.0, 1.0)


# --------------------------------------------------------------------------------------------
# Layout helpers


def panel_grid(n: int, width: float = 4.6, height: float = 3.6):
    """A figure with n panels (1 x n up to 2, then 2 columns); unused axes are removed."""
    n = max(int(n), 1)
    cols = n if n <= 2 else 2
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        fig.delaxes(ax)
    return fig, flat[:n]


def _errorbar(ax, x, y, yerr=None, xerr=None, **kwargs):
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ax.get_xscale() == "log" or kwargs.pop("logx", False):
        ok &= x > 0
    if kwargs.pop("logy", False):
        ok &= y > 0
    if not ok.any():
        return None
    pick = (lambda e: None if e is None else np.asarray(e, float)[ok])
    kwargs.setdefault("capsize", 2.5)
    kwargs.setdefault("ms", 4)
    kwargs.setdefault("lw", 1)
    return ax.errorbar(x[ok], y[ok], yerr=pick(yerr), xerr=pick(xerr), **kwargs)


def _no_data(ax, text="no data"):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _split_spheres(rows, overlay_spheres: bool):
    """(panel rows, sphere rows drawn as dashed lines in the first dimer panel)."""
    if not overlay_spheres:
        return rows, []
    spheres = [r for r in rows if T.alpha(r) == 1.0]
    dimers = [r for r in rows if T.alpha(r) != 1.0]
    if not dimers:
        return rows, []
    return dimers, spheres


# --------------------------------------------------------------------------------------------
# Generic: an observable against the applied stress, one panel per alpha, one curve per phi


def figure_vs_stress(rows, observable: str, ylabel: str, errorbar: str = "std",
                     logy: bool = False, inset: str | None = None, inset_ylabel: str = "",
                     inset_loc: str = "lower left", overlay_spheres: bool = False,
                     title: str = ""):
    """<observable> against tau/sigma_r (control.value), log x. With `inset` (another
    observable) each panel gets an inset of that observable against tau/sigma_r.

    data: {alpha: {curve key: {"x", "y", "yerr", "inset_y"}}}.
    """
    T.require(rows, ("control.value", "particles.phi", f"{observable}_mean"), title or observable)
    stress_rows = [r for r in rows if r.get("control.mode", "stress") in ("stress", "")]
    if not stress_rows:
        raise ValueError("no stress-controlled rows: the x axis is the applied stress")
    panel_rows, sphere_rows = _split_spheres(stress_rows, overlay_spheres)
    groups = T.panels(panel_rows)
    split = T.mixed_friction(stress_rows)
    fig, axes = panel_grid(len(groups))
    data = {}
    for ax, (a, group) in zip(axes, groups.items()):
        ax.set_xscale("log")
        if logy:
            ax.set_yscale("log")
        sub = None
        if inset:
            sub = ax.inset_axes(_INSET_BOXES[inset_loc])
            sub.set_xscale("log")
            sub.tick_params(labelsize="x-small")
            sub.set_ylabel(inset_ylabel, fontsize="x-small")
        data[a] = {}
        extra = sphere_rows if (sphere_rows and ax is axes[0]) else []
        for style, source in (("points", group), ("spheres", extra)):
            for i, (key, curve) in enumerate(T.curves(source, split).items()):
                x = T.column(curve, "control.value")
                y = T.column(curve, f"{observable}_mean")
                yerr = T.error_column(curve, observable, errorbar)
                entry = {"x": x, "y": y, "yerr": yerr}
                if style == "points":
                    kw = dict(marker=MARKERS[i % len(MARKERS)], label=T.curve_label(key))
                    color = None
                else:
                    kw = dict(ls="--", marker="", label=f"spheres, {T.curve_label(key)}")
                    color = "0.35"
                    entry["spheres"] = True
                    key = ("spheres",) + key
                line = _errorbar(ax, x, y, yerr, logy=logy, color=color, **kw)
                if sub is not None:
                    iy = T.column(curve, f"{inset}_mean")
                    entry["inset_y"] = iy
                    if line is not None:
                        color = line.lines[0].get_color()
                    sub.plot(x[np.isfinite(iy) & (x > 0)], iy[np.isfinite(iy) & (x > 0)],
                             marker=kw.get("marker") or None, ms=3, lw=0.8, color=color,
                             ls=kw.get("ls", "-"))
                data[a][key] = entry
        ax.set_title(T.alpha_label(a), fontsize="medium")
        ax.set_xlabel(TAU_LABEL)
        ax.set_ylabel(ylabel)
        if ax.lines or ax.collections:
            ax.legend(loc="best", fontsize="x-small", frameon=False)
        else:
            _no_data(ax)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    if title:
        fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig, data


_INSET_BOXES = {
    "lower left": [0.12, 0.1, 0.36, 0.34],
    "lower right": [0.6, 0.1, 0.36, 0.34],
    "upper left": [0.12, 0.58, 0.36, 0.34],
    "upper right": [0.6, 0.58, 0.36, 0.34],
}
INSET_LOCATIONS = tuple(_INSET_BOXES)


# --------------------------------------------------------------------------------------------
# Fig. 1 (and 13, left): flow curves


def _jammed_markers(ax, jams, y_flowing):
    """Jammed points of a panel's curves: where each curve ends. A stress-controlled point lies
    on its constant-stress line eta_r = (tau/sigma_r) / (gdot t0); jamming sends it up that line
    to eta_r -> infinity. Each is drawn as an open upward triangle where its line leaves the top
    of the panel (three times the largest flowing viscosity drawn, or, without any, the
    viscosity bound 1/jamming_window_rate), joined by a dotted line to the curve's last flowing
    point below its stress. `jams`: [(entry, color, flowing x, flowing y, flowing tau, rows)].
    """
    finite = [y for y in y_flowing if np.isfinite(y) and y > 0]
    bounds = [1.0 / T.number(r.get("jamming_window_rate")) for *_, rows in jams for r in rows]
    bounds = [b for b in bounds if math.isfinite(b) and b > 0]
    if finite:
        top = 3.0 * max(finite)
    elif bounds:
        top = min(bounds)
    else:
        top = 1e3
    labelled = False
    for entry, color, fx, fy, ftau, rows in jams:
        taus = np.array([T.number(r.get("control.value")) for r in rows])
        x, y = taus / top, np.full(taus.shape, top)
        entry["jammed"] = {"tau": taus, "x": x, "y": y}
        for tau, xj, yj in zip(taus, x, y):
            below = np.flatnonzero((ftau < tau) & np.isfinite(fx) & np.isfinite(fy) & (fx > 0))
            if below.size:
                k = below[np.argmax(ftau[below])]
                ax.plot([fx[k], xj], [fy[k], yj], ls=":", lw=0.8, color=color)
        ax.plot(x, y, ls="none", marker="^", ms=7, mfc="none", mew=1.2, color=color,
                label=None if labelled else "jammed (flow stopped)")
        labelled = True


def figure_flow_curve(rows, errorbar: str = "std", overlay_spheres: bool = False):
    """<eta_r> against <gdot t0>, log-log, one panel per alpha, one curve per phi, points
    joined in order of the imposed stress (an S-shaped DST curve shows as such). A jammed
    point (status "jammed") is where its curve ends: an open upward triangle on its
    constant-stress line at the top of the panel (_jammed_markers).

    data: {alpha: {curve key: {"x", "y", "xerr", "yerr", and "jammed": {"tau", "x", "y"} when
    the curve has jammed points}}}.
    """
    T.require(rows, ("particles.phi", "shear_rate_mean", "eta_r_mean"), "the flow curve")
    panel_rows, sphere_rows = _split_spheres(rows, overlay_spheres)
    groups = T.panels(panel_rows)
    split = T.mixed_friction(rows)
    fig, axes = panel_grid(len(groups))
    data, plotted = {}, 0
    for ax, (a, group) in zip(axes, groups.items()):
        ax.set_xscale("log")
        ax.set_yscale("log")
        data[a] = {}
        jams, y_flowing = [], []
        extra = sphere_rows if (sphere_rows and ax is axes[0]) else []
        for style, source in (("points", group), ("spheres", extra)):
            for i, (key, curve) in enumerate(T.curves(source, split).items()):
                flowing = [r for r in curve if not T.jammed(r)]
                x = T.column(flowing, "shear_rate_mean")
                y = T.column(flowing, "eta_r_mean")
                xerr = T.error_column(flowing, "shear_rate", errorbar)
                yerr = T.error_column(flowing, "eta_r", errorbar)
                if style == "points":
                    color = f"C{i % 10}"
                    kw = dict(marker=MARKERS[i % len(MARKERS)], label=T.curve_label(key),
                              color=color)
                else:
                    color = "0.35"
                    kw = dict(ls="--", marker="", color=color,
                              label=f"spheres, {T.curve_label(key)}")
                    key = ("spheres",) + key
                if _errorbar(ax, x, y, yerr, xerr, logy=True, **kw) is not None:
                    plotted += 1
                data[a][key] = {"x": x, "y": y, "xerr": xerr, "yerr": yerr}
                y_flowing.extend(y)
                jammed = [r for r in curve if T.jammed(r)]
                if jammed:
                    jams.append((data[a][key], color, x, y,
                                 T.column(flowing, "control.value"), jammed))
        if jams:
            _jammed_markers(ax, jams, y_flowing)
            plotted += 1
        ax.set_title(T.alpha_label(a), fontsize="medium")
        ax.set_xlabel(r"shear rate $\dot\gamma\,t_0$")
        ax.set_ylabel(r"relative viscosity $\eta_r$")
        if ax.lines or ax.collections:
            ax.legend(loc="best", fontsize="x-small", frameon=False)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    if plotted == 0:
        plt.close(fig)
        raise ValueError("no row has a positive mean shear rate and viscosity to plot")
    fig.tight_layout()
    return fig, data


# --------------------------------------------------------------------------------------------
# Figs. 3 and 5: N1, N2 against the stress, with N/tau insets


def figure_normal_stress(rows, which: str = "N1", errorbar: str = "std",
                         inset_loc: str = "lower left", overlay_spheres: bool = False):
    """N/(eta_f gdot) against tau/sigma_r per alpha and phi, inset N/tau against tau/sigma_r."""
    if which not in ("N1", "N2"):
        raise ValueError(f"which = {which!r}: expected N1 or N2")
    inset = None if inset_loc == "none" else f"{which}_tau"
    return figure_vs_stress(
        rows, f"{which}_eta", rf"${which[0]}_{which[1]}/(\eta_f\dot\gamma)$", errorbar,
        inset=inset, inset_ylabel=rf"${which[0]}_{which[1]}/\tau$",
        inset_loc=inset_loc if inset else "lower left", overlay_spheres=overlay_spheres)


# --------------------------------------------------------------------------------------------
# Fig. 4: N1/tau and N2/tau against alpha at one phi and two stresses


def _taus(rows):
    return sorted({T.number(r.get("control.value")) for r in rows
                   if math.isfinite(T.number(r.get("control.value")))})


def figure_normal_stress_alpha(rows, phi: float = 0.5, taus=None, errorbar: str = "std"):
    """N1/tau (left) and N2/tau (right) against alpha at volume fraction `phi`, one curve per
    applied stress (default: the smallest and the largest tau/sigma_r of the rows at phi).

    data: {"taus": [...], tau: {"alpha", "N1", "N2", "N1_err", "N2_err"}}.
    """
    T.require(rows, ("particles.phi", "control.value", "N1_tau_mean", "N2_tau_mean"),
              "N/tau against alpha")
    at_phi = [r for r in rows if T.near(T.number(r.get("particles.phi")), phi)]
    if not at_phi:
        raise ValueError(f"no rows at particles.phi = {phi:g}")
    present = _taus(at_phi)
    taus = [present[0], present[-1]] if not taus else list(taus)
    taus = list(dict.fromkeys(taus))
    fig, axes = panel_grid(2)
    data = {"taus": taus}
    for j, tau in enumerate(taus):
        sel = [r for r in at_phi if T.near(T.number(r.get("control.value")), tau)]
        if not sel:
            raise ValueError(f"no rows at particles.phi = {phi:g} and control.value = {tau:g}")
        sel.sort(key=T.alpha)
        entry = {"alpha": np.array([T.alpha(r) for r in sel])}
        for ax, which in zip(axes, ("N1", "N2")):
            y = T.column(sel, f"{which}_tau_mean")
            err = T.error_column(sel, f"{which}_tau", errorbar)
            entry[which], entry[f"{which}_err"] = y, err
            _errorbar(ax, entry["alpha"], y, err, marker=MARKERS[j % len(MARKERS)],
                      label=f"{TAU_LABEL} = {tau:g}")
        data[tau] = entry
    for ax, which in zip(axes, ("N1", "N2")):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel(r"aspect ratio $\alpha$")
        ax.set_ylabel(rf"${which[0]}_{which[1]}/\tau$")
        ax.set_title(f"φ = {phi:g}", fontsize="medium")
        ax.legend(loc="best", fontsize="x-small", frameon=False)
        ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    return fig, data


# --------------------------------------------------------------------------------------------
# Fig. 6 and Fig. 8: mu_M and lambda1 against the stress


def figure_mu_stress(rows, errorbar: str = "std"):
    return figure_vs_stress(rows, "mu_M", r"$\mu_M$", errorbar)


def figure_order(rows, errorbar: str = "std"):
    dimers = [r for r in rows if T.alpha(r) != 1.0]
    if rows and not dimers:
        raise ValueError("no dimer rows (alpha > 1): lambda1 is a dimer observable")
    return figure_vs_stress(dimers, "lambda1", r"nematic order $\lambda_1$", errorbar)


# --------------------------------------------------------------------------------------------
# Fig. 7: mu_M against J with the fits mu_M = mu_c + c J^(1/2) of the two branches


def _fit_branch(rows):
    """fit_mu_J on the rows' <J>, <mu_M> (unweighted: needs >= 3 points), or None."""
    J, mu = T.column(rows, "J_mean"), T.column(rows, "mu_M_mean")
    ok = np.isfinite(J) & np.isfinite(mu) & (J >= 0)
    if ok.sum() < 3:
        return None
    return fit_mu_J(J[ok], mu[ok])


def figure_mu_J(rows, low_max: float | None = None, high_min: float | None = None,
                errorbar: str = "std"):
    """<mu_M> against <J> (log x) per alpha and phi, with the fits of the low-stress branch
    (tau/sigma_r <= low_max, default the smallest tau of the panel: dashed) and of the
    high-stress branch (tau/sigma_r >= high_min, default the largest: dash-dotted), each over
    the volume fractions of the panel (at least 3 points), parameters written top left.

    data: {alpha: {"curves": {key: {"x", "y", "xerr", "yerr"}}, "low": FrictionFit | None,
    "high": FrictionFit | None, "low_max", "high_min"}}.
    """
    T.require(rows, ("particles.phi", "control.value", "J_mean", "mu_M_mean"), "mu_M(J)")
    groups = T.panels(rows)
    split = T.mixed_friction(rows)
    fig, axes = panel_grid(len(groups))
    data = {}
    for ax, (a, group) in zip(axes, groups.items()):
        ax.set_xscale("log")
        entry = {"curves": {}}
        for i, (key, curve) in enumerate(T.curves(group, split).items()):
            x, y = T.column(curve, "J_mean"), T.column(curve, "mu_M_mean")
            xerr = T.error_column(curve, "J", errorbar)
            yerr = T.error_column(curve, "mu_M", errorbar)
            _errorbar(ax, x, y, yerr, xerr, marker=MARKERS[i % len(MARKERS)],
                      label=T.curve_label(key))
            entry["curves"][key] = {"x": x, "y": y, "xerr": xerr, "yerr": yerr}
        taus = _taus(group)
        lo = taus[0] if low_max is None else low_max
        hi = taus[-1] if high_min is None else high_min
        entry["low_max"], entry["high_min"] = lo, hi
        tau = T.column(group, "control.value")
        branches = (
            ("low", [r for r, t in zip(group, tau) if in_low_branch(t, lo)], "--", "0"),
            ("high", [r for r, t in zip(group, tau) if in_high_branch(t, hi)], "-.", "1"),
        )
        text = []
        for name, branch, ls, index in branches:
            fit = _fit_branch(branch)
            entry[name] = fit
            if fit is None:
                text.append(f"branch {index}: fewer than 3 points, not fitted")
                continue
            J = T.column(branch, "J_mean")
            J = J[np.isfinite(J) & (J > 0)]
            grid = np.geomspace(J.min() / 2, J.max() * 2, 100)
            ax.plot(grid, fit.mu_c + fit.c * np.sqrt(grid), ls=ls, color="k", lw=1,
                    label=f"fit, {TAU_LABEL} {'≤' if name == 'low' else '≥'} "
                          f"{lo if name == 'low' else hi:g}")
            text.append(rf"$\mu^{index}_{{M,c}}$ = {fit.mu_c:.3g} ± {fit.mu_c_err:.2g}, "
                        rf"$c_{index}$ = {fit.c:.3g} ± {fit.c_err:.2g}")
        ax.text(0.03, 0.97, "\n".join(text), transform=ax.transAxes, va="top", ha="left",
                fontsize="x-small")
        data[a] = entry
        ax.set_title(T.alpha_label(a), fontsize="medium")
        ax.set_xlabel(r"viscous number $J = \eta_f\dot\gamma/P_p$")
        ax.set_ylabel(r"$\mu_M$")
        ax.legend(loc="lower right", fontsize="x-small", frameon=False)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    fig.tight_layout()
    return fig, data


# --------------------------------------------------------------------------------------------
# Fig. 2: eta_min and eta_max against phi, Wyart-Cates fits, phi_J against alpha


def in_low_branch(tau, low_max) -> bool:
    """tau/sigma_r <= low_max (None: every stress), with a relative tolerance for the round-off
    of stresses read back from a CSV."""
    return low_max is None or tau <= low_max * (1 + 1e-9)


def in_high_branch(tau, high_min) -> bool:
    """tau/sigma_r >= high_min (None: every stress), with the same tolerance."""
    return high_min is None or tau >= high_min * (1 - 1e-9)


def extrema_by_phi(rows, low_max=None, high_min=None):
    """{(alpha, mu_p): {"phi", "eta_min", "eta_max", "tau_min", "tau_max", "jammed",
    "phi_jammed"}}: the minimum and maximum of <eta_r> over the applied stresses of each flow
    curve, per volume fraction, over its flowing points. jammed[k]: the curve at phi[k] also
    has jammed points (status "jammed"), so its eta_max is only a lower bound of the maximum;
    phi_jammed: every phi with a jammed point, those with no flowing point included.

    low_max, high_min (optional): the minimum only over stresses tau/sigma_r <= low_max and the
    maximum only over tau/sigma_r >= high_min, so that a volume fraction run at a low stress
    alone does not pass its eta_r off as eta_max (the frictional branch); a phi with no point
    in a branch has NaN there (eta and tau)."""
    T.require(rows, ("particles.phi", "eta_r_mean"), "the jamming fits")
    out, jammed = {}, {}
    for row in rows:
        key = (T.alpha(row), T.number(row.get("contact.friction")))
        if T.jammed(row):
            jammed.setdefault(key, set()).add(T.number(row.get("particles.phi")))
            continue
        eta = T.number(row.get("eta_r_mean"))
        if not (eta > 0):
            continue
        out.setdefault(key, {}).setdefault(T.number(row.get("particles.phi")), []).append(
            (eta, T.number(row.get("control.value"))))
    none = (np.nan, np.nan)
    result = {}
    for key, by_phi in sorted(out.items()):
        phis = sorted(by_phi)
        mins = [min((e for e in by_phi[p] if in_low_branch(e[1], low_max)), default=none)
                for p in phis]
        maxs = [max((e for e in by_phi[p] if in_high_branch(e[1], high_min)), default=none)
                for p in phis]
        result[key] = {
            "phi": np.array(phis),
            "eta_min": np.array([m[0] for m in mins]),
            "tau_min": np.array([m[1] for m in mins]),
            "eta_max": np.array([m[0] for m in maxs]),
            "tau_max": np.array([m[1] for m in maxs]),
            "jammed": np.array([p in jammed.get(key, ()) for p in phis], dtype=bool),
            "phi_jammed": np.array(sorted(jammed.get(key, ()))),
        }
    return result


def _try_fit_jamming(phi, eta):
    if len(phi) < 3:
        return None, f"{len(phi)} volume fractions (a fit needs at least 3)"
    try:
        return fit_jamming(phi, eta), ""
    except ValueError as error:
        return None, str(error)


def figure_jamming(rows, low_max=None, high_min=None):
    """Left: eta_min (circles) and eta_max (squares) against phi (log y) with the fits
    eta = A (phi_J - phi)^-2; right: the same against phi_J^0 - phi (eta_min) and
    phi_J^1 - phi (eta_max), log-log, with the slope -2 lines; insets: phi_J^0 and phi_J^1
    against alpha (top right), phi_J^0 - phi_J^1 against alpha (bottom left).

    Fits are unweighted (the curvature of eta^(-1/2) and short runs make the error bars a
    poor weight) and need 3 or more volume fractions per (alpha, mu_p). A volume fraction
    whose flow curve jams (status "jammed" at some stress) has no finite eta_max: its largest
    flowing viscosity is drawn as an open upward triangle (a lower bound) and left out of the
    eta_max fit; its eta_min, the minimum over the flowing stresses, stays in the eta_min fit.
    A jammed phi is above the frictional jamming point at its stress, so a fitted phi_J^1 above
    the smallest jammed phi is flagged in the notes. low_max, high_min: the stresses of each
    branch (`extrema_by_phi`); a phi without a point in a branch is left out of its fit.
    data: {"extrema": extrema_by_phi(rows, low_max, high_min), "fits": {(alpha, mu_p):
    {"min": JammingFit|None, "max": JammingFit|None, "notes": [...]}}}.
    """
    extrema = extrema_by_phi(rows, low_max, high_min)
    if not extrema:
        raise ValueError("no row with a positive <eta_r>")
    fig, (left, right) = plt.subplots(1, 2, figsize=(10.4, 4.4))
    fits = {}
    for i, (key, ex) in enumerate(extrema.items()):
        a, mu_p = key
        color = f"C{i % 10}"
        label = T.alpha_label(a) + (f", $\\mu_p$ = {mu_p:g}" if len(
            {k[1] for k in extrema}) > 1 else "")
        entry = {"notes": [], "phi_jammed": ex["phi_jammed"]}
        for kind, marker in (("min", "o"), ("max", "s")):
            present = np.isfinite(ex[f"eta_{kind}"])  # a phi with no point in this branch
            phi, eta, jam = ex["phi"][present], ex[f"eta_{kind}"][present], ex["jammed"][present]
            if kind == "max" and jam.any():
                left.plot(phi[jam], eta[jam], marker="^", ms=7, ls="none",
                          color=color, mfc="none", label=f"{label}: jammed above η_max")
                entry["notes"].append(
                    "eta_max: phi = " + ", ".join(f"{p:g}" for p in phi[jam])
                    + " left out (jammed at a higher stress: eta_max is a lower bound)")
                phi, eta = phi[~jam], eta[~jam]
            left.plot(phi, eta, marker=marker, ls="none", color=color,
                      mfc=color if kind == "max" else "none",
                      label=f"{label}: η_{kind}")
            fit, note = _try_fit_jamming(phi, eta)
            entry[kind] = fit
            if fit is None:
                entry["notes"].append(f"eta_{kind}: {note}")
                continue
            if kind == "max" and ex["phi_jammed"].size and fit.phi_J > ex["phi_jammed"].min():
                entry["notes"].append(
                    f"phi_J^1 = {fit.phi_J:.4g} is above phi = {ex['phi_jammed'].min():g}, "
                    "which jammed")
            grid = np.linspace(phi.min() - 0.02, min(fit.phi_J - 1e-3, phi.max() + 0.02), 100)
            left.plot(grid, fit.prefactor * (fit.phi_J - grid) ** -2, color=color, lw=0.8,
                      ls="-" if kind == "max" else "--")
            dphi = fit.phi_J - phi
            ok = dphi > 0
            right.plot(dphi[ok], eta[ok], marker=marker, ls="none", color=color,
                       mfc=color if kind == "max" else "none")
            if ok.any():
                g = np.geomspace(dphi[ok].min() / 1.5, dphi[ok].max() * 1.5, 50)
                right.plot(g, fit.prefactor * g**-2, color=color, lw=0.8,
                           ls="-" if kind == "max" else "--")
        fits[key] = entry
    left.set_yscale("log")
    left.set_xlabel(r"volume fraction $\phi$")
    left.set_ylabel(r"$\eta_{min}$ (open), $\eta_{max}$ (filled)")
    left.legend(loc="upper left", fontsize="x-small", frameon=False)
    left.grid(True, which="both", lw=0.3, alpha=0.5)
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlabel(r"$\Delta\phi_0 = \phi_J^0 - \phi$ (open), "
                     r"$\Delta\phi_1 = \phi_J^1 - \phi$ (filled)")
    right.set_ylabel(r"$\eta_r$")
    right.grid(True, which="both", lw=0.3, alpha=0.5)
    # Insets: phi_J against alpha (top right), the contrast against alpha (bottom left).
    top = right.inset_axes([0.62, 0.6, 0.35, 0.36])
    bottom = right.inset_axes([0.1, 0.1, 0.32, 0.3])
    for ax in (top, bottom):
        ax.tick_params(labelsize="xx-small")
    frictions = sorted({k[1] for k in fits})
    for j, mu_p in enumerate(frictions):
        keys = sorted(k for k in fits if k[1] == mu_p)
        alphas = np.array([k[0] for k in keys])
        j0 = np.array([fits[k]["min"].phi_J if fits[k]["min"] else np.nan for k in keys])
        j1 = np.array([fits[k]["max"].phi_J if fits[k]["max"] else np.nan for k in keys])
        top.plot(alphas, j0, "o-", ms=3, lw=0.8, color="C0", mfc="none",
                 label=r"$\phi_J^0$" if j == 0 else None)
        top.plot(alphas, j1, ["s-", "^-", "v-", "D-"][j % 4], ms=3, lw=0.8, color="C3",
                 label=rf"$\phi_J^1$, $\mu_p$={mu_p:g}")
        bottom.plot(alphas, j0 - j1, ["s-", "^-", "v-", "D-"][j % 4], ms=3, lw=0.8, color="k")
    top.set_xlabel(r"$\alpha$", fontsize="xx-small", labelpad=0)
    top.set_ylabel(r"$\phi_J$", fontsize="xx-small", labelpad=0)
    top.legend(fontsize="xx-small", frameon=False)
    bottom.set_xlabel(r"$\alpha$", fontsize="xx-small", labelpad=0)
    bottom.set_ylabel(r"$\phi_J^0-\phi_J^1$", fontsize="xx-small", labelpad=0)
    fig.tight_layout()
    return fig, {"extrema": extrema, "fits": fits}


def jamming_table(data) -> list:
    """Rows (dicts) of the phi_J fits of `figure_jamming`, for a CSV."""
    out = []
    for (a, mu_p), entry in data["fits"].items():
        row = {"alpha": a, "contact.friction": mu_p}
        for kind, name in (("min", "phi_J0"), ("max", "phi_J1")):
            fit = entry.get(kind)
            row[name] = fit.phi_J if fit else float("nan")
            row[f"{name}_err"] = fit.phi_J_err if fit else float("nan")
            row[f"{name}_prefactor"] = fit.prefactor if fit else float("nan")
        row["notes"] = "; ".join(entry["notes"])
        out.append(row)
    return out


# --------------------------------------------------------------------------------------------
# Figs. 9 and 10 (and 13, right): director angles


def _angle_axis(ax):
    """Ticks at multiples of π/8 within the data's range (θ is drawn modulo π and may dip below
    0 in a series, or pass π/2 in a mean); call after plotting."""
    ax.axhline(np.pi / 2, color="0.6", lw=0.6, ls=":")
    low, high = ax.get_ylim()
    names = {0: "0", 1: "π/8", 2: "π/4", 3: "3π/8", 4: "π/2", 5: "5π/8", 6: "3π/4", 7: "7π/8", 8: "π"}
    ks = [k for k in range(-8, 9) if low <= k * np.pi / 8 <= high]
    ax.set_yticks([k * np.pi / 8 for k in ks])
    ax.set_yticklabels([("−" if k < 0 else "") + names[abs(k)] for k in ks])
    ax.set_ylim(low, high)
    ax.set_ylabel("angle (rad)")


def _dimer_rows(rows):
    dimers = [r for r in rows if T.alpha(r) != 1.0]
    if not dimers:
        raise ValueError("no dimer rows (alpha > 1): the director is a dimer observable")
    return dimers


def theta_reported(theta_mean, varphi_mean):
    """theta is reported only where the director is off the vorticity axis, varphi > 0.1
    (the paper's rule, applied to the averages; the per-record series is already NaN there)."""
    theta_mean = np.asarray(theta_mean, float).copy()
    theta_mean[~(np.asarray(varphi_mean, float) > 0.1)] = np.nan
    return theta_mean


THETA_COLUMNS = {"plain": "theta", "axial": "theta_axial"}


def _theta_column(theta: str) -> str:
    if theta not in THETA_COLUMNS:
        raise ValueError(f"theta = {theta!r}: expected 'plain' (PHYSICS.md §12) or 'axial'")
    return THETA_COLUMNS[theta]


def figure_director(rows, phi: float = 0.5, errorbar: str = "std", theta: str = "plain"):
    """<theta> and <varphi> against tau/sigma_r at volume fraction `phi`, one panel per alpha.
    theta = "plain": the mean of the [0, pi] values (PHYSICS.md §12); "axial": the axial mean
    (column theta_axial, meaningful also for a director near the flow axis).

    data: {alpha: {"x", "theta", "theta_err", "varphi", "varphi_err"}}.
    """
    column = _theta_column(theta)
    T.require(rows, ("particles.phi", "control.value", f"{column}_mean", "varphi_mean"),
              "the director angles")
    sel = [r for r in _dimer_rows(rows) if T.near(T.number(r.get("particles.phi")), phi)]
    if not sel:
        raise ValueError(f"no dimer rows at particles.phi = {phi:g}")
    groups = T.panels(sel)
    split = T.mixed_friction(sel)
    fig, axes = panel_grid(len(groups))
    data = {}
    for ax, (a, group) in zip(axes, groups.items()):
        ax.set_xscale("log")
        data[a] = {}
        for key, curve in T.curves(group, split).items():
            x = T.column(curve, "control.value")
            varphi = T.column(curve, "varphi_mean")
            angle = theta_reported(T.column(curve, f"{column}_mean"), varphi)
            suffix = f" ({T.curve_label(key)[len(f'φ = {key[0]:.3g}'):].lstrip(', ')})" \
                if len(key) > 1 else ""
            entry = {"x": x, "theta": angle, "varphi": varphi,
                     "theta_err": T.error_column(curve, column, errorbar),
                     "varphi_err": T.error_column(curve, "varphi", errorbar)}
            label = "θ (axial mean)" if theta == "axial" else "θ"
            _errorbar(ax, x, angle, entry["theta_err"], marker="o", label=f"{label}{suffix}")
            _errorbar(ax, x, varphi, entry["varphi_err"], marker="s", label=f"φ{suffix}")
            data[a][key] = entry
        ax.set_title(f"{T.alpha_label(a)}, volume fraction {phi:g}", fontsize="medium")
        ax.set_xlabel(TAU_LABEL)
        _angle_axis(ax)
        ax.legend(loc="best", fontsize="x-small", frameon=False)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    fig.tight_layout()
    return fig, data


def figure_angles_phi(rows, tau_low: float | None = None, tau_high: float | None = None,
                      errorbar: str = "std", theta: str = "plain"):
    """Left: <varphi> against the volume fraction at tau_low (default: the smallest applied
    stress); right: <theta> against the volume fraction at tau_high (default: the largest);
    one curve per alpha. theta: "plain" or "axial", as in figure_director.

    data: {"tau_low", "tau_high", "varphi": {alpha: (phi, y, err)}, "theta": {...}}.
    """
    column = _theta_column(theta)
    T.require(rows, ("particles.phi", "control.value", f"{column}_mean", "varphi_mean"),
              "the director angles")
    dimers = _dimer_rows(rows)
    taus = _taus(dimers)
    tau_low = taus[0] if tau_low is None else tau_low
    tau_high = taus[-1] if tau_high is None else tau_high
    fig, (left, right) = plt.subplots(1, 2, figsize=(9.2, 3.8))
    data = {"tau_low": tau_low, "tau_high": tau_high, "varphi": {}, "theta": {}}
    for ax, name, tau in ((left, "varphi", tau_low), (right, "theta", tau_high)):
        sel = [r for r in dimers if T.near(T.number(r.get("control.value")), tau)]
        if not sel:
            raise ValueError(f"no dimer rows at control.value = {tau:g}")
        for i, (a, group) in enumerate(T.panels(sel).items()):
            group = sorted(group, key=lambda r: T.number(r.get("particles.phi")))
            phi = T.column(group, "particles.phi")
            varphi = T.column(group, "varphi_mean")
            y = varphi if name == "varphi" else theta_reported(T.column(group, f"{column}_mean"),
                                                               varphi)
            err = T.error_column(group, name if name == "varphi" else column, errorbar)
            _errorbar(ax, phi, y, err, marker=MARKERS[i % len(MARKERS)], label=T.alpha_label(a))
            data[name][a] = (phi, y, err)
        ax.set_xlabel(r"volume fraction $\phi$")
        _angle_axis(ax)
        theta_label = "angle θ, axial mean" if theta == "axial" else "angle θ"
        ax.set_ylabel(("angle to vorticity φ" if name == "varphi" else theta_label) + " (rad)")
        ax.set_title(f"{TAU_LABEL} = {tau:g}", fontsize="medium")
        ax.legend(loc="best", fontsize="x-small", frameon=False)
        ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    return fig, data


# --------------------------------------------------------------------------------------------
# Fig. 11: P(cos beta)


def cos_beta_distribution(run: Run, transient: float = DEFAULT_TRANSIENT):
    """The probability density of cos(beta) over the steady records of a dimer run:
    (bin centres, density with integral 1 over [-1, 1], number of samples counted).
    The per-record histograms (docs/output.md) are summed over the records with
    |strain| >= transient."""
    series = run.series.get("dimers/cos_beta_histogram")
    if series is None:
        raise ValueError(f"{run.path}: no /observables/dimers/cos_beta_histogram (not a dimer run?)")
    counts = np.asarray(series.value, dtype=float)
    if counts.ndim != 2 or counts.shape[0] == 0:
        raise ValueError(f"{run.path}: the cos(beta) histogram has no records yet")
    steady_steps = run.step[steady_mask(run.strain, transient)]
    keep = np.isin(series.step, steady_steps)
    if not keep.any():
        raise ValueError(f"{run.path}: no record after the transient of {transient:g} strain")
    total = counts[keep].sum(axis=0)
    n = float(total.sum())
    edges = np.linspace(*COS_BETA_RANGE, counts.shape[1] + 1)
    width = np.diff(edges)
    density = total / (n * width) if n > 0 else np.full(total.shape, np.nan)
    return 0.5 * (edges[1:] + edges[:-1]), density, n


def figure_cos_beta(runs, transient: float = DEFAULT_TRANSIENT):
    """P(cos beta) per run, one panel per alpha, one curve per (tau/sigma_r, phi).

    data: {alpha: {label: (centres, density, n)}}.
    """
    by_alpha = {}
    for run in runs:
        if run.scene_value("particles.shape", "sphere") != "dimer":
            raise ValueError(f"{run.path}: not a dimer run")
        by_alpha.setdefault(float(run.scene_value("particles.aspect_ratio")), []).append(run)
    fig, axes = panel_grid(len(by_alpha))
    data = {}
    for ax, (a, group) in zip(axes, sorted(by_alpha.items())):
        phis = {run.scene_value("particles.phi") for run in group}
        group.sort(key=lambda r: (r.scene_value("particles.phi"), r.scene_value("control.value")))
        data[a] = {}
        for run in group:
            centres, density, n = cos_beta_distribution(run, transient)
            label = f"{TAU_LABEL} = {run.scene_value('control.value'):g}"
            if len(phis) > 1:
                label += f", φ = {run.scene_value('particles.phi'):g}"
            ax.step(centres, density, where="mid", lw=1.2, label=label)
            data[a][label] = (centres, density, n)
        ax.axhline(0.5, color="0.6", lw=0.6, ls=":")  # uniform neighbours: P = 1/2
        ax.set_xlim(*COS_BETA_RANGE)
        ax.set_ylim(bottom=0)
        ax.set_title(T.alpha_label(a) + (f", φ = {next(iter(phis)):g}" if len(phis) == 1 else ""),
                     fontsize="medium")
        ax.set_xlabel(r"$\cos\beta$")
        ax.set_ylabel(r"$P(\cos\beta)$")
        ax.legend(loc="upper left", fontsize="x-small", frameon=False)
    fig.tight_layout()
    return fig, data


# --------------------------------------------------------------------------------------------
# Fig. 12: the strain series of a stress switch


def stage_intervals(run: Run) -> list:
    """[(strain_start, strain_end, value)] of the protocol stages: from the scene's
    [[stages]] (exact end strains) when present, else from the /observables/stage series
    (a stage starts at the first record that carries its index)."""
    stages = run.scene.get("stages") if isinstance(run.scene, dict) else None
    if stages:
        out, start = [], 0.0
        for stage in stages:
            end = float(stage["end_strain"])
            out.append((start, end, float(stage["value"])))
            start = end
        return out
    strain = np.asarray(run.strain, float)
    value = run.scene_value("control.value", float("nan"))
    series = run.series.get("stage")
    if series is None or strain.size == 0:
        return [(0.0, float(strain[-1]) if strain.size else 0.0, value)]
    index = np.asarray(series.value, float)
    step_to_strain = dict(zip(run.step.tolist(), strain.tolist()))
    s = np.array([step_to_strain.get(int(k), np.nan) for k in series.step])
    out, start = [], 0.0
    changes = np.flatnonzero(np.diff(index) != 0) + 1
    for c in changes:
        out.append((start, float(s[c]), float("nan")))
        start = float(s[c])
    out.append((start, float(strain[-1]), float("nan")))
    return out


def figure_switch(run: Run):
    """eta_r (log), lambda1, and the director angles theta and varphi against strain, with
    the stage changes as vertical lines and each stage's tau/sigma_r written above.

    data: {"strain", "eta_r", "lambda1", "theta", "varphi", "stages": stage_intervals(run)}.
    """
    if run.n_records == 0:
        raise ValueError(f"{run.path}: no records yet, nothing to plot")
    strain = np.asarray(run.strain, float)
    step_index = {int(k): i for i, k in enumerate(run.step)}

    def aligned(name):
        series = run.series.get(name)
        out = np.full(strain.shape, np.nan)
        if series is None:
            return out
        for k, v in zip(series.step, np.asarray(series.value, float)):
            i = step_index.get(int(k))
            if i is not None:
                out[i] = v
        return out

    data = {
        "strain": strain,
        "eta_r": np.asarray(run.observables["eta_r"], float),
        "lambda1": aligned("dimers/lambda1"),
        "theta": aligned("dimers/theta"),
        "varphi": aligned("dimers/phi"),
        "stages": stage_intervals(run),
    }
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.4, 7.2))
    axes[0].plot(strain, data["eta_r"], lw=0.8)
    axes[0].set_yscale("log")
    axes[0].set_ylabel(r"$\eta_r$")
    axes[1].plot(strain, data["lambda1"], lw=0.8, color="C2")
    axes[1].set_ylabel(r"$\lambda_1$")
    # The director is a line (n and -n alike): theta and theta + pi are one orientation, so it is
    # drawn in (-pi/2, pi/2] and a director crossing the flow axis does not jump by pi.
    theta = np.mod(np.asarray(data["theta"], dtype=float) + 0.5 * np.pi, np.pi) - 0.5 * np.pi
    axes[2].plot(strain, theta, lw=0.8, color="C0", label="θ")
    axes[2].plot(strain, data["varphi"], lw=0.8, color="C3", label="φ (to vorticity)")
    _angle_axis(axes[2])
    axes[2].legend(loc="best", fontsize="x-small", frameon=False)
    for start, _, _ in data["stages"][1:]:
        for ax in axes:
            ax.axvline(start, color="k", lw=0.8, ls="--")
    for start, end, value in data["stages"]:
        if math.isfinite(value):
            axes[0].text(0.5 * (start + end), 1.02, f"{TAU_LABEL} = {value:g}",
                         transform=axes[0].get_xaxis_transform(), ha="center", va="bottom",
                         fontsize="small")
    axes[-1].set_xlabel(r"strain $\gamma$")
    axes[-1].set_xlim(0.0, strain.max())
    a = run.scene_value("particles.aspect_ratio")
    kind = "stress switch" if len(data["stages"]) > 1 else "strain series"
    fig.suptitle(f"{kind}: α = {a:g}, φ = {run.scene_value('particles.phi'):g}",
                 fontsize="medium")
    fig.align_ylabels(axes)
    fig.tight_layout()
    return fig, data


def _protocol_title(run: Run, extra: str = "") -> str:
    phi = run.scene_value("particles.phi")
    n = run.scene_value("particles.count")
    mu = run.scene_value("contact.friction")
    parts = [f"N = {n}" if n is not None else "", f"φ = {phi:g}" if phi is not None else "",
             f"μ = {mu:g}" if mu is not None else "", extra]
    return ", ".join(p for p in parts if p)


def figure_oscillation(run: Run, osc, cycle: int = -1):
    """G' and G'' against the cycle, and the Lissajous curves of one cycle: Sigma_xy against the
    strain (elastic projection) and against the shear rate (viscous projection).

    data: {"cycle", "G_storage", "G_loss", "lissajous": [M, 5] of the cycle shown}.
    """
    if osc.n_cycles == 0:
        raise ValueError(f"{run.path}: no completed cycle")
    if not -osc.n_cycles <= cycle < osc.n_cycles:
        raise ValueError(f"{run.path}: cycle {cycle}: the run has cycles 0 to {osc.n_cycles - 1}")
    data = {"cycle": osc["cycle"], "G_storage": osc["storage_modulus"], "G_loss": osc["loss_modulus"],
            "lissajous": osc.lissajous[cycle]}
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    axes[0].plot(data["cycle"], data["G_storage"], "o-", label="G′")
    axes[0].plot(data["cycle"], data["G_loss"], "s-", label="G″")
    axes[0].set_xlabel("cycle")
    axes[0].set_ylabel(r"modulus ($F_0/a^2$)")
    axes[0].legend()
    shown = int(osc["cycle"][cycle])
    sample = np.vstack([data["lissajous"][-1:], data["lissajous"]])  # closed curve from phase 0
    axes[1].plot(sample[:, 1], sample[:, 3], "-", lw=1)
    axes[1].set_xlabel(r"strain $\gamma$")
    axes[1].set_ylabel(r"$\Sigma_{xy}$ ($F_0/a^2$)")
    axes[1].set_title(f"elastic Lissajous, cycle {shown}")
    axes[2].plot(sample[:, 2], sample[:, 3], "-", lw=1, color="C1")
    axes[2].set_xlabel(r"shear rate $\dot\gamma$ ($1/t_0$)")
    axes[2].set_title(f"viscous Lissajous, cycle {shown}")
    mode = osc.mode
    amp = run.scene_value("oscillation.amplitude")
    label = (f"γ0 = {amp:g}" if mode == "rate" else f"τ0/σr = {amp:g}") + f", ω = {osc.omega:g}"
    fig.suptitle(_protocol_title(run, f"{mode} control, {label}"))
    fig.tight_layout()
    return fig, data


def figure_oscillation_amplitude(points: list, run: Run):
    """Cycle-averaged G' and G'' against the strain amplitude (log-log), error bars: the
    standard deviation over cycles; in rate control beside it the third-harmonic Chebyshev
    ratios e3/e1 (intracycle stiffening > 0) and v3/v1 (intracycle thickening > 0).
    data: the points (protocols.amplitude_sweep)."""
    if not points:
        raise ValueError("no oscillatory run to plot")
    x = np.array([p["strain_amplitude"] for p in points])
    nonlinear = all(np.isfinite(p.get("v3_v1", np.nan)) for p in points)
    if nonlinear:
        fig, (ax, ax3) = plt.subplots(1, 2, figsize=(10.4, 4.2))
        for key, marker, label in (("e3_e1", "o", "$e_3/e_1$ (elastic)"), ("v3_v1", "s", "$v_3/v_1$ (viscous)")):
            ax3.plot(x, [p[key] for p in points], marker=marker, ls="-", label=label)
        ax3.axhline(0, lw=0.6, color="0.6")
        ax3.set_xscale("log")
        ax3.set_xlabel(r"strain amplitude $\gamma_0$")
        ax3.set_ylabel("third-harmonic Chebyshev ratio")
        ax3.legend()
    else:
        fig, ax = plt.subplots(figsize=(5.6, 4.2))
    for key, marker, label in (("G_storage", "o", "G′"), ("G_loss", "s", "G″")):
        y = np.array([p[key] for p in points])
        e = np.array([p[key + "_std"] for p in points])
        positive = y > 0
        ax.errorbar(x[positive], y[positive], yerr=e[positive], marker=marker, ls="-", capsize=2,
                    label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"strain amplitude $\gamma_0$")
    ax.set_ylabel(r"first-harmonic modulus ($F_0/a^2$)")
    ax.legend()
    omega = points[0]["omega"]
    ax.set_title(_protocol_title(run, f"ω = {omega:g}"), fontsize=9)
    fig.tight_layout()
    return fig, points


def figure_reversal(run: Run, transient):
    """eta_r against the strain to the reversal (negative) and since it, with the steady value
    before the reversal dashed. data: the ReversalTransient."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(transient.before_strain, transient.before_eta_r, lw=0.8, color="C0", label="before reversal")
    ax.plot(transient.strain_since_reversal, transient.eta_r, lw=0.8, color="C3", label="after reversal")
    if np.isfinite(transient.eta_steady_before):
        ax.axhline(transient.eta_steady_before, ls="--", lw=0.8, color="0.4", label="steady, before")
    ax.axvline(0, lw=0.6, color="0.6")
    ax.set_xlabel("strain since the reversal (before it: strain to it)")
    ax.set_ylabel(r"$\eta_r$")
    value = run.scene_value("control.value")
    mode = run.scene_value("control.mode")
    ax.set_title(_protocol_title(run, f"{mode} control, |value| = {abs(value):g}" if value is not None else ""),
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, transient
