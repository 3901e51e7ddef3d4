"""The paper's figures on constructed inputs with known answers.

Table figures get rows built here from analytic functions (so the expected numbers, the fitted
phi_J and mu_c, c, are known exactly); each test checks the numbers returned and the lines
actually drawn. Run figures get synthetic trajectory.h5 files with known histograms and stages.
"""

import contextlib
import csv
import io
import json
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from densus_analysis import figures as F
from densus_analysis import tables as T
from densus_analysis.cli import main, summarize_run, summary_columns
from densus_analysis.reader import load_run
from densus_analysis.statistics import steady_mask
from synthetic import write_run

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ALPHAS = (1.0, 1.5, 2.0)
PHIS = (0.40, 0.45, 0.50)
TAUS = (0.2, 1.0, 10.0, 100.0)
# Known jamming fractions per alpha and prefactors (eta = A (phi_J - phi)^-2).
PHI_J0 = {1.0: 0.64, 1.5: 0.66, 2.0: 0.62}
PHI_J1 = {1.0: 0.57, 1.5: 0.58, 2.0: 0.55}
A0, A1 = 0.3, 0.8  # A0 < A1 and phi_J1 < phi_J0: eta_min < eta_max at every phi
# mu_M = mu_c + c sqrt(J) on the lowest and highest stress, per alpha.
MU0 = {1.0: (0.10, 1.0), 1.5: (0.12, 1.2), 2.0: (0.14, 1.4)}
MU1 = {1.0: (0.40, 2.0), 1.5: (0.45, 2.5), 2.0: (0.62, 3.0)}


def eta_of(a, phi, tau):
    """A flow curve with its minimum at the lowest and maximum at the highest stress."""
    lo = A0 * (PHI_J0[a] - phi) ** -2
    hi = A1 * (PHI_J1[a] - phi) ** -2
    w = math.log10(tau / TAUS[0]) / math.log10(TAUS[-1] / TAUS[0])  # 0 .. 1
    return lo + (hi - lo) * w**2


def j_of(a, phi, tau):
    return 1e-3 * (1.0 + 10 * (0.5 - phi)) * (1.0 + a) / (1.0 + math.log10(tau / 0.1))


def mu_of(a, phi, tau):
    J = j_of(a, phi, tau)
    if tau == TAUS[0]:
        mu_c, c = MU0[a]
    elif tau == TAUS[-1]:
        mu_c, c = MU1[a]
    else:
        mu_c, c = 0.3, 0.0  # in between: not on either branch
    return mu_c + c * math.sqrt(J)


def make_rows(alphas=ALPHAS, phis=PHIS, taus=TAUS, friction=0.5):
    """Summary rows (strings, as read from the CSV), in a scrambled order."""
    rows = []
    for a in alphas:
        for phi in phis:
            for tau in taus:
                eta = eta_of(a, phi, tau)
                gdot = tau / eta
                values = {
                    "eta_r": eta, "shear_rate": gdot, "N1_eta": -3 * a * tau + phi,
                    "N2_eta": -20 * phi * tau, "N1_tau": -0.01 * a + 0.001 * tau,
                    "N2_tau": -0.2 - 0.1 * phi / a, "mu_M": mu_of(a, phi, tau),
                    "J": j_of(a, phi, tau), "lambda1": 0.1 * a * phi + 0.01 * math.log10(tau),
                    "theta": 0.2 + 0.1 * math.log10(tau) + phi / 10,
                    "theta_axial": -0.3 + 0.1 * math.log10(tau) + phi / 10,
                    "varphi": 0.05 if tau < 1 and a < 2 else 1.2 + phi / 10,
                }
                row = {"particles.phi": f"{phi}", "control.mode": "stress",
                       "control.value": f"{tau}", "contact.friction": f"{friction}",
                       "particles.shape": "sphere" if a == 1.0 else "dimer",
                       "particles.aspect_ratio": "1.5" if a == 1.0 else f"{a}", "alpha": f"{a}"}
                for name, v in values.items():
                    row[f"{name}_mean"] = repr(v)
                    row[f"{name}_std"] = repr(abs(v) * 0.1 + 0.01)
                    row[f"{name}_err"] = repr(abs(v) * 0.01 + 0.001)
                if a == 1.0:
                    for name in ("lambda1", "theta", "theta_axial", "varphi"):
                        for field in ("mean", "std", "err"):
                            row[f"{name}_{field}"] = "nan"
                rows.append(row)
    rng = np.random.default_rng(3)
    return [rows[i] for i in rng.permutation(len(rows))]


