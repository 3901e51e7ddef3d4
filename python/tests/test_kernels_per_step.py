"""bench/kernels_per_step.py: the kernels of a time step from two Nsight Compute runs that differ
in the number of steps. The set-up kernels cancel; names lose namespaces and template arguments;
durations in any of ncu's units add up in microseconds."""

import tempfile
import unittest
from pathlib import Path

from bench_scripts import load_bench_script


def load():
    return load_bench_script("kernels_per_step.py", "kernels_per_step")


HEADER = ('"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream","Block Size",'
          '"Grid Size","Device","CC","Section Name","Metric Name","Metric Unit","Metric Value"\n')


def ncu_csv(kernels):
    """kernels: [(name, unit, value)] in launch order, after ncu's own log lines."""
    rows = [f'"{i}","1","bench","h","{name}","1","7","(128, 1, 1)","(8, 1, 1)","0","9.0",'
            f'"Command line profiler metrics","gpu__time_duration.sum","{unit}","{value}"\n'
            for i, (name, unit, value) in enumerate(kernels)]
    return "==PROF== Connected to process 1\n==PROF== Profiling \"k\"\n" + HEADER + "".join(rows)


class TestKernelsPerStep(unittest.TestCase):
    def test_the_difference_of_two_runs_is_the_steps_launches(self):
        k = load()
        setup = [("void densus::cuda::buildCells(densus::cuda::ParticleView)", "usecond", "50")]
        step = [("void densus::cuda::(anonymous namespace)::clusterCgKernel<512u, true>(int)", "msecond", "0.5"),
                ("void densus::cuda::moveBodies(int)", "nsecond", "4,000"),
                ("void densus::cuda::moveBodies(int)", "ns", "4,000")]  # the newer ncu's spelling
        with tempfile.TemporaryDirectory() as tmp:
            a, b = Path(tmp) / "a.csv", Path(tmp) / "b.csv"
            a.write_text(ncu_csv(setup + step * 2))
            b.write_text(ncu_csv(setup + step * 4))
            rows = k.per_step(k.read_kernels(a), k.read_kernels(b), 2)
        self.assertEqual(set(rows), {"clusterCgKernel", "moveBodies"})  # set-up cancelled
        self.assertEqual(rows["clusterCgKernel"], (1.0, 500.0))
        self.assertEqual(rows["moveBodies"], (2.0, 8.0))
        text = k.table(rows, "rigid")
        self.assertIn("| **all** | **3** | **508.0** |", text)

    def test_a_file_without_the_table_is_an_error(self):
        k = load()
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "x.csv"
            p.write_text("==ERROR== profiling failed\n")
            with self.assertRaises(ValueError):
                k.read_kernels(p)


if __name__ == "__main__":
    unittest.main()
