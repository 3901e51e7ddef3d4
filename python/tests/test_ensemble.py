"""Averages over seeds: the mean of per-run means and the standard error of their spread."""

import contextlib
import csv
import io
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from densus_analysis.cli import main
from densus_analysis.ensemble import difference, ensemble_rows
from synthetic import write_run


def row(run, seed, bond, eta, err=0.1, value=1.0):
    return {"run": run, "particles.seed": seed, "dimer.bond": bond, "control.value": value,
            "particles.phi": 0.5, "eta_r_mean": eta, "eta_r_err": err}


class TestEnsembleRows(unittest.TestCase):
    def test_groups_by_state_point_not_seed(self):
        rows = [row("a", 1, "spring", 10.0), row("b", 2, "spring", 12.0), row("c", 3, "spring", 14.0),
                row("d", 1, "rigid", 11.0, err=0.3), row("e", 1, "rigid", 11.0, value=100.0)]
        groups = {(g["dimer.bond"], g["control.value"]): g for g in ensemble_rows(rows, ["eta_r"])}
        self.assertEqual(len(groups), 3)
        spring = groups[("spring", "1.0")]
        self.assertEqual(spring["n_runs"], 3)
        self.assertAlmostEqual(spring["eta_r_mean"], 12.0)
        # std of (10, 12, 14) with ddof = 1 is 2; over sqrt(3)
        self.assertAlmostEqual(spring["eta_r_seed_err"], 2.0 / math.sqrt(3.0))
        self.assertAlmostEqual(spring["eta_r_run_err_max"], 0.1)
        single = groups[("rigid", "1.0")]
        self.assertEqual(single["n_runs"], 1)
        self.assertTrue(math.isnan(single["eta_r_seed_err"]))

    def test_difference_in_error_bars(self):
        a = {"x_mean": 3.0, "x_seed_err": 0.3}
        b = {"x_mean": 1.0, "x_seed_err": 0.4}
        d, e, z = difference(a, b, "x")
        self.assertAlmostEqual(d, 2.0)
        self.assertAlmostEqual(e, 0.5)
        self.assertAlmostEqual(z, 4.0)


class TestEnsembleCli(unittest.TestCase):
    def test_seeds_of_one_point_become_one_row(self):
        with tempfile.TemporaryDirectory() as tmp:
            rng = np.random.default_rng(3)
            dirs = []
            for seed in (1, 2, 3):
                d = Path(tmp) / f"s{seed}"
                write_run(d, rng=rng, n_records=160, seed=seed)
                dirs.append(d)
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["ensemble", *map(str, dirs), "--transient", "2"])
            self.assertEqual(code, 0, err.getvalue())
            rows = list(csv.DictReader(io.StringIO(out.getvalue())))
            self.assertEqual(len(rows), 1)
            self.assertEqual(int(rows[0]["n_runs"]), 3)

            from densus_analysis.cli import summarize_run
            from densus_analysis.reader import load_run

            means = [summarize_run(load_run(d), 2.0)["eta_r_mean"] for d in dirs]
            self.assertAlmostEqual(float(rows[0]["eta_r_mean"]), float(np.mean(means)), places=8)
            self.assertAlmostEqual(float(rows[0]["eta_r_seed_err"]),
                                   float(np.std(means, ddof=1) / math.sqrt(3)), places=8)

            # --csv writes the same table to a file, and replaces it only with --force
            table = Path(tmp) / "ensemble.csv"
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                self.assertEqual(main(["ensemble", *map(str, dirs), "--transient", "2", "--csv", str(table)]), 0)
                self.assertEqual(main(["ensemble", *map(str, dirs), "--csv", str(table)]), 2)
            self.assertEqual(table.read_text(), out.getvalue())


if __name__ == "__main__":
    unittest.main()
