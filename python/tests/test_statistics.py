"""Steady-state statistics on synthetic series with known answers.

tau_int convention (densus_analysis.statistics): tau_int = 1/2 + sum_{t>=1} rho(t), so white
noise has 1/2 and AR(1) with coefficient r has (1 + r) / (2 (1 - r)).
"""

import unittest

import numpy as np

from densus_analysis.statistics import (
    auto_error,
    autocorrelation,
    axial_unwrap,
    blocking_error,
    blocking_table,
    describe,
    integrated_autocorrelation_time,
    steady_mask,
    steady_state,
    tau_error,
)
from synthetic import ar1, ar1_sem, ar1_tau_int


class TestSyntheticReference(unittest.TestCase):
    """The AR(1) generator and the exact standard error the other tests compare with."""

    def test_spread_of_means_matches_exact_sem(self):
        rng = np.random.default_rng(11)
        n, rho = 2048, 0.9
        means = [ar1(rng, n, rho, mean=3.0).mean() for _ in range(300)]
        self.assertAlmostEqual(np.std(means) / ar1_sem(n, rho), 1.0, delta=0.12)
        self.assertAlmostEqual(np.mean(means), 3.0, delta=4 * ar1_sem(n, rho) / np.sqrt(300))

    def test_tau_int_formula(self):
        self.assertEqual(ar1_tau_int(0.0), 0.5)
        self.assertAlmostEqual(ar1_tau_int(0.9), 9.5)
        # the exact SEM tends to sqrt(2 tau_int / n) for n >> tau
        n = 100000
        self.assertAlmostEqual(ar1_sem(n, 0.9) / np.sqrt(2 * 9.5 / n), 1.0, delta=1e-3)


class TestAutocorrelationTime(unittest.TestCase):
    def test_white_noise_is_one_half(self):
        rng = np.random.default_rng(1)
        taus = []
        for _ in range(20):
            t = integrated_autocorrelation_time(rng.standard_normal(8192))
            self.assertTrue(t.converged)
            taus.append(t.tau)
        self.assertAlmostEqual(np.mean(taus), 0.5, delta=0.03)

    def test_ar1_recovers_tau(self):
        rng = np.random.default_rng(2)
        for rho in (0.5, 0.9):
            taus = [integrated_autocorrelation_time(ar1(rng, 16384, rho)).tau for _ in range(20)]
            self.assertAlmostEqual(np.mean(taus) / ar1_tau_int(rho), 1.0, delta=0.08, msg=rho)

    def test_window_is_self_consistent(self):
        rng = np.random.default_rng(3)
        t = integrated_autocorrelation_time(ar1(rng, 16384, 0.9), c=5.0)
        self.assertTrue(t.converged)
        self.assertGreaterEqual(t.window, 5.0 * t.tau)
        self.assertLess(t.window, 5.0 * t.tau + 5)  # the smallest such window
        self.assertGreater(t.tau_err, 0)
        self.assertLess(t.tau_err, 0.2 * t.tau)

    def test_too_short_series_is_flagged(self):
        rng = np.random.default_rng(4)
        t = integrated_autocorrelation_time(ar1(rng, 200, 0.995))
        self.assertFalse(t.converged)

    def test_autocorrelation(self):
        rng = np.random.default_rng(5)
        rho = autocorrelation(ar1(rng, 50000, 0.7))
        self.assertEqual(rho[0], 1.0)
        self.assertAlmostEqual(rho[1], 0.7, delta=0.02)
        self.assertAlmostEqual(rho[2], 0.49, delta=0.03)
        constant = autocorrelation(np.full(10, 2.5))
        np.testing.assert_array_equal(constant, np.eye(1, 10)[0])


