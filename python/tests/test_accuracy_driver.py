"""bench/accuracy.py's compact copy of a finished run (series.npz, what a long GPU map keeps
instead of the trajectory): the analysis must read the same series from it as from the
trajectory.h5 it was made from, so every mean, error bar and paired error is unchanged.
"""

import json
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from bench_scripts import load_bench_script
from synthetic import write_run


def load_driver():
    return load_bench_script("accuracy.py", "accuracy_driver")


class TestCompactSeries(unittest.TestCase):
    def test_the_analysis_reads_the_same_run_from_series_npz(self):
        acc = load_driver()
        rng = np.random.default_rng(3)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "dimer_phi0.50_tau1" / "baseline"
            summary = {"info": {"status": "completed"},
                       "values": {"wall_seconds": 10.0, "strain": 10.0, "seconds_per_strain": 1.0,
                                  "steps_per_strain": 2000.0, "cg_iterations_per_solve": 30.0}}
            write_run(out, rng=rng, n_records=300, summary=summary,
                      dimers={"lambda1": 0.2 + 0.01 * rng.standard_normal(300),
                              "aspect_ratio_max_relative_deviation": 0.01 + 0.001 * rng.random(300)})
            from_h5 = acc.run_series(out)
            self.assertEqual(sorted(from_h5), ["N1_eta", "N2_eta", "aspect_dev", "eta_r", "lambda1", "mu_M"])
            before = acc.analyse_run(out, transient=1.0)
            job = acc.Job(acc.Point("dimer", 0.5, 1.0), acc.Setting("baseline", "baseline", {}), out, [])
            acc.write_compact_series([job], log=lambda _: None)
            (out / "trajectory.h5").rename(out / "trajectory.h5.moved")
            from_npz = acc.run_series(out)
            for name, (strain, values) in from_h5.items():
                np.testing.assert_array_equal(from_npz[name][0], strain)
                np.testing.assert_array_equal(from_npz[name][1], values)
            after = acc.analyse_run(out, transient=1.0)
            for key, value in before.items():
                if key != "_series":
                    self.assertEqual(json.dumps(value), json.dumps(after[key]), key)

    def test_a_finished_start_is_compacted_too(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "sphere_phi0.50_tau3" / "start"
            summary = {"info": {"status": "completed"},
                       "values": {"wall_seconds": 3.0, "strain": 3.0, "seconds_per_strain": 1.0,
                                  "steps_per_strain": 2000.0, "cg_iterations_per_solve": 30.0}}
            write_run(out, rng=np.random.default_rng(4), n_records=150, summary=summary)
            from_h5 = acc.run_series(out)
            job = acc.Job(acc.Point("sphere", 0.5, 3.0), None, out, [])
            acc.write_compact_series([job], log=lambda _: None)
            (out / "trajectory.h5").unlink()
            np.testing.assert_array_equal(acc.run_series(out)["eta_r"][1], from_h5["eta_r"][1])

    def test_a_run_without_either_file_is_not_read(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            self.assertIsNone(acc.analyse_run(Path(tmp), transient=1.0))  # no summary: not completed


class TestARunFinishedOnAnotherBackend(unittest.TestCase):
    def test_its_wall_time_is_marked_and_a_run_on_its_own_backend_is_not(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "dimer_phi0.50_tau1" / "reference"
            out.mkdir(parents=True)
            (out / "scene.toml").write_text('[solver]\ntolerance = 1e-10\n\n[backend]\nname = "cuda"\nthreads = 0\n')
            self.assertEqual(acc.finished_elsewhere(out, {"info": {"backend": "cpu"}}), "cpu")
            self.assertEqual(acc.finished_elsewhere(out, {"info": {"backend": "cuda"}}), "")
            self.assertEqual(acc.finished_elsewhere(out, {"info": {}}), "")
            (out / "scene.toml").write_text('[backend]\nname = "cpu"\n')
            self.assertEqual(acc.finished_elsewhere(out, {"info": {"backend": "cpu"}}), "")

    def test_its_cost_on_another_card_is_no_stand_in(self):
        acc = load_driver()
        # A cost alone on another kind of card is demoted; the stand-in, a run's wall time, is a
        # shared card's, but not for a run finished on the CPU: none then.
        rows = [{"point": "p", "setting": s, "gpu_card": card, "cost": 1.0, "cost_measured": True,
                 "seconds_per_strain": 99.0, "finished_on": on}
                for s, card, on in (("a", "NVIDIA H200", ""), ("b", "NVIDIA H200", ""), ("e", "NVIDIA H200", ""),
                                    ("c", "NVIDIA H100", ""), ("d", "NVIDIA H100", "cpu"))]
        acc.one_cost_card(rows)
        self.assertEqual(rows[3]["cost"], 99.0)
        self.assertTrue(math.isnan(rows[4]["cost"]))


class TestTablesOfAMapStillRunning(unittest.TestCase):
    def test_a_setting_finished_before_its_reference_shows_its_value_not_a_difference(self):
        acc = load_driver()
        finished = {"setting": "eps=0.005", "eta_r_mean": 5.37, "eta_r_err": 0.035}
        self.assertEqual(acc.cell(finished, "eta_r"), "5.37 ± 0.035, no reference yet")
        compared = {**finished, "eta_r_diff": 0.5, "eta_r_comb_err": 0.1, "eta_r_paired_err": 0.05,
                    "eta_r_verdict": "effect"}
        self.assertEqual(acc.cell(compared, "eta_r"), "+0.5 ± 0.1 (0.05) **effect**")
        self.assertEqual(acc.cell({"setting": "baseline"}, "eta_r"), "–")


class TestCostOfASharedCard(unittest.TestCase):
    def rows(self, acc, measured):
        # Three settings of one point: 'cheap' is as accurate as 'dear' and a third of its cost.
        base = {"point": "p", "status": "completed", "eta_r_verdict": "noise", "eta_r_diff": 0.0}
        rows = [dict(base, setting="reference", eta_r_verdict="reference", cost=50.0, cost_measured=True),
                dict(base, setting="dear", cost=30.0, cost_measured=True),
                dict(base, setting="cheap", cost=10.0, cost_measured=measured)]
        acc.mark_dominated(rows)
        return {r["setting"]: r["dominated_by"] for r in rows}

    def test_a_cheaper_setting_dominates_only_with_a_measured_cost(self):
        acc = load_driver()
        self.assertEqual(self.rows(acc, measured=True), {"reference": "", "dear": "cheap", "cheap": ""})
        # Its wall time on a shared card says what ran beside it, not what it costs.
        self.assertEqual(self.rows(acc, measured=False), {"reference": "", "dear": "", "cheap": ""})

    def test_the_card_follows_the_cost_and_a_cost_on_another_card_is_a_stand_in(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            summary = {"info": {"status": "completed"},
                       "values": {"wall_seconds": 10.0, "strain": 5.0, "seconds_per_strain": 2.0,
                                  "steps_per_strain": 2000.0, "cg_iterations_per_solve": 30.0}}
            write_run(out, rng=np.random.default_rng(5), n_records=100, summary=summary)
            (out / "cost_gpu.txt").write_text("1.5 NVIDIA H200\n")
            row = acc.analyse_run(out, transient=1.0)
            self.assertAlmostEqual(row["gpu_seconds_per_strain"], 3.0)  # 1.5 ms x 2000 steps
            self.assertEqual(row["gpu_card"], "NVIDIA H200")
            (out / "cost_gpu.txt").write_text("1.5\n")  # written before the card was named
            self.assertEqual(acc.analyse_run(out, transient=1.0)["gpu_card"], "")

        def row(setting, card, cost):
            return {"point": "p", "setting": setting, "gpu_card": card, "cost": cost, "cost_measured": True,
                    "seconds_per_strain": 99.0}
        rows = [row("a", "NVIDIA H200", 1.0), row("b", "NVIDIA H200", 2.0), row("c", "NVIDIA H100", 3.0),
                row("d", "", 4.0)]
        self.assertEqual(acc.one_cost_card(rows), {"p": "NVIDIA H200"})
        self.assertEqual([r["cost_measured"] for r in rows], [True, True, False, True])
        self.assertEqual([r["cost"] for r in rows], [1.0, 2.0, 99.0, 4.0])  # c: its shared-card wall time
        # a cost without a card is of the map's first card (H200), so it outvotes an H100 alone
        rows = [row("a", "", 1.0), row("b", "", 2.0), row("c", "NVIDIA H100", 3.0)]
        self.assertEqual(acc.one_cost_card(rows), {"p": "NVIDIA H200"})
        self.assertEqual([r["cost_measured"] for r in rows], [True, True, False])
        # each point has its own card: a point costed on H100s keeps them
        rows = [row("a", "NVIDIA H200", 1.0), dict(row("a", "NVIDIA H100", 2.0), point="q"),
                dict(row("b", "NVIDIA H100", 3.0), point="q")]
        self.assertEqual(acc.one_cost_card(rows), {"p": "NVIDIA H200", "q": "NVIDIA H100"})
        self.assertEqual([r["cost_measured"] for r in rows], [True, True, True])
        self.assertEqual(acc.one_cost_card([dict(row("a", "", 1.0), cost_measured=False)]), {})


class TestKnobsOverAllPoints(unittest.TestCase):
    @staticmethod
    def row(point, setting, knob, verdict=None, status="completed", steps=1000.0, cg=20.0, cost=10.0,
            measured=True, diff=0.0):
        r = {"point": point, "setting": setting, "knob": knob, "status": status, "steps_per_strain": steps,
             "cg_iterations_per_solve": cg, "cost": cost, "cost_measured": measured}
        if verdict is not None:
            r.update({"eta_r_verdict": verdict, "eta_r_diff": diff, "eta_r_comb_err": 0.1})
        return r

    def test_a_setting_is_noise_only_once_every_planned_point_says_so(self):
        acc = load_driver()
        rows = []
        for p in ("a", "b"):
            rows += [self.row(p, "reference", "reference", "reference"), self.row(p, "baseline", "baseline", "noise")]
        rows += [self.row("a", "tol=1e-04", "tolerance", "noise", cg=5.0, cost=6.0),
                 self.row("b", "tol=1e-04", "tolerance", status="missing"),
                 self.row("a", "eps=0.005", "epsilon", "noise", steps=200.0, cost=3.0, measured=False),
                 self.row("b", "eps=0.005", "epsilon", "noise", steps=250.0, cost=2.0, measured=False),
                 self.row("a", "h_lub=0.5", "h_lub", "effect", diff=1.2),
                 self.row("b", "h_lub=0.5", "h_lub", "noise")]
        got = {e["setting"]: e for e in acc.knob_summary(rows)}
        self.assertEqual(got["tol=1e-04"]["verdict"], "noise so far")  # point b has not run it
        self.assertEqual((got["tol=1e-04"]["compared"], got["tol=1e-04"]["planned"]), (1, 2))
        self.assertEqual(got["tol=1e-04"]["cg"], [0.25])
        self.assertEqual(got["tol=1e-04"]["cost"], [0.6])
        self.assertEqual(got["eps=0.005"]["verdict"], "noise")
        self.assertEqual(got["eps=0.005"]["steps"], [0.2, 0.25])
        self.assertEqual(got["eps=0.005"]["cost"], [])  # shared-card wall times are no cost
        self.assertEqual(got["h_lub=0.5"]["verdict"], "effect")
        self.assertEqual(got["h_lub=0.5"]["effects"], [("a", "eta_r", 1.2, 0.1)])
        table = "\n".join(acc.knob_markdown(rows))
        self.assertIn("| epsilon | eps=0.005 | 2 of 2 | 0.20–0.25 | 1.00 | – | 0 of 2 | – | noise |", table)
        self.assertIn("| h_lub | h_lub=0.5 | 2 of 2 |", table)
        self.assertIn("effect (model parameter) |", table)


    def test_a_point_counts_as_compared_once_all_its_starts_have_finished(self):
        acc = load_driver()
        rows = []
        for p in ("a", "b"):
            rows += [self.row(p, "reference", "reference", "reference"), self.row(p, "baseline", "baseline", "noise")]
        rows += [self.row("a", "tol=1e-04", "tolerance", "noise"),
                 dict(self.row("b", "tol=1e-04", "tolerance", "noise"), replicas=2, replicas_planned=4)]
        got = {e["setting"]: e for e in acc.knob_summary(rows)}["tol=1e-04"]
        self.assertEqual((got["compared"], got["partly"], got["planned"]), (1, 1, 2))
        self.assertEqual(got["verdict"], "noise so far")
        self.assertEqual(len(got["comparisons"]), 2)  # its finished starts still enter Holm's test
        self.assertIn("| tolerance | tol=1e-04 | 1 of 2 (+1 with starts still running) |",
                      "\n".join(acc.knob_markdown(rows)))
        rows[-1]["replicas"] = 4
        self.assertEqual({e["setting"]: e for e in acc.knob_summary(rows)}["tol=1e-04"]["verdict"], "noise")
        # a setting whose only point is still running is not 'not run'
        only = [self.row("a", "reference", "reference", "reference"),
                dict(self.row("a", "eps=0.005", "epsilon", "noise"), replicas=1, replicas_planned=2)]
        self.assertEqual(acc.knob_summary(only)[0]["verdict"], "noise so far")

    def test_holm_keeps_what_a_family_of_comparisons_still_supports(self):
        acc = load_driver()
        # Holm by hand: p sorted 0.001, 0.011, 0.02, 0.04 against 0.05/4, 0.05/3, 0.05/2, 0.05/1:
        # 0.001 <= 0.0125, 0.011 <= 0.0167, 0.02 <= 0.025, 0.04 <= 0.05: all four rejected; with
        # 0.03 in place of 0.02 the third step fails (0.03 > 0.025) and stops the test there.
        self.assertEqual(acc.holm_rejected([0.04, 0.001, 0.02, 0.011]), [True, True, True, True])
        self.assertEqual(acc.holm_rejected([0.04, 0.001, 0.03, 0.011]), [False, True, False, True])
        self.assertAlmostEqual(acc.two_sided_p(1.959963984540054), 0.05, places=12)
        self.assertAlmostEqual(acc.two_sided_p(-1.0), 0.31731050786291404, places=12)

    def test_one_flag_among_many_comparisons_is_noise_and_a_large_one_an_effect(self):
        acc = load_driver()
        # 40 points: one difference of 2.3 combined error bars (p = 0.021, beyond two taken alone)
        # is what 40 comparisons give by chance (Holm's first threshold 0.05/40 = 0.00125); one of
        # 4.5 (p = 7e-6) is kept.
        rows = []
        for k in range(40):
            p = f"p{k}"
            rows += [self.row(p, "reference", "reference", "reference"), self.row(p, "baseline", "baseline", "noise")]
            chance = 0.23 if k == 7 else 0.05
            rows.append(self.row(p, "tol=1e-03", "tolerance", "effect" if k == 7 else "noise", diff=chance))
            large = 0.45 if k == 3 else -0.05
            rows.append(self.row(p, "eps=0.005", "epsilon", "effect" if k == 3 else "noise", diff=large))
        got = {e["setting"]: e for e in acc.knob_summary(rows)}
        self.assertEqual((got["tol=1e-03"]["flagged"], len(got["tol=1e-03"]["comparisons"])), (1, 40))
        self.assertEqual(got["tol=1e-03"]["effects"], [])
        self.assertEqual(got["tol=1e-03"]["verdict"], "noise")
        self.assertEqual(got["eps=0.005"]["effects"], [("p3", "eta_r", 0.45, 0.1)])
        self.assertEqual(got["eps=0.005"]["verdict"], "effect")
        table = "\n".join(acc.knob_markdown(rows))
        self.assertIn("| tolerance | tol=1e-03 | 40 of 40 |", table)
        self.assertIn("| 1 of 40 | – | noise |", table)


    def test_a_reference_off_its_settings_consensus_is_named_and_one_within_is_not(self):
        acc = load_driver()

        def rows_of(point, diffs, ref_err=0.5):
            ref = self.row(point, "reference", "reference", "reference")
            ref["eta_r_err"] = ref_err
            out = [ref, self.row(point, "baseline", "baseline", "noise", diff=diffs[0])]
            knobs = ["tolerance", "epsilon", "warm_start", "precision", "preconditioner", "resistance"]
            out += [self.row(point, f"s{k}", knob, "noise", diff=d) for k, (knob, d) in enumerate(zip(knobs, diffs[1:]))]
            # a model knob's large difference is not part of the consensus
            out.append(self.row(point, "h_lub=0.5", "h_lub", "effect", diff=-9.0))
            return out
        # Point "off": every numerical setting 1.1–1.6 above the reference, median 1.3 > 2 x 0.5.
        # Point "within": differences of both signs, median 0.1.
        rows = rows_of("off", [1.2, 1.3, 1.1, 1.6, 1.4, 1.3, 1.2]) + rows_of("within", [0.4, -0.3, 0.1, -0.5, 0.6, 0.1, -0.2])
        got = {o["point"]: o for o in acc.reference_offsets(rows)}
        self.assertTrue(got["off"]["offset"])
        self.assertAlmostEqual(got["off"]["median"], 1.3)
        self.assertEqual((got["off"]["settings"], got["off"]["same_sign"]), (7, 7))
        self.assertFalse(got["within"]["offset"])
        self.assertAlmostEqual(got["within"]["median"], 0.1)
        table = "\n".join(acc.reference_offsets_markdown(rows))
        self.assertIn("| off | η_r | +1.3 | 0.5 | 7 of 7 |", table)
        self.assertNotIn("| within |", table)
        # Too few settings compared: no verdict either way.
        self.assertEqual(acc.reference_offsets(rows_of("few", [3.0, 3.0, 3.0])), [])
        # The reference of three starts: a setting of one start is compared with that start's
        # reference, not with this error bar, and is left out of the consensus.
        rows = rows_of("starts", [1.2, 1.3, 1.1, 1.6, 1.4, 1.3, 1.2])
        for r in rows:
            r["replicas"] = 1 if r["setting"] in ("s0", "s1") else 3
        got = {o["point"]: o for o in acc.reference_offsets(rows)}
        self.assertEqual(got["starts"]["settings"], 5)

    def test_the_scatter_between_starts_against_their_error_bars(self):
        acc = load_driver()

        def start(mean, err, blocking):
            return {"eta_r_mean": mean, "eta_r_err": err, "_blocking_err": {"eta_r": blocking}}

        def setting(point, label, starts):
            return {"point": point, "setting": label, "status": "completed",
                    "_replicas": {k + 1: r for k, r in enumerate(starts)}}
        rows = [
            # means 1, 2, 3 about 2: chi^2 = 2 with error bars 1, 8 with blocking's 0.5
            setting("p", "reference", [start(1.0, 1.0, 0.5), start(2.0, 1.0, 0.5), start(3.0, 1.0, 0.5)]),
            # equal means: chi^2 = 0 whatever the error bars
            setting("p", "baseline", [start(5.0, 1.0, 0.5)] * 3),
            # two starts only: left out
            setting("p", "tol=1e-03", [start(0.0, 1.0, 1.0), start(9.0, 1.0, 1.0)]),
            setting("q", "reference", [start(1.0, 1.0, 1.0), start(4.0, 1.0, 1.0)]),
        ]
        # The differences baseline - reference, 4, 3, 2 about 3: chi^2 = 2 / 0.5^2 = 8 with the
        # paired error bars (0.5 each, given here), 2 / (sqrt 2)^2 = 1 with the combined ones.
        def pair_error(rep, ref, name):
            self.assertEqual(name, "eta_r")
            return 0.5
        got = acc.start_scatter(rows, pair_error=pair_error)
        self.assertEqual(len(got), 1)  # point q has no setting of three starts
        g = got[0]
        self.assertEqual((g["point"], g["observable"], g["settings"], g["dof"], g["starts"]), ("p", "eta_r", 2, 4, 3))
        self.assertAlmostEqual(g["chi2_used"], 2 / 4)
        self.assertAlmostEqual(g["chi2_blocking"], 8 / 4)
        self.assertEqual(g["dof_diff"], 2)  # the reference is no difference of its own
        self.assertAlmostEqual(g["chi2_paired"], 8 / 2)
        self.assertAlmostEqual(g["chi2_combined"], 1 / 2)
        # The table's own paired errors come from the runs' series, which these rows lack: no ratio.
        table = "\n".join(acc.start_scatter_markdown(rows))
        self.assertIn("| p | η_r | 3 | 2 | 0.50 | 2.00 | – | – |", table)

    def test_a_starts_memory_shared_by_a_pair_cancels_in_the_difference(self):
        acc = load_driver()
        rng = np.random.default_rng(7)
        strain = np.linspace(1.0, 10.0, 451)

        def start(values):
            return {"eta_r_mean": float(values.mean()), "eta_r_err": 0.1,
                    "_blocking_err": {"eta_r": 0.1}, "_series": {"eta_r": (strain, values)}}
        # Each start's offset (its memory, 10 error bars) is shared by both runs of its pair;
        # the setting adds its own white noise of 0.1 per record.
        offsets = [0.0, 1.0, -1.0]
        ref = [start(5.0 + o + np.zeros_like(strain)) for o in offsets]
        setting = [start(5.0 + o + 0.1 * rng.standard_normal(strain.size)) for o in offsets]
        rows = [{"point": "p", "setting": "reference", "status": "completed", "_replicas": dict(enumerate(ref, 1))},
                {"point": "p", "setting": "baseline", "status": "completed", "_replicas": dict(enumerate(setting, 1))}]
        g = acc.start_scatter(rows)[0]
        self.assertGreater(g["chi2_used"], 50)  # the means scatter by their offsets
        self.assertLess(g["chi2_combined"], 0.2)  # the differences do not
        # The paired error bars (0.1 / sqrt(451) per start) describe the differences' scatter.
        self.assertGreater(g["chi2_paired"], 0.05)
        self.assertLess(g["chi2_paired"], 5.0)

    def test_the_candidate_takes_each_knobs_cheapest_setting_that_is_noise_everywhere(self):
        acc = load_driver()

        def setting(p, label, knob, overrides, verdict="noise", cost=10.0, diff=0.0, measured=True):
            r = self.row(p, label, knob, verdict, cost=cost, diff=diff, measured=measured)
            r["overrides"] = overrides
            return r

        rows = []
        for p in ("a", "b"):
            rows += [self.row(p, "reference", "reference", "reference"), self.row(p, "baseline", "baseline", "noise")]
            rows += [setting(p, "tol=1e-03", "tolerance", "solver.tolerance=0.001", cost=4.0),
                     setting(p, "tol=1e-04", "tolerance", "solver.tolerance=0.0001", cost=5.0),
                     # eps=0.005 is cheapest but an effect at b (10 error bars); eps=0.002 is noise
                     setting(p, "eps=0.005", "epsilon", "integrator.epsilon=0.005", cost=2.0,
                             verdict="effect" if p == "b" else "noise", diff=1.0 if p == "b" else 0.0),
                     setting(p, "eps=0.002", "epsilon", "integrator.epsilon=0.002", cost=5.5),
                     setting(p, "warm_start=off", "warm_start", "solver.warm_start=false", cost=16.0),
                     setting(p, "preconditioner=jacobi", "preconditioner", 'solver.preconditioner="jacobi"',
                             cost=11.0),
                     # mixed precision is noise and cheaper, but b's cost is a shared-card wall time
                     setting(p, "precision=mixed", "precision", 'solver.precision="mixed"', cost=9.0,
                             measured=p == "a"),
                     # the model's h_lub is never a candidate
                     setting(p, "h_lub=0.5", "h_lub", "lubrication.range=0.5", cost=1.0)]
        c = acc.candidate_defaults(rows)
        self.assertEqual(c["overrides"], {"solver.tolerance": 0.001, "integrator.epsilon": 0.002})
        choices = {k: label for k, label, _ in c["choices"]}
        self.assertEqual(choices, {"tolerance": "tol=1e-03", "epsilon": "eps=0.002", "warm_start": None,
                                   "preconditioner": None})
        self.assertEqual([k for k, _ in c["undecided"]], ["precision"])
        why = dict((k, w) for k, _, w in c["choices"])
        self.assertIn("warm_start=off (not cheaper)", why["warm_start"])
        self.assertIn("0.55", why["epsilon"])

    def test_a_setting_dearer_than_the_baseline_somewhere_does_not_hold_its_knob_undecided(self):
        acc = load_driver()

        def setting(p, label, knob, overrides, cost, status="completed"):
            r = self.row(p, label, knob, "noise", cost=cost, status=status)
            r["overrides"] = overrides
            return r

        def rows_with(eps_cost_at_b):
            rows = []
            for p in ("a", "b", "c"):
                rows += [self.row(p, "reference", "reference", "reference"), self.row(p, "baseline", "baseline", "noise")]
                # eps=0.005 has not run at c yet; at b it costs eps_cost_at_b of the baseline's 10
                rows.append(setting(p, "eps=0.005", "epsilon", "integrator.epsilon=0.005",
                                    cost={"a": 3.0, "b": eps_cost_at_b, "c": 3.0}[p],
                                    status="running" if p == "c" else "completed"))
                rows.append(setting(p, "tol=1e-03", "tolerance", "solver.tolerance=0.001", cost=4.0))
            return rows

        # Dearer at b (10.6 against 10): out whatever c shows, so epsilon keeps the baseline now.
        c = acc.candidate_defaults(rows_with(10.6))
        self.assertEqual(c["overrides"], {"solver.tolerance": 0.001})
        self.assertEqual(c["undecided"], [])
        self.assertIn("eps=0.005 (not cheaper)", dict((k, w) for k, _, w in c["choices"])["epsilon"])
        # Cheaper where it has run: c may still decide, so epsilon waits.
        c = acc.candidate_defaults(rows_with(3.0))
        self.assertEqual([k for k, _ in c["undecided"]], ["epsilon"])
        self.assertEqual(c["overrides"], {"solver.tolerance": 0.001})

    def test_a_candidate_of_one_mapped_setting_takes_that_settings_verdict_as_its_combined_check(self):
        acc = load_driver()

        def setting(p, label, knob, overrides, verdict="noise", diff=0.0):
            r = dict(self.row(p, label, knob, verdict, diff=diff), shape="sphere")
            r["overrides"] = overrides
            return r

        rows = []
        for p in ("a", "b"):
            rows += [dict(self.row(p, "reference", "reference", "reference"), shape="sphere", overrides=""),
                     dict(self.row(p, "baseline", "baseline", "noise"), shape="sphere", overrides=""),
                     setting(p, "tol=1e-03", "tolerance", "solver.tolerance=0.001"),
                     setting(p, "eps=0.005", "epsilon", "integrator.epsilon=0.005")]
        line = acc.combined_check_line(rows, "sphere", {"solver.tolerance": 0.001, "dimer.stiffness": 5e3})
        self.assertIn("those of tol=1e-03", line)
        self.assertIn("noise, 2 of 2 points compared", line)
        self.assertIn("baseline", acc.combined_check_line(rows, "sphere", {"dimer.stiffness": 5e3}))
        # two knobs moved: a run of its own, no line; nor once candidate runs exist
        self.assertIsNone(acc.combined_check_line(rows, "sphere", {"solver.tolerance": 0.001,
                                                                   "integrator.epsilon": 0.005}))
        rows.append(setting("a", "candidate", "candidate", "solver.tolerance=0.001"))
        self.assertIsNone(acc.combined_check_line(rows, "sphere", {"solver.tolerance": 0.001}))

    def test_each_shape_gets_the_candidate_of_its_own_points_and_a_saved_one_is_kept(self):
        acc = load_driver()

        def setting(p, shape, label, knob, overrides, cost):
            r = self.row(p, label, knob, "noise", cost=cost)
            r.update(shape=shape, overrides=overrides)
            return r

        def rows_with(dimer_tol_cost):
            rows = []
            for p, shape in (("s1", "sphere"), ("s2", "sphere"), ("d1", "dimer")):
                rows += [dict(self.row(p, "reference", "reference", "reference"), shape=shape),
                         dict(self.row(p, "baseline", "baseline", "noise"), shape=shape)]
                # eps=0.005 is a quarter of the spheres' cost, but the dimers' step is not set by
                # epsilon: there it costs as much as the baseline.
                rows += [setting(p, shape, "eps=0.005", "epsilon", "integrator.epsilon=0.005",
                                 2.5 if shape == "sphere" else 10.0),
                         setting(p, shape, "tol=1e-04", "tolerance", "solver.tolerance=0.0001",
                                 5.0 if shape == "sphere" else dimer_tol_cost)]
            return rows

        rows = rows_with(dimer_tol_cost=6.0)
        self.assertEqual(acc.candidate_defaults(rows, "sphere")["overrides"],
                         {"integrator.epsilon": 0.005, "solver.tolerance": 0.0001})
        dimer = acc.candidate_defaults(rows, "dimer")
        self.assertEqual(dimer["overrides"], {"solver.tolerance": 0.0001})
        self.assertIn("eps=0.005 (not cheaper)", dict((k, w) for k, _, w in dimer["choices"])["epsilon"])
        # Over all points together the epsilon would be forbidden for both.
        self.assertNotIn("integrator.epsilon", acc.candidate_defaults(rows)["overrides"])
        with tempfile.TemporaryDirectory() as tmp:
            said = []
            self.assertEqual(acc.choose_candidates(rows, Path(tmp), said.append), 0)
            self.assertEqual(acc.saved_candidate(Path(tmp)),
                             {"sphere": {"integrator.epsilon": 0.005, "solver.tolerance": 0.0001},
                              "dimer": {"solver.tolerance": 0.0001}})
            # More data that would change the dimers' choice: the saved one stays, and is said.
            said.clear()
            self.assertEqual(acc.choose_candidates(rows_with(dimer_tol_cost=12.0), Path(tmp), said.append), 0)
            self.assertEqual(acc.saved_candidate(Path(tmp))["dimer"], {"solver.tolerance": 0.0001})
            self.assertTrue(any(line.startswith("# dimer: kept the saved candidate") for line in said), said)
            table = "\n".join(acc.candidate_markdown(rows, acc.saved_candidate(Path(tmp))))
            self.assertIn("Spheres:", table)
            self.assertIn("Dimers:", table)
            self.assertIn("Saved candidate: solver.tolerance = 0.0001.", table)
        with tempfile.TemporaryDirectory() as tmp:  # nothing decided: nothing written
            undecided = [r for r in rows if not (r["point"] == "d1" and r["setting"] == "tol=1e-04")]
            undecided.append(dict(self.row("d1", "tol=1e-04", "tolerance", status="missing"), shape="dimer"))
            undecided = [r for r in undecided if r["shape"] == "dimer"]
            self.assertEqual(acc.choose_candidates(undecided, Path(tmp), lambda _: None), 1)
            self.assertFalse((Path(tmp) / acc.CANDIDATE_FILE).exists())

    def test_a_saved_candidate_is_one_more_setting_at_every_point(self):
        acc = load_driver()
        plan = acc.make_plan("reduced")
        labels = [s.label for s in acc.settings_of(plan)]
        with_candidate = acc.settings_of(plan, {"solver.tolerance": 1e-4, "dimer.stiffness": 5e3})
        self.assertEqual([s.label for s in with_candidate], labels + ["candidate"])
        self.assertEqual(with_candidate[-1].overrides, {"solver.tolerance": 1e-4, "dimer.stiffness": 5e3})
        self.assertFalse(with_candidate[-1].cuda_only)
        self.assertTrue(acc.settings_of(plan, {"solver.precision": "mixed"})[-1].cuda_only)
        with tempfile.TemporaryDirectory() as tmp:
            self.assertIsNone(acc.saved_candidate(Path(tmp)))
            (Path(tmp) / acc.CANDIDATE_FILE).write_text(json.dumps({"overrides": {"integrator.epsilon": 0.002}}))
            self.assertEqual(acc.saved_candidate(Path(tmp)),  # one set for every shape
                             {"sphere": {"integrator.epsilon": 0.002}, "dimer": {"integrator.epsilon": 0.002}})
            # planned: the spheres' candidate run leaves the dimer keys out, the dimers' keeps them
            from types import SimpleNamespace
            (Path(tmp) / acc.CANDIDATE_FILE).write_text(json.dumps(
                {"overrides": {"solver.tolerance": 1e-4, "integrator.epsilon": 2e-3, "dimer.stiffness": 5e3}}))
            args = SimpleNamespace(out=tmp, backend="cpu", densus="densus", threads=1)
            keys = set(acc.BASELINE) | {"solver.precision"}
            jobs, _ = acc.plan_jobs(plan, args, keys)
            candidates = {j.point.shape: " ".join(j.argv) for j in jobs
                          if j.setting is not None and j.setting.label == "candidate"}
            self.assertEqual(set(candidates), {"sphere", "dimer"})
            self.assertIn("solver.tolerance=0.0001", candidates["sphere"])
            self.assertNotIn("dimer.stiffness", candidates["sphere"])
            self.assertIn("dimer.stiffness=5000.0", candidates["dimer"])
            # one knob moved (for the spheres, once the dimer keys are left out): that knob's
            # setting is the combined run, so the spheres get no second run of it
            (Path(tmp) / acc.CANDIDATE_FILE).write_text(json.dumps(
                {"overrides": {"solver.tolerance": 1e-4, "dimer.stiffness": 5e3}}))
            jobs, _ = acc.plan_jobs(plan, args, keys)
            shapes = [j.point.shape for j in jobs if j.setting is not None and j.setting.label == "candidate"]
            self.assertEqual(set(shapes), {"dimer"})
            self.assertTrue(any(j.setting is not None and j.setting.label == "tol=1e-04" and j.point.shape == "sphere"
                                for j in jobs))
            # a candidate of dimer keys alone is no run at the sphere points (their baseline is it);
            # a stiffness the map has not run is one at the dimer points (5e3, k_dimer x0.5, would not be)
            (Path(tmp) / acc.CANDIDATE_FILE).write_text(json.dumps({"overrides": {"dimer.stiffness": 7e3}}))
            jobs, _ = acc.plan_jobs(plan, args, keys)
            shapes = [j.point.shape for j in jobs if j.setting is not None and j.setting.label == "candidate"]
            self.assertEqual(shapes, ["dimer"])


class TestWhatTheMapStillNeeds(unittest.TestCase):
    @staticmethod
    def summary(folder, status, strain, steps_per_strain):
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps(
            {"info": {"status": status}, "values": {"strain": strain, "steps_per_strain": steps_per_strain}}))

    def test_the_strain_left_is_counted_at_each_runs_own_rate_else_its_starts(self):
        from types import SimpleNamespace
        acc = load_driver()
        point = acc.Point("sphere", 0.5, 3.0)
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            self.summary(d / "start", "completed", 3.0, 1000.0)
            self.summary(d / "done", "completed", 10.0, 1200.0)
            self.summary(d / "partial", "interrupted", 4.0, 2000.0)  # 6 left at its own 2000 per unit
            jobs = [acc.Job(point, None, d / "start", []), acc.Job(point, "a", d / "done", []),
                    acc.Job(point, "b", d / "partial", []), acc.Job(point, "c", d / "absent", [])]
            plan = SimpleNamespace(points=[point], preshear=3.0, strain=10.0, dear={})
            left = acc.work_left(plan, jobs, card_ms_per_step=0.5)
        self.assertEqual(len(left), 1)
        r = left[0]
        self.assertEqual((r["planned"], r["finished"]), (4, 2))
        self.assertAlmostEqual(r["strain_left"], 16.0)
        self.assertAlmostEqual(r["steps_left"], 6 * 2000.0 + 10 * 1000.0)  # the absent run at the start's rate
        self.assertAlmostEqual(r["card_hours"], 22000 * 0.5e-3 / 3600)
        table = "\n".join(acc.work_left_markdown(left, 0.5))
        self.assertIn("| sphere_phi0.50_tau3 | 2 of 4 | 16.0 | 0.02 |", table)

    def test_a_point_whose_start_has_not_run_has_no_estimate(self):
        from types import SimpleNamespace
        acc = load_driver()
        point = acc.Point("dimer", 0.5, 100.0, 2.0)
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            jobs = [acc.Job(point, None, d / "start", []), acc.Job(point, "a", d / "a", [])]
            left = acc.work_left(SimpleNamespace(points=[point], preshear=3.0, strain=10.0, dear={}), jobs)
        self.assertIsNone(left[0]["card_hours"])
        self.assertAlmostEqual(left[0]["strain_left"], 13.0)
        self.assertIn("no step rate yet", "\n".join(acc.work_left_markdown(left)))


if __name__ == "__main__":
    unittest.main()


class TestParetoLabels(unittest.TestCase):
    def test_labels_of_crowded_settings_do_not_cover_each_other(self):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        acc = load_driver()
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(1, 100)
        ax.set_ylim(0.1, 10)
        # Six settings at one cost and error, three more nearby, one far away.
        items = [(10.0, 1.0, f"(tol=1e-0{k})") for k in range(3, 9)]
        items += [(10.5, 1.05, "eps=0.005"), (11.0, 0.95, "h_lub=0.05"), (9.8, 1.02, "baseline"), (50.0, 5.0, "far")]
        acc.spread_labels(ax, items)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        texts = [t for t in ax.texts]
        self.assertEqual(sorted(t.get_text() for t in texts), sorted(text for _, _, text in items))
        from matplotlib.text import Text

        boxes = [Text.get_window_extent(t, renderer) for t in texts]  # the text, not its leader line
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                overlap_x = min(boxes[i].x1, boxes[j].x1) - max(boxes[i].x0, boxes[j].x0)
                overlap_y = min(boxes[i].y1, boxes[j].y1) - max(boxes[i].y0, boxes[j].y0)
                self.assertFalse(overlap_x > 0.5 and overlap_y > 0.5,
                                 f"{texts[i].get_text()} covers {texts[j].get_text()}")
        far = next(t for t in texts if t.get_text() == "far")
        self.assertIsNone(far.arrow_patch)  # alone: beside its point, no leader line
        plt.close(fig)


class TestResolution(unittest.TestCase):
    def test_the_smallest_effect_against_the_target_and_the_strain_that_would_reach_it(self):
        acc = load_driver()

        def row(point, setting, comb, paired, mean=100.0):
            return {"point": point, "setting": setting, "status": "completed", "eta_r_mean": mean,
                    "eta_r_comb_err": comb, "eta_r_paired_err": paired}
        rows = [row("a", "reference", 0.0, 0.0), row("a", "s1", 1.0, 0.2), row("a", "s2", 1.0, 0.2),
                row("a", "s3", 5.0, 0.4),  # median combined 1.0: 2 % of 100 is resolved
                row("b", "reference", 0.0, 0.0, mean=50.0), row("b", "s1", 3.0, 0.5), row("b", "s2", 3.0, 1.0)]
        res = {r["point"]: r for r in acc.resolution(rows, strain=10.0, transient=1.0)}
        self.assertAlmostEqual(res["a"]["combined"], 0.02)
        self.assertAlmostEqual(res["a"]["paired"], 0.004)
        self.assertTrue(res["a"]["by_combined"])
        # b: 2 x 3 / 50 = 12 %, four times the 3 % target: 16 times the 9 measured strain units.
        self.assertAlmostEqual(res["b"]["combined"], 0.12)
        self.assertFalse(res["b"]["by_combined"])
        self.assertAlmostEqual(res["b"]["paired"], 2 * 0.75 / 50)
        self.assertTrue(res["b"]["by_paired"])
        self.assertAlmostEqual(res["b"]["strain_for_target"], 1.0 + 9.0 * 16)
        self.assertEqual(res["b"]["replicas_for_target"], 16)
        self.assertEqual(res["a"]["replicas_for_target"], 1)
        self.assertNotIn("lambda1", {r["observable"] for r in acc.resolution(rows, 10.0, 1.0)})
        # A point of its own strain (5, 4 measured): 16 times its own 4 measured strain units.
        short = {r["point"]: r for r in acc.resolution(rows, 10.0, 1.0, {"b": 5.0})}
        self.assertAlmostEqual(short["b"]["strain_for_target"], 1.0 + 4.0 * 16)
        self.assertAlmostEqual(short["a"]["strain_for_target"], res["a"]["strain_for_target"])
        # Where only some settings run in the further starts, the point resolves what those do.
        few = [dict(row("c", "reference", 0.0, 0.0), replicas=3), dict(row("c", "s1", 1.0, 0.2), replicas=3),
               dict(row("c", "s2", 1.5, 0.2), replicas=3), row("c", "s3", 4.0, 0.4), row("c", "s4", 4.0, 0.4),
               row("c", "s5", 4.0, 0.4)]
        c = acc.resolution(few, 10.0, 1.0)[0]
        self.assertEqual((c["settings"], c["replicas"]), (2, 3))
        self.assertAlmostEqual(c["combined"], 2 * 1.25 / 100)


class TestReplicas(unittest.TestCase):
    def test_a_further_replica_shears_on_from_the_one_before_and_its_settings_run_from_it(self):
        from types import SimpleNamespace
        acc = load_driver()
        plan = acc.make_plan("reduced")
        name = plan.points[0].name
        plan.replicas = {name: 3}
        with tempfile.TemporaryDirectory() as tmp:
            args = SimpleNamespace(out=tmp, backend="cpu", densus="densus", threads=1)
            jobs, _ = acc.plan_jobs(plan, args, set(acc.BASELINE) | {"solver.precision"})
            one = [j for j in jobs if j.point.name == plan.points[1].name]
            mine = [j for j in jobs if j.point.name == name]
            self.assertEqual(len(mine), 3 * len(one))  # three starts and three of every setting
            starts = {j.replica: j for j in mine if j.setting is None}
            self.assertEqual(sorted(starts), [1, 2, 3])
            self.assertEqual(starts[2].out, Path(tmp) / f"{name}_r2" / "start")
            self.assertEqual(starts[2].after, [starts[1]])
            self.assertIn(f'particles.configuration="{Path(tmp) / name / "start" / "final.conf"}"', starts[2].argv)
            self.assertIn(f'particles.configuration="{Path(tmp) / (name + "_r2") / "start" / "final.conf"}"',
                          starts[3].argv)
            self.assertFalse(any(a.startswith("particles.configuration") for a in starts[1].argv))
            ref3 = next(j for j in mine if j.replica == 3 and j.setting and j.setting.label == "reference")
            self.assertEqual(ref3.after, [starts[3]])
            self.assertIn(f'particles.configuration="{starts[3].out / "final.conf"}"', ref3.argv)

    @staticmethod
    def full_plan_jobs():
        """The full plan's jobs on the GPU backend, with every scene key the plan uses."""
        from types import SimpleNamespace
        acc = load_driver()
        plan = acc.make_plan("full")
        with tempfile.TemporaryDirectory() as tmp:
            args = SimpleNamespace(out=tmp, backend="cuda", densus="densus", threads=1)
            jobs, _ = acc.plan_jobs(plan, args, set(acc.BASELINE) | {"solver.precision"})
        return acc, plan, jobs

    def test_further_starts_of_a_point_with_a_replica_list_run_that_list(self):
        acc, plan, jobs = self.full_plan_jobs()
        name = "sphere_phi0.56_tau30"
        self.assertIn(name, plan.replica_settings)
        by_replica = {}
        for j in jobs:
            if j.point.name == name and j.setting:
                by_replica.setdefault(j.replica, set()).add(j.setting.label)
        self.assertEqual(sorted(by_replica), list(range(1, plan.replicas[name] + 1)))
        sphere_cheaper = {s.label for s in acc.all_settings(plan, None)
                          if s.label in acc.CHEAPER_SETTINGS and not s.dimer_only}
        self.assertIn("tol=1e-08", by_replica[1])  # the first start runs the whole list
        self.assertEqual(len(by_replica[1]), len([s for s in acc.all_settings(plan, None) if not s.dimer_only]))
        for k in range(2, plan.replicas[name] + 1):
            self.assertEqual(by_replica[k], {"reference", "baseline", *sphere_cheaper})
        # another point's replicas keep the whole list
        other = {j.setting.label for j in jobs if j.point.name == "sphere_phi0.56_tau3" and j.replica == 2 and j.setting}
        self.assertEqual(other, by_replica[1])
        # the combined check runs in every start, the shorter list's too
        with_candidate = acc.settings_of(plan, {"solver.tolerance": 1e-3}, name, replica=2)
        self.assertIn("candidate", [x.label for x in with_candidate])

    def test_the_dimers_further_starts_run_each_label_of_their_list(self):
        # A label that names no setting would drop its runs without a word: every one runs.
        acc, plan, jobs = self.full_plan_jobs()
        for name in ("dimer_phi0.50_tau1", "dimer_phi0.50_tau100", "dimer2_phi0.50_tau1"):
            self.assertIs(plan.replica_settings[name], acc.DIMER_REPLICA_SETTINGS)
            for k in range(2, plan.replicas[name] + 1):
                labels = {j.setting.label for j in jobs if j.point.name == name and j.replica == k and j.setting}
                self.assertEqual(labels, {"reference", "baseline", *acc.DIMER_REPLICA_SETTINGS}, (name, k))

    def test_a_dear_point_runs_only_the_cheaper_settings_for_its_own_strain(self):
        acc, plan, jobs = self.full_plan_jobs()
        dear = "dimer2_phi0.50_tau100"
        self.assertIn(dear, plan.dear)
        labels = {p: {j.setting.label for j in jobs if j.point.name == p and j.setting}
                  for p in (dear, "dimer2_phi0.50_tau1")}
        # The full list at its neighbour; here the reference, the baseline and the twelve cheaper ones.
        self.assertEqual(len(labels["dimer2_phi0.50_tau1"]), 25)
        self.assertEqual(labels[dear], {"reference", "baseline", *acc.CHEAPER_SETTINGS})
        self.assertTrue(all(label in labels["dimer2_phi0.50_tau1"] for label in acc.CHEAPER_SETTINGS))
        ref = next(j for j in jobs if j.point.name == dear and j.setting and j.setting.label == "reference")
        other = next(j for j in jobs if j.point.name == "dimer2_phi0.50_tau1" and j.setting
                     and j.setting.label == "reference")
        for j in (ref, other):  # the same reference
            self.assertIn("integrator.epsilon=0.00025", j.argv)
            self.assertIn("solver.tolerance=1e-10", j.argv)
        # Five strain units of every run there, ten at its neighbour; the starts alike.
        self.assertIn("integrator.end_strain=5.0", ref.argv)
        self.assertIn("integrator.end_strain=10.0", other.argv)
        self.assertEqual(acc.strain_at(plan, dear), 5.0)
        self.assertEqual(acc.strain_at(plan, "dimer2_phi0.50_tau1"), plan.strain)
        # The bond dashpot at the dimer points only, and t_D = 0 in every other dimer run.
        dashpot = next(j for j in jobs if j.point.name == "dimer2_phi0.50_tau1" and j.setting
                       and j.setting.label == "t_D=0.001")
        self.assertIn("dimer.relaxation_time=0.001", dashpot.argv)
        self.assertIn("dimer.relaxation_time=0.0", other.argv)
        self.assertFalse(any(j.setting and j.setting.knob == "dimer_dashpot" for j in jobs
                             if j.point.shape == "sphere"))
        self.assertFalse(any("dimer.relaxation_time" in a for j in jobs if j.point.shape == "sphere"
                             for a in j.argv))
        # Every setting kept here is cheaper than the baseline by its epsilon or its knob.
        self.assertFalse({"tol=1e-08", "eps=0.0005", "warm_start=off", "resistance=recompute"} & labels[dear])

    def test_an_export_removes_a_dropped_setting_that_never_started_and_keeps_one_that_ran(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            point = Path(tmp) / "dimer2_phi0.50_tau100"
            kept, never, ran = point / "baseline", point / "tol_1e-08", point / "h_lub_0.05"
            for d in (kept, never, ran, point / "start"):
                d.mkdir(parents=True)
                (d / "scene.toml").write_text("# scene\n")
            (ran / "summary.json").write_text("{}")
            (point / "tol_1e-08.log").write_text("a log beside the folders is not a run folder")
            p = acc.Point("dimer", 0.5, 100, 2.0)
            start = acc.Job(p, None, point / "start", [])
            jobs = [start, acc.Job(p, acc.Setting("baseline", "baseline", {}), kept, [], [start])]
            said = []
            self.assertEqual(acc.unplanned_run_dirs(jobs), [ran, never])
            acc.remove_unplanned_run_dirs(jobs, said.append)
            self.assertFalse(never.exists())
            self.assertTrue((ran / "summary.json").exists())
            self.assertTrue((kept / "scene.toml").exists() and (point / "tol_1e-08.log").exists())
            self.assertEqual([line.split()[1] for line in said], ["kept", "removed"])

    def test_an_export_does_not_rewrite_the_scene_of_a_started_run(self):
        acc = load_driver()
        with tempfile.TemporaryDirectory() as tmp:
            run = Path(tmp) / "reference"
            run.mkdir()
            (run / "scene.toml").write_text("epsilon = 5e-4\n")
            acc.refuse_changed_scene_of_started_run(run, "epsilon = 2.5e-4\n")  # not started: rewritten
            (run / "checkpoint.bin").write_bytes(b"\0")
            acc.refuse_changed_scene_of_started_run(run, "epsilon = 5e-4\n")  # the same scene: fine
            with self.assertRaises(SystemExit) as e:
                acc.refuse_changed_scene_of_started_run(run, "epsilon = 2.5e-4\n")
            self.assertIn("remove the folder", str(e.exception))

    def test_replicas_merge_by_their_measured_strain_and_compare_over_those_both_have(self):
        acc = load_driver()

        def rep(mean, err, records, conv=1):
            strain = np.linspace(1.0, 10.0, records)
            return {"steps_per_strain": 100.0, "eta_r_mean": mean, "eta_r_err": err, "eta_r_converged": conv,
                    "_series": {"eta_r": (strain, mean + 0.0 * strain)}}
        one = rep(10.0, 0.3, 100)
        self.assertEqual(acc.merge_replicas({1: one})["eta_r_err"], 0.3)  # one replica: its own row
        merged = acc.merge_replicas({1: one, 2: rep(13.0, 0.6, 200, conv=0), 3: None})
        self.assertEqual(merged["replicas"], 2)
        self.assertAlmostEqual(merged["eta_r_mean"], (10.0 + 2 * 13.0) / 3)
        self.assertAlmostEqual(merged["eta_r_err"], math.sqrt((0.3 / 3) ** 2 + (2 * 0.6 / 3) ** 2))
        self.assertEqual(merged["eta_r_converged"], 0)
        self.assertEqual(merged["steps_per_strain"], 100.0)
        # compared over the reference's replicas only
        self.assertEqual(acc.merge_replicas({1: one, 2: rep(13.0, 0.6, 200)}, keep={1})["eta_r_mean"], 10.0)
        self.assertIsNone(acc.merge_replicas({2: rep(13.0, 0.6, 200)}, keep={1}))
        # an observable that only a later replica recorded comes from that replica alone
        later = dict(rep(13.0, 0.6, 200), mu_M_mean=0.4, mu_M_err=0.01, mu_M_converged=1)
        later["_series"] = dict(later["_series"], mu_M=(np.linspace(1, 10, 200), np.full(200, 0.4)))
        merged = acc.merge_replicas({1: one, 2: later})
        self.assertEqual((merged["mu_M_mean"], merged["mu_M_err"]), (0.4, 0.01))
        self.assertAlmostEqual(merged["eta_r_mean"], (10.0 + 2 * 13.0) / 3)


    def test_a_setting_of_one_start_meets_the_reference_of_that_start(self):
        # The reference ran from three starts whose means spread (10, 13, 16); a setting ran from
        # the first alone, 0.2 above that start's reference record by record. Against the
        # reference of all three starts it would read -2.8 and its paired error (of the pair of
        # the first start, 0.2 apart) would call that an effect; over the starts both have, the
        # difference is the pair's 0.2, within its errors.
        acc = load_driver()
        rng = np.random.default_rng(3)
        strain = np.linspace(1.0, 10.0, 451)

        def rep(series, err):
            return {"eta_r_mean": float(series.mean()), "eta_r_err": err, "eta_r_converged": 1,
                    "_series": {"eta_r": (strain, series)}}
        base = [m + rng.normal(0.0, 1.0, strain.size) for m in (10.0, 13.0, 16.0)]
        ref_reps = {k + 1: rep(x, 0.5) for k, x in enumerate(base)}
        setting = acc.merge_replicas({1: rep(base[0] + 0.2 + rng.normal(0.0, 0.05, strain.size), 0.5)},
                                     keep=set(ref_reps))
        out = acc.compare_to_reference(setting, ref_reps)
        self.assertAlmostEqual(out["eta_r_diff"], setting["eta_r_mean"] - ref_reps[1]["eta_r_mean"])
        self.assertAlmostEqual(out["eta_r_diff"], 0.2, delta=0.02)
        self.assertAlmostEqual(out["eta_r_comb_err"], math.hypot(0.5, 0.5))
        self.assertLess(out["eta_r_paired_err"], 0.02)  # the pair shares its start's noise
        self.assertEqual(out["eta_r_verdict"], "noise")
        self.assertEqual(out["eta_r_paired_verdict"], "effect")  # 0.2 is resolved by the pair
        # a setting of every start meets the reference of every start
        every = acc.merge_replicas({k: rep(x + 0.2, 0.5) for k, x in zip(ref_reps, base)}, keep=set(ref_reps))
        out = acc.compare_to_reference(every, ref_reps)
        self.assertAlmostEqual(out["eta_r_diff"], 0.2)
        self.assertAlmostEqual(out["eta_r_comb_err"], math.hypot(every["eta_r_err"], every["eta_r_err"]))
        # the reference against itself
        ref = acc.merge_replicas(ref_reps)
        out = acc.compare_to_reference(ref, ref_reps, is_reference=True)
        self.assertEqual((out["eta_r_diff"], out["eta_r_paired_err"], out["eta_r_verdict"]), (0.0, 0.0, "reference"))


class TestReplicasOption(unittest.TestCase):
    def test_replicas_name_points_of_the_plan_and_whole_counts(self):
        acc = load_driver()
        points = ["sphere_phi0.45_tau1", "dimer_phi0.45_tau1"]
        self.assertEqual(acc.parse_replicas("sphere_phi0.45_tau1=3, dimer_phi0.45_tau1=1", points),
                         {"sphere_phi0.45_tau1": 3, "dimer_phi0.45_tau1": 1})
        self.assertEqual(acc.parse_replicas("", points), {})
        for bad, says in (("sphere_phi0.45_tau1", "NAME=K"), ("sphere_phi0.56_tau1=2", "not a point"),
                          ("sphere_phi0.45_tau1=0", "at least 1"), ("sphere_phi0.45_tau1=1.5", "whole number")):
            with self.assertRaises(ValueError) as caught:
                acc.parse_replicas(bad, points)
            self.assertIn(says, str(caught.exception))


class TestPoolOrder(unittest.TestCase):
    def test_the_critical_path_first_then_whole_points_cheapest_first_spheres_before_dimers(self):
        from types import SimpleNamespace
        acc = load_driver()
        cheap, mid, dear = (acc.Point("sphere", 0.45, 1.0), acc.Point("dimer", 0.5, 1.0),
                            acc.Point("dimer", 0.5, 100.0, 2.0))
        slow = acc.Point("sphere", 0.56, 3.0)  # a sphere point dearer than the cheaper dimer one
        expected = {}

        def job(point, label, n):
            j = SimpleNamespace(point=point, label=label)
            expected[id(j)] = n
            return j
        jobs = [job(dear, "reference", 400), job(dear, "eps=5e-4", 200), job(dear, "baseline", 100),
                job(dear, "tol", 100), job(dear, "delta", 90), job(mid, "reference", 40), job(mid, "baseline", 10),
                job(cheap, "reference", 8), job(cheap, "baseline", 2), job(cheap, "tol", 2),
                job(slow, "reference", 60), job(slow, "baseline", 15)]
        order = [(j.point, j.label) for j in acc.pool_order(jobs, lambda j: expected[id(j)])]
        # 400 and 200 exceed 1.5 x the dearest point's median run (100): they start at once
        self.assertEqual(order[:2], [(dear, "reference"), (dear, "eps=5e-4")])
        # then whole points by what is left of them, cheapest first, longest run first within,
        # the spheres' (75 left at the slow one) before the dimers' (50 at mid)
        self.assertEqual(order[2:], [(cheap, "reference"), (cheap, "baseline"), (cheap, "tol"),
                                     (slow, "reference"), (slow, "baseline"),
                                     (mid, "reference"), (mid, "baseline"), (dear, "baseline"), (dear, "tol"),
                                     (dear, "delta")])
        self.assertEqual(acc.pool_order([], lambda j: 0), [])
