"""Flow protocols: oscillatory shear (/oscillation, docs/output.md) and shear reversal.

Oscillatory shear: one record per cycle of the first-harmonic moduli G', G'' and M Lissajous
samples (phase, strain, shear rate, Sigma_xy, N1); docs/physics/oscillatory_shear.md. In rate
control the higher odd harmonics of each cycle, their intensities and the Chebyshev measures of
intracycle nonlinearity (Ewoldt, Hosoi & McKinley 2008) come from the Lissajous samples.
Shear reversal: eta_r against /observables/strain_since_reversal; docs/physics/shear_reversal.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .reader import TRAJECTORY, Run, _open

ETA_F = 1.0 / (6.0 * np.pi)
LISSAJOUS_COLUMNS = ("phase", "strain", "shear_rate", "stress_xy", "N1")
# Per-cycle elements of /oscillation with one value per cycle.
CYCLE_SCALARS = ("cycle", "storage_modulus", "loss_modulus", "strain_amplitude", "stress_amplitude",
                 "mean_stress", "mean_pressure")


@dataclass
class Oscillation:
    """The /oscillation group of one run: arrays over the C completed cycles."""

    path: Path
    mode: str = "rate"
    omega: float = 1.0
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    values: dict = field(default_factory=dict)      # CYCLE_SCALARS and the [C, 2] harmonics
    lissajous: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 5)))  # [C, M, 5]

    @property
    def n_cycles(self) -> int:
        return len(self.time)

    def __getitem__(self, name):
        return self.values[name]


def read_oscillation(run: Run) -> Oscillation | None:
    """The oscillation data of a run, or None when the run had no [oscillation]."""
    path = Path(run.path) / TRAJECTORY
    with _open(path) as f:
        if "oscillation" not in f:
            return None
        group = f["oscillation"]
        osc = Oscillation(path, str(run.scene_value("control.mode", "stress")),
                          float(run.scene_value("oscillation.angular_frequency", 1.0)))
        osc.time = np.asarray(group["cycle/time"], dtype=float)
        for name in (*CYCLE_SCALARS, "stress_harmonics", "strain_harmonics", "dynamic_viscosity"):
            if name in group:
                osc.values[name] = np.asarray(group[name]["value"], dtype=float)
        if "lissajous" in group:
            osc.lissajous = np.asarray(group["lissajous/value"], dtype=float)
    return osc


def default_max_order(samples: int) -> int:
    """The highest odd harmonic used: 9, or the highest odd order below the Nyquist order M/2
    of M samples per cycle (higher ones alias)."""
    nyquist_below = (samples - 1) // 2
    top = min(9, nyquist_below)
    return top if top % 2 == 1 else top - 1


def cycle_harmonics(osc: Oscillation, cycle: int, max_order: int | None = None) -> dict:
    """Odd harmonics n = 1, 3, .. max_order of the shear stress over one cycle of a
    rate-controlled run (gamma = gamma_0 sin(theta)), by the discrete Fourier transform of its M
    Lissajous samples at the phases theta_j = 2 pi j / M (docs/physics/oscillatory_shear.md,
    "Higher harmonics"): G'_n, G''_n with Sigma_xy = gamma_0 sum_n [G'_n sin n theta + G''_n cos
    n theta] (the cycle mean dropped), I_n/I_1, the Chebyshev coefficients e_n = G'_n
    (-1)^((n-1)/2) and v_n = G''_n / omega, the moduli G'_M, G'_L, viscosities eta'_M, eta'_L and
    the stiffening and thickening ratios S, T."""
    if osc.mode != "rate":
        raise ValueError(f"{osc.path}: higher harmonics need rate control (a stress-controlled "
                         "oscillation imposes the stress; its response is the strain)")
    sample = osc.lissajous[cycle]
    m = sample.shape[0]
    top = default_max_order(m) if max_order is None else max_order
    if top < 1 or top % 2 == 0 or 2 * top >= m:
        raise ValueError(f"max_order = {top}: must be odd, >= 1 and below M/2 = {m / 2:g} "
                         f"({m} Lissajous samples per cycle)")
    theta, stress = sample[:, 0], sample[:, 3]
    gamma0 = float(osc["strain_amplitude"][cycle])
    orders = np.arange(1, top + 1, 2)
    g1 = np.array([2.0 / m * np.sum(stress * np.sin(n * theta)) for n in orders]) / gamma0
    g2 = np.array([2.0 / m * np.sum(stress * np.cos(n * theta)) for n in orders]) / gamma0
    sign = (-1.0) ** ((orders - 1) // 2)
    e, v = g1 * sign, g2 / osc.omega
    result = {"orders": orders, "G_storage_n": g1, "G_loss_n": g2, "e_n": e, "v_n": v,
              "intensity_ratio": np.hypot(g1, g2) / np.hypot(g1[0], g2[0]),
              "G_M": float(np.sum(orders * g1)), "G_L": float(np.sum(e)),
              "eta_M": float(np.sum(orders * sign * v)), "eta_L": float(np.sum(v))}
    result["e3_e1"] = e[1] / e[0] if top >= 3 else float("nan")
    result["v3_v1"] = v[1] / v[0] if top >= 3 else float("nan")
    result["S"] = (result["G_L"] - result["G_M"]) / result["G_L"] if result["G_L"] != 0 else float("nan")
    result["T"] = (result["eta_L"] - result["eta_M"]) / result["eta_L"] if result["eta_L"] != 0 else float("nan")
    return result


def _harmonic_columns(osc: Oscillation, cycle: int) -> dict:
    nan = float("nan")
    if osc.mode != "rate" or osc.lissajous.shape[1] < 7:  # I_3 needs M > 6
        return {"I3_I1": nan, "I5_I1": nan, "e3_e1": nan, "v3_v1": nan, "S_stiffening": nan, "T_thickening": nan}
    h = cycle_harmonics(osc, cycle)
    ratio = h["intensity_ratio"]
    return {"I3_I1": ratio[1], "I5_I1": ratio[2] if len(ratio) > 2 else nan, "e3_e1": h["e3_e1"],
            "v3_v1": h["v3_v1"], "S_stiffening": h["S"], "T_thickening": h["T"]}


def cycle_rows(run: Run, osc: Oscillation) -> list:
    """One row per cycle: the state point, the amplitudes, the moduli and (rate control) the
    measures of the higher harmonics."""
    rows = []
    for c in range(osc.n_cycles):
        loss, storage = osc["loss_modulus"][c], osc["storage_modulus"][c]
        rows.append({
            "run": str(run.path),
            "control.mode": osc.mode,
            "particles.phi": run.scene_value("particles.phi"),
            "oscillation.amplitude": run.scene_value("oscillation.amplitude"),
            "angular_frequency": osc.omega,
            "cycle": int(osc["cycle"][c]),
            "time": osc.time[c],
            "strain_amplitude": osc["strain_amplitude"][c],
            "stress_amplitude": osc["stress_amplitude"][c],
            "G_storage": storage,
            "G_loss": loss,
            "eta_prime_r": loss / (ETA_F * osc.omega),
            "tan_delta": loss / storage if storage != 0 else float("nan"),
            "mean_pressure": osc["mean_pressure"][c],
            **_harmonic_columns(osc, c),
        })
    return rows


CYCLE_COLUMNS = ("run", "control.mode", "particles.phi", "oscillation.amplitude", "angular_frequency",
                 "cycle", "time", "strain_amplitude", "stress_amplitude", "G_storage", "G_loss",
                 "eta_prime_r", "tan_delta", "mean_pressure", "I3_I1", "I5_I1", "e3_e1", "v3_v1",
                 "S_stiffening", "T_thickening")


def amplitude_sweep(runs_and_oscillations, skip_cycles: int = 1) -> list:
    """Per run: the mean (and standard deviation over cycles) of G', G'' after `skip_cycles`,
    against the measured strain amplitude (rate control: gamma_0)."""
    points = []
    for run, osc in runs_and_oscillations:
        keep = slice(skip_cycles, None) if osc.n_cycles > skip_cycles else slice(None)
        g1, g2 = osc["storage_modulus"][keep], osc["loss_modulus"][keep]
        kept = range(osc.n_cycles)[keep]
        nonlinear = [_harmonic_columns(osc, c) for c in kept]
        mean_of = {k: float(np.mean([row[k] for row in nonlinear])) for k in ("I3_I1", "e3_e1", "v3_v1")}
        points.append({
            **mean_of,
            "run": str(run.path),
            "strain_amplitude": float(np.mean(osc["strain_amplitude"][keep])),
            "stress_amplitude": float(np.mean(osc["stress_amplitude"][keep])),
            "G_storage": float(np.mean(g1)), "G_storage_std": float(np.std(g1)),
            "G_loss": float(np.mean(g2)), "G_loss_std": float(np.std(g2)),
            "cycles": int(len(g1)), "omega": osc.omega,
        })
    return sorted(points, key=lambda p: p["strain_amplitude"])


@dataclass
class ReversalTransient:
    """eta_r around the last shear reversal of a run."""

    strain_since_reversal: np.ndarray   # records after the reversal
    eta_r: np.ndarray
    before_strain: np.ndarray           # records before it: strain to the reversal (< 0)
    before_eta_r: np.ndarray
    eta_steady_before: float            # mean over the second half of the stage before
    eta_min: float                      # smallest eta_r after the reversal
    strain_at_min: float


def reversal_transient(run: Run) -> ReversalTransient:
    """Splits a run with a reversal at its last one (the last decrease of the strain since
    reversal, which restarts at 0 there)."""
    if "strain_since_reversal" not in run.series:
        raise ValueError(f"{run.path}: no /observables/strain_since_reversal (the run has no "
                         "shear reversal in its [[stages]])")
    since = np.asarray(run.series["strain_since_reversal"].value, dtype=float)
    stage = np.asarray(run.series["stage"].value, dtype=float)
    eta = np.asarray(run.observables["eta_r"], dtype=float)
    changes = np.nonzero(np.diff(stage) != 0)[0]
    starts = [k + 1 for k in changes if since[k + 1] < since[k]]
    if not starts:
        raise ValueError(f"{run.path}: the run has not reached its reversal yet")
    k0 = starts[-1]
    before = slice(0, k0)
    strain = np.asarray(run.observables["strain"], dtype=float)
    direction_before = np.sign(strain[k0 - 1] - strain[0]) or 1.0
    before_strain = direction_before * (strain[before] - strain[k0 - 1])
    half = before_strain >= 0.5 * before_strain[0] if len(before_strain) else before_strain
    after_eta = eta[k0:]
    k_min = int(np.argmin(after_eta)) if len(after_eta) else 0
    return ReversalTransient(
        strain_since_reversal=since[k0:], eta_r=after_eta,
        before_strain=before_strain, before_eta_r=eta[before],
        eta_steady_before=float(np.mean(eta[before][half])) if np.any(half) else float("nan"),
        eta_min=float(after_eta[k_min]) if len(after_eta) else float("nan"),
        strain_at_min=float(since[k0:][k_min]) if len(after_eta) else float("nan"))