class TestBlocking(unittest.TestCase):
    def test_table_by_hand(self):
        sizes, counts, sems, errs = blocking_table([1.0, 2.0, 3.0, 4.0, 5.0])
        np.testing.assert_array_equal(sizes, [1, 2])
        np.testing.assert_array_equal(counts, [5, 2])
        # level 0: variance 2 (over n), sem = sqrt(2 / 4); level 1: blocks 1.5, 3.5
        self.assertAlmostEqual(sems[0], np.sqrt(0.5))
        self.assertAlmostEqual(sems[1], np.sqrt(1.0 / 1.0))
        self.assertAlmostEqual(errs[0], np.sqrt(0.5) / np.sqrt(8.0))

    def test_level_zero_is_the_naive_error(self):
        x = np.random.default_rng(6).standard_normal(1000)
        _, _, sems, _ = blocking_table(x)
        self.assertAlmostEqual(sems[0], x.std(ddof=1) / np.sqrt(x.size), places=14)

    def test_white_noise(self):
        rng = np.random.default_rng(7)
        n = 4096
        ratios = []
        for _ in range(50):
            b = blocking_error(rng.standard_normal(n))
            self.assertTrue(b.plateau)
            ratios.append(b.sem * np.sqrt(n))
        self.assertAlmostEqual(np.mean(ratios), 1.0, delta=0.05)

    def test_constant_series(self):
        b = blocking_error(np.full(64, 7.0))
        self.assertEqual(b.sem, 0.0)
        self.assertTrue(b.plateau)

    def test_too_short_series_is_flagged(self):
        rng = np.random.default_rng(8)
        flagged = [not blocking_error(ar1(rng, 256, 0.99)).plateau for _ in range(20)]
        self.assertGreaterEqual(np.mean(flagged), 0.9)

    def test_chosen_level_has_enough_blocks(self):
        b = blocking_error(ar1(np.random.default_rng(9), 4096, 0.95), min_blocks=32)
        self.assertGreaterEqual(b.n_blocks[b.level], 32)
        self.assertEqual(b.block_size, 2**b.level)


class TestErrorBarsOnAR1(unittest.TestCase):
    """Both estimators against the exact standard error of the mean, over many seeds."""

    n = 8192
    seeds = 100

    def _ratios(self, rho):
        rng = np.random.default_rng(int(rho * 1000))
        exact = ar1_sem(self.n, rho)
        blocking, tau, naive, n_eff = [], [], [], []
        for _ in range(self.seeds):
            x = ar1(rng, self.n, rho, mean=-2.0, sigma=3.0)
            s = describe(x)
            blocking.append(s.err_blocking / (3.0 * exact))
            tau.append(s.err_tau / (3.0 * exact))
            naive.append(x.std(ddof=1) / np.sqrt(self.n) / (3.0 * exact))
            n_eff.append(s.n_eff)
        return np.array(blocking), np.array(tau), np.array(naive), np.array(n_eff)

    def _check(self, rho):
        blocking, tau, naive, n_eff = self._ratios(rho)
        for name, r in (("blocking", blocking), ("tau", tau)):
            with self.subTest(rho=rho, method=name):
                self.assertAlmostEqual(r.mean(), 1.0, delta=0.1)
                self.assertGreaterEqual(np.mean(np.abs(r - 1.0) <= 0.3), 0.9)
        expected_n_eff = self.n / (2 * ar1_tau_int(rho))
        self.assertAlmostEqual(np.median(n_eff) / expected_n_eff, 1.0, delta=0.2)
        return blocking, naive

    def test_moderate_correlation(self):
        self._check(0.5)

    def test_strong_correlation_is_far_from_naive(self):
        blocking, naive = self._check(0.9)
        # naive / exact = 1 / sqrt(2 tau_int) = 0.23
        self.assertLess(np.max(naive), 0.3)
        self.assertGreater(np.min(blocking / naive), 3.0)

    def test_tau_error_function(self):
        x = ar1(np.random.default_rng(10), self.n, 0.9)
        t = integrated_autocorrelation_time(x)
        self.assertAlmostEqual(tau_error(x), x.std(ddof=1) * np.sqrt(2 * t.tau / x.size))


