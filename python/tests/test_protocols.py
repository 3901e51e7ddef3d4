"""Oscillatory shear (/oscillation) and shear reversal: reading, per-cycle tables, amplitude
sweeps, reversal transients and their figures, on synthetic files in the layout of
docs/output.md (the expected values are those written in)."""

from __future__ import annotations

import contextlib
import io
import tempfile
import unittest
from pathlib import Path

import numpy as np

from densus_analysis import cli
from densus_analysis.protocols import (Oscillation, amplitude_sweep, cycle_harmonics, cycle_rows,
                                      read_oscillation, reversal_transient)
from densus_analysis.reader import load_run

from synthetic import ETA_F, _element, h5py, write_run

OMEGA = 2.0


def add_oscillation(run_dir: Path, amplitude: float, storage, loss, samples: int = 8) -> None:
    """An /oscillation group of len(storage) cycles of a rate-controlled run at strain amplitude
    `amplitude`, with a Lissajous ellipse per cycle, and the [oscillation] table in the scene."""
    storage, loss = np.asarray(storage, float), np.asarray(loss, float)
    cycles = len(storage)
    period = 2 * np.pi / OMEGA
    steps = np.arange(1, cycles + 1, dtype=np.int64) * 1000
    time = period * np.arange(1, cycles + 1)
    phase = 2 * np.pi * np.arange(1, samples + 1) / samples
    lissajous = np.zeros((cycles, samples, 5))
    for c in range(cycles):
        lissajous[c, :, 0] = phase
        lissajous[c, :, 1] = amplitude * np.sin(phase)
        lissajous[c, :, 2] = amplitude * OMEGA * np.cos(phase)
        lissajous[c, :, 3] = amplitude * (storage[c] * np.sin(phase) + loss[c] * np.cos(phase))
    with h5py.File(run_dir / "trajectory.h5", "a") as f:
        group = f.create_group("oscillation")
        ones = np.ones(cycles)
        for name, value, unit in (
                ("cycle", np.arange(cycles, dtype=float), "1"),
                ("storage_modulus", storage, "F0/a^2"),
                ("loss_modulus", loss, "F0/a^2"),
                ("strain_amplitude", amplitude * ones, "1"),
                ("stress_amplitude", amplitude * np.hypot(storage, loss), "F0/a^2"),
                ("mean_stress", 0 * ones, "F0/a^2"),
                ("mean_pressure", 0.3 * ones, "F0/a^2"),
                ("stress_harmonics", amplitude * np.stack([storage, loss], axis=1), "F0/a^2"),
                ("strain_harmonics", np.stack([amplitude * ones, 0 * ones], axis=1), "1"),
                ("lissajous", lissajous, "per column: rad 1 1/t0 F0/a^2 F0/a^2")):
            _element(group, name, steps, time, value, unit, chunk=16)
        text = f["parameters"].attrs["scene_toml"]
        text = text.decode() if isinstance(text, bytes) else text
        f["parameters"].attrs["scene_toml"] = (
            text + f"\n[oscillation]\nenabled = true\namplitude = {amplitude}\n"
                   f"angular_frequency = {OMEGA}\ncycles = {cycles}\nsamples_per_cycle = {samples}\n")


def add_reversal(run_dir: Path, n_before: int, n_after: int, interval: float = 0.05):
    """stage and strain_since_reversal series for a run whose records are n_before forward and
    n_after after a reversal; returns (since, stage) as written."""
    steps = np.arange(1, n_before + n_after + 1, dtype=np.int64) * 100
    time = np.arange(1, n_before + n_after + 1, dtype=float)
    strain_before = interval * np.arange(1, n_before + 1)
    since = np.concatenate([strain_before, interval * np.arange(1, n_after + 1)])
    stage = np.concatenate([np.zeros(n_before), np.ones(n_after)])
    with h5py.File(run_dir / "trajectory.h5", "a") as f:
        obs = f["observables"]
        _element(obs, "stage", steps, time, stage, "1")
        _element(obs, "strain_since_reversal", steps, time, since, "1")
        # The accumulated strain goes forward, then back.
        strain = np.concatenate([strain_before, strain_before[-1] - interval * np.arange(1, n_after + 1)])
        obs["strain/value"][...] = strain
        # eta_r: steady 10 before, a dip to 3 right after the reversal, recovering to 10.
        eta = np.concatenate([10.0 * np.ones(n_before), 10.0 - 7.0 * np.exp(-since[n_before:] / 0.5)])
        eta[n_before + 2] = 2.5  # the minimum
        obs["eta_r/value"][...] = eta
    return since, stage, eta


