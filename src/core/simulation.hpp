#pragma once
// A whole run: initial state, the time loop, output, summary. Used by the CLI and the tests.
#include <cmath>
#include <csignal>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "backend.hpp"
#include "scene.hpp"
#include "stepper.hpp"

namespace densus {

struct RunOptions {
  std::string outDir;          // created; must not hold a run unless overwrite
  bool overwrite = false;
  bool progressOnTerminal = true;
  std::string scenePath;       // for the summary only
  int threads = -1;            // resume only: replaces backend.threads when >= 0
  std::string backend;         // resume only: replaces backend.name when not empty (a run
                               // continues on another backend; bitwise only on the same one)
  // Progress lines go here (nullptr: stderr); runs in threads of one process each get their own.
  std::FILE* log = nullptr;
  // Set (by a signal handler) to ask the run to stop after the current step with a checkpoint.
  const volatile std::sig_atomic_t* stopRequested = nullptr;
};

enum class RunStatus { Completed, Interrupted };

struct RunOutcome {
  std::int64_t steps = 0;
  double strain = 0, wallSeconds = 0;
  std::string trajectoryPath, summaryPath, checkpointPath;
  RunStatus status = RunStatus::Completed;
};

// The physics of a scene in code units (units resolved here, once). Stiffnesses follow the
// control value of the current stage (controlValue; NaN: control.value).
PhysicsParameters physicsFromScene(const Scene& scene, double controlValue = std::nan(""));
// The stages of a run: scene.stages, or one stage (control.value up to integrator.end_strain).
std::vector<Scene::Stage> stagesOf(const Scene& scene);
ControlSettings controlFromScene(const Scene& scene);
// "cpu" always; "cuda" when compiled in. Throws InputError naming backend.name otherwise.
std::unique_ptr<Backend> makeBackend(const std::string& name);
// The same check without making a backend (a device must be present for "cuda").
void checkBackendAvailable(const std::string& name);

// Checks that the output directory can be used (before anything is computed or written).
void checkOutputDirectory(const std::string& dir, bool overwrite);

RunOutcome runSimulation(const Scene& scene, const RunOptions& options);
// Continues the run in options.outDir from its checkpoint (--resume): the scene is the one the
// checkpoint holds, and the continued run equals an uninterrupted one bit for bit when the
// checkpoint was a periodic one (output.checkpoint_interval). Throws InputError if there is no
// usable checkpoint or trajectory, or the run has completed.
RunOutcome resumeSimulation(const RunOptions& options);

}  // namespace densus