class TestAutoOnShortSeries(unittest.TestCase):
    """451 records with tau_int = 10 records (a run of the accuracy map: 9 strain units every
    0.02, a slowly relaxing observable): blocking, at most 28 blocks of 16, finds no plateau and
    reads low against the exact AR(1) error of the mean; "auto" takes the larger of it and
    Sokal's estimate then, nearer the exact one."""

    def test_auto_is_near_the_exact_error_where_blocking_reads_low(self):
        n, tau = 451, 10.0
        rho = (2 * tau - 1) / (2 * tau + 1)
        exact = ar1_sem(n, rho)
        rng = np.random.default_rng(21)
        blocking, auto, plateaus = [], [], 0
        for _ in range(200):
            x = ar1(rng, n, rho)
            s = describe(x, method="auto")
            blocking.append(s.err_blocking / exact)
            auto.append(s.err / exact)
            plateaus += blocking_error(x).plateau
        # over 1000 series: blocking 0.69 of the exact error, auto 0.90 (Sokal's window is itself
        # about 10 % low at n = 45 tau_int, docs/analysis.md)
        self.assertLess(np.mean(blocking), 0.8)
        self.assertGreater(np.mean(auto), 0.82)
        self.assertGreater(np.mean(auto) - np.mean(blocking), 0.15)
        self.assertLess(plateaus, 10)

    def test_choice_between_the_estimators(self):
        self.assertEqual(auto_error(1.0, True, 2.0, True), (1.0, True))    # blocking's plateau first
        self.assertEqual(auto_error(1.0, False, 2.0, True), (2.0, True))   # then Sokal's, larger
        self.assertEqual(auto_error(1.0, False, 0.5, True), (1.0, True))   # blocking's a lower bound
        self.assertEqual(auto_error(1.0, False, 2.0, False), (2.0, False))  # no window: unconverged
        self.assertEqual(auto_error(3.0, False, 2.0, False), (3.0, False))

    def test_white_noise_gives_the_naive_error(self):
        x = np.random.default_rng(22).standard_normal(4096)
        s = describe(x, method="auto")
        self.assertAlmostEqual(s.err / (x.std(ddof=1) / np.sqrt(x.size)), 1.0, delta=0.25)


class TestDescribe(unittest.TestCase):
    def test_white_noise_n_eff_is_n(self):
        x = np.random.default_rng(12).standard_normal(2048)
        s = describe(x)
        self.assertEqual(s.n, 2048)
        self.assertAlmostEqual(s.mean, x.mean())
        self.assertAlmostEqual(s.std, x.std(ddof=1))
        if s.block_size == 1:
            self.assertAlmostEqual(s.n_eff, 2048.0)
        self.assertAlmostEqual(s.n_eff / 2048, 1.0, delta=0.25)

    def test_method_tau(self):
        x = ar1(np.random.default_rng(13), 4096, 0.8)
        s = describe(x, method="tau")
        self.assertEqual(s.err, s.err_tau)
        self.assertAlmostEqual(s.n_eff, x.size / (2 * s.tau_int))
        with self.assertRaises(ValueError):
            describe(x, method="bootstrap")

    def test_non_finite_values_are_dropped(self):
        x = np.array([1.0, np.nan, 3.0, np.inf, 5.0])
        s = describe(x)
        self.assertEqual(s.n, 3)
        self.assertEqual(s.mean, 3.0)

    def test_empty_and_single(self):
        self.assertTrue(np.isnan(describe([]).mean))
        self.assertEqual(describe([]).n, 0)
        one = describe([4.0])
        self.assertEqual((one.n, one.mean), (1, 4.0))
        self.assertTrue(np.isnan(one.err))


