"""The command line on synthetic runs: the summary CSV and the two plots."""

import contextlib
import csv
import io
import tempfile
import unittest
from pathlib import Path

import numpy as np

from densus_analysis.cli import STATE_COLUMNS, SUMMARY_OBSERVABLES, main, summary_columns
from densus_analysis.statistics import describe
from synthetic import write_run

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


class TestCli(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.root = Path(self.tmp.name)
        self.runs = []
        rng = np.random.default_rng(5)
        for i, (phi, value) in enumerate([(0.50, 1.0), (0.50, 10.0), (0.55, 1.0), (0.55, 10.0)]):
            d = self.root / f"run{i}"
            write_run(d, rng=rng, n_records=160, phi=phi, value=value, seed=i)
            self.runs.append(d)

    def tearDown(self):
        self.tmp.cleanup()

    def test_summarize_csv(self):
        out = self.root / "summary.csv"
        code, _, err = run_cli("summarize", *self.runs, "--csv", out)
        self.assertEqual(code, 0, err)
        with open(out, newline="") as stream:
            reader = csv.DictReader(stream)
            rows = list(reader)
            self.assertEqual(reader.fieldnames, summary_columns())
        self.assertEqual(len(rows), 4)
        for column in STATE_COLUMNS:
            self.assertIn(column, rows[0])
        for name in SUMMARY_OBSERVABLES:
            for field in ("mean", "std", "err", "n_eff"):
                self.assertIn(f"{name}_{field}", rows[0])
        row = rows[2]
        self.assertEqual(float(row["particles.phi"]), 0.55)
        self.assertEqual(row["control.mode"], "stress")
        self.assertEqual(float(row["control.value"]), 1.0)
        self.assertEqual(int(row["particles.seed"]), 2)
        self.assertEqual(int(row["n_steady"]), 61)  # strain 5.00 .. 8.00 in steps of 0.05

        # the numbers are those of describe() on the steady part
        from densus_analysis.reader import load_run

        run = load_run(self.runs[2])
        expected = describe(run.observables["eta_r"][run.strain >= 5.0])
        self.assertAlmostEqual(float(row["eta_r_mean"]), expected.mean, places=8)
        self.assertAlmostEqual(float(row["eta_r_err"]) / expected.err, 1.0, places=8)
        self.assertGreater(float(row["eta_r_err"]), 0.0)

    def test_summarize_stdout_and_transient(self):
        code, out, _ = run_cli("summarize", self.runs[0], "--transient", "2")
        self.assertEqual(code, 0)
        rows = list(csv.DictReader(io.StringIO(out)))
        self.assertEqual(len(rows), 1)
        self.assertEqual(int(rows[0]["n_steady"]), 121)

    def test_summarize_errors(self):
        code, _, err = run_cli("summarize", self.root / "missing")
        self.assertEqual(code, 2)
        self.assertIn("no such file", err)
        self.assertEqual(err.count("\n"), 1)
        code, _, err = run_cli("summarize", self.runs[0], "--transient", "-1")
        self.assertEqual(code, 2)

    def test_plot_series(self):
        png = self.root / "series.png"
        code, _, err = run_cli("plot-series", self.runs[0], "--out", png)
        self.assertEqual(code, 0, err)
        self.assertEqual(png.read_bytes()[:8], PNG_SIGNATURE)
        pdf = self.root / "series.pdf"
        code, _, err = run_cli("plot-series", self.runs[0], "--out", pdf)
        self.assertEqual(code, 0, err)
        self.assertEqual(pdf.read_bytes()[:5], b"%PDF-")
        self.assertEqual(pdf.with_suffix(".png").read_bytes()[:8], PNG_SIGNATURE)
        code, _, err = run_cli("plot-series", self.runs[0], "--out", self.root / "x.jpg")
        self.assertEqual(code, 2)
        self.assertIn(".png or .pdf", err)

    def test_plot_flow_curve(self):
        table = self.root / "runs.csv"
        self.assertEqual(run_cli("summarize", *self.runs, "--csv", table)[0], 0)
        out = self.root / "flow.pdf"
        code, _, err = run_cli("plot-flow-curve", table, "--out", out)
        self.assertEqual(code, 0, err)
        self.assertEqual(out.read_bytes()[:5], b"%PDF-")
        self.assertGreater(out.with_suffix(".png").stat().st_size, 1000)

    def test_flow_curve_groups_by_phi(self):
        from densus_analysis.plotting import plot_flow_curve, plt

        table = self.root / "runs.csv"
        run_cli("summarize", *self.runs, "--csv", table)
        with open(table, newline="") as stream:
            rows = list(csv.DictReader(stream))
        captured = {}
        original = plt.Figure.savefig

        def capture(fig, *args, **kwargs):
            ax = fig.axes[0]
            captured["labels"] = [t.get_text() for t in ax.get_legend().get_texts()]
            captured["scales"] = (ax.get_xscale(), ax.get_yscale())
            captured["xlabel"] = ax.get_xlabel()
            return original(fig, *args, **kwargs)

        plt.Figure.savefig = capture
        try:
            plot_flow_curve(rows, self.root / "flow.png")
        finally:
            plt.Figure.savefig = original
        self.assertEqual(captured["labels"], ["φ = 0.5", "φ = 0.55"])
        self.assertEqual(captured["scales"], ("log", "log"))
        self.assertIn(r"\dot\gamma", captured["xlabel"])

    def test_flow_curve_needs_summary_columns(self):
        bad = self.root / "bad.csv"
        bad.write_text("a,b\n1,2\n")
        code, _, err = run_cli("plot-flow-curve", bad, "--out", self.root / "f.png")
        self.assertEqual(code, 2)
        self.assertIn("eta_r_mean", err)


if __name__ == "__main__":
    unittest.main()
