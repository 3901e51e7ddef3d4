"""Fits of PHYSICS.md §12: the jamming fraction (Wyart–Cates) and mu_M(J).

Both are straight-line least-squares fits, y = intercept + slope * x, with the parameter
covariance either from the given uncertainties of y (`y_err`, taken as absolute standard
deviations) or, without them, from the scatter of the residuals (RSS / (n - 2)), as for an
ordinary unweighted fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LineFit:
    """y = intercept + slope * x with the 2x2 covariance of (intercept, slope)."""

    intercept: float
    slope: float
    covariance: np.ndarray
    chi2: float  # weighted sum of squared residuals (plain RSS without y_err)
    dof: int


def fit_line(x, y, y_err=None) -> LineFit:
    """Weighted linear least squares of y against x (see the module docstring)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-d of equal length (got {x.shape} and {y.shape})")
    n = x.size
    need = 2 if y_err is not None else 3  # without errors the scatter needs one spare point
    if n < need:
        raise ValueError(f"{n} points: a line fit needs at least {need}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x and y must be finite")
    if y_err is None:
        w = np.ones(n)
    else:
        y_err = np.broadcast_to(np.asarray(y_err, dtype=float), y.shape)
        if not np.all(np.isfinite(y_err) & (y_err > 0)):
            raise ValueError("y_err must be finite and > 0")
        w = 1.0 / y_err**2
    if np.ptp(x) == 0.0:
        raise ValueError("x values are all equal: the slope is undetermined")
    design = np.column_stack([np.ones(n), x])
    normal = design.T @ (w[:, None] * design)
    covariance = np.linalg.inv(normal)
    intercept, slope = covariance @ (design.T @ (w * y))
    residuals = y - (intercept + slope * x)
    chi2 = float(np.sum(w * residuals**2))
    dof = n - 2
    if y_err is None:
        covariance = covariance * (chi2 / dof)
    return LineFit(float(intercept), float(slope), covariance, chi2, dof)


# --------------------------------------------------------------------------------------------
# Wyart–Cates: eta = A (phi_J - phi)^(-2)  <=>  eta^(-1/2) = A^(-1/2) (phi_J - phi)


@dataclass(frozen=True)
class JammingFit:
    """phi_J from eta^(-1/2) = intercept + slope * phi, i.e. eta = A (phi_J - phi)^(-2).

    phi_J = -intercept / slope, and phi_J_err propagates the full covariance of the line to
    first order. prefactor = A = 1 / slope^2.
    """

    phi_J: float
    phi_J_err: float
    prefactor: float
    line: LineFit


def fit_jamming(phi, eta, eta_err=None) -> JammingFit:
    """Fit eta^(-1/2) linear in phi; return the jamming fraction phi_J and its error.

    eta_err (optional) are standard errors of eta; they become errors of eta^(-1/2) by
    (1/2) eta^(-3/2) eta_err (first order). eta must be > 0, and eta^(-1/2) must fall with
    phi (negative slope), else there is no jamming point to extrapolate to.
    """
    phi = np.asarray(phi, dtype=float)
    eta = np.asarray(eta, dtype=float)
    if np.any(~(eta > 0)):
        raise ValueError("eta must be > 0 (and finite) for eta^(-1/2)")
    y = eta**-0.5
    y_err = None if eta_err is None else 0.5 * eta**-1.5 * np.asarray(eta_err, dtype=float)
    line = fit_line(phi, y, y_err)
    if not line.slope < 0.0:  # also catches a slope that is zero up to rounding
        raise ValueError(
            f"eta^(-1/2) does not decrease with phi (slope {line.slope:.3g}): no jamming point"
        )
    a, b = line.intercept, line.slope
    phi_J = -a / b
    gradient = np.array([-1.0 / b, a / b**2])  # d phi_J / d(intercept, slope)
    phi_J_err = float(np.sqrt(gradient @ line.covariance @ gradient))
    return JammingFit(float(phi_J), phi_J_err, float(1.0 / b**2), line)


# --------------------------------------------------------------------------------------------
# mu_M(J) = mu_c + c J^(1/2)


@dataclass(frozen=True)
class FrictionFit:
    """mu_M = mu_c + c J^(1/2), fitted as a line in J^(1/2)."""

    mu_c: float
    mu_c_err: float
    c: float
    c_err: float
    line: LineFit


def fit_mu_J(J, mu_M, mu_err=None) -> FrictionFit:
    """Fit mu_M = mu_c + c sqrt(J) by linear least squares in sqrt(J); J must be >= 0."""
    J = np.asarray(J, dtype=float)
    if np.any(~(J >= 0)):
        raise ValueError("J must be >= 0 (and finite)")
    line = fit_line(np.sqrt(J), mu_M, mu_err)
    errors = np.sqrt(np.diag(line.covariance))
    return FrictionFit(line.intercept, float(errors[0]), line.slope, float(errors[1]), line)
