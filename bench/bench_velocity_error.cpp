// Per-step velocity error of the solver settings (bench/accuracy.py): for each CG
// tolerance, a run of the scene as it is (warm start, operator storage, precision as the scene
// says) is advanced; every `every` steps its production solve at the current configuration
// (warm-started from the previous solution, as the next step's predictor would be) is compared
// with a cold solve at tolerance 1e-12 of the same configuration by a second backend instance
// built from the reference settings (--reference-set, e.g. solver.precision="double"), uploaded
// from the production instance's state:
//
//     error = || V - V_ref || / || V_ref ||,   V = gamma_dot X0 + X1 (all 6N non-affine velocities)
//
// Like bench_throughput's --tolerances study, but for any backend and with the reference on
// its own instance, so that a reduced-precision operator is measured against double.
// Spheres and spring dimers (rigid dimers solve for body velocities: not supported here).
#include <CLI/CLI.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "backends/cpu/cpu_backend.hpp"
#include "backends/registry.hpp"
#ifdef DENSUS_HAVE_CUDA
#include "backends/cuda/cuda_backend.hpp"
#endif
#include "core/initial_state.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"

using namespace densus;

namespace {

// The solution vector X in the state's particle order: 12 values per particle (column 0, the
// rate-proportional problem, then column 1), whatever the backend's own storage order.
std::vector<double> solutionOf(Backend& backend, std::size_t n) {
  std::vector<double> stored;
  std::vector<std::size_t> slot(n);
  if (auto* c = dynamic_cast<cpu::CpuBackend*>(&backend)) {
    stored = c->vector(SolverVector::X);
    for (std::size_t p = 0; p < n; ++p) slot[p] = c->slot(p);
  }
#ifdef DENSUS_HAVE_CUDA
  else if (auto* g = dynamic_cast<cuda::CudaBackend*>(&backend)) {
    stored = g->readVector(SolverVector::X);
    for (std::size_t p = 0; p < n; ++p) slot[p] = g->slot(p);
  }
#endif
  else {
    throw std::runtime_error("bench_velocity_error: backend " + backend.name() + " exposes no solution vector");
  }
  if (stored.size() < 12 * n) throw std::runtime_error("bench_velocity_error: solution vector too short");
  std::vector<double> x(12 * n);
  for (std::size_t p = 0; p < n; ++p)
    std::copy(stored.begin() + 12 * slot[p], stored.begin() + 12 * slot[p] + 12, x.begin() + 12 * p);
  return x;
}

std::vector<double> velocity(const std::vector<double>& x, double gammaDot) {
  std::vector<double> v(x.size() / 2);
  for (std::size_t p = 0; p < v.size() / 6; ++p)
    for (int c = 0; c < 6; ++c) v[p * 6 + c] = gammaDot * x[p * 12 + c] + x[p * 12 + 6 + c];
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct Instance {
  std::unique_ptr<Backend> backend;
  Instance(const Scene& scene, const SimulationState& state) : backend(makeBackend(scene.backend.name)) {
    backend->configure(physicsFromScene(scene));
    backend->upload(state);
    backend->updatePairs(true);
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"densus per-step velocity error of the CG settings against a cold 1e-12 solve"};
  std::string scenePath, configuration;
  std::vector<std::string> overrides, referenceOverrides;
  std::vector<double> tolerances{1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10};
  int threads = 1, warmup = 100, samples = 10, every = 20;
  double referenceTolerance = 1e-12;
  bool csv = false;
  app.add_option("scene", scenePath, "scene file")->required();
  app.add_option("--configuration", configuration, "start from this text configuration");
  app.add_option("--set", overrides, "scene overrides key=value (production and reference)");
  app.add_option("--reference-set", referenceOverrides,
                 "further overrides of the reference solve only, e.g. solver.precision=\"double\"");
  app.add_option("--tolerances", tolerances, "CG tolerances of the production solve")->delimiter(',');
  app.add_option("--reference-tolerance", referenceTolerance, "tolerance of the cold reference solve");
  app.add_option("--threads", threads, "OpenMP threads");
  app.add_option("--warmup", warmup, "steps before the first sample");
  app.add_option("--samples", samples, "samples per tolerance");
  app.add_option("--every", every, "steps between samples");
  app.add_flag("--csv", csv, "CSV (tolerance,cg_iterations_per_solve,median,max) instead of Markdown");
  CLI11_PARSE(app, argc, argv);

  try {
    omp_set_num_threads(threads);
    if (!configuration.empty()) overrides.push_back("particles.configuration=\"" + configuration + "\"");
    const Scene base = loadScene(scenePath, overrides);
    if (base.particles.shape == "dimer" && base.dimer.bond == "rigid")
      throw std::runtime_error("rigid dimers solve for body velocities: not supported");
    std::vector<std::string> refOverrides = overrides;
    refOverrides.insert(refOverrides.end(), referenceOverrides.begin(), referenceOverrides.end());
    Scene refScene = loadScene(scenePath, refOverrides);
    refScene.solver.warm_start = false;
    refScene.solver.tolerance = referenceTolerance;
    const SimulationState start = initialState(base);
    const std::size_t n = start.size();
    std::printf("# backend %s (reference %s), N = %zu, %s, phi = %g, %s = %g, epsilon = %g, warm start %s, %s "
                "operator; %d warm-up steps, %d samples %d steps apart; reference: cold, tolerance %g\n",
                base.backend.name.c_str(), refScene.backend.name.c_str(), n, base.particles.shape.c_str(),
                base.particles.phi, base.control.mode.c_str(), base.control.value, base.integrator.epsilon,
                base.solver.warm_start ? "on" : "off", base.solver.resistance.c_str(), warmup, samples, every,
                referenceTolerance);
    if (csv)
      std::printf("tolerance,cg_iterations_per_solve,median_relative_velocity_error,max_relative_velocity_error\n");
    else
      std::printf("\n| CG tolerance | CG iterations per solve | median relative velocity error | max |\n|---|---|---|---|\n");
    std::fflush(stdout);
    for (double tol : tolerances) {
      Scene scene = base;
      scene.solver.tolerance = tol;
      Instance run(scene, start);
      Stepper stepper(*run.backend, controlFromScene(scene));
      for (int k = 0; k < warmup; ++k) stepper.step(1e9, "warm-up step " + std::to_string(k));
      std::vector<double> errors;
      double iterations = 0;
      for (int s = 0; s < samples; ++s) {
        for (int k = 0; k < every; ++k) stepper.step(1e9, "step " + std::to_string(k));
        const Evaluation e = stepper.evaluate();
        iterations += e.cgIterations;
        const std::vector<double> v = velocity(solutionOf(*run.backend, n), e.gammaDot);
        SimulationState state = start;
        run.backend->download(state);
        Instance reference(refScene, state);
        Stepper tight(*reference.backend, controlFromScene(refScene));
        const Evaluation t = tight.evaluate();
        const std::vector<double> w = velocity(solutionOf(*reference.backend, n), t.gammaDot);
        double diff = 0, size = 0;
        for (std::size_t k = 0; k < v.size(); ++k) {
          diff += (v[k] - w[k]) * (v[k] - w[k]);
          size += w[k] * w[k];
        }
        errors.push_back(std::sqrt(diff / size));
      }
      const double mx = *std::max_element(errors.begin(), errors.end());
      if (csv)
        std::printf("%.0e,%.2f,%.3e,%.3e\n", tol, iterations / samples, median(errors), mx);
      else
        std::printf("| %.0e | %.1f | %.2e | %.2e |\n", tol, iterations / samples, median(errors), mx);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_velocity_error: %s\n", e.what());
    return 1;
  }
  return 0;
}
