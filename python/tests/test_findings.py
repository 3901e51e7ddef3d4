"""The paper's findings (findings.py) on constructed summary rows.

A synthetic world built to obey every statement of the paper must reproduce each finding; the
same world with one relation reversed must not reproduce that one; error bars larger than the
effects must leave it undecided; missing state points must say "not run". The expected
verdicts follow from how the rows were built, not from running the code.
"""

import contextlib
import io
import math
import tempfile
import unittest
from pathlib import Path

from densus_analysis import findings
from densus_analysis.cli import main, summary_columns, write_csv
from densus_analysis.findings import (NOT_REPRODUCED, NOT_RUN, PARTLY, REPRODUCED, UNDECIDED, Estimate,
                                      Table, evaluate)

ALPHAS = (1.0, 1.1, 1.2, 1.5, 2.0)
PHIS = (0.45, 0.50, 0.54)
TAUS = (0.2, 1.0, 10.0, 100.0)
# Frictionless and frictional jamming fractions with the paper's shape in alpha.
# Frictional: a weaker maximum, at alpha = 1.5, so that eta_r falls from 1 to 1.5 at every stress.
PHI_J0 = {1.0: 0.58, 1.1: 0.60, 1.2: 0.62, 1.5: 0.63, 2.0: 0.60}
PHI_J1 = {1.0: 0.56, 1.1: 0.562, 1.2: 0.565, 1.5: 0.57, 2.0: 0.55}


def frictional_share(tau: float) -> float:
    """0 at tau/sigma_r = 0.2, 1 at 100, linear in log tau."""
    return min(1.0, max(0.0, math.log10(tau / 0.2) / math.log10(500.0)))


def paper_row(a: float, phi: float, tau: float, relative_err: float = 0.01) -> dict:
    f = frictional_share(tau)
    eta = (1 - f) * (PHI_J0[a] - phi) ** -2 + f * (PHI_J1[a] - phi) ** -2
    dimer = a > 1.0
    values = {
        "eta_r": eta,
        "shear_rate": tau / eta,
        "N1_tau": (0.05 if not dimer else (-0.02 + 0.05 * f if a == 2.0 else -0.05)),
        "N2_tau": -0.2 - 0.2 * f,
        "mu_M": 0.35 + 0.8 * f * (1 - f) + 0.2 * (a - 1) * f,
        "J": (0.6 - phi) * (1 - 0.5 * f),
    }
    if dimer:
        values["lambda1"] = 0.1 + 0.1 * (a - 1) - (0 if a == 1.5 else 0.05 * f)
        aligned = a > 1.7 or (a == 1.5 and tau >= 10)
        values["varphi"] = 1.3 if aligned else 0.3
        values["theta_axial"] = 0.3
    row = {c: "" for c in summary_columns()}
    row.update({"run": f"a{a}_phi{phi}_tau{tau}", "status": "completed", "control.mode": "stress",
                "contact.friction": "0.5", "particles.phi": str(phi), "control.value": str(tau),
                "alpha": str(a), "particles.shape": "dimer" if dimer else "sphere"})
    if dimer and tau == 100.0:
        row["aspect_deviation_max"] = "0.02"
    for name, value in values.items():
        err = abs(value) * relative_err if name in ("eta_r", "shear_rate") else 0.005 * relative_err / 0.01
        row[f"{name}_mean"], row[f"{name}_err"] = str(value), str(err)
        row[f"{name}_converged"] = "1"
    return row


def paper_world(**kwargs) -> list:
    return [paper_row(a, phi, tau, **kwargs) for a in ALPHAS for phi in PHIS for tau in TAUS]


def verdicts(rows) -> dict:
    return {f.name: o.verdict for f, o in evaluate(rows)}


class TestPaperWorld(unittest.TestCase):
    def test_every_finding_reproduced(self):
        results = evaluate(paper_world())
        for finding, outcome in results:
            self.assertEqual(outcome.verdict, REPRODUCED,
                             f"{finding.name}: {outcome.measured} / {outcome.reason}")

    def test_jamming_fractions_recovered_from_the_flow_curves(self):
        table = Table(paper_world())
        fits = findings.jamming_fractions(table, 0.2)
        for a, phi_j in PHI_J0.items():
            self.assertAlmostEqual(fits[a].value, phi_j, places=9)

    def test_markdown_has_one_row_per_finding(self):
        text = findings.markdown(evaluate(paper_world()))
        lines = text.strip().splitlines()
        self.assertEqual(len(lines), 2 + len(findings.FINDINGS))
        self.assertTrue(all(line.count(" | ") >= 4 for line in lines[2:]))