def run_cli(*argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(list(map(str, argv)))
    return code, out.getvalue(), err.getvalue()


class OscillationTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def oscillatory_run(self, name, amplitude, storage, loss):
        run_dir = self.dir / name
        write_run(run_dir, n_records=50, mode="rate", value=1.0)
        add_oscillation(run_dir, amplitude, storage, loss)
        return run_dir

    def test_reads_the_cycles_and_the_lissajous_samples(self):
        run_dir = self.oscillatory_run("a", 0.1, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
        run = load_run(run_dir)
        osc = read_oscillation(run)
        self.assertEqual(osc.n_cycles, 3)
        self.assertEqual(osc.mode, "rate")
        self.assertEqual(osc.omega, OMEGA)
        np.testing.assert_array_equal(osc["storage_modulus"], [1.0, 2.0, 3.0])
        self.assertEqual(osc.lissajous.shape, (3, 8, 5))
        rows = cycle_rows(run, osc)
        self.assertEqual([r["cycle"] for r in rows], [0, 1, 2])
        # eta'_r = G''/(eta_f omega), tan delta = G''/G'
        self.assertAlmostEqual(rows[1]["eta_prime_r"], 5.0 / (ETA_F * OMEGA), places=12)
        self.assertAlmostEqual(rows[2]["tan_delta"], 2.0, places=12)

    def test_a_run_without_oscillation_has_none(self):
        write_run(self.dir / "steady", n_records=20)
        self.assertIsNone(read_oscillation(load_run(self.dir / "steady")))
        code, _, err = run_cli("oscillation", self.dir / "steady")
        self.assertEqual(code, 2)
        self.assertIn("no /oscillation", err)

    def test_amplitude_sweep_averages_after_the_first_cycles(self):
        pairs = []
        for name, amplitude, storage in (("big", 1.0, [9.0, 1.0, 3.0]), ("small", 0.01, [9.0, 5.0, 7.0])):
            run = load_run(self.oscillatory_run(name, amplitude, storage, [2.0, 2.0, 4.0]))
            pairs.append((run, read_oscillation(run)))
        points = amplitude_sweep(pairs, skip_cycles=1)
        self.assertEqual([p["strain_amplitude"] for p in points], [0.01, 1.0])  # sorted
        self.assertAlmostEqual(points[0]["G_storage"], 6.0)
        self.assertAlmostEqual(points[1]["G_storage"], 2.0)
        self.assertAlmostEqual(points[1]["G_storage_std"], 1.0)
        self.assertAlmostEqual(points[0]["G_loss"], 3.0)
        self.assertEqual(points[0]["cycles"], 2)

    def test_cli_table_and_figures(self):
        a = self.oscillatory_run("a", 0.1, [1.0, 2.0], [4.0, 5.0])
        b = self.oscillatory_run("b", 0.5, [0.5, 0.6], [6.0, 7.0])
        code, out, _ = run_cli("oscillation", a, b)
        self.assertEqual(code, 0)
        lines = out.strip().splitlines()
        self.assertEqual(len(lines), 1 + 4)
        self.assertTrue(lines[0].startswith("run,control.mode"))
        for args, name in ((("plot-oscillation", a), "osc.png"),
                           (("plot-oscillation-amplitude", a, b), "amp.png")):
            out_path = self.dir / name
            code, _, err = run_cli(*args, "--out", out_path)
            self.assertEqual(code, 0, err)
            self.assertGreater(out_path.stat().st_size, 1000)
        code, _, err = run_cli("plot-oscillation", a, "--cycle", "5", "--out", self.dir / "x.png")
        self.assertEqual(code, 2)
        self.assertIn("cycle 5", err)


def one_cycle(stress_of, gamma0: float, omega: float = OMEGA, samples: int = 64, mode: str = "rate"):
    """An Oscillation of one rate-controlled cycle, gamma = gamma0 sin(theta), whose Lissajous
    stress is stress_of(gamma, gamma_dot) at the M sampling phases."""
    theta = 2 * np.pi * np.arange(1, samples + 1) / samples
    gamma, rate = gamma0 * np.sin(theta), gamma0 * omega * np.cos(theta)
    sample = np.stack([theta, gamma, rate, stress_of(gamma, rate), 0 * theta], axis=1)
    osc = Oscillation(Path("synthetic"), mode, omega)
    osc.time = np.array([2 * np.pi / omega])
    osc.values["strain_amplitude"] = np.array([gamma0])
    osc.lissajous = sample[None, :, :]
    return osc


class HigherHarmonicsTest(unittest.TestCase):
    """Analytic responses (docs/physics/oscillatory_shear.md, "Higher harmonics")."""

    def test_given_harmonics_come_back(self):
        g0 = 0.3
        gp, gpp = {1: 2.0, 3: -0.4, 5: 0.1}, {1: 5.0, 3: 0.7, 5: -0.2}

        def stress(gamma, rate):
            theta = np.arctan2(gamma / g0, rate / (g0 * OMEGA))
            return 1.5 + g0 * sum(gp[n] * np.sin(n * theta) + gpp[n] * np.cos(n * theta) for n in (1, 3, 5))

        h = cycle_harmonics(one_cycle(stress, g0), 0, max_order=7)
        np.testing.assert_array_equal(h["orders"], [1, 3, 5, 7])
        np.testing.assert_allclose(h["G_storage_n"], [2.0, -0.4, 0.1, 0.0], atol=1e-12)
        np.testing.assert_allclose(h["G_loss_n"], [5.0, 0.7, -0.2, 0.0], atol=1e-12)
        np.testing.assert_allclose(h["intensity_ratio"][1], np.hypot(0.4, 0.7) / np.hypot(2.0, 5.0), rtol=1e-12)
        # e_n = G'_n (-1)^((n-1)/2), v_n = G''_n / omega
        np.testing.assert_allclose(h["e_n"][:3], [2.0, 0.4, 0.1], atol=1e-12)
        np.testing.assert_allclose(h["v_n"][:3], np.array([5.0, 0.7, -0.2]) / OMEGA, atol=1e-12)

    def test_viscous_thickening_law(self):
        # Sigma = eta gdot + c gdot^3: cos^3 = (3 cos + cos 3)/4, so eta'_M = eta (slope at gdot = 0),
        # eta'_L = eta + c gdot0^2 (secant at the largest rate), v3/v1 = (c gdot0^2/4)/(eta + 3 c gdot0^2/4).
        eta, c, g0 = 2.0, 0.5, 0.4
        gdot0 = g0 * OMEGA
        h = cycle_harmonics(one_cycle(lambda g, r: eta * r + c * r ** 3, g0), 0)
        self.assertAlmostEqual(h["eta_M"], eta, places=12)
        self.assertAlmostEqual(h["eta_L"], eta + c * gdot0 ** 2, places=12)
        self.assertAlmostEqual(h["v3_v1"], (c * gdot0 ** 2 / 4) / (eta + 0.75 * c * gdot0 ** 2), places=12)
        self.assertAlmostEqual(h["T"], c * gdot0 ** 2 / (eta + c * gdot0 ** 2), places=12)
        self.assertGreater(h["T"], 0)  # intracycle shear thickening
        np.testing.assert_allclose(h["G_storage_n"], 0, atol=1e-12)

    def test_elastic_stiffening_law(self):
        # Sigma = G gamma + k gamma^3: sin^3 = (3 sin - sin 3)/4, so G'_M = G, G'_L = G + k gamma0^2,
        # e3/e1 = (k gamma0^2/4)/(G + 3 k gamma0^2/4).
        g, k, g0 = 3.0, 2.0, 0.5
        h = cycle_harmonics(one_cycle(lambda gamma, r: g * gamma + k * gamma ** 3, g0), 0)
        self.assertAlmostEqual(h["G_M"], g, places=12)
        self.assertAlmostEqual(h["G_L"], g + k * g0 ** 2, places=12)
        self.assertAlmostEqual(h["e3_e1"], (k * g0 ** 2 / 4) / (g + 0.75 * k * g0 ** 2), places=12)
        self.assertAlmostEqual(h["S"], k * g0 ** 2 / (g + k * g0 ** 2), places=12)
        np.testing.assert_allclose(h["G_loss_n"], 0, atol=1e-12)

    def test_linear_response_has_no_higher_harmonics(self):
        h = cycle_harmonics(one_cycle(lambda g, r: 4.0 * g + 0.5 * r, 0.01), 0)
        np.testing.assert_allclose(h["intensity_ratio"][1:], 0, atol=1e-12)
        self.assertAlmostEqual(h["S"], 0, places=10)
        self.assertAlmostEqual(h["T"], 0, places=10)

    def test_refusals(self):
        with self.assertRaisesRegex(ValueError, "rate control"):
            cycle_harmonics(one_cycle(lambda g, r: r, 0.1, mode="stress"), 0)
        with self.assertRaisesRegex(ValueError, "max_order = 4"):
            cycle_harmonics(one_cycle(lambda g, r: r, 0.1), 0, max_order=4)
        with self.assertRaisesRegex(ValueError, "below M/2 = 4"):
            cycle_harmonics(one_cycle(lambda g, r: r, 0.1, samples=8), 0, max_order=5)

    def test_table_columns(self):
        osc = one_cycle(lambda g, r: 2.0 * g + 0.5 * r + 0.1 * r ** 3, 0.4)  # linear elastic part
        osc.values.update({k: np.zeros(1) for k in ("cycle", "storage_modulus", "loss_modulus",
                                                    "stress_amplitude", "mean_pressure")})

        class FakeRun:
            path = "synthetic"

            @staticmethod
            def scene_value(name, default=None):
                return default

        row = cycle_rows(FakeRun(), osc)[0]
        self.assertGreater(row["v3_v1"], 0)
        self.assertAlmostEqual(row["e3_e1"], 0, places=12)
        self.assertGreater(row["T_thickening"], 0)


class ReversalTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def test_transient_splits_at_the_reversal(self):
        run_dir = self.dir / "rev"
        write_run(run_dir, n_records=100, stages=[(10.0, 2.5), (-10.0, 5.0)])
        since, _, eta = add_reversal(run_dir, 50, 50)
        t = reversal_transient(load_run(run_dir))
        np.testing.assert_array_equal(t.strain_since_reversal, since[50:])
        self.assertEqual(len(t.before_strain), 50)
        self.assertAlmostEqual(t.before_strain[-1], 0.0)
        self.assertLess(t.before_strain[0], 0.0)
        self.assertAlmostEqual(t.eta_steady_before, 10.0)
        self.assertAlmostEqual(t.eta_min, 2.5)
        self.assertAlmostEqual(t.strain_at_min, since[52])
        out_path = self.dir / "rev.png"
        code, _, err = run_cli("plot-reversal", run_dir, "--out", out_path)
        self.assertEqual(code, 0, err)
        self.assertIn("minimum after it 2.5", err)
        self.assertTrue(out_path.exists())

    def test_a_run_without_reversal_is_refused(self):
        write_run(self.dir / "steady", n_records=20)
        code, _, err = run_cli("plot-reversal", self.dir / "steady", "--out", self.dir / "x.png")
        self.assertEqual(code, 2)
        self.assertIn("strain_since_reversal", err)


if __name__ == "__main__":
    unittest.main()