class TestTransient(unittest.TestCase):
    def setUp(self):
        self.strain = 0.05 * np.arange(1, 201)  # 0.05 .. 10, as output.interval = 0.05
        rng = np.random.default_rng(14)
        values = ar1(rng, self.strain.size, 0.5, mean=1.0, sigma=0.1)
        self.values = np.where(self.strain < 5.0, values + 100.0, values)  # a big transient

    def test_mask(self):
        mask = steady_mask(self.strain)
        self.assertEqual(mask.sum(), np.count_nonzero(self.strain >= 5.0))
        self.assertEqual(mask.sum(), 101)  # 5.00 .. 10.00
        self.assertFalse(mask[: np.argmax(self.strain >= 5.0)].any())
        self.assertEqual(steady_mask(self.strain, 2.0).sum(), 161)
        self.assertEqual(steady_mask(self.strain, 0.0).sum(), 200)
        with self.assertRaises(ValueError):
            steady_mask(self.strain, -1.0)

    def test_transient_is_discarded(self):
        s = steady_state(self.strain, {"eta_r": self.values})["eta_r"]
        self.assertEqual(s.n, 101)
        self.assertAlmostEqual(s.mean, 1.0, delta=max(4 * s.err, 0.02))
        self.assertLess(s.std, 0.2)
        kept = steady_state(self.strain, {"eta_r": self.values}, transient=0.0)["eta_r"]
        self.assertGreater(kept.mean, 40.0)
        self.assertEqual(kept.n, 200)

    def test_negative_strain(self):
        mask = steady_mask(-self.strain, 5.0)
        np.testing.assert_array_equal(mask, steady_mask(self.strain, 5.0))

    def test_transient_longer_than_run(self):
        s = steady_state(self.strain, {"x": self.values}, transient=20.0)["x"]
        self.assertEqual(s.n, 0)
        self.assertTrue(np.isnan(s.mean))

    def test_length_mismatch(self):
        with self.assertRaises(ValueError):
            steady_state(self.strain, {"x": self.values[:-1]})


class TestAxialUnwrap(unittest.TestCase):
    """A director angle theta in [0, pi] describes a line: theta and theta + pi are the same."""

    def test_director_near_the_flow_axis(self):
        # tilts of +-0.1 rad about the flow axis, written as 0.1 and pi - 0.1 in [0, pi]
        theta = np.array([0.1, np.pi - 0.1, 0.1, np.pi - 0.1, 0.2, np.pi - 0.2])
        self.assertAlmostEqual(float(theta.mean()), np.pi / 2, places=12)  # the plain mean
        np.testing.assert_allclose(axial_unwrap(theta), [0.1, -0.1, 0.1, -0.1, 0.2, -0.2],
                                   atol=1e-12)
        self.assertAlmostEqual(float(axial_unwrap(theta).mean()), 0.0, places=12)

    def test_values_away_from_the_ends_are_unchanged(self):
        for theta in (np.array([0.6, 0.8, 1.1, 0.7, 1.4]),      # towards extension
                      np.array([1.7, 2.0, 2.2, 1.9, 2.1])):      # past pi/2, towards compression
            np.testing.assert_allclose(axial_unwrap(theta), theta, rtol=0, atol=1e-12)

    def test_a_director_near_pi_over_two_and_nan(self):
        theta = np.array([np.pi / 2 - 0.3, np.nan, np.pi / 2 + 0.3])
        out = axial_unwrap(theta)
        self.assertTrue(np.isnan(out[1]))
        np.testing.assert_allclose(out[[0, 2]], theta[[0, 2]], atol=1e-12)
        self.assertTrue(np.all(np.isnan(axial_unwrap(np.array([np.nan, np.nan])))))
        self.assertEqual(axial_unwrap(np.zeros(0)).size, 0)

    def test_invariant_under_a_half_turn_of_any_value(self):
        rng = np.random.default_rng(5)
        theta = np.mod(0.3 + 0.2 * rng.standard_normal(50), np.pi)
        shifted = theta.copy()
        shifted[::3] = np.mod(shifted[::3] + np.pi, np.pi)  # same lines, some written differently
        shifted[1::3] += np.pi
        np.testing.assert_allclose(axial_unwrap(shifted), axial_unwrap(theta), atol=1e-12)


if __name__ == "__main__":
    unittest.main()
