#include "simulation.hpp"

#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "initial_state.hpp"
#include "order_parameter.hpp"
#include "io/configuration_io.hpp"
#include "io/h5md_writer.hpp"
#include "io/summary.hpp"
#include "units.hpp"
#include "backends/cpu/cpu_backend.hpp"
#ifdef DENSUS_HAVE_CUDA
#include "backends/cuda/cuda_backend.hpp"
#endif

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
  const cpu::PairList close = cpu::buildPairList(s.position, s.radius, s.partner, s.box, 0.1, 0.0);
  const auto cosines = interlockingCosines(s.box, s.position, s.radius, s.partner, close.i, close.j, 0.1);
  writer.appendSeries("dimers/cos_beta_histogram", step, t, histogram(cosines, -1.0, 1.0, 40), "count");
}

class Progress {
 public:
  Progress(double endStrain, double logInterval, bool terminal)
      : end_(endStrain), logInterval_(logInterval), terminal_(terminal), start_(wallClock()) {}

  void update(const SimulationState& s, const ObservableRecord& r, bool force = false) {
    const double now = wallClock();
    const bool due = terminal_ ? now - lastPrint_ > 0.5 : s.strain >= nextLog_;
    if (!due && !force) return;
    lastPrint_ = now;
    while (nextLog_ <= s.strain) nextLog_ += logInterval_;
    const double elapsed = now - start_;
    const double rate = elapsed > 0 ? s.step / elapsed : 0;
    const double left = s.strain > 0 ? elapsed * (end_ - s.strain) / s.strain : 0;
    std::fprintf(stderr, "%sstrain %.4f/%.4g  rate %.4g  eta_r %.4g  %.1f steps/s  left %.0f s%s",
                 terminal_ ? "\r" : "", s.strain, end_, r.shear_rate, r.rheology.eta_r, rate,
                 std::max(0.0, left), terminal_ ? "   " : "\n");
    std::fflush(stderr);
  }
  void finish() {
    if (terminal_) std::fprintf(stderr, "\n");
  }

 private:
  double end_, logInterval_;
  bool terminal_;
  double start_, lastPrint_ = 0, nextLog_ = 0;
};

}  // namespace

std::vector<Scene::Stage> stagesOf(const Scene& scene) {
  if (!scene.stages.empty()) return scene.stages;
  return {{scene.control.value, scene.integrator.end_strain}};
}

