"""Synthetic data for the tests: AR(1) series and small trajectory.h5 files (docs/output.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from densus_analysis.reader import h5py  # imported after HDF5_USE_FILE_LOCKING is set

ETA_F = 1.0 / (6.0 * np.pi)


def ar1(rng, n: int, rho: float, mean: float = 0.0, sigma: float = 1.0) -> np.ndarray:
    """Stationary AR(1): x_t - mean = rho (x_{t-1} - mean) + eps_t, marginal std `sigma`."""
    eps = rng.standard_normal(n) * sigma * np.sqrt(1.0 - rho**2)
    eps[0] = rng.standard_normal() * sigma  # start in the stationary distribution
    return mean + lfilter([1.0], [1.0, -rho], eps)


def ar1_tau_int(rho: float) -> float:
    """tau_int = 1/2 + sum_t rho^t = (1 + rho) / (2 (1 - rho))."""
    return (1.0 + rho) / (2.0 * (1.0 - rho))


def ar1_sem(n: int, rho: float, sigma: float = 1.0) -> float:
    """Exact standard error of the mean of n records of a stationary AR(1) process."""
    t = np.arange(1, n)
    variance = sigma**2 / n**2 * (n + 2.0 * np.sum((n - t) * rho**t))
    return float(np.sqrt(variance))


SCENE_TEMPLATE = """# densus scene, every field resolved (docs/scenes.md)

[particles]
count = {count}
phi = {phi}
seed = {seed}
shape = "{shape}"
aspect_ratio = {aspect_ratio}

[contact]
enabled = true
friction = {friction}

[control]
mode = "{mode}"
value = {value}

[integrator]
epsilon = 0.001
end_strain = 10.0

[solver]
tolerance = 0.001

[output]
interval = 0.05
{stages}"""


def _element(group, name, step, time, value, unit, chunk=64):
    element = group.create_group(name)
    maxshape = (None,) + value.shape[1:]
    for key, data in (("step", step), ("time", time)):
        element.create_dataset(key, data=data, maxshape=(None,), chunks=(chunk,))
    ds = element.create_dataset(
        "value", data=value, maxshape=maxshape, chunks=(chunk,) + value.shape[1:]
    )
    ds.attrs["unit"] = unit
    return ds


def make_series(rng, n_records: int = 200, interval: float = 0.05, value: float = 10.0,
                phi: float = 0.5):
    """Records of a stress-controlled run: strain, stress tensors and derived observables."""
    strain = interval * np.arange(1, n_records + 1)
    sigma_xy = value * ETA_F  # imposed tau, PHYSICS.md §1.2 (F0 = A_R)
    eta_r = 20.0 * (0.6 - phi) ** -0.5 / 3.0 + ar1(rng, n_records, 0.8, 0.0, 1.0)
    shear_rate = sigma_xy / (ETA_F * eta_r)
    time = np.cumsum(interval / shear_rate)
    contact = np.zeros((n_records, 6))
    contact[:, 0] = 0.2 * sigma_xy + 0.01 * rng.standard_normal(n_records)
    contact[:, 1] = 0.5 * sigma_xy + 0.01 * rng.standard_normal(n_records)
    contact[:, 2] = 0.4 * sigma_xy + 0.01 * rng.standard_normal(n_records)
    contact[:, 0:3] *= -1.0  # compressive
    solvent = np.zeros((n_records, 6))
    solvent[:, 3] = ETA_F * shear_rate
    contact[:, 3] = sigma_xy - solvent[:, 3]
    total = solvent + contact
    pressure = -total[:, 0:3].sum(axis=1) / 3.0
    n1 = total[:, 0] - total[:, 1]
    n2 = total[:, 1] - total[:, 2]
    scalars = {
        "strain": (strain, "1"),
        "time": (time, "t0"),
        "shear_rate": (shear_rate, "1/t0"),
        "eta_r": (total[:, 3] / (ETA_F * shear_rate), "1"),
        "N1": (n1, "F0/a^2"),
        "N2": (n2, "F0/a^2"),
        "N1_eta": (n1 / (ETA_F * shear_rate), "1"),
        "N2_eta": (n2 / (ETA_F * shear_rate), "1"),
        "N1_tau": (n1 / total[:, 3], "1"),
        "N2_tau": (n2 / total[:, 3], "1"),
        "pressure": (pressure, "F0/a^2"),
        "mu_M": (total[:, 3] / pressure, "1"),
        "J": (ETA_F * shear_rate / pressure, "1"),
        "contacts": (rng.integers(300, 400, n_records).astype(np.int32), "1"),
    }
    stress = {"total": total, "solvent": solvent, "contact": contact,
              "hydrodynamic": np.zeros((n_records, 6))}
    return scalars, stress


def write_run(run_dir, rng=None, n_records=200, phi=0.5, value=10.0, mode="stress",
              friction=0.5, count=500, seed=1, scene=True, summary=None, extra_records=None,
              dimers=None, aspect_ratio=1.5, stages=None):
    """Write trajectory.h5 (and summary.json if given) in the documented layout.

    extra_records: {name: k} appends k more records to that observable only, as a reader
    sees a file while the writer is between two appends. dimers: {name: [T, ...] array} for
    the series /observables/dimers/<name> (lambda1, theta, phi, cos_beta_histogram, ...) and
    "stage" for /observables/stage, written at the record steps; the scene then says
    shape = "dimer". stages: [(value, end_strain)] written as [[stages]] in the scene.
    Returns (scalars, stress, steps).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    scalars, stress = make_series(rng, n_records, value=value, phi=phi)
    steps = np.arange(1, n_records + 1, dtype=np.int64) * 100
    time = scalars["time"][0]
    with h5py.File(run_dir / "trajectory.h5", "w") as f:
        f.create_group("h5md").attrs["version"] = np.array([1, 1], dtype=np.int32)
        obs = f.create_group("observables")
        for name, (value_, unit) in scalars.items():
            k = (extra_records or {}).get(name, 0)
            v = np.concatenate([value_, value_[-1:].repeat(k)]) if k else value_
            s = np.concatenate([steps, steps[-1] + 100 * np.arange(1, k + 1)]) if k else steps
            t = np.concatenate([time, time[-1] + np.arange(1, k + 1)]) if k else time
            _element(obs, name, s, t, v, unit)
        stress_group = obs.create_group("stress")
        for effect, tensor in stress.items():
            ds = _element(stress_group, effect, steps, time, tensor, "F0/a^2")
            ds.attrs["components"] = "xx yy zz xy xz yz"
        for name, series in (dimers or {}).items():
            series = np.asarray(series)
            path = "stage" if name == "stage" else f"dimers/{name}"
            unit = "rad" if name in ("theta", "phi") else ("count" if "histogram" in name else "1")
            group = obs.require_group("dimers") if path.startswith("dimers/") else obs
            _element(group, path.split("/")[-1], steps[: len(series)], time[: len(series)],
                     series, unit)
        if scene:
            stage_text = "".join(
                f"\n[[stages]]\nvalue = {v}\nend_strain = {e}\n" for v, e in (stages or ()))
            text = SCENE_TEMPLATE.format(count=count, phi=phi, seed=seed, friction=friction,
                                         mode=mode, value=value,
                                         shape="dimer" if dimers else "sphere",
                                         aspect_ratio=aspect_ratio, stages=stage_text)
            f.create_group("parameters").attrs["scene_toml"] = text
    if summary is not None:
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return scalars, stress, steps