class TestAgainstThePaper(unittest.TestCase):
    def test_reversed_alpha_dependence_is_not_reproduced(self):
        rows = paper_world()
        for row in rows:  # alpha = 2 as fluid as can be: below alpha = 1.5 everywhere
            if row["alpha"] == "2.0":
                row["eta_r_mean"] = str(float(row["eta_r_mean"]) * 0.1)
        self.assertEqual(verdicts(rows)["viscosity_alpha"], NOT_REPRODUCED)

    def test_small_alpha_at_high_stress_is_shown_not_scored(self):
        rows = paper_world()

        def flow_align(tau: str) -> int:
            changed = 0
            for row in rows:
                if row["alpha"] == "1.2" and row["control.value"] == tau:
                    row["varphi_mean"], changed = "1.5", changed + 1
            return changed

        # alpha = 1.2 in the shear plane at tau/sigma_r = 100: the paper is silent there
        self.assertGreater(flow_align("100.0"), 0)
        self.assertEqual(verdicts(rows)["director"], REPRODUCED)
        self.assertGreater(flow_align("0.2"), 0)  # at tau/sigma_r = 0.2 it is scored
        self.assertEqual(verdicts(rows)["director"], NOT_REPRODUCED)

    def test_viscosity_order_is_checked_at_every_volume_fraction(self):
        rows = paper_world()
        for row in rows:  # spheres below alpha = 1.5 at phi = 0.45 only
            if row["alpha"] == "1.0" and row["particles.phi"] == "0.45":
                row["eta_r_mean"] = str(float(row["eta_r_mean"]) * 0.1)
        outcome = dict((f.name, o) for f, o in evaluate(rows))["viscosity_alpha"]
        self.assertEqual(outcome.verdict, NOT_REPRODUCED)
        self.assertIn("against the paper: φ = 0.45, τ/σ_r = 0.2: spheres above α = 1.5", outcome.reason)
        self.assertNotIn("against the paper: τ/σ_r", outcome.reason)  # phi = 0.5 agrees

    def test_onset_friction_is_compared_between_the_alphas_that_ran(self):
        # Without the ends of the paper's range (alpha = 1.1 and 2) the rise is read from the
        # alphas that ran, and the ends are listed as missing.
        rows = [r for r in paper_world() if r["alpha"] not in ("1.1", "2.0")]
        outcome = dict((f.name, o) for f, o in evaluate(rows))["mu_c1"]
        self.assertEqual(outcome.verdict, PARTLY)
        self.assertIn("not run: μ_M,c^1 of α = 1.1", outcome.reason)
        self.assertIn("μ_M,c^1 of α = 2", outcome.reason)
        for row in rows:  # mu_M falling with alpha at high stress: against the paper
            if row["control.value"] == "100.0" and row["alpha"] == "1.5":
                row["mu_M_mean"] = str(float(row["mu_M_mean"]) - 0.3)
        self.assertEqual(verdicts(rows)["mu_c1"], NOT_REPRODUCED)

    def test_positive_N1_at_small_alpha_is_not_reproduced(self):
        rows = paper_world()
        for row in rows:
            if row["alpha"] == "1.2":
                row["N1_tau_mean"] = "0.2"
        self.assertEqual(verdicts(rows)["N1"], NOT_REPRODUCED)

    def test_a_jam_below_phi_c_is_not_reproduced(self):
        rows = paper_world()
        for row in rows:  # alpha = 1.5 at phi = 0.5 jams at the highest stress
            if (row["alpha"], row["particles.phi"], row["control.value"]) == ("1.5", "0.5", "100.0"):
                row["status"] = "jammed"
                for name in ("eta_r", "shear_rate"):
                    row[f"{name}_mean"] = row[f"{name}_err"] = ""
        self.assertEqual(verdicts(rows)["discontinuous"], NOT_REPRODUCED)

    def test_deformed_dimers_are_not_reproduced(self):
        rows = paper_world()
        rows[-1]["aspect_deviation_max"] = "0.05"
        self.assertEqual(verdicts(rows)["rigidity"], NOT_REPRODUCED)


