// The host memory a run needs before any backend holds its particles: the scene's initial state
// (random placement and overlap relaxation, on the host for every backend), as the peak resident
// set (VmHWM) grows while it is built. A GPU run's host side is this plus the backend's
// transfer copies; the memory check before a run (src/core/memory_budget.hpp) takes its least
// bytes per particle from it.
//
// Usage: bench_host_memory SCENE [--set KEY=VALUE ...]
// Prints the particles, the peak resident memory before and after, and the bytes per particle.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <string>

#include "core/initial_state.hpp"
#include "core/scene.hpp"

using namespace densus;

namespace {

// The process's peak resident set so far, in bytes (Linux /proc/self/status, VmHWM).
double peakResidentBytes() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) * 1024.0;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Peak host memory of a scene's initial state (placement and relaxation)"};
  std::string scenePath;
  std::vector<std::string> overrides;
  app.add_option("scene", scenePath, "scene file")->required();
  app.add_option("--set", overrides, "KEY=VALUE overrides of the scene");
  CLI11_PARSE(app, argc, argv);

  const Scene scene = loadScene(scenePath, overrides);
  const double before = peakResidentBytes();
  RelaxationReport report;
  const SimulationState state = initialState(scene, &report);
  const double after = peakResidentBytes();
  const double particles = static_cast<double>(state.size());
  std::printf("particles %.0f  relaxation iterations %d (dimers placed again %d)  peak resident before %.1f MB, after %.1f MB  "
              "(%.0f bytes per particle)\n",
              particles, report.iterations, report.placedAgain, before / 1e6, after / 1e6, (after - before) / particles);
  return 0;
}
