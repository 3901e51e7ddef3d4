// Throughput of the CPU backend on one state point: time per step, CG iterations per solve,
// steps and seconds per strain unit, for several thread counts in one run (medians of repeats);
// and, with --tolerances, the velocity error of each CG tolerance against a 1e-12 solve.
// Performance is measured here, never asserted in tests (bench/RESULTS.md).
#include <CLI/CLI.hpp>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <condition_variable>
#include <exception>
#include <map>
#include <mutex>
#include <thread>
#include <sstream>

#include "backends/cpu/cpu_backend.hpp"
#include "backends/registry.hpp"
#include "core/host_threads.hpp"
#include "core/initial_state.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#ifdef DENSUS_HAVE_CUDA
#include "backends/cuda/cuda_backend.hpp"
#endif

using namespace densus;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Measurement {
  double secondsPerStep = 0, iterationsPerSolve = 0, stepsPerStrain = 0, secondsPerStrain = 0;
  double blocksPerParticle = 0;  // operator pair blocks (lubricated pairs + contacts) per particle
  double secondsPerIteration = 0;  // CG loop time over CG iterations (needs phase timing)
  std::map<std::string, PhaseCounter> phases;  // timed steps only
  int threads = 0;  // the threads it ran on (--threads 0: the runs' default choice)
};

// Phase counters accumulated between two snapshots.
std::map<std::string, PhaseCounter> phaseDifference(const std::map<std::string, PhaseCounter>& before,
                                                    const std::map<std::string, PhaseCounter>& after) {
  std::map<std::string, PhaseCounter> d;
  for (const auto& [name, c] : after) {
    PhaseCounter b;
    if (auto it = before.find(name); it != before.end()) b = it->second;
    d[name] = PhaseCounter{c.calls - b.calls, c.seconds - b.seconds};
  }
  return d;
}

