"""bench/paper_size_repeats.py: two runs are one realisation when their resolved scenes agree in
everything but where they ran and what they wrote; the seed, the physics and the integrator's
knobs all count."""

import unittest

from bench_scripts import load_bench_script


RESOLVED = """# densus scene, every field resolved (docs/scenes.md)

[particles]
count = 1000
phi = 0.54
seed = 1

[integrator]
epsilon = 0.001
end_strain = 10.0

[output]
interval = 0.05

[backend]
name = "cuda"
threads = 0
"""


def load():
    return load_bench_script("paper_size_repeats.py", "paper_size_repeats")


class TestRealisation(unittest.TestCase):
    def setUp(self):
        self.m = load()
        self.gpu = self.m.parse_resolved(RESOLVED)

    def variant(self, old, new):
        return self.m.parse_resolved(RESOLVED.replace(old, new))

    def test_parse_reads_tables_and_fields(self):
        self.assertEqual(self.gpu[("particles", "phi")], "0.54")
        self.assertEqual(self.gpu[("backend", "name")], '"cuda"')
        self.assertEqual(len(self.gpu), 8)

    def test_backend_output_and_end_strain_do_not_make_another_realisation(self):
        cpu = self.variant('name = "cuda"\nthreads = 0', 'name = "cpu"\nthreads = 1')
        cpu = {**cpu, ("output", "interval"): "0.02", ("integrator", "end_strain"): "20.0"}
        self.assertEqual(self.m.identity(cpu), self.m.identity(self.gpu))

    def test_seed_physics_and_step_do(self):
        for old, new in (("seed = 1", "seed = 2"), ("phi = 0.54", "phi = 0.56"),
                         ("epsilon = 0.001", "epsilon = 0.0005")):
            with self.subTest(new):
                self.assertNotEqual(self.m.identity(self.variant(old, new)), self.m.identity(self.gpu))


if __name__ == "__main__":
    unittest.main()
