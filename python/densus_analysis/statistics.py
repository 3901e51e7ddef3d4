"""Steady-state averages of time series, with error bars corrected for correlation.

Successive records of a sheared suspension are correlated, so the naive standard error
sqrt(var/n) is too small. Two estimators are provided; both take plain arrays.

* **Blocking** (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989)): average neighbouring
  pairs of records again and again; once the blocks are longer than the correlation time the
  block means are independent and the naive formula applied to them is right. This is the
  default (see `describe`).
* **Integrated autocorrelation time** with Sokal's self-consistent window: the error is
  std * sqrt(2 tau_int / n).

Definition used throughout: tau_int = 1/2 + sum_{t>=1} rho(t), with rho the normalised
autocorrelation function, in units of records. White noise has tau_int = 1/2, an AR(1) process
x_t = r x_{t-1} + noise has tau_int = (1 + r) / (2 (1 - r)), and Var(mean) ~= 2 tau_int var / n,
so the effective number of independent samples is n_eff = n / (2 tau_int).

Why blocking by default: it assumes nothing about the shape of the correlations (the window
rule of the tau estimate is tuned for roughly exponential decays), it carries an uncertainty on
its own estimate at every level, and it knows when the series is too short: on series only a
few tens of correlation times long both estimators are too small (the tau estimate less so
for exponential correlations), but only blocking says so (`plateau` False), while Sokal's window
is found anyway. The tau estimate is always computed as a cross-check (`SeriesStats.err_tau`,
`SeriesStats.tau_int`). docs/analysis.md gives the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_TRANSIENT = 5.0  # strain units discarded at the start of a run (PHYSICS.md §12)
DEFAULT_MIN_BLOCKS = 16  # blocking levels with fewer blocks are not used to choose the error
DEFAULT_WINDOW_C = 5.0  # Sokal's window: smallest M with M >= c * tau_int(M)


# --------------------------------------------------------------------------------------------
# Transient


def steady_mask(strain, transient: float = DEFAULT_TRANSIENT) -> np.ndarray:
    """Boolean mask of the records in the steady state: |strain| >= transient.

    The accumulated strain of a run starts at 0 (it is reset after the relaxation), so the
    first `transient` strain units are discarded. The absolute value covers negative shear
    rates in rate control.
    """
    strain = np.asarray(strain, dtype=float)
    if transient < 0:
        raise ValueError(f"transient = {transient}: must be >= 0")
    return np.abs(strain) >= transient


# --------------------------------------------------------------------------------------------
# Blocking (Flyvbjerg & Petersen 1989)


@dataclass(frozen=True)
class BlockingResult:
    """Standard error of the mean from block averages.

    `sem` is the estimate at the chosen `level` (blocks of `block_size` records) and `sem_err`
    its own uncertainty. `plateau` is True when a usable level met the block-size criterion of
    `blocking_error`; False means the series is too short for its correlation time, and `sem`
    (then the value at the highest usable level) is likely an underestimate.
    The per-level arrays are the whole blocking table, for inspection or plotting.
    """

    sem: float
    sem_err: float
    level: int
    block_size: int
    plateau: bool
    block_sizes: np.ndarray
    n_blocks: np.ndarray
    sems: np.ndarray
    sem_errs: np.ndarray


def blocking_table(x):
    """All blocking levels of x, down to 2 blocks.

    Returns (block_sizes, n_blocks, sems, sem_errs), one entry per level. At a level with n'
    blocks whose means have variance c0 (divided by n'), the standard error of the mean is
    sqrt(c0 / (n' - 1)) and its uncertainty that value / sqrt(2 (n' - 1)) (FP89, eqs. 27-28).
    A trailing odd record is dropped when pairing.
    """
    x = np.asarray(x, dtype=float)
    sizes, counts, sems, errs = [], [], [], []
    size = 1
    while x.size >= 2:
        n = x.size
        sem = np.sqrt(x.var() / (n - 1))
        sizes.append(size)
        counts.append(n)
        sems.append(sem)
        errs.append(sem / np.sqrt(2.0 * (n - 1)))
        m = n // 2
        x = 0.5 * (x[0 : 2 * m : 2] + x[1 : 2 * m : 2])
        size *= 2
    return (
        np.array(sizes, dtype=np.int64),
        np.array(counts, dtype=np.int64),
        np.array(sems),
        np.array(errs),
    )


def blocking_error(x, min_blocks: int = DEFAULT_MIN_BLOCKS) -> BlockingResult:
    """Standard error of the mean of a correlated series by blocking (FP89).

    The estimate grows with the block size B towards a plateau, the true standard error; its
    relative bias falls like tau/B while its noise, 1/sqrt(2 n_B), grows like sqrt(B / 2n).
    With g(B) = (sem_B / sem_1)^2, which tends to 2 tau_int, we take the smallest B with

        2 B^3 >= n g(B)^2,

    where the bias (about g / (4B) for exponential correlations) is at most about half the
    noise. Only levels with at least `min_blocks` blocks are used; if none meets the
    criterion, the highest of them is returned with `plateau` False.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        nan, empty = float("nan"), np.array([])
        return BlockingResult(nan, nan, 0, 1, False, empty, empty, empty, empty)
    sizes, counts, sems, errs = blocking_table(x)
    usable = np.flatnonzero(counts >= min_blocks)
    top = int(usable[-1]) if usable.size else 0  # too short to block: the naive error, flagged
    chosen, plateau = top, False
    if sems[0] == 0.0:  # constant series: exact mean
        chosen, plateau = 0, True
    elif usable.size:
        g = (sems / sems[0]) ** 2
        for k in range(top + 1):
            if 2.0 * float(sizes[k]) ** 3 >= n * g[k] ** 2:
                chosen, plateau = k, True
                break
    return BlockingResult(
        sem=float(sems[chosen]),
        sem_err=float(errs[chosen]),
        level=chosen,
        block_size=int(sizes[chosen]),
        plateau=bool(plateau),
        block_sizes=sizes,
        n_blocks=counts,
        sems=sems,
        sem_errs=errs,
    )


# --------------------------------------------------------------------------------------------
# Integrated autocorrelation time (Sokal's window)


@dataclass(frozen=True)
class AutocorrelationTime:
    """Integrated autocorrelation time in records, with its window and uncertainty.

    `converged` is False when no window M < n/2 satisfied M >= c * tau_int(M): the series is
    too short and `tau` (then the largest partial sum) is a lower bound.
    """

    tau: float
    tau_err: float
    window: int
    converged: bool


def autocorrelation(x) -> np.ndarray:
    """Normalised autocorrelation rho(t), t = 0 .. n-1, of x (mean removed; FFT, biased 1/n).

    A constant series gives rho = [1, 0, 0, ...].
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    d = x - x.mean()
    size = 1 << (2 * n - 1).bit_length()  # zero padding: no wrap-around
    f = np.fft.rfft(d, size)
    acov = np.fft.irfft(f * np.conj(f), size)[:n]
    if acov[0] <= 0.0:
        rho = np.zeros(n)
        rho[0] = 1.0
        return rho
    return acov / acov[0]


def integrated_autocorrelation_time(x, c: float = DEFAULT_WINDOW_C) -> AutocorrelationTime:
    """tau_int = 1/2 + sum_{t=1}^{M} rho(t) with Sokal's window: the smallest M >= c tau_int(M).

    The uncertainty is Sokal's sqrt(2 (2M + 1) / n) * tau_int. c = 5 suits roughly exponential
    decays; larger c lowers the bias and raises the noise.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        return AutocorrelationTime(float("nan"), float("nan"), 0, False)
    rho = autocorrelation(x)
    partial = 0.5 + np.cumsum(rho[1:])  # partial[M-1] = tau_int(M), M = 1 .. n-1
    windows = np.arange(1, n)
    limit = max(1, n // 2)
    ok = np.flatnonzero((windows >= c * partial) & (windows <= limit))
    if ok.size:
        m = int(windows[ok[0]])
        tau, converged = float(partial[m - 1]), True
    else:
        i = int(np.argmax(partial[:limit]))
        m, tau, converged = int(windows[i]), float(partial[i]), False
    tau = max(tau, 0.0)
    tau_err = tau * np.sqrt(2.0 * (2 * m + 1) / n)
    return AutocorrelationTime(tau, float(tau_err), m, converged)


def tau_error(x, c: float = DEFAULT_WINDOW_C) -> float:
    """Standard error of the mean from tau_int: std * sqrt(2 tau_int / n)."""
    x = np.asarray(x, dtype=float)
    t = integrated_autocorrelation_time(x, c)
    return float(x.std(ddof=1) * np.sqrt(2.0 * t.tau / x.size))


# --------------------------------------------------------------------------------------------
# One series, several series


@dataclass(frozen=True)
class SeriesStats:
    """Mean, spread and correlation-corrected error of one series.

    `err` is `err_blocking` or `err_tau`, following `method` ("auto": blocking's where it found
    its plateau, else the larger of the two, see auto_error); n_eff = (std / err)^2 is the
    number of independent samples the error corresponds to (n / (2 tau_int) for `tau`).
    `converged` says whether the chosen estimator trusted its own answer (blocking plateau
    found, or Sokal window found). Non-finite values are dropped before anything is computed.
    """

    mean: float
    std: float
    err: float
    n: int
    n_eff: float
    method: str
    converged: bool
    err_blocking: float
    err_tau: float
    tau_int: float
    block_size: int


METHODS = ("blocking", "tau", "auto")


def auto_error(err_blocking: float, plateau: bool, err_tau: float, window_found: bool) -> tuple:
    """(error, converged): blocking's where it found its plateau; else the larger of blocking's
    (still on the rise, so a lower bound) and Sokal's tau_int estimate, converged where Sokal's
    window was found.

    A series of a few hundred records blocks into at most n/16 records a block: for a slowly
    relaxing observable (a dimer's order) the top level is still on the rise and reads low, while
    the window M >= c tau_int is found well inside n/2.
    """
    if plateau:
        return err_blocking, True
    return max(err_blocking, err_tau), bool(window_found)


def describe(
    x,
    method: str = "blocking",
    min_blocks: int = DEFAULT_MIN_BLOCKS,
    c: float = DEFAULT_WINDOW_C,
) -> SeriesStats:
    """Mean, standard deviation (ddof=1), correlated error and n_eff of a series."""
    if method not in METHODS:
        raise ValueError(f"method = {method!r}: expected one of {', '.join(map(repr, METHODS))}")
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    nan = float("nan")
    if n == 0:
        return SeriesStats(nan, nan, nan, 0, 0.0, method, False, nan, nan, nan, 1)
    mean = float(x.mean())
    if n == 1:
        return SeriesStats(mean, nan, nan, 1, 1.0, method, False, nan, nan, nan, 1)
    std = float(x.std(ddof=1))
    block = blocking_error(x, min_blocks=min_blocks)
    tau = integrated_autocorrelation_time(x, c)
    err_tau = std * float(np.sqrt(2.0 * tau.tau / n))
    if method == "blocking":
        err, converged = block.sem, block.plateau
    elif method == "tau":
        err, converged = err_tau, tau.converged
    else:
        err, converged = auto_error(block.sem, block.plateau, err_tau, tau.converged)
    n_eff = float(n) if err == 0.0 else (std / err) ** 2
    return SeriesStats(
        mean=mean,
        std=std,
        err=float(err),
        n=n,
        n_eff=float(n_eff),
        method=method,
        converged=bool(converged),
        err_blocking=block.sem,
        err_tau=err_tau,
        tau_int=tau.tau,
        block_size=block.block_size,
    )


def steady_state(
    strain, series: dict, transient: float = DEFAULT_TRANSIENT, **options
) -> dict:
    """`describe` each array of `series` (name -> array aligned with `strain`) after the transient.

    Extra keyword arguments go to `describe` (method, min_blocks, c).
    """
    mask = steady_mask(strain, transient)
    out = {}
    for name, values in series.items():
        values = np.asarray(values)
        if values.shape[0] != mask.shape[0]:
            raise ValueError(
                f"series {name!r} has {values.shape[0]} records, strain has {mask.shape[0]}"
            )
        out[name] = describe(values[mask], **options)
    return out


def axial_unwrap(theta) -> np.ndarray:
    """Angles of a line (theta and theta + pi are one orientation) moved next to their axial mean.

    The axial mean c is half the mean direction of 2 theta, taken in [-pi/4, 3pi/4): the cut
    lies at the compressional axis, where sheared dimers rarely point. Each finite value is
    shifted by a multiple of pi to within pi/2 of c (NaN stays NaN). The plain mean of the result
    is then the mean orientation also when the director lies near the flow axis, where the
    [0, pi] values of PHYSICS.md §12 fall near 0 and near pi and their plain mean near pi/2 says
    nothing. Values already within pi/2 of c are returned unchanged: a director around 2 rad
    stays around 2 rad, one around 0.1 rad written partly as pi - 0.05 comes back near 0.
    """
    t = np.asarray(theta, dtype=float)
    out = t.copy()
    finite = np.isfinite(t)
    if not finite.any():
        return out
    centre = 0.5 * float(np.arctan2(np.mean(np.sin(2.0 * t[finite])), np.mean(np.cos(2.0 * t[finite]))))
    if centre < -0.25 * np.pi:
        centre += np.pi
    out[finite] = centre + np.mod(t[finite] - centre + 0.5 * np.pi, np.pi) - 0.5 * np.pi
    return out
