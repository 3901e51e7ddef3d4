// densus command line: run a scene, check a scene, print the resolved scene.
#include <CLI/CLI.hpp>
#include <omp.h>

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "core/sweep.hpp"

namespace {

constexpr int kExitBadInput = 2;
constexpr int kExitNumerical = 3;

std::string defaultOutDir(const std::string& scenePath) {
  return (std::filesystem::path("runs") / std::filesystem::path(scenePath).stem()).string();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"densus: dense suspensions of spheres and dimers under shear (LF-DEM)"};
  app.require_subcommand(1);

  std::string scenePath, outDir, backend;
  std::vector<std::string> overrides;
  int threads = -1;
  bool force = false;

  CLI::App* run = app.add_subcommand("run", "run a scene");
  run->add_option("scene", scenePath, "scene file (TOML)")->required();
  run->add_option("--backend", backend, "cpu or cuda (overrides backend.name)");
  run->add_option("--threads", threads, "OpenMP threads (overrides backend.threads)");
  run->add_option("--out", outDir, "output directory (default runs/<scene name>)");
  run->add_option("--set", overrides, "override a scene field: key=value (repeatable)");
  run->add_flag("--force", force, "overwrite an existing run in the output directory");

  CLI::App* check = app.add_subcommand("check", "validate a scene and print it resolved");
  check->add_option("scene", scenePath, "scene file (TOML)")->required();
  check->add_option("--set", overrides, "override a scene field: key=value (repeatable)");

  densus::SweepOptions sweepOptions;
  CLI::App* sweep = app.add_subcommand("sweep", "run a parameter sweep (docs/sweeps.md)");
  sweep->add_option("sweep", sweepOptions.sweepPath, "sweep file (TOML)")->required();
  sweep->add_option("--out", sweepOptions.outDir, "parent directory of the sweep (default runs)");
  sweep->add_option("--jobs", sweepOptions.jobs, "concurrent runs (default 1)")->check(CLI::PositiveNumber);
  sweep->add_flag("--slurm", sweepOptions.slurm, "write a Slurm job-array script instead of running");
  sweep->add_flag("--dry-run", sweepOptions.dryRun, "print the state points, write nothing");
  sweep->add_flag("--force", sweepOptions.force, "rerun every point, finished ones included");

  app.add_subcommand("version", "print the version");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }

  try {
    if (app.got_subcommand("version")) {
      std::cout << "densus " << DENSUS_VERSION << "\n";
      return 0;
    }
    if (app.got_subcommand("sweep")) {
      // The points run this very program; resolve the link now, while it names us.
      sweepOptions.executable = std::filesystem::read_symlink("/proc/self/exe").string();
      return densus::runSweepCommand(sweepOptions, std::cout, std::cerr);
    }
    if (!backend.empty()) overrides.push_back("backend.name=\"" + backend + "\"");
    if (threads >= 0) overrides.push_back("backend.threads=" + std::to_string(threads));
    const densus::Scene scene = densus::loadScene(scenePath, overrides);
    if (app.got_subcommand("check")) {
      std::cout << densus::sceneToToml(scene);
      return 0;
    }
    densus::RunOptions options;
    options.outDir = outDir.empty() ? defaultOutDir(scenePath) : outDir;
    options.overwrite = force;
    options.scenePath = scenePath;
    const densus::RunOutcome outcome = densus::runSimulation(scene, options);
    std::fprintf(stderr, "densus: %lld steps to strain %.6g in %.1f s; output in %s\n",
                 static_cast<long long>(outcome.steps), outcome.strain, outcome.wallSeconds,
                 options.outDir.c_str());
    return 0;
  } catch (const densus::InputError& e) {
    std::fprintf(stderr, "densus: error: %s\n", e.what());
    return kExitBadInput;
  } catch (const densus::NumericalError& e) {
    std::fprintf(stderr, "densus: numerical failure: %s\n", e.what());
    return kExitNumerical;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "densus: error: %s\n", e.what());
    return 1;
  }
}