class TestWhatTheDataCannotSay(unittest.TestCase):
    def test_error_bars_larger_than_the_effects_decide_nothing(self):
        found = verdicts(paper_world(relative_err=100.0))
        for name in ("thickening", "viscosity_alpha", "N2", "mu_tau", "lambda1"):
            self.assertEqual(found[name], UNDECIDED, name)

    def test_spheres_alone_leave_the_dimer_findings_not_run(self):
        rows = [r for r in paper_world() if r["alpha"] == "1.0"]
        found = verdicts(rows)
        for name in ("viscosity_alpha", "N1", "lambda1", "director", "rigidity", "mu_c1"):
            self.assertEqual(found[name], NOT_RUN, name)
        self.assertEqual(found["thickening"], PARTLY)  # spheres thicken; dimers not run

    def test_other_friction_and_rate_control_are_left_out(self):
        rows = paper_world()
        for row in rows:
            row["contact.friction"] = "1.0"
        self.assertTrue(all(v == NOT_RUN for v in verdicts(rows).values()))
        self.assertEqual(Table(rows).ignored, len(rows))
        self.assertTrue(all(v != NOT_RUN for v in verdicts(paper_world()).values()))

    def test_one_bond_model_at_a_time(self):
        rows = paper_world()
        for row in rows:
            row["dimer.bond"] = "spring"
        rigid = [dict(r, **{"dimer.bond": "rigid", "eta_r_mean": "1e6"}) for r in rows
                 if r["particles.shape"] == "dimer"]
        table = Table(rows + rigid)  # the paper's springs: the rigid rows are not averaged in
        self.assertEqual(table.ignored, len(rigid))
        self.assertEqual(verdicts(rows + rigid)["viscosity_alpha"], REPRODUCED)
        self.assertEqual(Table(rows + rigid, bond="rigid").get(1.5, 0.5, 1.0, "eta_r").value, 1e6)

    def test_the_reference_codes_double_counted_bond_stress_is_another_model(self):
        rows = paper_world()
        for row in rows:
            row["compat.dimer_stress_double_count"] = "True"
        self.assertEqual(Table(rows).ignored, len(rows))


    def test_a_statement_with_parts_not_run_is_partly_reproduced(self):
        rows = [r for r in paper_world() if r["control.value"] in ("0.2", "1.0")]
        found = verdicts(rows)
        self.assertEqual(found["thickening"], PARTLY)  # only up to tau/sigma_r = 1
        self.assertEqual(found["N2"], PARTLY)  # sign at 0.2, no thickened state to compare

    def test_unfinished_runs_are_left_out(self):
        rows = paper_world()
        for row in rows:
            if row["alpha"] == "2.0":
                row["status"] = "unknown"  # still running: no summary.json yet
        table = Table(rows)
        self.assertEqual(len(table.unfinished), len(PHIS) * len(TAUS))
        self.assertNotIn(2.0, table.alphas())


    def test_unconverged_single_runs_make_a_verdict_provisional(self):
        rows = paper_world()
        for row in rows:
            row["eta_r_converged"] = "0"
        found = verdicts(rows)
        self.assertEqual(found["viscosity_alpha"], REPRODUCED + " (provisional)")
        self.assertEqual(found["N2"], REPRODUCED)  # reads no eta_r
        # two seeds of every point: the spread settles the error bar
        found = verdicts(rows + [dict(r) for r in rows])
        self.assertEqual(found["viscosity_alpha"], REPRODUCED)


