// Throughput against N (bench/accuracy.py --scaling): for each particle number, a
// freshly relaxed random state of the scene is stepped (warm-up, then timed steps) through the
// same Stepper as a run, on any backend. Reports wall and process CPU time per step, CG
// iterations per solve, steps and time per strain unit. On a shared machine the CPU time of a
// one-thread run is the robust number (it does not count the time the process waited for a
// core); on a GPU the wall time is the one that counts.
#include <CLI/CLI.hpp>
#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>

#include "backends/registry.hpp"
#include "core/initial_state.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"

using namespace densus;

namespace {

double wallNow() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double cpuNow() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"densus time per step against N"};
  std::string scenePath;
  std::vector<std::string> overrides;
  std::vector<long> sizes{1000, 10000};
  int threads = 1, warmup = 5, steps = 20;
  long stepBudget = 0;
  bool csv = false;
  app.add_option("scene", scenePath, "scene file")->required();
  app.add_option("--set", overrides, "scene overrides key=value");
  app.add_option("--sizes", sizes, "particle numbers (particles.count)")->delimiter(',');
  app.add_option("--threads", threads, "OpenMP threads");
  app.add_option("--warmup", warmup, "warm-up steps at the smallest N");
  app.add_option("--steps", steps, "timed steps at the smallest N");
  app.add_option("--particle-steps", stepBudget,
                 "if > 0: timed steps = max(3, particle-steps / N), warm-up = max(2, steps / 3)");
  app.add_flag("--csv", csv, "CSV instead of Markdown");
  CLI11_PARSE(app, argc, argv);
  try {
    omp_set_num_threads(threads);
    if (csv)
      std::printf("N,threads,warmup,steps,setup_seconds,wall_ms_per_step,cpu_ms_per_step,cg_iterations_per_solve,"
                  "steps_per_strain,wall_seconds_per_strain,cpu_seconds_per_strain\n");
    else
      std::printf("| N | warm-up + timed steps | set-up (s) | wall ms/step | CPU ms/step | CG it. per solve | "
                  "steps per strain | wall s per strain |\n|---|---|---|---|---|---|---|---|\n");
    for (long n : sizes) {
      std::vector<std::string> o = overrides;
      o.push_back("particles.count=" + std::to_string(n));
      const Scene scene = loadScene(scenePath, o);
      int timed = steps, warm = warmup;
      if (stepBudget > 0) {
        timed = static_cast<int>(std::max<long>(3, stepBudget / n));
        warm = std::max(2, timed / 3);
      }
      const double s0 = wallNow();
      const SimulationState start = initialState(scene);
      std::unique_ptr<Backend> backend = makeBackend(scene.backend.name);
      backend->configure(physicsFromScene(scene));
      backend->upload(start);
      backend->updatePairs(true);
      Stepper stepper(*backend, controlFromScene(scene));
      const double setup = wallNow() - s0;
      double iterations = 0, strain = 0;
      for (int k = 0; k < warm; ++k) stepper.step(1e9, "warm-up step " + std::to_string(k));
      const double w0 = wallNow(), c0 = cpuNow();
      for (int k = 0; k < timed; ++k) {
        const StepResult r = stepper.step(1e9, "step " + std::to_string(k));
        iterations += r.cgIterations;
        strain += r.strainIncrement;
      }
      const double wall = wallNow() - w0, cpu = cpuNow() - c0;
      const double perStrain = timed / std::fabs(strain);
      if (csv)
        std::printf("%ld,%d,%d,%d,%.3f,%.4f,%.4f,%.2f,%.1f,%.4g,%.4g\n", n, threads, warm, timed, setup,
                    1e3 * wall / timed, 1e3 * cpu / timed, iterations / (2.0 * timed), perStrain,
                    wall / std::fabs(strain), cpu / std::fabs(strain));
      else
        std::printf("| %ld | %d + %d | %.1f | %.2f | %.2f | %.1f | %.0f | %.4g |\n", n, warm, timed, setup,
                    1e3 * wall / timed, 1e3 * cpu / timed, iterations / (2.0 * timed), perStrain,
                    wall / std::fabs(strain));
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_scaling: %s\n", e.what());
    return 1;
  }
  return 0;
}
