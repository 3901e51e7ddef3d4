#pragma once
// A whole run: initial state, the time loop, output, summary. The backend comes from the
// factory in RunOptions, progress goes to its callback: the core knows no backend and no terminal.
#include <cmath>
#include <csignal>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "backend.hpp"
#include "io/configuration_io.hpp"
#include "jamming_monitor.hpp"
#include "scene.hpp"
#include "stepper.hpp"

namespace densus {

// Where a run stands, for a progress display: once when the loop starts (a resumed run: at its
// checkpoint), after every record, and once when the loop ends.
struct RunProgress {
  // Step: after a step that wrote no record (a crawling run writes records rarely). Relaxing:
  // every 100 iterations of the initial relaxation, before Started (10^5 particles near jamming
  // relax for minutes).
  enum class Event { Relaxing, Started, Record, Step, Ended };
  Event event = Event::Started;
  std::int64_t step = 0;
  double strain = 0;
  double shearRate = 0;                    // this step's shear rate (1/t0)
  double endStrain = 0;                    // the strain the run ends at
  double logInterval = 0;                  // output.log_interval
  const ObservableRecord* record = nullptr;  // the last record (Record; Step and Ended if any)
  bool completed = false;                  // Ended: reached endStrain (else stopped by a request)
  int relaxationIteration = 0, relaxationMaxIterations = 0;  // Relaxing
  double relaxationMinGap = 0;                               // Relaxing: the worst reduced gap
};

using BackendFactory = std::function<std::unique_ptr<Backend>(const Scene&)>;

struct RunOptions {
  std::string outDir;          // created; must not hold a run unless overwrite
  bool overwrite = false;
  std::string scenePath;       // for the summary only
  int threads = -1;            // resume only: replaces backend.threads when >= 0
  std::string backend;         // resume only: replaces backend.name when not empty (a run
                               // continues on another backend; bitwise only on the same one)
  int timePhases = -1;         // resume only: replaces backend.time_phases when 0 or 1 (no
                               // effect on the physics)
  double endStrain = 0;        // resume only: replaces integrator.end_strain when > 0, so that a
                               // completed (or stopped) run shears on to it (plain runs only)
  // Makes the run's backend for its scene, before anything is written; it refuses a scene the
  // backend cannot run (the application passes the backend registry's makeBackendFor).
  BackendFactory makeBackend;
  // Told where the run stands (the command line's progress line); may be empty.
  std::function<void(const RunProgress&)> onProgress;
  // Set (by a signal handler) to ask the run to stop after the current step with a checkpoint.
  const volatile std::sig_atomic_t* stopRequested = nullptr;
  // Set to 1 by the run while it writes the checkpoint of a stop request, so that the signal
  // handler can keep a further signal from ending the process before the checkpoint is on disk.
  volatile std::sig_atomic_t* stopInProgress = nullptr;
};

// A run directory that cannot be used. The message names the directory, not how it was given:
// the command line words it with the option that gave it.
class RunDirectoryError : public InputError {
 public:
  enum class Use { NewRun, Resume };
  // InUse: another process holds its lock; Completed: a resume of a run that reached its end.
  enum class Problem { Unusable, HoldsARun, InUse, Completed };
  RunDirectoryError(Use use, std::string directory, std::string problem, Problem kind = Problem::Unusable);
  Use use() const { return use_; }
  Problem kind() const { return kind_; }
  const std::string& directory() const { return directory_; }
  const std::string& problem() const { return problem_; }

 private:
  Use use_;
  Problem kind_;
  std::string directory_, problem_;
};

// Jammed: under stress control the flow stopped before the end strain (jamming_monitor.hpp);
// the run ends with its outputs, a checkpoint and the window that showed it (RunOutcome::jamming).
enum class RunStatus { Completed, Interrupted, Jammed };

struct RunOutcome {
  std::int64_t steps = 0;
  double strain = 0, wallSeconds = 0;
  std::string trajectoryPath, summaryPath, checkpointPath;
  RunStatus status = RunStatus::Completed;
  JammingVerdict jamming;      // Jammed only
  JammingCriterion criterion;  // Jammed only: the criterion it met
  double stress = 0;           // Jammed only: tau/sigma_r of the stage that jammed
};

// The jamming criterion of a scene (its [jamming] table).
JammingCriterion jammingCriterionFromScene(const Scene& scene);

// The physics of a scene in code units (units resolved here, once). Stiffnesses follow the
// control value of the current stage (controlValue; NaN: control.value).
PhysicsParameters physicsFromScene(const Scene& scene, double controlValue = std::nan(""));
// The stages of a run: scene.stages, or one stage (control.value up to integrator.end_strain).
std::vector<Scene::Stage> stagesOf(const Scene& scene);
ControlSettings controlFromScene(const Scene& scene);
// Checks that the output directory can be used (before anything is computed or written).
void checkOutputDirectory(const std::string& dir, bool overwrite);

RunOutcome runSimulation(const Scene& scene, const RunOptions& options);
// Continues the run in options.outDir from its checkpoint: the scene is the one the
// checkpoint holds, and the continued run equals an uninterrupted one bit for bit when the
// checkpoint was a periodic one (output.checkpoint_interval). Throws InputError if there is no
// usable checkpoint or trajectory, or the run has completed.
RunOutcome resumeSimulation(const RunOptions& options);

// A state as a text configuration (box, shift, positions, radii, dimer partners): what
// particles.configuration starts a new run from; velocities and contact history are not in it.
TextConfiguration textConfiguration(const SimulationState& state);
// Writes the state of runDir's checkpoint as a text configuration to outPath (`densus export`),
// from which a new run can start (a stopped run's state, e.g. to branch at another stress).
// Throws InputError when runDir has no checkpoint (naming final.conf when the run completed),
// the checkpoint is unreadable, or outPath exists and overwrite is not set. runDir may also name
// a checkpoint file itself (a failed run's checkpoint.previous.bin).
struct ExportedCheckpoint {
  std::string checkpoint;  // the file read
  double strain;           // its state's strain
};
ExportedCheckpoint exportCheckpointConfiguration(const std::string& runDir, const std::string& outPath,
                                                 bool overwrite);

}  // namespace densus