// The CG loop's own time: one phase on the device loop, operator + vector phases on the host loop
// (the first operator application of each solve, for the start residual, is counted in).
double cgLoopSeconds(const std::map<std::string, PhaseCounter>& phases) {
  auto seconds = [&](const char* n) { auto it = phases.find(n); return it == phases.end() ? 0.0 : it->second.seconds; };
  const double loop = seconds("cg_loop");
  return loop > 0 ? loop : seconds("resistance_apply") + seconds("cg_vector");
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct Run {
  cpu::CpuBackend backend;
  Stepper stepper;
  Run(const Scene& scene, const SimulationState& start)
      : stepper(backend, controlFromScene(scene)) {
    backend.configure(physicsFromScene(scene));
    backend.upload(start);
    backend.updatePairs(true);
  }
  // Steps, returning (iterations, solves, strain).
  void advance(int steps, double& iterations, double& strain) {
    for (int k = 0; k < steps; ++k) {
      const StepResult r = stepper.step(1e9, "bench step " + std::to_string(k));
      iterations += r.cgIterations;
      strain += r.strainIncrement;
    }
  }
  std::vector<double> velocity(double gammaDot) {
    const auto& X = backend.vector(SolverVector::X);
    std::vector<double> v(X.size() / 2);
    for (std::size_t p = 0; p < v.size() / 6; ++p)
      for (int c = 0; c < 6; ++c) v[p * 6 + c] = gammaDot * X[p * 12 + c] + X[p * 12 + 6 + c];
    return v;
  }
};

// Any backend by name (scene.backend.name), through the same Stepper as a run.
// hostCgLoop: the CUDA backend's CG loop driven from the host (the loop before the device
// loop, kept for before/after measurements); ignored by other backends.
struct CudaModes {
  bool hostCgLoop = false, noPhaseTiming = false, noCgGraph = false;
  long cgClusterLimit = -1;  // -1: the backend's default
  std::vector<unsigned> cgClusterShape;  // threads, blocks, particles per block; empty: default
};

// A backend of the scene (CUDA modes applied) with the start uploaded and its pair list built.
std::unique_ptr<Backend> startedBackend(const Scene& scene, const SimulationState& start, const CudaModes& modes) {
  std::unique_ptr<Backend> backend = makeBackend(scene.backend.name);
#ifdef DENSUS_HAVE_CUDA
  if (auto* gpu = dynamic_cast<cuda::CudaBackend*>(backend.get())) {
    gpu->setDeviceLoop(!modes.hostCgLoop);
    gpu->setPhaseTiming(!modes.noPhaseTiming);
    gpu->setCgGraph(!modes.noCgGraph);
    if (modes.cgClusterLimit >= 0) gpu->setCgClusterLimit(static_cast<std::size_t>(modes.cgClusterLimit));
    if (modes.cgClusterShape.size() == 3)
      gpu->setCgClusterShape(modes.cgClusterShape[0], modes.cgClusterShape[1], modes.cgClusterShape[2]);
  }
#else
  (void)modes;
#endif
  backend->configure(physicsFromScene(scene));
  backend->upload(start);
  backend->updatePairs(true);
  return backend;
}

Measurement measure(const Scene& scene, const SimulationState& start, int threads, int warmup, int steps,
                    const CudaModes& modes) {
  if (threads == 0) {  // the runs' default: cores less the other running processes
    const ThreadChoice choice = defaultThreadCount();
    std::printf("# --threads 0: %d (%s)\n", choice.threads, choice.reason.c_str());
    threads = choice.threads;
  }
  omp_set_num_threads(threads);
  std::unique_ptr<Backend> backend = startedBackend(scene, start, modes);
  Stepper stepper(*backend, controlFromScene(scene));
  double iterations = 0, strain = 0;
  auto advance = [&](int count) {
    for (int k = 0; k < count; ++k) {
      const StepResult r = stepper.step(1e9, "bench step " + std::to_string(k));
      iterations += r.cgIterations;
      strain += r.strainIncrement;
    }
  };
  advance(warmup);
  iterations = 0;
  strain = 0;
  const auto phasesBefore = backend->counters().phases;
  const double t0 = now();
  advance(steps);
  const double seconds = now() - t0;
  Measurement m;
  m.threads = threads;
  m.phases = phaseDifference(phasesBefore, backend->counters().phases);
  m.secondsPerIteration = iterations > 0 ? cgLoopSeconds(m.phases) / iterations : 0.0;
  m.secondsPerStep = seconds / steps;
  m.iterationsPerSolve = iterations / (2.0 * steps);
  m.stepsPerStrain = steps / std::fabs(strain);
  m.secondsPerStrain = seconds / std::fabs(strain);
  const PairStatistics ps = backend->pairStatistics();
  m.blocksPerParticle = static_cast<double>(ps.lubricated + ps.contacts) / static_cast<double>(start.size());
  return m;
}

// Neighbour-list rebuilds a backend has made so far.
double neighbourSearches(Backend& backend) {
  const auto& phases = backend.counters().phases;
  const auto it = phases.find("neighbour_search");
  return it == phases.end() ? 0.0 : static_cast<double>(it->second.calls);
}

// Device allocations of every CUDA backend of this process so far (0 without CUDA): each one
// synchronises the whole card, all runs' streams.
std::size_t deviceAllocations() {
#ifdef DENSUS_HAVE_CUDA
  return cuda::deviceAllocations();
#else
  return 0;
#endif
}

// K independent runs of the same start in K host threads of this process, each with its own
// backend (on CUDA its own stream: kernels of different runs may overlap on the GPU, which
// separate processes without MPS cannot). All start timing together after their warm-up.
void measureConcurrent(const Scene& scene, const SimulationState& start, int runs, int threads,
                       int warmup, int steps, const CudaModes& modes) {
  std::vector<double> seconds(runs), strain(runs), rebuilds(runs);
  std::mutex mutex;
  std::condition_variable ready;
  int warmed = 0;
  double wallStart = 0;
  std::size_t allocationsStart = 0;
  auto body = [&](int r) {
    omp_set_num_threads(threads);
    std::unique_ptr<Backend> backend = startedBackend(scene, start, modes);
    Stepper stepper(*backend, controlFromScene(scene));
    for (int k = 0; k < warmup; ++k) stepper.step(1e9, "warm-up");
    {
      std::unique_lock<std::mutex> lock(mutex);
      if (++warmed == runs) {
        wallStart = now();
        allocationsStart = deviceAllocations();
        ready.notify_all();
      } else {
        ready.wait(lock, [&] { return warmed == runs; });
      }
    }
    const double t0 = now();
    const double rebuildsBefore = neighbourSearches(*backend);
    double s = 0;
    for (int k = 0; k < steps; ++k) s += stepper.step(1e9, "timed").strainIncrement;
    seconds[r] = now() - t0;
    strain[r] = std::fabs(s);
    rebuilds[r] = neighbourSearches(*backend) - rebuildsBefore;
  };
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(runs);
  for (int r = 0; r < runs; ++r)
    pool.emplace_back([&, r] {
      try {
        body(r);
      } catch (...) {
        errors[r] = std::current_exception();
        std::lock_guard<std::mutex> lock(mutex);
        if (++warmed == runs) ready.notify_all();  // let the others go on
      }
    });
  for (auto& t : pool) t.join();
  const double wall = now() - wallStart;
  const std::size_t allocations = deviceAllocations() - allocationsStart;
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  double totalStrain = 0;
  for (double s : strain) totalStrain += s;
  std::printf("| %d | %.2f | %.1f | %.0f | %.1f | %.1f | %zu |\n", runs, 1e3 * median(seconds) / steps,
              static_cast<double>(runs) * steps / wall, 3600.0 * totalStrain / wall,
              3600.0 * totalStrain / wall / runs, median(rebuilds), allocations);
  std::fflush(stdout);
}

// Relative velocity error of the production solve (warm-started, tolerance tol) against a cold
// 1e-12 solve at the same configuration, sampled after every `every` steps.
void toleranceStudy(Scene scene, const SimulationState& start, const std::vector<double>& tolerances,
                    int warmup, int samples, int every) {
  std::printf("\n| CG tolerance | CG iterations per solve | max relative velocity error | median |\n");
  std::printf("|---|---|---|---|\n");
  for (double tol : tolerances) {
    scene.solver.tolerance = tol;
    Run run(scene, start);
    double iterations = 0, strain = 0;
    run.advance(warmup, iterations, strain);
    ControlSettings tight = controlFromScene(scene);
    tight.cg.tolerance = 1e-12;
    tight.cg.warmStart = false;
    Stepper reference(run.backend, tight);
    std::vector<double> errors;
    double solveIterations = 0;
    for (int s = 0; s < samples; ++s) {
      run.advance(every, iterations, strain);
      const Evaluation e = run.stepper.evaluate();
      solveIterations += e.cgIterations;
      const std::vector<double> v = run.velocity(e.gammaDot);
      const std::vector<double> saved = run.backend.vector(SolverVector::X);
      const Evaluation t = reference.evaluate();
      const std::vector<double> w = run.velocity(t.gammaDot);
      run.backend.vector(SolverVector::X) = saved;  // keep the production warm start
      double diff = 0, size = 0;
      for (std::size_t k = 0; k < v.size(); ++k) {
        diff += (v[k] - w[k]) * (v[k] - w[k]);
        size += w[k] * w[k];
      }
      errors.push_back(std::sqrt(diff / size));
    }
    std::printf("| %.0e | %.1f | %.2e | %.2e |\n", tol, solveIterations / samples,
                *std::max_element(errors.begin(), errors.end()), median(errors));
    std::fflush(stdout);
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"densus throughput benchmark (CPU backend)"};
  std::string scenePath, configuration;
  std::vector<std::string> overrides;
  std::vector<int> threads{1, 2};
  std::vector<double> tolerances;
  int warmup = 100, steps = 400, repeat = 3, samples = 10, every = 20;
  CudaModes modes;
  bool printPhases = false;
  std::vector<int> concurrent;
  app.add_option("scene", scenePath, "scene file")->required();
  app.add_option("--configuration", configuration, "start from this text configuration");
  app.add_option("--set", overrides, "scene overrides key=value");
  app.add_option("--threads", threads, "thread counts to measure")->delimiter(',');
  app.add_option("--warmup", warmup, "steps before timing");
  app.add_option("--steps", steps, "timed steps");
  app.add_option("--repeat", repeat, "repeats (the median is reported)");
  app.add_option("--tolerances", tolerances, "CG tolerances for the velocity-error study")->delimiter(',');
  app.add_option("--samples", samples, "velocity-error samples per tolerance");
  app.add_flag("--host-cg-loop", modes.hostCgLoop, "CUDA: drive the CG loop from the host (before/after comparisons)");
  app.add_flag("--no-phase-timing", modes.noPhaseTiming, "CUDA: no stream synchronisation for phase times");
  app.add_flag("--no-cg-graph", modes.noCgGraph, "CUDA: launch the device loop's kernels one by one, not as a graph");
  app.add_option("--cg-cluster-limit", modes.cgClusterLimit,
                 "CUDA: largest N solved in one launch on a thread-block cluster (0: never)");
  app.add_option("--cg-cluster-shape", modes.cgClusterShape,
                 "CUDA: threads per block, most blocks, particles per block of the cluster CG")
      ->delimiter(',')
      ->expected(3);
  app.add_option("--concurrent", concurrent,
                 "numbers of runs in threads of this process at once (per run --threads[0] OpenMP threads)")
      ->delimiter(',');
  app.add_flag("--phases", printPhases, "print each phase's calls and time per step (last repeat)");
  CLI11_PARSE(app, argc, argv);

  try {
    if (!configuration.empty()) overrides.push_back("particles.configuration=\"" + configuration + "\"");
    const Scene scene = loadScene(scenePath, overrides);
    const SimulationState start = initialState(scene);
    std::printf("# backend %s, N = %zu, phi = %g, %s = %g, epsilon = %g, CG tolerance = %g, %s, %s operator\n",
                scene.backend.name.c_str(), start.size(), scene.particles.phi, scene.control.mode.c_str(), scene.control.value,
                scene.integrator.epsilon, scene.solver.tolerance, scene.solver.preconditioner.c_str(),
                scene.solver.resistance.c_str());
    std::printf("# %d warm-up steps, %d timed steps, median of %d repeats%s%s\n\n", warmup, steps, repeat,
                modes.hostCgLoop ? ", CG loop driven from the host" : "", modes.noPhaseTiming ? ", no phase timing" : "");
    if (modes.noCgGraph) std::printf("# device loop without CUDA graphs\n");
    if (modes.cgClusterLimit >= 0) std::printf("# cluster CG up to N = %ld\n", modes.cgClusterLimit);
    if (modes.cgClusterShape.size() == 3)
      std::printf("# cluster CG shape: %u threads, at most %u blocks, %u particles per block\n",
                  modes.cgClusterShape[0], modes.cgClusterShape[1], modes.cgClusterShape[2]);
    if (!concurrent.empty()) {
      const char* queues = std::getenv("CUDA_DEVICE_MAX_CONNECTIONS");
      std::printf("# CUDA_DEVICE_MAX_CONNECTIONS=%s\n", queues != nullptr ? queues : "(unset)");
      std::printf("| runs at once | ms per step per run (median) | steps per second, all runs | strain units per hour, all runs | per run | list rebuilds per run (median) | device allocations, all runs |\n");
      std::printf("|---|---|---|---|---|---|---|\n");
      for (int k : concurrent) measureConcurrent(scene, start, k, threads.front(), warmup, steps, modes);
      return 0;
    }
    std::printf("| threads | time per step (ms) | CG iterations per solve | steps per strain | time per strain (s) | pair blocks per particle | CG µs per iteration |\n");
    std::printf("|---|---|---|---|---|---|---|\n");
    for (int t : threads) {
      std::vector<double> perStep, iterations, stepsPerStrain, perStrain, perIteration;
      double blocks = 0;
      int ran = t;
      std::map<std::string, PhaseCounter> phases;
      for (int r = 0; r < repeat; ++r) {
        const Measurement m = measure(scene, start, t, warmup, steps, modes);
        perStep.push_back(m.secondsPerStep);
        iterations.push_back(m.iterationsPerSolve);
        stepsPerStrain.push_back(m.stepsPerStrain);
        perStrain.push_back(m.secondsPerStrain);
        blocks = m.blocksPerParticle;
        perIteration.push_back(m.secondsPerIteration);
        phases = m.phases;
        ran = m.threads;
      }
      std::printf("| %s | %.2f | %.1f | %.0f | %.1f | %.2f | %.1f |\n",
                  t == 0 ? ("default: " + std::to_string(ran)).c_str() : std::to_string(t).c_str(), 1e3 * median(perStep), median(iterations),
                  median(stepsPerStrain), median(perStrain), blocks, 1e6 * median(perIteration));
      if (printPhases) {
        std::printf("\n| phase | calls per step | ms per step |\n|---|---|---|\n");
        for (const auto& [name, c] : phases)
          std::printf("| %s | %.1f | %.3f |\n", name.c_str(), static_cast<double>(c.calls) / steps, 1e3 * c.seconds / steps);
        std::printf("\n");
      }
      std::fflush(stdout);
    }
    if (!tolerances.empty() && scene.backend.name == "cpu") {
      omp_set_num_threads(threads.back());
      toleranceStudy(scene, start, tolerances, warmup, samples, every);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_throughput: %s\n", e.what());
    return 1;
  }
  return 0;
}
