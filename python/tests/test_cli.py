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
        # the numerical settings each run was made with, from its resolved scene
        self.assertEqual(float(row["solver.tolerance"]), 0.001)  # synthetic.SCENE_TEMPLATE's
        self.assertEqual(float(row["integrator.epsilon"]), 0.001)
        self.assertEqual(int(row["n_steady"]), 61)  # strain 5.00 .. 8.00 in steps of 0.05

        # the numbers are those of describe() on the steady part
        from densus_analysis.reader import load_run

        run = load_run(self.runs[2])
        expected = describe(run.observables["eta_r"][run.strain >= 5.0])
        self.assertAlmostEqual(float(row["eta_r_mean"]), expected.mean, places=8)
        self.assertAlmostEqual(float(row["eta_r_err"]) / expected.err, 1.0, places=8)
        self.assertGreater(float(row["eta_r_err"]), 0.0)
        # no summary.json yet (a run in progress): no provenance
        self.assertEqual((row["backend"], row["source_revision"]), ("", ""))

    def test_summarize_names_the_backend_and_source_revision_of_each_run(self):
        import json

        info = {"backend": "cuda", "source_revision": "0123456789ab-dirty", "status": "completed"}
        (self.runs[1] / "summary.json").write_text(json.dumps({"info": info, "values": {}}))
        code, out, err = run_cli("summarize", self.runs[0], self.runs[1])
        self.assertEqual(code, 0, err)
        rows = list(csv.DictReader(io.StringIO(out)))
        self.assertEqual([(r["backend"], r["source_revision"]) for r in rows],
                         [("", ""), ("cuda", "0123456789ab-dirty")])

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

    def test_an_existing_output_is_replaced_only_with_force(self):
        table = self.root / "runs.csv"
        self.assertEqual(run_cli("summarize", *self.runs, "--csv", table)[0], 0)
        table.write_text("kept\n")
        code, _, err = run_cli("summarize", *self.runs, "--csv", table)
        self.assertEqual(code, 2)
        self.assertEqual(err, f"densus_analysis: error: {table}: exists (pass --force to overwrite)\n")
        self.assertEqual(table.read_text(), "kept\n")
        code, _, err = run_cli("summarize", *self.runs, "--csv", table, "--force")
        self.assertEqual(code, 0, err)
        self.assertEqual(len(list(csv.DictReader(io.StringIO(table.read_text())))), 4)
        figure = self.root / "flow.png"
        figure.write_bytes(b"kept")
        code, _, err = run_cli("plot-flow-curve", table, "--out", figure)
        self.assertEqual((code, figure.read_bytes()), (2, b"kept"))
        code, _, err = run_cli("plot-flow-curve", table, "--out", figure, "--force")
        self.assertEqual(code, 0, err)
        self.assertEqual(figure.read_bytes()[:8], PNG_SIGNATURE)
        # a refused run reads nothing first: the check comes before the inputs (here missing)
        code, _, err = run_cli("plot-flow-curve", self.root / "missing.csv", "--out", figure)
        self.assertIn("exists (pass --force", err)
        # no temporary file is left beside the outputs
        self.assertEqual(sorted(p.name for p in self.root.iterdir() if p.name.startswith(".")), [])

    def test_inputs_that_are_not_runs_or_tables_are_named_in_the_error(self):
        import h5py

        cases = {}
        text_file = self.root / "notes.txt"
        text_file.write_text("not a run\n")
        cases["summarize", text_file] = f"{text_file}: not a run directory"
        not_hdf5 = self.root / "not_hdf5"
        not_hdf5.mkdir()
        (not_hdf5 / "trajectory.h5").write_text("not HDF5\n")
        cases["summarize", not_hdf5] = f"{not_hdf5 / 'trajectory.h5'}: not a readable densus trajectory"
        truncated = self.root / "truncated"
        truncated.mkdir()
        (truncated / "trajectory.h5").write_bytes((self.runs[0] / "trajectory.h5").read_bytes()[:4000])
        cases["summarize", truncated] = f"{truncated / 'trajectory.h5'}: not a readable densus trajectory"
        foreign = self.root / "foreign"
        foreign.mkdir()
        with h5py.File(foreign / "trajectory.h5", "w") as f:
            f["x"] = [1.0, 2.0]
        cases["summarize", foreign] = "no /h5md group"
        cases["plot-order", self.runs[0]] = f"{self.runs[0]}: a directory, not a CSV"
        cases["plot-order", self.runs[0] / "trajectory.h5"] = "not a CSV from `summarize --csv` (not UTF-8 text)"
        # an empty file and a single line hold no run (they read as "no rows to plot for ...")
        for name, text in (("empty.csv", ""), ("one_line.csv", "garbage\n")):
            (self.root / name).write_text(text)
            cases["plot-flow-curve", self.root / name] = f"{self.root / name}: no rows (a CSV from `summarize --csv`"
        cases["findings", self.root / "empty.csv"] = f"{self.root / 'empty.csv'}: no rows"
        for (command, path), message in cases.items():
            extra = ("--out", self.root / "o.png") if command.startswith("plot") else ()
            code, out, err = run_cli(command, path, *extra)
            self.assertEqual(code, 2, (command, path))
            self.assertIn(message, err, (command, path))
            self.assertEqual(err.count("\n"), 1, err)
            self.assertEqual(out, "")
        self.assertFalse((self.root / "o.png").exists())

    def test_plot_series(self):
        png = self.root / "series.png"
        code, _, err = run_cli("plot-series", self.runs[0], "--out", png)
        self.assertEqual(code, 0, err)
        self.assertEqual(png.read_bytes()[:8], PNG_SIGNATURE)
        pdf = self.root / "series.pdf"
        # the PDF's PNG would replace series.png: refused without --force, the PNG untouched
        before = png.read_bytes()
        code, _, err = run_cli("plot-series", self.runs[0], "--out", pdf)
        self.assertEqual(code, 2)
        self.assertIn("series.png: exists (pass --force to overwrite)", err)
        self.assertFalse(pdf.exists())
        self.assertEqual(png.read_bytes(), before)
        code, _, err = run_cli("plot-series", self.runs[0], "--out", pdf, "--force")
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
