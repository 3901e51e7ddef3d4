// densus command line: run a scene, check a scene, print the resolved scene.
#include <CLI/CLI.hpp>
#include <omp.h>

#include <unistd.h>

#include <csignal>
#include <ctime>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "app/messages.hpp"
#include "app/gpu_placement.hpp"
#include "app/progress.hpp"
#include "app/sweep.hpp"
#include "backends/registry.hpp"
#include "core/initial_state.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "densus/source_revision.hpp"

namespace {

constexpr int kExitBadInput = 2;
constexpr int kExitNumerical = 3;
constexpr int kExitInterrupted = 4;  // SIGINT/SIGTERM: stopped cleanly with a checkpoint
constexpr int kExitJammed = 5;       // stress control: the flow stopped (a result, with a checkpoint)

volatile std::sig_atomic_t stopRequested = 0;
volatile std::sig_atomic_t stopInProgress = 0;  // set by the run while it writes its stop checkpoint
volatile std::sig_atomic_t firstStopSignal = 0;
timespec firstStopTime{};

// A signal identical to the first within this many seconds is the same request: `timeout` and
// job schedulers signal the process and then its process group.
constexpr double kRepeatWindowSeconds = 1.0;

// The first SIGINT or SIGTERM asks the run to stop after the current step with a checkpoint.
// The same signal again within kRepeatWindowSeconds, or any while the stop checkpoint is being
// written, is absorbed (the run exits as soon as the checkpoint is on disk). Any later one ends
// the process at once (checkpoints are atomic, so nothing is left half-made).
extern "C" void onStopSignal(int signal) {
  timespec now{};
  clock_gettime(CLOCK_MONOTONIC, &now);  // async-signal-safe
  if (!stopRequested) {
    firstStopSignal = signal;
    firstStopTime = now;
    stopRequested = signal;  // its number: a sweep sends the same to its child points
    return;
  }
  const double since = double(now.tv_sec - firstStopTime.tv_sec) + 1e-9 * double(now.tv_nsec - firstStopTime.tv_nsec);
  if (signal == firstStopSignal && since < kRepeatWindowSeconds) return;
  if (stopInProgress) return;
  std::signal(signal, SIG_DFL);
  std::raise(signal);
}

void installStopHandlers() {
  struct sigaction action {};
  action.sa_handler = onStopSignal;
  sigemptyset(&action.sa_mask);
  sigaddset(&action.sa_mask, SIGINT);  // one handler at a time: it reads and writes shared state
  sigaddset(&action.sa_mask, SIGTERM);
  action.sa_flags = 0;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

std::string defaultOutDir(const std::string& scenePath) {
  return (std::filesystem::path("runs") / std::filesystem::path(scenePath).stem()).string();
}

// What every run of this command gets: the registry's backends, the progress line on stderr,
// the stop request of the signal handlers.
densus::RunOptions runOptions(const std::string& outDir) {
  densus::RunOptions options;
  options.outDir = outDir;
  options.makeBackend = densus::makeBackendFor;
  options.onProgress = densus::progressLine(stderr, isatty(fileno(stderr)));
  options.stopRequested = &stopRequested;
  options.stopInProgress = &stopInProgress;
  return options;
}

// `densus export --out FILE`: a file to write in an existing folder, replaced only with --force.
void checkExportTarget(const std::string& out, bool force) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path path(out);
  if (fs::is_directory(path, ec))
    throw densus::InputError("--out " + out + ": is a directory; give the configuration file to write");
  const fs::path parent = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  if (!fs::is_directory(parent, ec))
    throw densus::InputError("--out " + out + ": its folder " + parent.string() + " does not exist");
  if (!force && fs::exists(path, ec))
    throw densus::InputError("--out " + out + ": file already exists; pass --force to overwrite it");
}

int report(const densus::RunOutcome& outcome, const std::string& outDir) {
  if (outcome.status == densus::RunStatus::Interrupted) {
    std::fprintf(stderr, "densus: stopped by a signal at step %lld, strain %.6g; checkpoint %s; "
                 "continue with: densus run --resume %s\n",
                 static_cast<long long>(outcome.steps), outcome.strain,
                 outcome.checkpointPath.c_str(), outDir.c_str());
    return kExitInterrupted;
  }
  if (outcome.status == densus::RunStatus::Jammed) {
    std::fprintf(stderr, "%s\n", densus::jammedMessage(outcome, outDir).c_str());
    return kExitJammed;
  }
  std::fprintf(stderr, "densus: %lld steps to strain %.6g in %.1f s; output in %s\n",
               static_cast<long long>(outcome.steps), outcome.strain, outcome.wallSeconds,
               outDir.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"densus: dense suspensions of spheres and dimers under shear (LF-DEM)"};
  app.require_subcommand(1);
  // A parse error is one line, like every other input error (CLI11's own adds a second).
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("densus: error: ") + e.what() + " (see `densus --help`, `densus COMMAND --help`)\n";
  });
  // An option given an empty value (`--out "$DIR"` with DIR unset) is an error, not the default.
  const CLI::Validator nonEmpty(
      [](std::string& value) {
        return value.empty() ? std::string("an empty value (give one, or leave the option out)") : std::string();
      },
      "NONEMPTY");

  std::string scenePath, outDir, backend;
  std::vector<std::string> overrides;
  int threads = -1;
  bool force = false;
  bool timePhases = false;

  std::string resumeDir;
  CLI::App* run = app.add_subcommand("run", "run a scene, or continue a stopped run (--resume)");
  run->add_option("scene", scenePath, "scene file (TOML)")->check(nonEmpty);
  run->add_option("--resume", resumeDir, "continue the run in this output directory from its checkpoint")->check(nonEmpty);
  run->add_option("--backend", backend, "cpu or cuda (overrides backend.name)")->check(nonEmpty);
  run->add_option("--threads", threads, "threads of the CPU backend (overrides backend.threads); 0: OMP_NUM_THREADS when set, else the cores no other process is using")
      ->check(CLI::Validator(
          [](std::string& value) {
            int n = -1;
            return CLI::detail::lexical_cast(value, n) && n >= 0
                       ? std::string()
                       : value + ": must be an integer >= 0 (0: OMP_NUM_THREADS when set, else the free cores)";
          },
          "INT>=0"));
  run->add_option("--out", outDir, "output directory (default runs/<scene name>)")->check(nonEmpty);
  run->add_option("--set", overrides, "override a scene field: key=value (repeatable)");
  double endStrain = 0;
  run->add_option("--end-strain", endStrain,
                  "with --resume: shear on to this strain (integrator.end_strain), also a run that has completed")
      ->check(CLI::PositiveNumber);
  run->add_flag("--force", force, "overwrite an existing run in the output directory");
  run->add_flag("--time-phases", timePhases,
                "CUDA: time each phase of a step into summary.json (sets backend.time_phases; the host "
                "then waits for the card at every phase); --time-phases=false turns it off");

  CLI::App* check = app.add_subcommand("check", "validate a scene and print it resolved");
  check->add_option("scene", scenePath, "scene file (TOML)")->required()->check(nonEmpty);
  check->add_option("--set", overrides, "override a scene field: key=value (repeatable)");

  densus::SweepOptions sweepOptions;
  CLI::App* sweep = app.add_subcommand("sweep", "run a parameter sweep (docs/sweeps.md)");
  std::string jobs, runsPerGpu, pointsPerTask, gres;
  sweep->add_option("sweep", sweepOptions.sweepPath, "sweep file (TOML)")->check(nonEmpty);
  sweep->add_option("--out", sweepOptions.outDir, "parent directory of the sweep (default runs)")->check(nonEmpty);
  sweep->add_option("--jobs", jobs, "concurrent CPU points (default 1)");
  sweep->add_option("--runs-per-gpu", runsPerGpu,
                    "cuda points at once on each visible GPU (default min(16, host cores / GPUs))");
  sweep->add_option("--points-per-task", pointsPerTask,
                    "with --slurm: cuda points per task of the GPU job array (default 16)");
  sweep->add_option("--gres", gres, "with --slurm: GRES request of each GPU task (default gpu:1)")->check(nonEmpty);
  sweep->add_option("--run-dirs", sweepOptions.runDirs,
                    "run these point directories (written by densus sweep) instead of a sweep file; "
                    "what a task of sweep_gpu.slurm runs")
      ->expected(1, -1);
  sweep->add_flag("--slurm", sweepOptions.slurm, "write a Slurm job-array script instead of running");
  sweep->add_flag("--dry-run", sweepOptions.dryRun, "print the state points, write nothing");
  sweep->add_flag("--force", sweepOptions.force, "rerun every point, finished ones included");
  sweep->add_flag("--in-process", sweepOptions.inProcess,
                  "run points as threads of this process (always so for backend cuda: the runs share the GPU)");

  std::string exportDir, exportOut;
  bool exportForce = false;
  CLI::App* exportCmd = app.add_subcommand(
      "export", "write the state of a run's checkpoint as a text configuration (particles.configuration)");
  exportCmd->add_option("run", exportDir, "run directory holding checkpoint.bin, or a checkpoint file")->required()->check(nonEmpty);
  exportCmd->add_option("--out", exportOut, "configuration file to write")->required()->check(nonEmpty);
  exportCmd->add_flag("--force", exportForce, "overwrite an existing file");

  app.add_subcommand("version", "print the version");

  // A word that names no command (`densus rn`): CLI11 would only say that one is required.
  if (argc > 1 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known = known || sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "densus: error: \"" << densus::quotedExcerpt(argv[1]) << "\": not a command (allowed: " << names << ")\n";
      return kExitBadInput;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }

  try {
    if (app.got_subcommand("version")) {
      std::cout << "densus " << DENSUS_VERSION << " (source " << DENSUS_SOURCE_REVISION << ")\n";
      return 0;
    }
    if (app.got_subcommand("export")) {
      checkExportTarget(exportOut, exportForce);
      const densus::ExportedCheckpoint e = densus::exportCheckpointConfiguration(exportDir, exportOut, exportForce);
      std::fprintf(stderr, "densus: wrote %s, the state of %s at strain %.6g\n", exportOut.c_str(),
                   e.checkpoint.c_str(), e.strain);
      return 0;
    }
    if (app.got_subcommand("sweep")) {
      if (sweep->count("--jobs"))
        sweepOptions.jobs = densus::parseCountOption("--jobs", jobs, "the CPU points that run at once; default 1");
      if (sweep->count("--runs-per-gpu"))
        sweepOptions.runsPerGpu = densus::parseCountOption(
            "--runs-per-gpu", runsPerGpu, "the cuda points that run at once on each GPU; default min(16, host cores / GPUs)");
      if (sweep->count("--points-per-task"))
        sweepOptions.pointsPerTask = densus::parseCountOption(
            "--points-per-task", pointsPerTask, "cuda points per task of the Slurm GPU array; default 16");
      if (sweep->count("--gres")) sweepOptions.gres = gres;
      // The points run this very program; resolve the link now, while it names us.
      sweepOptions.executable = std::filesystem::read_symlink("/proc/self/exe").string();
      // A stop signal: no new points; in-process points stop with a checkpoint, child
      // processes of the same terminal get the signal themselves.
      sweepOptions.stopRequested = &stopRequested;
      installStopHandlers();
      return densus::runSweepCommand(sweepOptions, std::cout, std::cerr);
    }
    if (app.got_subcommand("run") && !resumeDir.empty()) {
      if (!scenePath.empty() || !overrides.empty() || !outDir.empty() || force)
        throw densus::InputError("--resume " + resumeDir +
                                 ": takes no scene, --set, --out or --force (the run continues with the "
                                 "scene of its checkpoint; only --threads, --backend, --time-phases and --end-strain "
                                 "may change)");
      densus::RunOptions options = runOptions(resumeDir);
      options.endStrain = endStrain;
      options.threads = threads;
      options.backend = backend;
      if (run->count("--time-phases")) options.timePhases = timePhases ? 1 : 0;
      installStopHandlers();
      const densus::RunOutcome outcome = densus::resumeSimulation(options);
      return report(outcome, options.outDir);
    }
    if (app.got_subcommand("run") && scenePath.empty())
      throw densus::InputError("run: a scene file is required (or --resume DIR)");
    if (run->count("--end-strain"))
      throw densus::InputError("--end-strain: only with --resume DIR (a new run takes --set integrator.end_strain=S)");
    if (!backend.empty()) overrides.push_back("backend.name=\"" + backend + "\"");
    if (threads >= 0) overrides.push_back("backend.threads=" + std::to_string(threads));
    if (run->count("--time-phases")) overrides.push_back(std::string("backend.time_phases=") + (timePhases ? "true" : "false"));
    const densus::Scene scene = densus::loadScene(scenePath, overrides, "--set");
    densus::checkSceneRunnable(scene, scenePath);
    if (app.got_subcommand("check")) {
      std::cout << densus::sceneToToml(scene);
      return 0;
    }
    densus::RunOptions options = runOptions(outDir.empty() ? defaultOutDir(scenePath) : outDir);
    options.overwrite = force;
    options.scenePath = scenePath;
    installStopHandlers();
    const densus::RunOutcome outcome = densus::runSimulation(scene, options);
    return report(outcome, options.outDir);
  } catch (const densus::InputError& e) {
    std::fprintf(stderr, "densus: error: %s\n", densus::printable(densus::commandLineMessage(e)).c_str());
    return kExitBadInput;
  } catch (const densus::RelaxationStopped& e) {
    std::fprintf(stderr, "densus: %s\n", e.what());
    return kExitInterrupted;
  } catch (const densus::NumericalError& e) {
    std::fprintf(stderr, "densus: numerical failure: %s\n", densus::printable(e.what()).c_str());
    if (!e.detail().empty()) std::fprintf(stderr, "%s\n", e.detail().c_str());
    return kExitNumerical;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "densus: error: %s\n", densus::outOfMemoryMessage(scenePath, overrides, resumeDir).c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "densus: error: %s\n", densus::printable(e.what()).c_str());
    return 1;
  }
}
