"""Analysis of densus runs: read trajectory.h5, steady-state statistics with correlated
error bars, jamming and mu_M(J) fits, plots. See docs/analysis.md."""

from .fits import fit_jamming, fit_line, fit_mu_J
from .reader import Run, load_run
from .statistics import (
    blocking_error,
    describe,
    integrated_autocorrelation_time,
    steady_mask,
    steady_state,
)

__all__ = [
    "Run",
    "blocking_error",
    "describe",
    "fit_jamming",
    "fit_line",
    "fit_mu_J",
    "integrated_autocorrelation_time",
    "load_run",
    "steady_mask",
    "steady_state",
]
