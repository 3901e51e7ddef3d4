"""Fits recover known parameters, and their error bars have the right coverage."""

import unittest

import numpy as np

from densus_analysis.fits import fit_jamming, fit_line, fit_mu_J

PHI = np.linspace(0.50, 0.58, 6)
PHI_J, PREFACTOR = 0.64, 2.0
J = np.logspace(-3, -1, 8)
MU_C, C = 0.32, 1.1


def jamming_eta(phi):
    return PREFACTOR * (PHI_J - phi) ** -2


class TestLine(unittest.TestCase):
    def test_exact_line(self):
        x = np.array([0.0, 1.0, 2.0, 3.0])
        fit = fit_line(x, 2.0 - 0.5 * x, y_err=0.1)
        self.assertAlmostEqual(fit.intercept, 2.0, places=12)
        self.assertAlmostEqual(fit.slope, -0.5, places=12)
        self.assertAlmostEqual(fit.chi2, 0.0, places=12)
        self.assertEqual(fit.dof, 2)

    def test_unweighted_covariance_is_textbook(self):
        rng = np.random.default_rng(1)
        x = np.linspace(0, 1, 10)
        y = 1.0 + 3.0 * x + 0.1 * rng.standard_normal(10)
        fit = fit_line(x, y)
        slope, intercept = np.polyfit(x, y, 1)
        self.assertAlmostEqual(fit.slope, slope, places=10)
        self.assertAlmostEqual(fit.intercept, intercept, places=10)
        s2 = np.sum((y - intercept - slope * x) ** 2) / (x.size - 2)
        sxx = np.sum((x - x.mean()) ** 2)
        self.assertAlmostEqual(fit.covariance[1, 1], s2 / sxx, places=12)
        self.assertAlmostEqual(fit.covariance[0, 0], s2 * (1 / x.size + x.mean() ** 2 / sxx),
                               places=12)

    def test_invalid_input(self):
        with self.assertRaises(ValueError):
            fit_line([1.0, 2.0], [1.0, 2.0])  # no spare point for the scatter
        with self.assertRaises(ValueError):
            fit_line([1.0, 1.0, 1.0], [1.0, 2.0, 3.0])
        with self.assertRaises(ValueError):
            fit_line([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], y_err=[0.1, 0.0, 0.1])
        with self.assertRaises(ValueError):
            fit_line([1.0, 2.0, 3.0], [1.0, np.nan, 3.0])


class TestJamming(unittest.TestCase):
    def test_noise_free(self):
        fit = fit_jamming(PHI, jamming_eta(PHI))
        self.assertAlmostEqual(fit.phi_J, PHI_J, places=10)
        self.assertAlmostEqual(fit.prefactor, PREFACTOR, places=8)
        self.assertLess(fit.phi_J_err, 1e-8)

    def test_noisy_with_errors_single_seed(self):
        rng = np.random.default_rng(2)
        eta = jamming_eta(PHI)
        eta_err = 0.02 * eta
        fit = fit_jamming(PHI, eta + eta_err * rng.standard_normal(PHI.size), eta_err)
        self.assertGreater(fit.phi_J_err, 1e-4)
        self.assertLess(abs(fit.phi_J - PHI_J), 3 * fit.phi_J_err)

    def test_coverage(self):
        """phi_J_err is a standard deviation: about 68 % of fits land within 1 sigma."""
        rng = np.random.default_rng(3)
        eta = jamming_eta(PHI)
        eta_err = 0.02 * eta
        for weighted in (True, False):
            pulls = []
            for _ in range(400):
                noisy = eta + eta_err * rng.standard_normal(PHI.size)
                fit = fit_jamming(PHI, noisy, eta_err if weighted else None)
                pulls.append((fit.phi_J - PHI_J) / fit.phi_J_err)
            pulls = np.abs(pulls)
            with self.subTest(weighted=weighted):
                self.assertAlmostEqual(np.mean(pulls < 1), 0.68, delta=0.08)
                # unweighted: errors from 4 dof of scatter, Student-t tails
                self.assertGreater(np.mean(pulls < 2), 0.87 if not weighted else 0.91)

    def test_invalid(self):
        with self.assertRaises(ValueError):
            fit_jamming([0.5, 0.55, 0.6], [10.0, -1.0, 30.0])
        with self.assertRaises(ValueError):
            fit_jamming([0.5, 0.55, 0.6], [10.0, 10.0, 10.0])  # flat: no jamming
        with self.assertRaises(ValueError):
            fit_jamming([0.5, 0.55, 0.6], [30.0, 20.0, 10.0])  # thinning with phi


class TestMuJ(unittest.TestCase):
    def test_noise_free(self):
        fit = fit_mu_J(J, MU_C + C * np.sqrt(J))
        self.assertAlmostEqual(fit.mu_c, MU_C, places=12)
        self.assertAlmostEqual(fit.c, C, places=12)

    def test_noisy_recovers_within_errors(self):
        rng = np.random.default_rng(4)
        sigma = 0.005
        for weighted in (True, False):
            pulls_mu, pulls_c = [], []
            for _ in range(400):
                mu = MU_C + C * np.sqrt(J) + sigma * rng.standard_normal(J.size)
                fit = fit_mu_J(J, mu, sigma if weighted else None)
                pulls_mu.append((fit.mu_c - MU_C) / fit.mu_c_err)
                pulls_c.append((fit.c - C) / fit.c_err)
            for name, pulls in (("mu_c", pulls_mu), ("c", pulls_c)):
                with self.subTest(weighted=weighted, parameter=name):
                    pulls = np.array(pulls)
                    self.assertAlmostEqual(np.mean(pulls), 0.0, delta=0.15)
                    self.assertAlmostEqual(np.mean(np.abs(pulls) < 1), 0.68, delta=0.07)
            if weighted:
                self.assertAlmostEqual(fit.mu_c_err, np.sqrt(fit.line.covariance[0, 0]))

    def test_invalid(self):
        with self.assertRaises(ValueError):
            fit_mu_J([-0.01, 0.01, 0.02], [0.3, 0.4, 0.5])


if __name__ == "__main__":
    unittest.main()
