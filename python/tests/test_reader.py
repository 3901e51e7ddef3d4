"""The reader on small synthetic files in the documented layout, and on the real runs if present."""

import tempfile
import unittest
from pathlib import Path

import numpy as np

from densus_analysis.reader import ETA_F, h5py, load_run, normal_stress_ratio, scene_value
from synthetic import write_run

REPO = Path(__file__).resolve().parents[2]
REAL_RUNS = [REPO / "runs" / "phi050_tau1", REPO / "runs" / "phi050_tau10"]


class TestSyntheticRun(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name) / "run"
        summary = {"info": {"status": "completed"}, "values": {"steps": 20000}}
        self.scalars, self.stress, self.steps = write_run(
            self.dir, n_records=120, phi=0.55, value=10.0, summary=summary
        )

    def tearDown(self):
        self.tmp.cleanup()

    def test_observables_and_stress(self):
        run = load_run(self.dir)
        self.assertEqual(run.n_records, 120)
        np.testing.assert_array_equal(run.step, self.steps)
        np.testing.assert_array_equal(run.time, self.scalars["time"][0])
        for name, (value, _) in self.scalars.items():
            np.testing.assert_array_equal(run.observables[name], value, err_msg=name)
        self.assertEqual(run.observables["contacts"].dtype, np.int32)
        self.assertEqual(set(run.stress), set(self.stress))
        self.assertEqual(run.stress["total"].shape, (120, 6))
        np.testing.assert_array_equal(run.stress_component("total", "xy"),
                                      self.stress["total"][:, 3])
        np.testing.assert_array_equal(run.strain, self.scalars["strain"][0])
        self.assertEqual(run.units["shear_rate"], "1/t0")
        self.assertEqual(run.units["stress/total"], "F0/a^2")
        self.assertEqual(run.path, self.dir)

    def test_scene_and_summary(self):
        run = load_run(self.dir / "trajectory.h5")  # the file itself works too
        self.assertEqual(run.scene["particles"]["phi"], 0.55)
        self.assertEqual(run.scene_value("control.mode"), "stress")
        self.assertEqual(run.scene_value("contact.friction"), 0.5)
        self.assertEqual(run.scene_value("particles.count"), 500)
        self.assertIsNone(run.scene_value("particles.nothing"))
        self.assertEqual(scene_value({"a": {"b": 1}}, "a.b.c", "x"), "x")
        self.assertIn("[particles]", run.scene_toml)
        self.assertEqual(run.status, "completed")
        self.assertEqual(run.summary["values"]["steps"], 20000)

    def test_normal_stress_ratio(self):
        run = load_run(self.dir)
        np.testing.assert_allclose(normal_stress_ratio(run, "N1"), self.scalars["N1_eta"][0])
        del run.observables["N2_eta"]  # an older file: computed from N2 and the shear rate
        np.testing.assert_allclose(normal_stress_ratio(run, "N2"), self.scalars["N2_eta"][0],
                                   rtol=1e-12)