class TestSeeds(unittest.TestCase):
    def test_seeds_of_one_point_are_averaged_with_their_spread(self):
        a, b = paper_row(1.5, 0.5, 1.0), paper_row(1.5, 0.5, 1.0)
        a["eta_r_mean"], a["eta_r_err"] = "1.0", "0.1"
        b["eta_r_mean"], b["eta_r_err"] = "3.0", "0.1"
        e = Table([a, b]).get(1.5, 0.5, 1.0, "eta_r")
        self.assertAlmostEqual(e.value, 2.0)
        self.assertAlmostEqual(e.err, 1.0)  # spread/sqrt(2) = 1 beats sqrt(0.01 + 0.01)/2

    def test_error_propagates_when_seeds_agree(self):
        a, b = paper_row(1.5, 0.5, 1.0), paper_row(1.5, 0.5, 1.0)
        for row in (a, b):
            row["eta_r_mean"], row["eta_r_err"] = "2.0", "0.2"
        e = Table([a, b]).get(1.5, 0.5, 1.0, "eta_r")
        self.assertAlmostEqual(e.err, math.sqrt(0.08) / 2)

    def test_runs_of_one_seed_are_one_realisation(self):
        # The same seed run twice (CPU and GPU): one run counts, the one with the longer steady
        # series; a third run with another seed is averaged with it as a seed.
        a, b, c = (paper_row(1.5, 0.5, 1.0) for _ in range(3))
        for row, seed, mean, steady in ((a, "1", "2.0", "100"), (b, "1", "2.0001", "141"), (c, "2", "3.0", "141")):
            row["particles.seed"], row["eta_r_mean"], row["eta_r_err"], row["n_steady"] = seed, mean, "0.1", steady
            row["run"] = f"seed{seed}_{steady}"
        table = Table([a, b])
        e = table.get(1.5, 0.5, 1.0, "eta_r")
        self.assertAlmostEqual(e.value, 2.0001)
        self.assertAlmostEqual(e.err, 0.1)  # one run's error, not 0.1 / sqrt(2)
        self.assertEqual(table.duplicates, ["seed1_100"])
        e = Table([a, b, c]).get(1.5, 0.5, 1.0, "eta_r")
        self.assertAlmostEqual(e.value, (2.0001 + 3.0) / 2)
        # Another bond model with the same seed is another point's run, not a repeat.
        d = dict(b, **{"dimer.bond": "rigid"})
        self.assertEqual(Table([a, d], bond="rigid").duplicates, [])

    def test_z_score(self):
        self.assertAlmostEqual(findings.z_score(Estimate(3, 0.3), Estimate(1, 0.4)), 4.0)
        self.assertTrue(math.isnan(findings.z_score(Estimate(3, math.nan), Estimate(1, 0.4))))


class TestAspectDeviationColumn(unittest.TestCase):
    def test_largest_deviation_over_the_steady_records(self):
        import numpy as np
        from densus_analysis.cli import summarize_run
        from densus_analysis.reader import load_run
        from densus_analysis.statistics import steady_mask
        from synthetic import write_run

        with tempfile.TemporaryDirectory() as tmp:
            n = 160
            deviation = np.linspace(0.001, 0.002, n)
            deviation[10] = 0.5  # in the transient: not counted
            write_run(Path(tmp) / "d", n_records=n, dimers={
                "lambda1": np.full(n, 0.2), "aspect_ratio_max_relative_deviation": deviation})
            write_run(Path(tmp) / "s", n_records=n)
            run = load_run(Path(tmp) / "d")
            row = summarize_run(run, transient=5.0)
            sphere = summarize_run(load_run(Path(tmp) / "s"), transient=5.0)
        steady = steady_mask(run.observables["strain"], 5.0)
        self.assertFalse(steady[10])
        self.assertAlmostEqual(row["aspect_deviation_max"], float(deviation[steady].max()), places=15)
        self.assertEqual(sphere["aspect_deviation_max"], "")


class TestCommand(unittest.TestCase):
    def test_writes_the_table_and_never_overwrites(self):
        with tempfile.TemporaryDirectory() as tmp:
            csv_path, out = Path(tmp) / "rows.csv", Path(tmp) / "findings.md"
            with open(csv_path, "w", newline="") as stream:
                write_csv(paper_world(), stream)
            with contextlib.redirect_stderr(io.StringIO()):
                self.assertEqual(main(["findings", str(csv_path), "--out", str(out)]), 0)
                text = out.read_text()
                self.assertIn("**reproduced**", text)
                self.assertEqual(main(["findings", str(csv_path), "--out", str(out)]), 2)
                out.write_text("kept")
                self.assertEqual(main(["findings", str(csv_path), "--out", str(out)]), 2)
                self.assertEqual(out.read_text(), "kept")
                self.assertEqual(main(["findings", str(csv_path), "--out", str(out), "--force"]), 0)


if __name__ == "__main__":
    unittest.main()
