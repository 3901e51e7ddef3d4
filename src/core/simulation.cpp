#include "simulation.hpp"

#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

#include "densus/source_revision.hpp"
#include "host_threads.hpp"
#include "initial_state.hpp"
#include "order_parameter.hpp"
#include "io/checkpoint.hpp"
#include "io/configuration_io.hpp"
#include "io/h5md_writer.hpp"
#include "io/run_lock.hpp"
#include "io/summary.hpp"
#include "memory_budget.hpp"
#include "oscillatory_shear.hpp"
#include "pair_search.hpp"
#include "shear_protocol.hpp"
#include "units.hpp"

namespace densus {
namespace fs = std::filesystem;

namespace {

constexpr const char* kTrajectory = "trajectory.h5";
constexpr const char* kSummary = "summary.json";

double wallClock() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

ObservableRecord makeRecord(const SimulationState& s, const StepResult& step,
                            const PairStatistics& pairs) {
  ObservableRecord r;
  r.step = s.step;
  r.strain = s.strain;
  r.time = s.time;
  r.dt = step.dt;
  r.shear_rate = step.corrector.gammaDot;
  r.stress = step.corrector.byEffect;
  r.rheology = rheologyFromStress(step.corrector.stress, step.corrector.gammaDot);
  r.contacts = pairs.contacts;
  r.frictional_contacts = pairs.frictional;
  r.sliding_contacts = pairs.sliding;
  r.lubricated_pairs = pairs.lubricated;
  r.min_gap = pairs.pairs > 0 ? pairs.minGap : 0;
  r.cg_iterations = step.cgIterations;
  r.cg_residual = step.cgResidual;
  return r;
}

// Total velocities for output: u = v + gamma_dot y x, omega = w + Omega^inf.
void totalVelocities(const SimulationState& s, double gammaDot, std::vector<Vec3>& u,
                     std::vector<Vec3>& omega) {
  u.resize(s.size());
  omega.resize(s.size());
  for (std::size_t p = 0; p < s.size(); ++p) {
    u[p] = s.velocity[p].lin + Vec3{gammaDot * s.position[p].y, 0, 0};
    omega[p] = s.velocity[p].ang + Vec3{0, 0, -0.5 * gammaDot};
  }
}

// §12 observables of dimers at a record: Q tensor, director, aspect ratios, P(cos beta).
void writeDimerObservables(H5mdWriter& writer, const SimulationState& s) {
  if (s.bonds.empty()) return;
  std::vector<Vec3> bond;
  std::vector<double> aspect;
  for (const DimerBond& b : s.bonds) {
    const Vec3 r = s.box.minimumImage(s.position[b.j] - s.position[b.i]);
    bond.push_back(r);
    aspect.push_back(dimer::measuredAspectRatio(r, s.radius[b.i], s.radius[b.j]));
  }
  const NematicOrder order = nematicOrder(bond);
  const auto step = s.step;
  const double t = s.time;
  writer.appendSeries("dimers/lambda1", step, t, {order.lambda1}, "1");
  writer.appendSeries("dimers/director", step, t, {order.director.x, order.director.y, order.director.z}, "1");
  writer.appendSeries("dimers/theta", step, t, {order.thetaDefined ? order.theta : std::nan("")}, "rad");
  writer.appendSeries("dimers/phi", step, t, {order.phi}, "rad");
  double mean = 0, worst = 0;
  for (std::size_t b = 0; b < aspect.size(); ++b) {
    const double nominal = 1 + s.bonds[b].rest / (s.radius[s.bonds[b].i] + s.radius[s.bonds[b].j]);
    mean += aspect[b] / aspect.size();
    worst = std::max(worst, std::fabs(aspect[b] / nominal - 1));
  }
  writer.appendSeries("dimers/aspect_ratio_mean", step, t, {mean}, "1");
  writer.appendSeries("dimers/aspect_ratio_max_relative_deviation", step, t, {worst}, "1");
  writer.appendSeries("dimers/aspect_ratio_histogram", step, t, histogram(aspect, 1.0, 2.1, 110), "count");
  const PairList close = buildPairList(s.position, s.radius, s.partner, s.box, 0.1, 0.0);
  const auto cosines = interlockingCosines(s.box, s.position, s.radius, s.partner, close.i, close.j, 0.1);
  writer.appendSeries("dimers/cos_beta_histogram", step, t, histogram(cosines, -1.0, 1.0, 40), "count");
}

// Moves `next` past `clock` by whole intervals. A few additions per record as always (the
// schedule of every run so far, bit for bit); after 1000 it jumps, so no interval, however small
// against a step, can make this loop for long.
void scheduleAfter(double& next, double interval, double clock) {
  for (int k = 0; next <= clock * (1 + 1e-12); ++k) {
    if (k == 1000) {
      next = clock * (1 + 1e-12) + interval;
      if (next <= clock * (1 + 1e-12)) next = std::nextafter(clock * (1 + 1e-12), clock + 1);
      return;
    }
    next += interval;
  }
}

}  // namespace

std::vector<Scene::Stage> stagesOf(const Scene& scene) {
  if (scene.oscillation.enabled)  // one stage that the oscillation ends (its springs: the amplitude)
    return {{oscillationStiffnessValue(scene), std::numeric_limits<double>::infinity()}};
  if (!scene.stages.empty()) return scene.stages;
  return {{scene.control.value, scene.integrator.end_strain}};
}

PhysicsParameters physicsFromScene(const Scene& scene, double controlValue) {
  if (std::isnan(controlValue))
    controlValue = scene.oscillation.enabled ? oscillationStiffnessValue(scene) : scene.control.value;
  PhysicsParameters p;
  p.lubrication = scene.lubrication.enabled;
  p.contact = scene.contact.enabled;
  p.repulsion = scene.repulsion.enabled;
  p.delta = scene.lubrication.roughness;
  p.lubricationRange = scene.lubrication.range;
  const double stressScale = units::stiffnessStressScale(scene.control.mode, controlValue);
  p.contactLaw.kn = scene.contact.kn * stressScale;
  p.contactLaw.kt = scene.contact.kt * stressScale;
  p.contactLaw.mu = scene.contact.friction;
  p.contactLaw.delta = scene.lubrication.roughness;
  p.contactLaw.normalRelaxationTime = scene.contact.normal_relaxation_time;
  p.repulsionLaw.amplitude = 1.0;  // A_R is the force unit (§1.1)
  p.repulsionLaw.length = scene.repulsion.length;
  p.repulsionLaw.cutoff = scene.repulsion.cutoff < 0 ? 7 * scene.repulsion.length : scene.repulsion.cutoff;
  p.criticalLoad = scene.critical_load.enabled;
  p.criticalLoadLaw.load = scene.critical_load.load;  // units of A_R, the force unit
  // Rolling springs exist only with mu_r > 0: mu_r = 0 stores and computes nothing.
  p.rolling = scene.rolling.enabled && scene.contact.enabled && scene.rolling.friction > 0;
  p.rollingLaw.kr = scene.rolling.kr * stressScale;
  p.rollingLaw.mu = scene.rolling.friction;
  p.cohesion = scene.cohesion.enabled;
  p.cohesionLaw.amplitude = scene.cohesion.amplitude;  // units of A_R, the force unit
  p.cohesionLaw.range = scene.cohesion.range;
  p.skin = scene.neighbours.skin;
  p.bondLaw.kt = p.bondLaw.ka = scene.dimer.stiffness * stressScale;
  p.bondLaw.gammaT = p.bondLaw.gammaA = p.bondLaw.kt * scene.dimer.relaxation_time;
  p.dimerStressDoubleCount = scene.compat.dimer_stress_double_count;
  p.rigidDimers = scene.dimer.bond == "rigid";
  p.stressletRotationUsesYM = scene.compat.stresslet_rotation_uses_YM;
  p.dashpotTorqueFromForce = scene.compat.dashpot_torque_from_force;
  p.storedResistance = scene.solver.resistance == "stored";
  p.blockJacobi = scene.solver.preconditioner == "block_jacobi";
  p.mixedPrecision = scene.solver.precision == "mixed";
  return p;
}

JammingCriterion jammingCriterionFromScene(const Scene& scene) {
  return {scene.jamming.rate_floor, scene.jamming.window};
}

ControlSettings controlFromScene(const Scene& scene) {
  ControlSettings c;
  c.stressControl = scene.control.mode == "stress";
  c.target = c.stressControl ? units::stressToCode(scene.control.value) : scene.control.value;
  c.epsilon = scene.integrator.epsilon;
  c.maxDt = scene.integrator.max_dt;
  c.leesEdwardsPredictorRate = scene.compat.lees_edwards_predictor_rate;
  c.cg.tolerance = scene.solver.tolerance;
  c.cg.maxIterations = scene.solver.max_iterations;
  c.cg.warmStart = scene.solver.warm_start;
  return c;
}

RunDirectoryError::RunDirectoryError(Use use, std::string directory, std::string problem, Problem kind)
    : InputError(std::string(use == Use::Resume ? "run directory" : "output directory") +
                 (directory.empty() ? "" : " " + directory) + ": " + problem),
      use_(use), kind_(kind), directory_(std::move(directory)), problem_(std::move(problem)) {}

namespace {
template <class Refuse>
void checkOutputDirectoryPaths(const std::string& dir, bool overwrite, const Refuse& refuse) {
  if (dir.empty()) refuse("the output directory must not be empty");
  const fs::path d(dir);
  if (fs::exists(d) && !fs::is_directory(d)) refuse("exists and is not a directory");
  for (const char* name : {kTrajectory, kSummary, kCheckpointFile})
    if (fs::exists(d / name) && !overwrite)
      throw RunDirectoryError(RunDirectoryError::Use::NewRun, dir,
                              std::string("already holds a run (") + name + ")",
                              RunDirectoryError::Problem::HoldsARun);
  // Probe that the directory can be written before anything is computed.
  fs::path probe = d;
  while (!probe.empty() && !fs::exists(probe)) probe = probe.parent_path();
  if (probe.empty()) probe = ".";
  if (!fs::is_directory(probe)) refuse(probe.string() + " is not a directory");
  if (::access(probe.c_str(), W_OK | X_OK) != 0)
    refuse("cannot write in " + probe.string() + " (" + std::strerror(errno) + ")");
}
}  // namespace

void checkOutputDirectory(const std::string& dir, bool overwrite) {
  auto refuse = [&](const std::string& problem) {
    throw RunDirectoryError(RunDirectoryError::Use::NewRun, dir, problem);
  };
  try {
    checkOutputDirectoryPaths(dir, overwrite, refuse);
  } catch (const fs::filesystem_error& e) {  // a symbolic-link loop, a name too long, ...
    refuse("cannot use this path (" + e.code().message() + ")");
  }
}

namespace {

// One run, fresh or resumed from a checkpoint: the loop and everything it carries.
class Run {
 public:
  Run(const Scene& scene, const RunOptions& options) : scene_(scene), options_(options) {}
  RunOutcome execute(Checkpoint* from);
  // Takes the run directory's lock (it must exist); held until the run object ends.
  void lockDirectory(bool resume) {
    if (!lock_) lock_ = std::make_unique<RunDirectoryLock>(options_.outDir, resume);
  }
  // The resumed run had completed: once it is going again (its backend made, its trajectory
  // reopened), its summary and final configuration no longer describe it and are removed.
  void continuesACompletedRun() { continuesCompleted_ = true; }