PhysicsParameters physicsFromScene(const Scene& scene, double controlValue) {
  if (std::isnan(controlValue)) controlValue = scene.control.value;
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
  p.skin = scene.neighbours.skin;
  p.bondLaw.kt = p.bondLaw.ka = scene.dimer.stiffness * stressScale;
  p.bondLaw.gammaT = p.bondLaw.gammaA = p.bondLaw.kt * scene.dimer.relaxation_time;
  p.dimerStressDoubleCount = scene.compat.dimer_stress_double_count;
  p.rigidDimers = scene.dimer.bond == "rigid";
  p.stressletRotationUsesYM = scene.compat.stresslet_rotation_uses_YM;
  p.dashpotTorqueFromForce = scene.compat.dashpot_torque_from_force;
  p.storedResistance = scene.solver.resistance == "stored";
  p.blockJacobi = scene.solver.preconditioner == "block_jacobi";
  return p;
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

std::unique_ptr<Backend> makeBackend(const std::string& name) {
  if (name == "cpu") return std::make_unique<cpu::CpuBackend>();
#ifdef DENSUS_HAVE_CUDA
  if (name == "cuda" && !cuda::deviceAvailable())
    throw InputError("backend.name = \"cuda\": no CUDA device is available");
  if (name == "cuda") return std::make_unique<cuda::CudaBackend>();
#endif
  if (name == "cuda")
    throw InputError("backend.name = \"cuda\": this build has no CUDA backend "
                     "(configure with -DDENSUS_CUDA=ON on a machine with nvcc); allowed here: cpu");
  throw InputError("backend.name = \"" + name + "\": allowed values are cpu, cuda");
}

void checkOutputDirectory(const std::string& dir, bool overwrite) {
  if (dir.empty()) throw InputError("--out: the output directory must not be empty");
  const fs::path d(dir);
  if (fs::exists(d) && !fs::is_directory(d))
    throw InputError("--out " + dir + ": exists and is not a directory");
  for (const char* name : {kTrajectory, kSummary})
    if (fs::exists(d / name) && !overwrite)
      throw InputError("--out " + dir + ": already holds a run (" + name +
                       "); choose another directory or pass --force to overwrite it");
}

RunOutcome runSimulation(const Scene& scene, const RunOptions& options) {
  const double wallStart = wallClock();
  checkOutputDirectory(options.outDir, options.overwrite);
  std::unique_ptr<Backend> backend = makeBackend(scene.backend.name);
  if (scene.backend.threads > 0) omp_set_num_threads(scene.backend.threads);

  RelaxationReport relaxation;
  SimulationState state = initialState(scene, &relaxation);
  const std::vector<Scene::Stage> stages = stagesOf(scene);
  std::size_t stage = 0;
  auto target = [&](double value) {
    return scene.control.mode == "stress" ? units::stressToCode(value) : value;
  };
  backend->configure(physicsFromScene(scene, stages[0].value));
  backend->upload(state);
  backend->updatePairs(true);
  Stepper stepper(*backend, controlFromScene(scene));
  stepper.setTarget(target(stages[0].value));

  fs::create_directories(options.outDir);
  RunOutcome outcome;
  outcome.trajectoryPath = (fs::path(options.outDir) / kTrajectory).string();
  outcome.summaryPath = (fs::path(options.outDir) / kSummary).string();
  H5mdStatic info;
  info.creator_version = DENSUS_VERSION;
  info.resolved_scene_toml = sceneToToml(scene);
  info.radius = state.radius;
  for (double a : state.radius) info.species.push_back(a > 1.0 ? 1 : 0);
  for (const DimerBond& b : state.bonds) info.bonds.push_back({static_cast<int>(b.i), static_cast<int>(b.j)});
  H5mdWriter writer(outcome.trajectoryPath, info, options.overwrite);
  std::vector<Vec3> u, omega;
  auto writeFrame = [&](double gammaDot) {
    backend->download(state);
    totalVelocities(state, gammaDot, u, omega);
    writer.appendFrame(state.step, state.time, state.strain, state.box, state.position, u, omega);
  };
  writeFrame(0.0);

  const double end = stages.back().end_strain;
  double nextRecord = scene.output.interval, nextFrame = scene.output.particles_interval;
  Progress progress(end, scene.output.log_interval,
                    options.progressOnTerminal && isatty(fileno(stderr)));
  std::int64_t cgIterations = 0, cgSolves = 0;
  // CG statistics of every solve since the last record, and over the run.
  std::int64_t recordIterations = 0;
  double recordResidual = 0, worstResidual = 0, maxStepIterations = 0;
  StepResult last;
  ObservableRecord record;
  double outputSeconds = 0;
  while (state.strain < end * (1 - 1e-12)) {
    if (state.strain >= stages[stage].end_strain * (1 - 1e-12) && stage + 1 < stages.size()) {
      ++stage;  // the springs follow the applied stress of the stage
      backend->configure(physicsFromScene(scene, stages[stage].value));
      stepper.setTarget(target(stages[stage].value));
    }
    std::ostringstream where;
    where << "step " << state.step << " at strain " << state.strain;
    last = stepper.step(stages[stage].end_strain - state.strain, where.str());
    state.step += 1;
    state.strain += last.strainIncrement;
    state.time += last.dt;
    cgIterations += last.cgIterations;
    cgSolves += 2;
    recordIterations += last.cgIterations;
    recordResidual = std::max(recordResidual, last.cgResidual);
    worstResidual = std::max(worstResidual, last.cgResidual);
    maxStepIterations = std::max(maxStepIterations, double(last.cgIterations));
    const bool finished = state.strain >= end * (1 - 1e-12);
    if (state.strain >= nextRecord * (1 - 1e-12) || finished) {
      const double t0 = wallClock();
      record = makeRecord(state, last, backend->pairStatistics());
      record.cg_iterations = static_cast<int>(recordIterations);
      record.cg_residual = recordResidual;
      recordIterations = 0;
      recordResidual = 0;
      writer.appendObservables(record);
      if (!state.bonds.empty()) {
        backend->download(state);
        writeDimerObservables(writer, state);
        writer.appendSeries("dimers/max_bond_stretch", state.step, state.time,
                            {backend->pairStatistics().maxBondStretch}, "1");
      }
      writer.appendSeries("stage", state.step, state.time, {double(stage)}, "1");
      while (nextRecord <= state.strain * (1 + 1e-12)) nextRecord += scene.output.interval;
      if (scene.output.particles_interval > 0 && state.strain >= nextFrame * (1 - 1e-12) && !finished) {
        writeFrame(last.corrector.gammaDot);
        while (nextFrame <= state.strain * (1 + 1e-12)) nextFrame += scene.output.particles_interval;
      }
      outputSeconds += wallClock() - t0;
      PhaseCounter& c = backend->counters().phases["output"];
      ++c.calls;
      progress.update(state, record);
    }
  }
  writeFrame(last.corrector.gammaDot);
  progress.update(state, record, true);
  progress.finish();
  backend->counters().phases["output"].seconds += outputSeconds;

  TextConfiguration final;
  final.Lx = final.Ly = final.Lz = state.box.L;
  final.shift = state.box.shift;
  final.position = state.position;
  final.radius = state.radius;
  final.partner = state.partner;
  writeConfiguration((fs::path(options.outDir) / "final.conf").string(), final, true,
                     "densus final configuration at strain " + std::to_string(state.strain));

  outcome.steps = state.step;
  outcome.strain = state.strain;
  outcome.wallSeconds = wallClock() - wallStart;
  RunSummary summary = backend->counters();
  summary.values["wall_seconds"] = outcome.wallSeconds;
  summary.values["steps"] = static_cast<double>(state.step);
  summary.values["strain"] = state.strain;
  summary.values["time"] = state.time;
  summary.values["cg_iterations"] = static_cast<double>(cgIterations);
  summary.values["cg_solves"] = static_cast<double>(cgSolves);
  summary.values["cg_iterations_per_solve"] = cgSolves ? double(cgIterations) / cgSolves : 0.0;
  summary.values["cg_worst_relative_residual"] = worstResidual;
  summary.values["cg_max_iterations_per_step"] = maxStepIterations;
  summary.values["steps_per_strain"] = state.strain > 0 ? state.step / state.strain : 0.0;
  summary.values["seconds_per_strain"] = state.strain > 0 ? outcome.wallSeconds / state.strain : 0.0;
  summary.values["relaxation_iterations"] = relaxation.iterations;
  summary.values["threads"] = omp_get_max_threads();
  summary.info["backend"] = backend->name();
  summary.info["scene"] = options.scenePath;
  summary.info["version"] = DENSUS_VERSION;
  summary.info["status"] = "completed";
  writeSummary(outcome.summaryPath, summary);
  return outcome;
}

}  // namespace densus