def lines_xy(ax):
    """(x, y) of every data line drawn on an axes (errorbar lines included)."""
    return [(np.asarray(l.get_xdata(), float), np.asarray(l.get_ydata(), float))
            for l in ax.get_lines()]


def has_line(ax, x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    for lx, ly in lines_xy(ax):
        if lx.shape == x.shape and np.allclose(lx, x) and np.allclose(ly, y):
            return True
    return False


def close(fig):
    F.plt.close(fig)


class TestTables(unittest.TestCase):
    def test_alpha_of_rows(self):
        self.assertEqual(T.alpha({"particles.shape": "sphere", "particles.aspect_ratio": "1.5"}),
                         1.0)
        self.assertEqual(T.alpha({"particles.shape": "dimer", "particles.aspect_ratio": "2"}),
                         2.0)
        self.assertEqual(T.alpha({"alpha": "1.2", "particles.shape": "dimer"}), 1.2)

    def test_select(self):
        rows = make_rows() + make_rows(alphas=(2.0,), friction=0.0)
        only = T.select(rows, ["contact.friction=0"])
        self.assertEqual(len(only), len(PHIS) * len(TAUS))
        self.assertTrue(all(r["contact.friction"] == "0.0" for r in only))
        both = T.select(rows, ["alpha=2", "particles.phi=0.45"])
        self.assertEqual(len(both), 2 * len(TAUS))
        self.assertEqual(T.select(rows, ["control.mode=stress"]), rows)
        with self.assertRaises(ValueError):
            T.select(rows, ["nosuchcolumn=1"])
        with self.assertRaisesRegex(ValueError, "--where alpha=7 --where particles.phi=0.45: no row of the"):
            T.select(rows, ["alpha=7", "particles.phi=0.45"])
        with self.assertRaises(ValueError):
            T.parse_where(["phi"])

    def test_curves_sorted_by_stress(self):
        curves = T.curves([r for r in make_rows() if T.alpha(r) == 1.5])
        self.assertEqual(list(curves), [(p,) for p in PHIS])
        for curve in curves.values():
            np.testing.assert_array_equal(T.column(curve, "control.value"), TAUS)

    def test_error_column(self):
        rows = make_rows()[:3]
        np.testing.assert_array_equal(T.error_column(rows, "eta_r", "std"),
                                      [float(r["eta_r_std"]) for r in rows])
        np.testing.assert_array_equal(T.error_column(rows, "eta_r", "err"),
                                      [float(r["eta_r_err"]) for r in rows])
        self.assertIsNone(T.error_column(rows, "eta_r", "none"))


class TestTableFigures(unittest.TestCase):
    def setUp(self):
        self.rows = make_rows()

    def test_flow_curve_panels_and_points(self):
        fig, data = F.figure_flow_curve(self.rows)
        self.assertEqual(list(data), list(ALPHAS))
        self.assertEqual(len(fig.axes), 3)
        for ax, a in zip(fig.axes, ALPHAS):
            self.assertEqual((ax.get_xscale(), ax.get_yscale()), ("log", "log"))
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            self.assertEqual(labels, [f"φ = {p:g}" for p in PHIS])
            for phi in PHIS:
                eta = [eta_of(a, phi, t) for t in TAUS]
                gdot = [t / e for t, e in zip(TAUS, eta)]
                self.assertTrue(has_line(ax, gdot, eta), (a, phi))
                np.testing.assert_allclose(data[a][(phi,)]["yerr"],
                                           [abs(e) * 0.1 + 0.01 for e in eta])
        self.assertIn("spheres", fig.axes[0].get_title())
        close(fig)

    def test_flow_curve_overlay_spheres(self):
        fig, data = F.figure_flow_curve(self.rows, errorbar="none", overlay_spheres=True)
        self.assertEqual(list(data), [1.5, 2.0])
        self.assertEqual(len(fig.axes), 2)
        dashed = [l for l in fig.axes[0].get_lines() if l.get_linestyle() == "--"]
        self.assertEqual(len(dashed), len(PHIS))
        self.assertIn(("spheres", 0.4), data[1.5])
        self.assertFalse(any(l.get_linestyle() == "--" for l in fig.axes[1].get_lines()))
        close(fig)

    def test_normal_stress_with_insets(self):
        for which in ("N1", "N2"):
            fig, data = F.figure_normal_stress(self.rows, which)
            for ax, a in zip(fig.axes, ALPHAS):
                self.assertEqual(ax.get_xscale(), "log")
                self.assertIn(which[1], ax.get_ylabel())
                insets = ax.child_axes
                self.assertEqual(len(insets), 1)
                self.assertIn(r"/\tau", insets[0].get_ylabel())
                for phi in PHIS:
                    rows = sorted((r for r in self.rows if T.alpha(r) == a
                                   and float(r["particles.phi"]) == phi),
                                  key=lambda r: float(r["control.value"]))
                    y = [float(r[f"{which}_eta_mean"]) for r in rows]
                    inset_y = [float(r[f"{which}_tau_mean"]) for r in rows]
                    self.assertTrue(has_line(ax, TAUS, y), (which, a, phi))
                    self.assertTrue(has_line(insets[0], TAUS, inset_y), (which, a, phi))
            close(fig)
        fig, _ = F.figure_normal_stress(self.rows, "N2", inset_loc="none")
        self.assertEqual(fig.axes[0].child_axes, [])
        close(fig)

    def test_normal_stress_against_alpha(self):
        fig, data = F.figure_normal_stress_alpha(self.rows, phi=0.5)
        self.assertEqual(data["taus"], [0.2, 100.0])  # default: smallest and largest stress
        for tau in (0.2, 100.0):
            np.testing.assert_array_equal(data[tau]["alpha"], ALPHAS)
            n1 = [-0.01 * a + 0.001 * tau for a in ALPHAS]
            n2 = [-0.2 - 0.1 * 0.5 / a for a in ALPHAS]
            np.testing.assert_allclose(data[tau]["N1"], n1)
            np.testing.assert_allclose(data[tau]["N2"], n2)
            self.assertTrue(has_line(fig.axes[0], ALPHAS, n1))
            self.assertTrue(has_line(fig.axes[1], ALPHAS, n2))
        close(fig)
        fig, data = F.figure_normal_stress_alpha(self.rows, phi=0.45, taus=[10.0])
        self.assertEqual(data["taus"], [10.0])
        close(fig)
        with self.assertRaises(ValueError):
            F.figure_normal_stress_alpha(self.rows, phi=0.3)
        with self.assertRaises(ValueError):
            F.figure_normal_stress_alpha(self.rows, phi=0.5, taus=[3.0])

    def test_mu_J_fits_recover_both_branches(self):
        fig, data = F.figure_mu_J(self.rows)
        for ax, a in zip(fig.axes, ALPHAS):
            entry = data[a]
            self.assertEqual((entry["low_max"], entry["high_min"]), (0.2, 100.0))
            self.assertAlmostEqual(entry["low"].mu_c, MU0[a][0], places=10)
            self.assertAlmostEqual(entry["low"].c, MU0[a][1], places=8)
            self.assertAlmostEqual(entry["high"].mu_c, MU1[a][0], places=10)
            self.assertAlmostEqual(entry["high"].c, MU1[a][1], places=8)
            text = " ".join(t.get_text() for t in ax.texts)
            self.assertIn(f"{MU1[a][0]:.3g}", text)
            self.assertEqual(ax.get_xscale(), "log")
            fit_lines = [l for l in ax.get_lines() if l.get_linestyle() in ("--", "-.")]
            self.assertEqual(len(fit_lines), 2)
        close(fig)
        # A branch with the intermediate stresses is a different (flat) line: mu = 0.3.
        rows = [r for r in self.rows if float(r["control.value"]) in (1.0, 10.0)]
        fig, data = F.figure_mu_J(rows, low_max=1.0, high_min=10.0)
        self.assertAlmostEqual(data[1.5]["low"].mu_c, 0.3, places=10)
        self.assertAlmostEqual(data[1.5]["low"].c, 0.0, places=8)
        close(fig)

    def test_mu_J_too_few_points(self):
        rows = [r for r in self.rows if float(r["particles.phi"]) != 0.4]
        fig, data = F.figure_mu_J(rows)
        self.assertIsNone(data[2.0]["low"])
        self.assertIn("fewer than 3", fig.axes[0].texts[0].get_text())
        close(fig)

    def test_jamming_fits_recover_phi_J(self):
        fig, data = F.figure_jamming(self.rows)
        for a in ALPHAS:
            ex = data["extrema"][(a, 0.5)]
            np.testing.assert_array_equal(ex["phi"], PHIS)
            np.testing.assert_array_equal(ex["tau_min"], [0.2] * 3)
            np.testing.assert_array_equal(ex["tau_max"], [100.0] * 3)
            fits = data["fits"][(a, 0.5)]
            self.assertAlmostEqual(fits["min"].phi_J, PHI_J0[a], places=10)
            self.assertAlmostEqual(fits["max"].phi_J, PHI_J1[a], places=10)
            self.assertAlmostEqual(fits["min"].prefactor, A0, places=8)
            self.assertAlmostEqual(fits["max"].prefactor, A1, places=8)
        left, right = fig.axes[0], fig.axes[1]
        self.assertEqual(left.get_yscale(), "log")
        self.assertEqual((right.get_xscale(), right.get_yscale()), ("log", "log"))
        top, bottom = right.child_axes
        self.assertTrue(has_line(top, ALPHAS, [PHI_J0[a] for a in ALPHAS]))
        self.assertTrue(has_line(top, ALPHAS, [PHI_J1[a] for a in ALPHAS]))
        self.assertTrue(has_line(bottom, ALPHAS, [PHI_J0[a] - PHI_J1[a] for a in ALPHAS]))
        # right panel: eta_max of alpha = 2 against phi_J^1 - phi
        self.assertTrue(has_line(right, [PHI_J1[2.0] - p for p in PHIS],
                                 [A1 * (PHI_J1[2.0] - p) ** -2 for p in PHIS]))
        table = F.jamming_table(data)
        self.assertEqual(len(table), 3)
        self.assertAlmostEqual(table[2]["phi_J1"], PHI_J1[2.0], places=10)
        close(fig)

    def test_jamming_branches_by_stress(self):
        # A denser fraction run at the lowest stress only (as the CPU's paper-size sweeps are):
        # counted as its own eta_max it would bend the frictional fit; with high_min it is left
        # out of that branch and kept in the frictionless one, and both fits stay exact.
        dense = make_rows(phis=(0.53,), taus=(TAUS[0],))
        rows = self.rows + dense
        fig, mixed = F.figure_jamming(rows)
        self.assertGreater(abs(mixed["fits"][(2.0, 0.5)]["max"].phi_J - PHI_J1[2.0]), 1e-3)
        close(fig)
        fig, data = F.figure_jamming(rows, low_max=TAUS[0], high_min=TAUS[-1])
        for a in ALPHAS:
            ex = data["extrema"][(a, 0.5)]
            np.testing.assert_array_equal(ex["phi"], PHIS + (0.53,))
            self.assertTrue(np.isnan(ex["eta_max"][-1]) and np.isnan(ex["tau_max"][-1]))
            self.assertEqual(ex["tau_min"][-1], TAUS[0])
            fits = data["fits"][(a, 0.5)]
            self.assertAlmostEqual(fits["min"].phi_J, PHI_J0[a], places=10)
            self.assertAlmostEqual(fits["max"].phi_J, PHI_J1[a], places=10)
        close(fig)
        # A branch bound that selects fewer than three fractions: no fit, and the note says so.
        fig, data = F.figure_jamming(self.rows + dense, high_min=1000.0)
        self.assertIsNone(data["fits"][(1.5, 0.5)]["max"])
        self.assertIn("0 volume fractions", " ".join(data["fits"][(1.5, 0.5)]["notes"]))
        close(fig)

    def test_jamming_needs_three_phis(self):
        rows = [r for r in self.rows if float(r["particles.phi"]) != 0.4]
        fig, data = F.figure_jamming(rows)
        self.assertIsNone(data["fits"][(1.5, 0.5)]["min"])
        self.assertIn("at least 3", data["fits"][(1.5, 0.5)]["notes"][0])
        close(fig)

    def test_order_excludes_spheres(self):
        fig, data = F.figure_order(self.rows)
        self.assertEqual(list(data), [1.5, 2.0])
        for ax, a in zip(fig.axes, (1.5, 2.0)):
            for phi in PHIS:
                y = [0.1 * a * phi + 0.01 * math.log10(t) for t in TAUS]
                self.assertTrue(has_line(ax, TAUS, y))
        close(fig)
        with self.assertRaises(ValueError):
            F.figure_order([r for r in self.rows if T.alpha(r) == 1.0])

    def test_mu_stress(self):
        fig, data = F.figure_mu_stress(self.rows)
        np.testing.assert_allclose(data[2.0][(0.45,)]["y"], [mu_of(2.0, 0.45, t) for t in TAUS])
        close(fig)

    def test_director_masks_theta_near_vorticity(self):
        fig, data = F.figure_director(self.rows, phi=0.5)
        self.assertEqual(list(data), [1.5, 2.0])
        d15 = data[1.5][(0.5,)]
        # alpha = 1.5, tau = 0.2: varphi = 0.05 <= 0.1, so theta is not reported there
        self.assertTrue(np.isnan(d15["theta"][0]))
        np.testing.assert_allclose(d15["theta"][1:],
                                   [0.2 + 0.1 * math.log10(t) + 0.05 for t in TAUS[1:]])
        np.testing.assert_allclose(d15["varphi"], [0.05, 1.25, 1.25, 1.25])
        self.assertTrue(has_line(fig.axes[0], TAUS[1:], d15["theta"][1:]))
        self.assertTrue(has_line(fig.axes[0], TAUS, d15["varphi"]))
        self.assertTrue(has_line(fig.axes[1], TAUS, data[2.0][(0.5,)]["theta"]))
        close(fig)

    def test_director_axial_mean_option(self):
        fig, data = F.figure_director(self.rows, phi=0.5, theta="axial")
        d15 = data[1.5][(0.5,)]
        self.assertTrue(np.isnan(d15["theta"][0]))  # varphi <= 0.1 there, as for the plain mean
        np.testing.assert_allclose(d15["theta"][1:],
                                   [-0.3 + 0.1 * math.log10(t) + 0.05 for t in TAUS[1:]])
        self.assertTrue(has_line(fig.axes[0], TAUS[1:], d15["theta"][1:]))
        close(fig)
        fig, data = F.figure_angles_phi(self.rows, theta="axial")
        np.testing.assert_allclose(data["theta"][2.0][1], [-0.3 + 0.2 + p / 10 for p in PHIS])
        close(fig)
        with self.assertRaises(ValueError):
            F.figure_director(self.rows, phi=0.5, theta="circular")

    def test_angles_against_phi(self):
        fig, data = F.figure_angles_phi(self.rows)
        self.assertEqual((data["tau_low"], data["tau_high"]), (0.2, 100.0))
        phi, y, _ = data["varphi"][1.5]
        np.testing.assert_allclose(phi, PHIS)
        np.testing.assert_allclose(y, [0.05] * 3)
        phi, y, _ = data["theta"][2.0]
        np.testing.assert_allclose(y, [0.2 + 0.2 + p / 10 for p in PHIS])
        self.assertTrue(has_line(fig.axes[1], PHIS, y))
        self.assertNotIn(1.0, data["theta"])
        close(fig)


class TestRunFigures(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.root = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def dimer_run(self, name, n=160, **kwargs):
        """A dimer run: records every 0.05 strain (0.05 .. 8); the transient (strain < 5)
        histograms are all in the first bin, the steady ones follow a known shape."""
        strain = 0.05 * np.arange(1, n + 1)
        hist = np.zeros((n, 40))
        hist[strain < 5.0, 0] = 7
        shape = np.arange(40, dtype=float)  # counts k in bin k
        hist[strain >= 5.0] = shape
        lam = np.where(strain < 5, 0.1, 0.3)
        theta = np.where(np.arange(n) % 4 == 0, np.nan, 0.6)
        dimers = {"lambda1": lam, "theta": theta, "phi": np.full(n, 1.2),
                  "cos_beta_histogram": hist}
        dimers.update(kwargs.pop("dimers", {}))
        write_run(self.root / name, n_records=n, dimers=dimers, **kwargs)
        return self.root / name

    def test_cos_beta_density(self):
        run = load_run(self.dimer_run("a", aspect_ratio=1.5, value=0.2))
        centres, density, n = F.cos_beta_distribution(run, transient=5.0)
        steady = int(np.sum(0.05 * np.arange(1, 161) >= 5.0))
        self.assertEqual(n, steady * np.arange(40).sum())
        np.testing.assert_allclose(centres, -1 + 0.025 + 0.05 * np.arange(40))
        np.testing.assert_allclose(density, np.arange(40) / (np.arange(40).sum() * 0.05))
        self.assertAlmostEqual(float(np.sum(density) * 0.05), 1.0, places=12)
        # with the transient kept, the first bin gets the 7 counts of each early record
        _, with_transient, _ = F.cos_beta_distribution(run, transient=0.0)
        self.assertGreater(with_transient[0], 0.0)

    def test_cos_beta_figure_panels(self):
        runs = [load_run(self.dimer_run(f"r{i}", aspect_ratio=a, value=v))
                for i, (a, v) in enumerate([(1.5, 0.2), (1.5, 10.0), (2.0, 0.2)])]
        fig, data = F.figure_cos_beta(runs, transient=5.0)
        self.assertEqual(sorted(data), [1.5, 2.0])
        self.assertEqual(sorted(data[1.5]), [r"$\tau/\sigma_r$ = 0.2", r"$\tau/\sigma_r$ = 10"])
        self.assertEqual(len([l for l in fig.axes[0].get_lines() if l.get_linestyle() == "-"]),
                         2)
        close(fig)
        sphere = self.root / "sphere"
        write_run(sphere, n_records=20)
        with self.assertRaises(ValueError):
            F.figure_cos_beta([load_run(sphere)])

    def test_switch_stages_from_scene(self):
        n = 80  # strain 0.05 .. 4.0, stage 1 from strain 2.05 on
        stage = (0.05 * np.arange(1, n + 1) > 2.0 + 1e-9).astype(float)
        run = load_run(self.dimer_run("s", n=n, stages=[(0.2, 2.0), (100.0, 4.0)],
                                      dimers={"stage": stage}))
        self.assertEqual(F.stage_intervals(run), [(0.0, 2.0, 0.2), (2.0, 4.0, 100.0)])
        fig, data = F.figure_switch(run)
        for ax in fig.axes:
            vlines = [l for l in ax.get_lines() if l.get_linestyle() == "--"]
            self.assertEqual(len(vlines), 1)
            np.testing.assert_allclose(vlines[0].get_xdata(), [2.0, 2.0])
        labels = [t.get_text() for t in fig.axes[0].texts]
        self.assertEqual(labels, [r"$\tau/\sigma_r$ = 0.2", r"$\tau/\sigma_r$ = 100"])
        np.testing.assert_allclose(data["lambda1"], np.where(data["strain"] < 5, 0.1, 0.3))
        self.assertEqual(fig.axes[0].get_yscale(), "log")
        close(fig)

    def test_switch_stages_from_series(self):
        n = 80
        stage = (np.arange(n) >= 41).astype(float)  # record 41 has strain 2.10
        run = load_run(self.dimer_run("t", n=n, dimers={"stage": stage}))
        intervals = F.stage_intervals(run)
        self.assertEqual(len(intervals), 2)
        self.assertAlmostEqual(intervals[1][0], 2.10, places=12)
        self.assertAlmostEqual(intervals[1][1], 4.0, places=12)

    def test_summarize_dimer_columns_and_sweep_directory(self):
        sweep = self.root / "sweep"
        d0 = self.dimer_run("sweep/000_a", aspect_ratio=2.0, value=1.0)
        write_run(sweep / "001_b", n_records=160, phi=0.45)  # a sphere run
        points = [{"index": 0, "directory": "000_a", "values": {}},
                  {"index": 1, "directory": "001_b", "values": {}},
                  {"index": 2, "directory": "002_c", "values": {}}]  # not started yet
        (sweep / "sweep.json").write_text(json.dumps({"name": "s", "points": points}))
        out = self.root / "s.csv"
        stderr = io.StringIO()
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            code = main(["summarize", str(sweep), "--csv", str(out)])
        self.assertEqual(code, 0, stderr.getvalue())
        self.assertIn("1 sweep point(s) without trajectory.h5", stderr.getvalue())
        with open(out, newline="") as stream:
            reader = csv.DictReader(stream)
            rows = list(reader)
            self.assertEqual(reader.fieldnames, summary_columns())
        self.assertEqual([Path(r["run"]).name for r in rows], ["000_a", "001_b"])
        dimer, sphere = rows
        self.assertEqual((dimer["particles.shape"], float(dimer["alpha"])), ("dimer", 2.0))
        self.assertEqual((sphere["particles.shape"], float(sphere["alpha"])), ("sphere", 1.0))
        # steady state (strain >= 5): lambda1 = 0.3 exactly, theta = 0.6 where finite
        self.assertAlmostEqual(float(dimer["lambda1_mean"]), 0.3, places=12)
        self.assertAlmostEqual(float(dimer["lambda1_std"]), 0.0, places=12)
        self.assertAlmostEqual(float(dimer["theta_mean"]), 0.6, places=12)
        self.assertAlmostEqual(float(dimer["theta_axial_mean"]), 0.6, places=12)  # far from 0, pi
        self.assertAlmostEqual(float(dimer["varphi_mean"]), 1.2, places=12)
        self.assertTrue(math.isnan(float(sphere["lambda1_mean"])))
        self.assertEqual(Path(d0).name, "000_a")


class TestThetaNearTheFlowAxis(unittest.TestCase):
    """A director tilted by +-0.1 rad about the flow axis: the [0, pi] values alternate between
    0.1 and pi - 0.1, their plain mean is near pi/2, their axial mean near 0."""

    def test_summary_columns(self):
        with tempfile.TemporaryDirectory() as tmp:
            n = 160  # records at strain 0.05 .. 8; steady from strain 5 (records 99 .. 159)
            theta = np.where(np.arange(n) % 2 == 0, 0.1, np.pi - 0.1)
            write_run(Path(tmp) / "d", n_records=n, aspect_ratio=1.5,
                      dimers={"lambda1": np.full(n, 0.2), "theta": theta, "phi": np.full(n, 1.2)})
            run = load_run(Path(tmp) / "d")
            row = summarize_run(run, transient=5.0)
        index = np.flatnonzero(steady_mask(run.observables["strain"], 5.0))
        even, odd = int(np.sum(index % 2 == 0)), int(np.sum(index % 2 == 1))
        self.assertGreater(min(even, odd), 20)
        total = even + odd
        self.assertAlmostEqual(row["theta_mean"], (even * 0.1 + odd * (np.pi - 0.1)) / total,
                               places=12)
        self.assertAlmostEqual(row["theta_axial_mean"], (even * 0.1 - odd * 0.1) / total, places=12)
        self.assertAlmostEqual(row["theta_axial_std"], float(np.std([0.1] * even + [-0.1] * odd,
                                                                    ddof=1)), places=12)


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exit_:  # --help
            code = exit_.code
    return code, out.getvalue(), err.getvalue()


class TestFigureCommands(unittest.TestCase):
    TABLE_COMMANDS = (
        ("plot-flow-curve",), ("plot-normal-stress", "--which", "N1"),
        ("plot-normal-stress", "--which", "N2"), ("plot-normal-stress-alpha",),
        ("plot-mu-stress",), ("plot-mu-J",), ("plot-jamming",), ("plot-order",),
        ("plot-director",), ("plot-angles-phi",),
    )

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.root = Path(self.tmp.name)
        self.csv = self.root / "rows.csv"
        rows = make_rows()
        with open(self.csv, "w", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    def tearDown(self):
        self.tmp.cleanup()

    def test_every_table_command_writes_a_png(self):
        for command in self.TABLE_COMMANDS:
            out = self.root / f"{'_'.join(command)}.png"
            code, _, err = run_cli(*command, self.csv, "--out", out)
            self.assertEqual(code, 0, f"{command}: {err}")
            self.assertEqual(out.read_bytes()[:8], PNG_SIGNATURE, command)

    def test_help_names_the_figure(self):
        figures = {"plot-flow-curve": "Fig. 1", "plot-jamming": "Fig. 2",
                   "plot-normal-stress": "Fig. 3", "plot-normal-stress-alpha": "Fig. 4",
                   "plot-mu-stress": "Fig. 6", "plot-mu-J": "Fig. 7", "plot-order": "Fig. 8",
                   "plot-director": "Fig. 9", "plot-angles-phi": "Fig. 10",
                   "plot-cos-beta": "Fig. 11", "plot-switch": "Fig. 12"}
        for command, figure in figures.items():
            code, out, _ = run_cli(command, "--help")
            self.assertEqual(code, 0)
            self.assertIn(figure, " ".join(out.split()), command)

    def test_jamming_command_prints_the_fits(self):
        fits = self.root / "fits.csv"
        code, out, err = run_cli("plot-jamming", self.csv, "--out", self.root / "j.png",
                                 "--fits-csv", fits)
        self.assertEqual(code, 0, err)
        rows = list(csv.DictReader(io.StringIO(out)))
        self.assertEqual([float(r["alpha"]) for r in rows], list(ALPHAS))
        for r in rows:
            self.assertAlmostEqual(float(r["phi_J0"]), PHI_J0[float(r["alpha"])], places=8)
        self.assertEqual(fits.read_text(), out)

    def test_where_filters_and_errors(self):
        out = self.root / "f.png"
        code, _, err = run_cli("plot-flow-curve", self.csv, "--out", out, "--where", "alpha=7")
        self.assertEqual(code, 2)
        n = len(make_rows())
        self.assertEqual(err, f"densus_analysis: error: --where alpha=7: no row of the {n} matches\n")
        code, _, err = run_cli("plot-director", self.csv, "--out", out, "--phi", "0.3")
        self.assertEqual(code, 2)
        self.assertIn("particles.phi = 0.3", err)
        code, _, err = run_cli("plot-mu-J", self.root / "missing.csv", "--out", out)
        self.assertEqual(code, 2)
        self.assertIn("no such file", err)


class TestReadableLogAxes(unittest.TestCase):
    """A panel of one point on log axes: widened to 1.5 decades about the point, no minor labels;
    an axis that already spans more is left alone."""

    def test_narrow_log_axes_are_widened(self):
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter

        from densus_analysis.plotting import readable_log_axes

        fig, (one, wide) = plt.subplots(1, 2)
        one.set_xscale("log")
        one.set_yscale("log")
        one.errorbar([0.0137], [14.2], yerr=[0.9], marker="o")
        wide.set_xscale("log")
        wide.plot([1e-3, 1.0], [1.0, 2.0])
        wide_limits = wide.get_xlim()
        readable_log_axes(fig)
        for lo, hi in (one.get_xlim(), one.get_ylim()):
            self.assertAlmostEqual(math.log10(hi / lo), 1.5, places=9)
        self.assertTrue(one.get_xlim()[0] < 0.0137 < one.get_xlim()[1])
        self.assertIsInstance(one.xaxis.get_minor_formatter(), NullFormatter)
        self.assertEqual(wide.get_xlim(), wide_limits)
        self.assertNotIsInstance(wide.xaxis.get_minor_formatter(), NullFormatter)
        plt.close(fig)


if __name__ == "__main__":
    unittest.main()