class TestRunInProgress(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.root = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def test_records_are_cut_to_the_shortest_observable(self):
        # the writer has appended the next record to strain and eta_r only
        write_run(self.root, n_records=50, extra_records={"strain": 1, "eta_r": 1})
        run = load_run(self.root)
        self.assertEqual(run.n_records, 50)
        lengths = {len(v) for v in run.observables.values()}
        lengths |= {len(v) for v in run.stress.values()}
        self.assertEqual(lengths, {50})
        self.assertIsNone(run.summary)
        self.assertEqual(run.status, "unknown")

    def test_file_without_records_or_parameters(self):
        with h5py.File(self.root / "trajectory.h5", "w") as f:
            f.create_group("h5md")
        run = load_run(self.root)
        self.assertEqual(run.n_records, 0)
        self.assertEqual(run.scene, {})
        self.assertEqual(run.observables, {})

    def test_no_scene(self):
        write_run(self.root, n_records=10, scene=False)
        run = load_run(self.root)
        self.assertEqual(run.scene, {})
        self.assertEqual(run.n_records, 10)

    def test_missing_file(self):
        with self.assertRaises(FileNotFoundError):
            load_run(self.root / "nothing")

    def test_unreadable_and_foreign_files_are_errors_naming_the_file(self):
        path = self.root / "trajectory.h5"
        path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))  # a signature, then nothing
        with self.assertRaisesRegex(OSError, f"^{path}: not a readable densus trajectory"):
            load_run(self.root, retries=0)
        with h5py.File(path, "w") as f:  # HDF5, but not H5MD: not written by densus
            f["positions"] = np.zeros(3)
        with self.assertRaisesRegex(OSError, "no /h5md group"):
            load_run(self.root, retries=0)
        other = self.root / "copy.h5"  # a run is its directory, whatever its file is called
        other.write_bytes(b"")
        with self.assertRaisesRegex(ValueError, "not a run directory"):
            load_run(other)

    def test_series_with_their_own_cadence(self):
        write_run(self.root, n_records=40)
        with h5py.File(self.root / "trajectory.h5", "a") as f:
            order = f["observables"].create_group("order")
            lam = order.create_group("lambda1")
            lam["step"] = np.array([100, 2000, 4000], dtype=np.int64)
            lam["time"] = np.array([0.1, 2.0, 4.0])
            lam["value"] = np.array([0.01, 0.2, 0.3])
            lam["value"].attrs["unit"] = "1"
            hist = order.create_group("histogram")
            hist["step"] = np.array([100, 2000], dtype=np.int64)
            hist["time"] = np.array([0.1, 2.0, 4.0])  # one more: being appended
            hist["value"] = np.ones((2, 4))
            order.create_group("partial")["value"] = np.zeros(2)  # being created
        run = load_run(self.root)
        self.assertEqual(run.n_records, 40)  # not cut to the shorter series
        self.assertEqual(set(run.series), {"order/lambda1", "order/histogram"})
        np.testing.assert_array_equal(run.series["order/lambda1"].value, [0.01, 0.2, 0.3])
        self.assertEqual(run.series["order/lambda1"].unit, "1")
        self.assertEqual(run.series["order/histogram"].value.shape, (2, 4))
        self.assertEqual(run.series["order/histogram"].time.shape, (2,))
        self.assertNotIn("order/lambda1", run.observables)

    def test_misaligned_steps_are_an_error(self):
        write_run(self.root, n_records=10)
        with h5py.File(self.root / "trajectory.h5", "a") as f:
            f["observables/eta_r/step"][3] = 12345
        with self.assertRaisesRegex(ValueError, "eta_r/step"):
            load_run(self.root)

    def test_wrong_component_order_is_an_error(self):
        write_run(self.root, n_records=10)
        with h5py.File(self.root / "trajectory.h5", "a") as f:
            f["observables/stress/total/value"].attrs["components"] = "xx xy xz yy yz zz"
        with self.assertRaisesRegex(ValueError, "components"):
            load_run(self.root)


@unittest.skipUnless(all((d / "trajectory.h5").is_file() for d in REAL_RUNS),
                     "real runs not present under runs/")
class TestRealRuns(unittest.TestCase):
    """The simulator's own files: layout and the relations of docs/output.md between them."""

    def test_layout_and_relations(self):
        for run_dir in REAL_RUNS:
            with self.subTest(run=run_dir.name):
                run = load_run(run_dir)
                self.assertGreater(run.n_records, 1)
                self.assertTrue(np.all(np.diff(run.step) > 0))
                self.assertTrue(np.all(np.diff(run.strain) > 0))
                self.assertEqual(run.scene_value("particles.phi"), 0.5)
                self.assertIn(run.scene_value("control.mode"), ("stress", "rate"))
                o, total = run.observables, run.stress["total"]
                gdot, xy = o["shear_rate"], total[:, 3]
                pressure = -total[:, :3].sum(axis=1) / 3
                close = dict(rtol=1e-9, atol=0)
                np.testing.assert_allclose(o["eta_r"], xy / (ETA_F * gdot), **close)
                np.testing.assert_allclose(o["pressure"], pressure, **close)
                np.testing.assert_allclose(o["mu_M"], xy / pressure, **close)
                np.testing.assert_allclose(o["J"], ETA_F * gdot / pressure, **close)
                np.testing.assert_allclose(o["N1"], total[:, 0] - total[:, 1], **close)
                np.testing.assert_allclose(o["N2_eta"], (total[:, 1] - total[:, 2]) / (ETA_F * gdot),
                                           **close)
                parts = sum(v for k, v in run.stress.items() if k != "total")
                np.testing.assert_allclose(parts, total, rtol=0, atol=1e-12 * np.abs(total).max())
                np.testing.assert_allclose(o["time"], run.time, **close)
                if run.scene_value("control.mode") == "stress":
                    # Sigma_xy = tau = value * sigma_r, sigma_r = 1/(6 pi) in code units
                    tau = run.scene_value("control.value") * ETA_F
                    np.testing.assert_allclose(xy, tau, rtol=1e-6)


if __name__ == "__main__":
    unittest.main()