 private:
  fs::path file(const char* name) const { return fs::path(options_.outDir) / name; }
  Checkpoint snapshot(const char* reason);
  void checkpointAndContinue();
  void recordConfigurationSize();
  [[noreturn]] void failure(const NumericalError& error);
  void writeRunSummary(const std::string& status, const std::string& failure = "");
  void writeFinalConfiguration();
  std::string diagnostics();

  Scene scene_;  // a copy: a configuration file's N and phi replace particles.count and phi
  const RunOptions& options_;
  std::unique_ptr<RunDirectoryLock> lock_;  // first: released after every file is closed
  std::unique_ptr<Backend> backend_;
  std::string threadChoice_;  // how many threads and why, for summary.json
  std::unique_ptr<Stepper> stepper_;
  std::unique_ptr<H5mdWriter> writer_;
  std::unique_ptr<JammingMonitor> jamming_;  // stress control with jamming.enabled
  SimulationState state_;
  std::vector<Scene::Stage> stages_;
  std::size_t stage_ = 0;
  double nextRecord_ = 0, nextFrame_ = 0, nextCheckpoint_ = 0;
  // The run's clock, which stage ends, records, frames and checkpoints are scheduled on: the
  // strain in stress control (a transient backward flow is made up before the run goes on), the
  // strain traversed, the sum of |strain increments|, in rate control, so that a negative rate
  // (or a reversed stage) runs to -end_strain. Equal to the strain when the rate is positive.
  // In stress control with reversals the strain counts in the direction of each stage's shear
  // (docs/physics/shear_reversal.md); an oscillation counts the strain traversed.
  bool clockIsTraversed_ = false;
  bool continuesCompleted_ = false;
  double strainTraversed_ = 0;
  double strainDirected_ = 0;   // the sum of direction * strain increment
  double clock() const { return clockIsTraversed_ ? strainTraversed_ : strainDirected_; }
  double direction_ = 1;        // of the current stage's shear
  double reversalStrain_ = 0;   // the strain at the last reversal
  bool recordReversal_ = false; // the scene reverses the shear: record the strain since reversal
  std::unique_ptr<OscillatoryShear> oscillation_;  // only with [oscillation]
  RunTotals totals_;
  double segmentStart_ = 0;      // wall clock at the start of this process's segment
  double lastCheckpointStrain_ = -1;
};

Checkpoint Run::snapshot(const char* reason) {
  Checkpoint c;
  c.reason = reason;
  c.sceneToml = sceneToToml(scene_);
  c.scenePath = options_.scenePath;
  c.state = state_;
  c.stage = stage_;
  c.nextRecord = nextRecord_;
  c.nextFrame = nextFrame_;
  c.nextCheckpoint = nextCheckpoint_;
  c.totals = totals_;
  const double segment = wallClock() - segmentStart_;  // read once: the totals must agree
  c.totals.wallSeconds += segment;
  c.totals.wallSecondsByBackend[backend_->name()] += segment;
  c.timeStep = stepper_->timeStepState();
  c.counters = backend_->counters();
  c.strainTraversed = strainTraversed_;
  if (jamming_) c.jamming = jamming_->marks();
  c.strainDirected = strainDirected_;
  c.reversalStrain = reversalStrain_;
  if (oscillation_) c.oscillation = oscillation_->state();
  return c;
}

// A run from a configuration file has the file's particles and box: the scene it records
// (/parameters, checkpoints, summary) says so instead of the unused particles.count and phi.
void Run::recordConfigurationSize() {
  auto& p = scene_.particles;
  const bool dimers = p.shape == "dimer" && 2 * state_.bonds.size() == state_.size();
  p.count = static_cast<int>(dimers ? state_.bonds.size() : state_.size());
  const double phi = volumeFraction(state_, p.aspect_ratio);
  if (phi > 0 && phi < 0.74) p.phi = phi;  // the scene's range (a resumed run parses it again)
}

// A periodic checkpoint. The state after it must be a function of the checkpoint alone, so the
// run starts over from it exactly as a resumed run does: upload (new particle order, new
// neighbour list) and the saved warm start.
void Run::checkpointAndContinue() {
  // Every record up to this step must be on disk before a checkpoint says it was written: a
  // run killed after the checkpoint but before the writer's next flush would otherwise resume
  // past a record that never reached the file.
  writer_->flush();
  backend_->download(state_);
  Checkpoint c = snapshot("interval");
  c.solution = backend_->solution();
  writeCheckpoint(file(kCheckpointFile).string(), c);
  lastCheckpointStrain_ = state_.strain;
  backend_->upload(state_);
  backend_->setSolution(c.solution);
  backend_->updatePairs(true);
}

// The writers refuse to replace a directory or device with an InputError, which is right before
// a run; at its end nothing is wrong with the input: such a failure is a system error (exit 1).
template <class Write>
void writeOutput(const Write& write) {
  try {
    write();
  } catch (const InputError& e) {
    throw std::runtime_error(e.what());
  }
}

void Run::writeRunSummary(const std::string& status, const std::string& failure) {
  RunSummary summary = backend_->counters();
  const double segment = wallClock() - segmentStart_;  // read once: the totals must agree
  const double wall = totals_.wallSeconds + segment;
  summary.phases["output"].seconds += totals_.outputSeconds;
  summary.values["wall_seconds"] = wall;
  // Each backend's share (a run resumed on another says what each spent); what a checkpoint
  // older than the split carried is on no backend's account.
  std::map<std::string, double> byBackend = totals_.wallSecondsByBackend;
  byBackend[backend_->name()] += segment;
  double attributed = 0;
  for (const auto& [backend, seconds] : byBackend) {
    summary.values["wall_seconds_" + backend] = seconds;
    attributed += seconds;
  }
  if (wall - attributed > 1e-6 * wall) summary.values["wall_seconds_unattributed"] = wall - attributed;
  summary.values["steps"] = static_cast<double>(state_.step);
  summary.values["strain"] = state_.strain;
  summary.values["time"] = state_.time;
  summary.values["cg_iterations"] = static_cast<double>(totals_.cgIterations);
  summary.values["cg_solves"] = static_cast<double>(totals_.cgSolves);
  summary.values["cg_iterations_per_solve"] =
      totals_.cgSolves ? double(totals_.cgIterations) / totals_.cgSolves : 0.0;
  summary.values["cg_worst_relative_residual"] = totals_.worstResidual;
  summary.values["cg_max_iterations_per_step"] = totals_.maxStepIterations;
  if (clockIsTraversed_) summary.values["strain_traversed"] = strainTraversed_;
  summary.values["steps_per_strain"] = clock() > 0 ? state_.step / clock() : 0.0;
  summary.values["seconds_per_strain"] = clock() > 0 ? wall / clock() : 0.0;
  summary.values["relaxation_iterations"] = totals_.relaxationIterations;
  summary.values["threads"] = omp_get_max_threads();
  if (!threadChoice_.empty()) summary.info["threads_chosen"] = threadChoice_;
  summary.values["particles"] = static_cast<double>(state_.size());
  summary.values["phi"] = volumeFraction(state_, scene_.particles.aspect_ratio);
  summary.info["backend"] = backend_->name();
  for (const auto& [key, value] : backend_->deviceInfo()) summary.info[key] = value;
  summary.info["scene"] = options_.scenePath;
  summary.info["version"] = DENSUS_VERSION;
  summary.info["source_revision"] = DENSUS_SOURCE_REVISION;
  summary.info["status"] = status;
  if (!failure.empty()) summary.info["failure"] = failure;
  std::map<std::string, double> statusValues;
  if (status == "jammed") {
    const JammingVerdict& v = jamming_->verdict();
    statusValues = {{"jammed_at_strain", v.endStrain},
                    {"jammed_at_time", v.endTime},
                    {"jamming_window_start_time", v.startTime},
                    {"jamming_window_viscous_times", v.viscousTimes},
                    {"jamming_window_strain", v.strainAdvanced},
                    {"jamming_window_rate", v.meanRate},
                    {"jamming_rate_floor", jamming_->criterion().rateFloor},
                    {"jamming_stress", jamming_->stress()}};
    for (const auto& [name, value] : statusValues) summary.values[name] = value;
  }
  writeOutput([&] { writeSummary(file(kSummary).string(), summary); });
  if (writer_) writer_->setRunStatus(status, statusValues);
}

void Run::writeFinalConfiguration() {
  writeOutput([&] {
    writeConfiguration(file("final.conf").string(), textConfiguration(state_), true,
                       "densus final configuration at strain " + std::to_string(state_.strain));
  });
}

// Where the state is worst: the first non-finite particle, else the closest pair and the
// fastest particle of the last completed step.
std::string Run::diagnostics() {
  std::ostringstream out;
  out.precision(6);
  for (std::size_t p = 0; p < state_.size(); ++p) {
    const Vec3 r = state_.position[p];
    if (!std::isfinite(r.x) || !std::isfinite(r.y) || !std::isfinite(r.z)) {
      out << "particle " << p << " has a non-finite position (" << r.x << ", " << r.y << ", " << r.z << ")";
      return out.str();
    }
  }
  const PairList close = buildPairList(state_.position, state_.radius, state_.partner, state_.box, 0.0, 0.5);
  double minGap = std::numeric_limits<double>::infinity();
  std::size_t worst = 0;
  for (std::size_t k = 0; k < close.size(); ++k) {
    const Vec3 d = state_.box.minimumImage(state_.position[close.j[k]] - state_.position[close.i[k]]);
    const double a = state_.radius[close.i[k]] + state_.radius[close.j[k]];
    const double h = 2 * (norm(d) - a) / a;
    if (h < minGap) {
      minGap = h;
      worst = k;
    }
  }
  if (close.size() > 0)
    out << "closest pair: particles " << close.i[worst] << " and " << close.j[worst] << " at reduced gap h = " << minGap;
  else
    out << "no pair within 0.5 a of contact";
  double vmax = -1;
  std::size_t fastest = 0;
  for (std::size_t p = 0; p < state_.velocity.size(); ++p) {
    const double v = norm(state_.velocity[p].lin);
    if (!(v <= vmax)) {
      vmax = v;
      fastest = p;
    }
  }
  if (vmax >= 0 || std::isnan(vmax))
    out << "; fastest particle of the last completed step: " << fastest << ", |v - u_inf| = " << vmax;
  return out.str();
}

void Run::failure(const NumericalError& error) {
  backend_->download(state_);
  std::string detail = error.detail();
  auto addLine = [&](const std::string& line) { detail += (detail.empty() ? "" : "\n") + line; };
  addLine(diagnostics());
  if (error.stateIsGood()) {
    Checkpoint c = snapshot("failure");  // no warm start: the failing solve left X unusable
    try {
      // The last periodic checkpoint may be the last physical state (after a time-step collapse
      // the failing step's start is not): kept beside the failure's, not replaced by it.
      if (lastCheckpointStrain_ >= 0 && fs::exists(file(kCheckpointFile))) {
        fs::rename(file(kCheckpointFile), file(kPreviousCheckpointFile));
        std::ostringstream kept;
        kept << "the checkpoint before it (strain " << lastCheckpointStrain_ << ") is kept in "
             << file(kPreviousCheckpointFile).string() << " (densus export reads either file)";
        addLine(kept.str());
      }
      writeCheckpoint(file(kCheckpointFile).string(), c);
      std::ostringstream line;
      // The start of the failing step: finite and consistent, though after a time-step collapse
      // it may already be far from physical.
      line << "the state at the start of the failing step (step " << state_.step << ", strain " << state_.strain
           << ") is in " << file(kCheckpointFile).string();
      addLine(line.str());
    } catch (const std::exception& e) {
      addLine(std::string("could not write a checkpoint of the last good state: ") + e.what());
    }
  } else if (lastCheckpointStrain_ >= 0) {
    std::ostringstream line;
    line << "the last checkpoint (strain " << lastCheckpointStrain_ << ") is in " << file(kCheckpointFile).string();
    addLine(line.str());
  }
  try {
    writeRunSummary("failed", error.what());
  } catch (const std::exception& e) {
    addLine(std::string("could not write summary.json: ") + e.what());
  }
  throw NumericalError(error.what(), detail, error.stateIsGood());
}

RunOutcome Run::execute(Checkpoint* from) {
  segmentStart_ = wallClock();
  if (!options_.makeBackend) throw std::logic_error("RunOptions::makeBackend is not set");
  backend_ = options_.makeBackend(scene_);
  if (scene_.backend.threads > 0) {
    omp_set_num_threads(scene_.backend.threads);
    threadChoice_ = "backend.threads = " + std::to_string(scene_.backend.threads);
  } else if (scene_.backend.name == "cpu") {  // the cores not taken by other running processes
    const ThreadChoice choice = defaultThreadCount();
    omp_set_num_threads(choice.threads);
    threadChoice_ = std::to_string(choice.threads) + " (" + choice.reason + ")";
  }
  stages_ = stagesOf(scene_);
  auto target = [&](double value) {
    return scene_.control.mode == "stress" ? units::stressToCode(value) : value;
  };
  const double checkpointInterval = scene_.output.checkpoint_interval;
  clockIsTraversed_ = scene_.control.mode == "rate" || scene_.oscillation.enabled;
  recordReversal_ = hasShearReversal(stages_);
  if (scene_.oscillation.enabled) oscillation_ = std::make_unique<OscillatoryShear>(oscillationFromScene(scene_));
  if (from) {
    state_ = std::move(from->state);
    stage_ = from->stage;
    nextRecord_ = from->nextRecord;
    nextFrame_ = from->nextFrame;
    nextCheckpoint_ = from->nextCheckpoint;
    totals_ = from->totals;
    strainTraversed_ = from->strainTraversed;
    strainDirected_ = from->strainDirected;
    reversalStrain_ = from->reversalStrain;
    if (oscillation_) oscillation_->restore(from->oscillation, file(kCheckpointFile).string());
    lastCheckpointStrain_ = state_.strain;
    if (stage_ >= stages_.size())
      throw InputError(file(kCheckpointFile).string() + ": corrupted checkpoint: stage " +
                       std::to_string(stage_) + " of a scene with " + std::to_string(stages_.size()));
  } else {
    RelaxationReport relaxation;
    RelaxationProgress relaxing;
    if (options_.onProgress)
      relaxing = [this](int iteration, double minGap) {
        RunProgress p;
        p.event = RunProgress::Event::Relaxing;
        p.relaxationIteration = iteration;
        p.relaxationMaxIterations = scene_.relaxation.max_iterations;
        p.relaxationMinGap = minGap;
        options_.onProgress(p);
      };
    state_ = initialState(scene_, &relaxation, options_.stopRequested, relaxing);
    totals_.relaxationIterations = relaxation.iterations;
    if (!scene_.particles.configuration.empty()) recordConfigurationSize();
    nextRecord_ = scene_.output.interval;
    nextFrame_ = scene_.output.particles_interval;
    nextCheckpoint_ = checkpointInterval > 0 ? checkpointInterval : std::numeric_limits<double>::infinity();
  }
  direction_ = shearDirection(stages_[stage_]);
  backend_->configure(physicsFromScene(scene_, stages_[stage_].value));
  backend_->upload(state_);
  stepper_ = std::make_unique<Stepper>(*backend_, controlFromScene(scene_));
  if (from) {
    backend_->setSolution(from->solution);
    backend_->counters() = from->counters;
    stepper_->setTimeStepState(from->timeStep);
  }
  backend_->updatePairs(true);
  stepper_->setTarget(target(stages_[stage_].value));
  // An oscillating stress has no steady viscous time to judge the flow by: no monitor then.
  if (scene_.control.mode == "stress" && scene_.jamming.enabled && !scene_.oscillation.enabled) {
    jamming_ = std::make_unique<JammingMonitor>(jammingCriterionFromScene(scene_), stages_[stage_].value);
    jamming_->restart(state_.time, state_.strain, stages_[stage_].value);
    if (from) jamming_->setMarks(from->jamming, state_.time, state_.strain);
  }

  RunOutcome outcome;
  outcome.trajectoryPath = file(kTrajectory).string();
  outcome.summaryPath = file(kSummary).string();
  outcome.checkpointPath = file(kCheckpointFile).string();
  std::vector<Vec3> u, omega;
  auto writeFrame = [&](double gammaDot) {
    backend_->download(state_);
    totalVelocities(state_, gammaDot, u, omega);
    writer_->appendFrame(state_.step, state_.time, state_.strain, state_.box, state_.position, u, omega);
  };
  if (from) {
    writer_ = std::make_unique<H5mdWriter>(outcome.trajectoryPath, state_.size(), state_.step);
    if (options_.endStrain > 0) writer_->setSceneToml(sceneToToml(scene_));  // the moved end strain
    if (continuesCompleted_)  // a summary that says completed must not outlive the end it names
      for (const char* name : {kSummary, "final.conf"}) fs::remove(file(name));
  } else {
    std::error_code ec;
    fs::create_directories(options_.outDir, ec);
    if (ec)
      throw RunDirectoryError(RunDirectoryError::Use::NewRun, options_.outDir,
                              "cannot create the directory (" + ec.message() + ")");
    if (!lock_) {  // the directory did not exist before: lock it now, then look again
      lockDirectory(false);
      checkOutputDirectory(options_.outDir, options_.overwrite);
    }
    if (options_.overwrite)  // a stale checkpoint or summary must not outlive the run it belonged to
      for (const char* name : {kCheckpointFile, kPreviousCheckpointFile, kSummary, "final.conf"}) fs::remove(file(name));
    H5mdStatic info;
    info.creator_version = DENSUS_VERSION " (source " DENSUS_SOURCE_REVISION ")";
    info.resolved_scene_toml = sceneToToml(scene_);
    info.radius = state_.radius;
    for (double a : state_.radius) info.species.push_back(a > 1.0 ? 1 : 0);
    for (const DimerBond& b : state_.bonds) info.bonds.push_back({static_cast<int>(b.i), static_cast<int>(b.j)});
    writer_ = std::make_unique<H5mdWriter>(outcome.trajectoryPath, info, options_.overwrite);
    writeFrame(0.0);
  }
  writer_->setRunStatus("running");

  const double end = stages_.back().end_strain;
  // The run ends at the last stage's end, or after the oscillation's last cycle.
  auto runDone = [&] { return oscillation_ ? oscillation_->done() : clock() >= end * (1 - 1e-12); };
  StepResult last;
  last.corrector.gammaDot = totals_.lastGammaDot;
  auto tell = [&](RunProgress::Event event, const ObservableRecord* record, bool completed) {
    if (!options_.onProgress) return;
    RunProgress p;
    p.event = event;
    p.step = state_.step;
    p.strain = clock();
    p.endStrain = end;
    if (oscillation_) p.endStrain = oscillation_->clockAtEnd(state_.time, clock());
    p.logInterval = scene_.output.log_interval;
    p.shearRate = last.corrector.gammaDot;
    p.record = record;
    p.completed = completed;
    options_.onProgress(p);
  };
  tell(RunProgress::Event::Started, nullptr, false);
  ObservableRecord record;
  bool recorded = false;  // record holds a record of this segment
  double outputSeconds = 0;
  while (!runDone()) {
    if (clock() >= stages_[stage_].end_strain * (1 - 1e-12) && stage_ + 1 < stages_.size()) {
      ++stage_;  // the springs follow the applied stress of the stage
      backend_->configure(physicsFromScene(scene_, stages_[stage_].value));
      stepper_->setTarget(target(stages_[stage_].value));
      if (jamming_) jamming_->restart(state_.time, state_.strain, stages_[stage_].value);
      if (reversesShear(stages_, stage_)) reversalStrain_ = state_.strain;
      direction_ = shearDirection(stages_[stage_]);
    }
    std::ostringstream where;
    where << "step " << state_.step << " at strain " << state_.strain;
    const double timeBefore = state_.time;
    try {
      if (oscillation_) {
        const TimeDependentControl control = oscillation_->control(state_.time);
        last = stepper_->step(std::numeric_limits<double>::infinity(), where.str(), &control);
      } else {
        last = stepper_->step(stages_[stage_].end_strain - clock(), where.str());
      }
    } catch (const NumericalError& e) {
      totals_.outputSeconds += outputSeconds;
      failure(e);
    }
    state_.step += 1;
    state_.strain += last.strainIncrement;
    strainTraversed_ += std::fabs(last.strainIncrement);
    strainDirected_ += direction_ * last.strainIncrement;
    state_.time += last.dt;
    totals_.lastGammaDot = last.corrector.gammaDot;
    totals_.cgIterations += last.cgIterations;
    totals_.cgSolves += 2;
    totals_.recordIterations += last.cgIterations;
    totals_.recordResidual = std::max(totals_.recordResidual, last.cgResidual);
    totals_.worstResidual = std::max(totals_.worstResidual, last.cgResidual);
    totals_.maxStepIterations = std::max(totals_.maxStepIterations, double(last.cgIterations));
    if (!(state_.time > timeBefore)) {  // the absolute floor of the time step
      std::ostringstream msg;
      msg << where.str() << ": time step collapsed: dt = " << last.dt
          << " no longer advances the time t = " << timeBefore;
      totals_.outputSeconds += outputSeconds;
      failure(NumericalError(msg.str(), "", true));
    }
    if (oscillation_)
      if (const auto cycle = oscillation_->addStep(timeBefore, state_.time, last, state_.strain))
        writeOscillationCycle(*writer_, *cycle, state_.step, state_.time, scene_.oscillation.angular_frequency);
    const bool finished = runDone();
    const bool jammed = !finished && jamming_ && jamming_->observe(state_.time, state_.strain);
    if (clock() >= nextRecord_ * (1 - 1e-12) || finished || jammed) {
      const double t0 = wallClock();
      record = makeRecord(state_, last, backend_->pairStatistics());
      record.cg_iterations = static_cast<int>(totals_.recordIterations);
      record.cg_residual = totals_.recordResidual;
      totals_.recordIterations = 0;
      totals_.recordResidual = 0;
      writer_->appendObservables(record);
      if (!state_.bonds.empty()) {
        backend_->download(state_);
        writeDimerObservables(*writer_, state_);
        writer_->appendSeries("dimers/max_bond_stretch", state_.step, state_.time,
                              {backend_->pairStatistics().maxBondStretch}, "1");
      }
      writer_->appendSeries("stage", state_.step, state_.time, {double(stage_)}, "1");
      if (recordReversal_)
        writer_->appendSeries("strain_since_reversal", state_.step, state_.time,
                              {direction_ * (state_.strain - reversalStrain_)}, "1");
      scheduleAfter(nextRecord_, scene_.output.interval, clock());
      if (scene_.output.particles_interval > 0 && clock() >= nextFrame_ * (1 - 1e-12) && !finished) {
        writeFrame(last.corrector.gammaDot);
        scheduleAfter(nextFrame_, scene_.output.particles_interval, clock());
      }
      outputSeconds += wallClock() - t0;
      PhaseCounter& c = backend_->counters().phases["output"];
      ++c.calls;
      recorded = true;
      tell(RunProgress::Event::Record, &record, false);
    } else {
      tell(RunProgress::Event::Step, recorded ? &record : nullptr, false);
    }
    if (jammed) {  // the flow has stopped: the jammed state is the result
      totals_.outputSeconds += outputSeconds;
      writeFrame(last.corrector.gammaDot);
      writeFinalConfiguration();
      const JammingVerdict verdict = jamming_->verdict();
      const double stress = jamming_->stress();
      jamming_->restart(state_.time, state_.strain, stress);  // a resumed run watches a new window
      Checkpoint c = snapshot("jammed");
      c.solution = backend_->solution();
      writeCheckpoint(outcome.checkpointPath, c);
      writeRunSummary("jammed");  // last: a summary that says jammed has its checkpoint
      tell(RunProgress::Event::Ended, &record, false);
      outcome.steps = state_.step;
      outcome.strain = state_.strain;
      outcome.wallSeconds = totals_.wallSeconds + (wallClock() - segmentStart_);
      outcome.status = RunStatus::Jammed;
      outcome.jamming = verdict;
      outcome.criterion = jamming_->criterion();
      outcome.stress = stress;
      return outcome;
    }
    if (!finished && clock() >= nextCheckpoint_ * (1 - 1e-12)) {
      scheduleAfter(nextCheckpoint_, checkpointInterval, clock());
      totals_.outputSeconds += outputSeconds;
      outputSeconds = 0;
      checkpointAndContinue();
    }
    if (!finished && options_.stopRequested && *options_.stopRequested) {
      if (options_.stopInProgress) *options_.stopInProgress = 1;
      totals_.outputSeconds += outputSeconds;
      backend_->download(state_);
      Checkpoint c = snapshot("signal");
      c.solution = backend_->solution();
      writeCheckpoint(outcome.checkpointPath, c);
      writer_->flush();
      writeRunSummary("interrupted");
      tell(RunProgress::Event::Ended, nullptr, false);
      outcome.steps = state_.step;
      outcome.strain = state_.strain;
      outcome.wallSeconds = wallClock() - segmentStart_;
      outcome.status = RunStatus::Interrupted;
      return outcome;
    }
  }
  writeFrame(last.corrector.gammaDot);
  tell(RunProgress::Event::Ended, &record, true);
  totals_.outputSeconds += outputSeconds;

  writeFinalConfiguration();
  // Kept: a resume to a larger end strain continues from here as a stopped run would.
  Checkpoint c = snapshot("completed");
  c.solution = backend_->solution();
  writeCheckpoint(outcome.checkpointPath, c);
  writeRunSummary("completed");  // last: a summary that says completed has its checkpoint

  outcome.steps = state_.step;
  outcome.strain = state_.strain;
  outcome.wallSeconds = totals_.wallSeconds + (wallClock() - segmentStart_);
  return outcome;
}

}  // namespace

TextConfiguration textConfiguration(const SimulationState& state) {
  TextConfiguration c;
  c.Lx = c.Ly = c.Lz = state.box.L;
  c.shift = state.box.shift;
  c.position = state.position;
  c.radius = state.radius;
  c.partner = state.partner;
  return c;
}

ExportedCheckpoint exportCheckpointConfiguration(const std::string& runDir, const std::string& outPath,
                                                 bool overwrite) {
  std::error_code ec;
  // A checkpoint file named directly (a failed run's checkpoint.previous.bin, say), or a run's folder.
  const bool namedFile = fs::is_regular_file(runDir, ec);
  const fs::path dir = namedFile ? fs::path(runDir).parent_path() : fs::path(runDir);
  const fs::path checkpoint = namedFile ? fs::path(runDir) : dir / kCheckpointFile;
  if (!namedFile && !fs::is_directory(dir, ec))
    throw InputError("run directory " + runDir + ": no such folder (expected a run's folder holding " +
                     std::string(kCheckpointFile) + ", or a checkpoint file)");
  if (!fs::exists(checkpoint, ec)) {
    const bool completed = fs::exists(dir / "final.conf", ec);
    throw InputError(runDir + ": no " + std::string(kCheckpointFile) +
                     (completed ? " (the run has completed: its last state is " + (dir / "final.conf").string() + ")"
                                : " (a run writes one every output.checkpoint_interval and when it stops)"));
  }
  // Checkpoints are written atomically: one being written beside this read is either old or new.
  const Checkpoint c = readCheckpoint(checkpoint.string());
  writeConfiguration(outPath, textConfiguration(c.state), overwrite,
                     "densus configuration of " + checkpoint.string() + " at strain " +
                         std::to_string(c.state.strain) + ", step " + std::to_string(c.state.step));
  return {checkpoint.string(), c.state.strain};
}

RunOutcome runSimulation(const Scene& scene, const RunOptions& options) {
  if (scene.particles.configuration.empty())  // a configuration's count is its file's, bounded by its size
    checkParticlesFitInMemory(spheresOfScene(scene), scene.backend.name, processMemoryLimit(),
                              "particles.count = " + std::to_string(scene.particles.count));
  checkOutputDirectory(options.outDir, options.overwrite);
  Run run(scene, options);
  if (fs::is_directory(options.outDir)) {
    // Locked before anything is computed: an overwrite of a live run is refused at once.
    run.lockDirectory(false);
    checkOutputDirectory(options.outDir, options.overwrite);  // again, now that nobody writes
  }
  return run.execute(nullptr);
}

namespace {

// The end strain a resume goes on to: options.endStrain, which a completed run needs (beyond its
// end) and a stopped one may give (beyond where it stopped). Only a run of one stage has one end
// strain to move: stages and oscillation cycles are refused.
double checkExtension(const Checkpoint& checkpoint, const RunOptions& options, bool completed) {
  const Scene scene = parseScene(checkpoint.sceneToml, {}, options.outDir + "/" + kCheckpointFile + " (scene)");
  // The run's clock (Run::clock): end strains count the strain traversed in rate control, the
  // strain in the direction of shear in stress control.
  const bool traversed = scene.control.mode == "rate";
  const double clock = traversed ? checkpoint.strainTraversed : checkpoint.strainDirected;
  char at[64], asked[64];
  std::snprintf(at, sizeof at, "%.6g", clock);
  std::snprintf(asked, sizeof asked, "%.6g", options.endStrain);
  if (options.endStrain <= 0)
    throw RunDirectoryError(RunDirectoryError::Use::Resume, options.outDir,
                            std::string("the run has completed at strain ") + at +
                                " (summary.json); to shear it further, continue it to a larger integrator.end_strain",
                            RunDirectoryError::Problem::Completed);
  if (scene.oscillation.enabled || !scene.stages.empty())
    throw InputError(std::string("integrator.end_strain = ") + asked + ": a resume moves the end of a "
                     "run of one stage; this run has " +
                     (scene.oscillation.enabled ? std::string("[oscillation] (its cycles end it)")
                                                : std::string("[[stages]] (each has its own end_strain)")));
  // A stopped run sent on to the end it already has (a sweep resumes every point to its scene's end
  // strain): a plain resume, even where it stopped at that end.
  const double own = scene.integrator.end_strain;
  if (!completed && std::abs(options.endStrain - own) <= 1e-12 * own) return own;
  if (!(options.endStrain > clock * (1 + 1e-12)))
    throw InputError(std::string("integrator.end_strain = ") + asked + ": must be beyond the strain " +
                     (completed ? "the run has completed at, " : "the run stopped at, ") + at +
                     (traversed ? " (strain traversed, rate control)" : ""));
  return options.endStrain;
}

}  // namespace

RunOutcome resumeSimulation(const RunOptions& options) {
  const fs::path dir(options.outDir);
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw RunDirectoryError(RunDirectoryError::Use::Resume, options.outDir,
                            ec && ec != std::errc::no_such_file_or_directory ? "cannot use this path (" + ec.message() + ")"
                                                                             : "not a directory");
  // Held from here to the end of the run: a resume of a run that is still going is refused.
  RunDirectoryLock lock(options.outDir, true);
  const std::string summaryPath = (dir / kSummary).string();
  bool completed = false;
  if (fs::exists(summaryPath)) {
    std::ifstream in(summaryPath);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    completed = text.find("\"status\": \"completed\"") != std::string::npos;
  }
  if (completed && !fs::exists(dir / kCheckpointFile))  // completed before final checkpoints were kept
    throw RunDirectoryError(RunDirectoryError::Use::Resume, options.outDir,
                            "the run has completed and kept no checkpoint (summary.json); to shear it further, start "
                            "a run from its last state: particles.configuration = \"" +
                                (dir / "final.conf").string() + "\" (the springs of contacts and bonds start unstretched)");
  Checkpoint checkpoint = readCheckpoint((dir / kCheckpointFile).string());
  // Temporary files of a checkpoint write that was killed.
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().filename().string().rfind(std::string(".") + kCheckpointFile + ".tmp.", 0) == 0)
      fs::remove(entry.path());
  std::vector<std::string> overrides;
  if (completed || options.endStrain > 0) {
    const double end = checkExtension(checkpoint, options, completed);
    char value[40];
    std::snprintf(value, sizeof value, "%.17g", end);
    overrides.push_back(std::string("integrator.end_strain=") + value);
  }
  if (options.threads >= 0) overrides.push_back("backend.threads=" + std::to_string(options.threads));
  if (!options.backend.empty()) overrides.push_back("backend.name=\"" + options.backend + "\"");
  if (options.timePhases >= 0)
    overrides.push_back(std::string("backend.time_phases=") + (options.timePhases ? "true" : "false"));
  const Scene scene = parseScene(checkpoint.sceneToml, overrides, (dir / kCheckpointFile).string() + " (scene)");
  checkParticlesFitInMemory(static_cast<double>(checkpoint.state.size()), scene.backend.name, processMemoryLimit(),
                            (dir / kCheckpointFile).string());
  RunOptions resumed = options;
  resumed.scenePath = checkpoint.scenePath;
  Run run(scene, resumed);
  if (completed) run.continuesACompletedRun();
  return run.execute(&checkpoint);
}

}  // namespace densus
