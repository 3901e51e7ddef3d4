// Hard cases (docs/robustness.md): gaps at and below contact, volume fractions near jamming,
// stress jumps of three decades, kissing and nearly spherical dimers, no and strong friction,
// long runs with many Lees-Edwards wraps; and the engine's own guards (CG failures, time-step
// collapse, the last good state after a failed step). Written once and run on every built
// backend (backend_instances.hpp: instances .../cpu and .../cuda), rigid dimers included.
//
// Every sheared case checks at every step: all stresses and the shear rate finite, Sigma_xy = tau
// in stress control (the rate is solved for it, §9.3), the CG residual at its tolerance, the
// minimum gap and the largest dimer bond stretch within the bounds stated per case; at the end
// every position finite and inside the box. Suites named RobustnessLong carry the ctest label
// `long` (tests/CMakeLists.txt) and are not run by scripts/test.sh by default.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <set>
#include <string>

#include "backend_instances.hpp"
#include "backends/cpu/cell_list.hpp"
#include "core/conjugate_gradient.hpp"
#include "core/initial_state.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "dense_check.hpp"
#include "test_support.hpp"

using namespace densus;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Bounds {
  double minGap = -0.05;          // no overlap deeper than 2.5% of the mean radius
  double maxDeformation = 0.02;   // | |r_ij|/s - 1 | of dimer bonds
};

struct Outcome {
  int particles = 0, steps = 0;
  double strain = 0;
  double minGap = kInf, maxDeformation = 0, worstResidual = 0, worstStressError = 0;
  double startDeformation = 0;  // bond deformation of the initial state (after relaxation)
  double minRate = kInf, maxRate = -kInf;
  bool finite = true, insideBox = true;
  std::string failure;  // a NumericalError, if any
};

bool finite(const Sym3& s) {
  return std::isfinite(s.xx) && std::isfinite(s.yy) && std::isfinite(s.zz) && std::isfinite(s.xy) &&
         std::isfinite(s.xz) && std::isfinite(s.yz);
}

// Shears a scene on the named backend the way a run does (stages included) and records the
// checks of every step. `everyStep` may inspect the backend after each step.
Outcome shear(const std::string& backendName, const Scene& scene, SimulationState state,
              const std::function<void(Backend&, const Outcome&)>& everyStep = {}) {
  Outcome out;
  out.particles = static_cast<int>(state.size());
  const std::vector<Scene::Stage> stages = stagesOf(scene);
  auto target = [&](double v) { return scene.control.mode == "stress" ? units::stressToCode(v) : v; };
  const std::unique_ptr<Backend> owned = densus::testing::makeTestBackend(backendName);
  Backend& backend = *owned;
  std::size_t stage = 0;
  backend.configure(physicsFromScene(scene, stages[0].value));
  backend.upload(state);
  backend.updatePairs(true);
  out.startDeformation = backend.pairStatistics().maxBondStretch;
  Stepper stepper(backend, controlFromScene(scene));
  stepper.setTarget(target(stages[0].value));
  const double end = stages.back().end_strain, tolerance = scene.solver.tolerance;
  try {
    while (out.strain < end * (1 - 1e-12)) {
      if (out.strain >= stages[stage].end_strain * (1 - 1e-12) && stage + 1 < stages.size()) {
        ++stage;
        backend.configure(physicsFromScene(scene, stages[stage].value));
        stepper.setTarget(target(stages[stage].value));
      }
      const StepResult r = stepper.step(stages[stage].end_strain - out.strain, "hard case");
      ++out.steps;
      out.strain += r.strainIncrement;
      const Evaluation& e = r.corrector;
      out.finite = out.finite && std::isfinite(e.gammaDot) && finite(e.stress) && std::isfinite(r.dt);
      if (scene.control.mode == "stress") {
        const double tau = target(stages[stage].value);
        // gamma_dot prop + indep: round-off relative to the larger of tau and the parts.
        const double scale = std::max({tau, std::fabs(e.split.indep.total().xy),
                                       std::fabs(e.gammaDot * e.split.prop.total().xy)});
        out.worstStressError = std::max(out.worstStressError, std::fabs(e.stress.xy - tau) / scale);
      }
      out.minRate = std::min(out.minRate, e.gammaDot);
      out.maxRate = std::max(out.maxRate, e.gammaDot);
      out.worstResidual = std::max(out.worstResidual, r.cgResidual);
      const PairStatistics p = backend.pairStatistics();
      if (p.pairs > 0) out.minGap = std::min(out.minGap, p.minGap);
      out.maxDeformation = std::max(out.maxDeformation, p.maxBondStretch);
      if (everyStep) everyStep(backend, out);
    }
  } catch (const NumericalError& e) {
    out.failure = e.what();
  }
  SimulationState final;
  backend.download(final);
  for (const Vec3& r : final.position) {
    out.finite = out.finite && std::isfinite(r.x) && std::isfinite(r.y) && std::isfinite(r.z);
    const double L = final.box.L;
    out.insideBox = out.insideBox && r.x >= 0 && r.x < L && r.y >= 0 && r.y < L && r.z >= 0 && r.z < L;
  }
  (void)tolerance;
  return out;
}

// The checks every case shares, and one table row (docs/robustness.md) on stdout.
void expectStable(const std::string& name, const Scene& scene, const Outcome& o, const Bounds& b) {
  const auto* result = ::testing::UnitTest::GetInstance()->current_test_info()->result();
  const int partsBefore = result->total_part_count();
  EXPECT_EQ(o.failure, "") << name;
  EXPECT_TRUE(o.finite) << name << ": a non-finite value";
  EXPECT_TRUE(o.insideBox) << name << ": a particle outside the box";
  EXPECT_GE(o.strain, stagesOf(scene).back().end_strain * (1 - 1e-9)) << name;
  if (scene.control.mode == "stress") EXPECT_LT(o.worstStressError, 1e-10) << name << ": Sigma_xy != tau";
  EXPECT_LE(o.worstResidual, scene.solver.tolerance) << name << ": CG residual above tolerance";
  EXPECT_GT(o.minGap, b.minGap) << name << ": overlap deeper than the bound";
  EXPECT_LT(o.maxDeformation, b.maxDeformation) << name << ": dimer deformed beyond the bound";
  const bool pass = result->total_part_count() == partsBefore;
  std::printf("| %s | %d | %.3g | %.3g | %.3g | %.2g | %.2g | %s |\n", name.c_str(), o.particles, o.strain,
              o.minGap, o.maxDeformation, o.worstResidual, o.worstStressError, pass ? "pass" : "FAIL");
}

Scene sceneOf(const std::string& toml) { return parseScene(toml, {}, "hard case"); }

std::string base(int count, double phi, double tau, double strain, const std::string& shape = "sphere",
                 double alpha = 1.5) {
  char text[512];
  std::snprintf(text, sizeof text,
                "[particles]\ncount = %d\nphi = %.17g\nseed = 7\nshape = \"%s\"\naspect_ratio = %.17g\n"
                "[control]\nmode = \"stress\"\nvalue = %.17g\n"
                "[integrator]\nepsilon = 2e-3\nend_strain = %.17g\n"
                "[relaxation]\nmax_iterations = 2000000\n",
                count, phi, shape.c_str(), alpha, tau, strain);
  return text;
}

Outcome shearScene(const std::string& backendName, const Scene& scene) {
  return shear(backendName, scene, initialState(scene));
}

class Robustness : public densus::testing::BackendTest {};
class RobustnessGuards : public densus::testing::BackendTest {};
class RobustnessLong : public densus::testing::BackendTest {};

}  // namespace

INSTANTIATE_TEST_SUITE_P(Backends, Robustness, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, RobustnessGuards, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, RobustnessLong, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);

// ---------------------------------------------------------------------------------------------
// Gaps at and below contact

// Pairs exactly at contact (h = 0) and overlapping (h = -0.02) with every effect on: the
// operator (lubrication at the regularised gap, contact dashpots) is symmetric positive definite
// and the CG solution equals a dense direct solve.
TEST_P(Robustness, OperatorPositiveDefiniteAtAndBelowContact) {
  for (double h : {0.0, -0.02}) {
    SimulationState s = densus::testing::twoSpheres(1.0, 1.4, h, densus::testing::unit({1, 0.5, 0.2}), 12);
    const Scene scene = sceneOf("[control]\nmode = \"rate\"\nvalue = 1.0\n");
    const auto backend = makeBackend();
    densus::testing::startBackend(*backend, physicsFromScene(scene), s);
    ASSERT_EQ(backend->pairStatistics().contacts, 1) << "h = " << h;
    backend->computeRhs();
    backend->prepareOperator();
    densus::testing::expectCgEqualsDenseSolve(*backend, s.size());
  }
  // A dense random start with deep overlaps (no relaxation): phi ~ 0.55, pairs down to h ~ -1.
  SimulationState s = densus::testing::randomDense(40, 8.5, 5);
  const auto backend = makeBackend();
  densus::testing::startBackend(*backend, physicsFromScene(sceneOf("")), s);
  const PairStatistics p = backend->pairStatistics();
  EXPECT_LT(p.minGap, -0.3) << "the start is meant to have deep overlaps";
  EXPECT_GT(p.contacts, 10);
  backend->computeRhs();
  backend->prepareOperator();
  densus::testing::expectCgEqualsDenseSolve(*backend, s.size());
}

// From the same kind of deeply overlapping start, stress-controlled shear stays finite and the
// springs push the overlaps open (the minimum gap at the end is above the one at the start).
TEST_P(Robustness, DeepOverlapsFromADenseRandomStartRelaxUnderShear) {
  const Scene scene = sceneOf(base(60, 0.5, 10, 0.05));
  SimulationState s = randomSpheres(60, 0.5, 1.4, 9);  // not relaxed
  double startGap = kInf;
  for (std::size_t i = 0; i < s.size(); ++i)
    for (std::size_t j = i + 1; j < s.size(); ++j) {
      const double a = s.radius[i] + s.radius[j];
      startGap = std::min(startGap, 2 * (norm(s.box.minimumImage(s.position[j] - s.position[i])) - a) / a);
    }
  ASSERT_LT(startGap, -0.5);
  double endGap = kInf;
  const Outcome o = shear(backendName(), scene, s,
                          [&](Backend& b, const Outcome&) { endGap = b.pairStatistics().minGap; });
  Bounds bounds;
  bounds.minGap = startGap - 0.01;  // never deeper than the start
  expectStable("deep overlaps, random start, tau/sigma_r = 10", scene, o, bounds);
  EXPECT_GT(endGap, startGap + 0.1) << "overlaps did not open";
}

// ---------------------------------------------------------------------------------------------
// Near jamming

struct JammingCase {
  const char* name;
  const char* shape;
  double phi, tau;
};
void PrintTo(const JammingCase& c, std::ostream* os) { *os << c.name; }

// Parameterised by backend and case: instance names read cpu_<case> and cuda_<case>.
class NearJamming : public ::testing::TestWithParam<std::tuple<std::string, JammingCase>> {
 protected:
  void SetUp() override {
    const std::string why = densus::testing::whyBackendCannotRun(std::get<0>(GetParam()));
    if (!why.empty()) GTEST_SKIP() << why;
  }
};

TEST_P(NearJamming, StaysStable) {
  const auto& [backendName, c] = GetParam();
  const bool dimer = std::string(c.shape) == "dimer";  // spring bonds: on every backend
  const Scene scene = sceneOf(base(dimer ? 50 : 100, c.phi, c.tau, 0.01, c.shape));
  expectStable(c.name, scene, shearScene(backendName, scene), Bounds{});
  // The spheres' standard preset (CG tolerance 1e-3, scenes/default.toml's) was chosen at
  // phi <= 0.56; a user who raises phi on the default scene takes it to jamming.
  if (dimer) return;
  const Scene standard = sceneOf(base(100, c.phi, c.tau, 0.01) + "[accuracy]\npreset = \"standard\"\n");
  ASSERT_EQ(standard.solver.tolerance, 1e-3);
  expectStable(std::string(c.name) + ", standard preset", standard, shearScene(backendName, standard), Bounds{});
}

INSTANTIATE_TEST_SUITE_P(Backends, NearJamming,
                         ::testing::Combine(::testing::ValuesIn(densus::testing::builtBackends()),
                                            ::testing::Values(JammingCase{"spheres_phi058_tau0p1", "sphere", 0.58, 0.1},
                                                              JammingCase{"spheres_phi058_tau100", "sphere", 0.58, 100},
                                                              JammingCase{"spheres_phi060_tau0p1", "sphere", 0.60, 0.1},
                                                              JammingCase{"spheres_phi060_tau100", "sphere", 0.60, 100},
                                                              JammingCase{"dimers15_phi058_tau0p1", "dimer", 0.58, 0.1},
                                                              JammingCase{"dimers15_phi058_tau100", "dimer", 0.58, 100})),
                         [](const auto& info) {
                           return std::get<0>(info.param) + "_" + std::get<1>(info.param).name;
                         });

// ---------------------------------------------------------------------------------------------
// Stress jumps

// tau/sigma_r 0.1 -> 100 -> 0.1: three decades up, then down. Sigma_xy follows the target in the
// very first step of each stage, and after the drop the stored elastic stress drives the flow
// backwards for a while (negative shear rates), which the integrator must handle.
TEST_P(Robustness, StressJumpsThreeDecadesAndNegativeRatesAfterTheDrop) {
  const Scene scene = sceneOf(base(80, 0.55, 0.1, 1.0) +
                              "[[stages]]\nvalue = 0.1\nend_strain = 0.01\n"
                              "[[stages]]\nvalue = 100.0\nend_strain = 0.03\n"
                              "[[stages]]\nvalue = 0.1\nend_strain = 0.035\n");
  const Outcome o = shearScene(backendName(), scene);
  expectStable("stress jump 0.1 -> 100 -> 0.1", scene, o, Bounds{});
  std::printf("shear rates between %.3g and %.3g\n", o.minRate, o.maxRate);
  EXPECT_LT(o.minRate, 0) << "the drop is meant to produce negative shear rates";
}

// ---------------------------------------------------------------------------------------------
// Dimers, friction

namespace {

// Kissing (alpha = 2) and nearly spherical (alpha = 1.05) dimers with `bond` springs or rigid.
void expectDimersStable(const std::string& backendName, const std::string& bond) {
  for (double alpha : {2.0, 1.05}) {
    const Scene scene = sceneOf(base(50, 0.5, 10, 0.01, "dimer", alpha) + "[dimer]\nbond = \"" + bond + "\"\n");
    char name[64];
    std::snprintf(name, sizeof name, "dimers alpha = %g, %s", alpha, bond.c_str());
    const Outcome o = shearScene(backendName, scene);
    // Rigid bodies keep the bond lengths of the relaxed start (within 1e-3 of rest, so up to
    // 0.7 % of s at alpha = 1.05) to round-off; springs stay within 2 % of s.
    Bounds bounds;
    bounds.maxDeformation = bond == "rigid" ? o.startDeformation + 1e-9 : 0.02;
    expectStable(name, scene, o, bounds);
  }
}

}  // namespace

TEST_P(Robustness, KissingAndNearlySphericalSpringDimers) { expectDimersStable(backendName(), "spring"); }

TEST_P(Robustness, KissingAndNearlySphericalRigidDimers) {
  expectDimersStable(backendName(), "rigid");
}

TEST_P(Robustness, FrictionlessAndStrongFriction) {
  for (double mu : {0.0, 1.0}) {
    const Scene scene = sceneOf(base(100, 0.56, 10, 0.01) + "[contact]\nfriction = " + std::to_string(mu) + "\n");
    expectStable(mu == 0 ? "spheres phi = 0.56, mu_p = 0" : "spheres phi = 0.56, mu_p = 1", scene,
                 shearScene(backendName(), scene), Bounds{});
  }
}

// ---------------------------------------------------------------------------------------------
// Lees-Edwards wraps: the volume fraction cannot drift (fixed box, every particle kept inside
// it) and the Verlet list never loses a pair: every pair within the interaction range by brute
// force at the current positions is in the backend's list, and the list has no duplicates.

namespace {

void expectNoLostPairs(const std::string& backendName, const std::string& toml, const char* name) {
  const Scene scene = sceneOf(toml);
  SimulationState s = initialState(scene);
  const double phi0 = [&] {
    double v = 0;
    for (double a : s.radius) v += 4.0 / 3.0 * M_PI * a * a * a;
    return v / (s.box.L * s.box.L * s.box.L);
  }();
  const double range = physicsFromScene(scene).interactionRange();
  int checks = 0, lost = 0, duplicated = 0;
  double lastShift = 0, wraps = 0;
  double finalL = 0;
  std::size_t finalCount = 0;
  const Outcome o = shear(backendName, scene, s, [&](Backend& b, const Outcome& now) {
    finalL = b.box().L;
    if (b.box().shift < lastShift) ++wraps;
    lastShift = b.box().shift;
    if (now.steps % 25 != 0) return;
    SimulationState at = s;  // radii and partners; download() brings the positions
    b.download(at);
    finalCount = at.position.size();
    const auto truth = cpu::bruteForcePairList(at.position, at.radius, at.partner, at.box, range, 0.0);
    std::set<std::pair<std::uint32_t, std::uint32_t>> listed;
    const ListedPairs list = b.listedPairs();
    std::vector<std::uint32_t> stateOf(at.size());  // stored index -> state index
    for (std::size_t p = 0; p < at.size(); ++p) stateOf[b.slot(p)] = static_cast<std::uint32_t>(p);
    for (std::size_t k = 0; k < list.size(); ++k) {
      const std::uint32_t i = stateOf[list.i[k]], j = stateOf[list.j[k]];
      if (!listed.insert({std::min(i, j), std::max(i, j)}).second) ++duplicated;
    }
    for (std::size_t k = 0; k < truth.size(); ++k)
      if (!listed.count({truth.i[k], truth.j[k]})) ++lost;
    ++checks;
  });
  expectStable(name, scene, o, Bounds{});
  // The volume fraction is fixed by the box and the particles: same L, same count, all inside.
  EXPECT_EQ(finalL, s.box.L);
  EXPECT_EQ(finalCount, s.size());
  EXPECT_GT(phi0, 0.49);
  EXPECT_GT(checks, 5);
  EXPECT_EQ(lost, 0);
  EXPECT_EQ(duplicated, 0);
  EXPECT_GE(wraps, std::floor(o.strain) - 1) << "the shift wraps once per strain unit";
  std::printf("%s: %d pair-list checks, %g wraps\n", name, checks, wraps);
}

}  // namespace

TEST_P(Robustness, LeesEdwardsWrapsLoseNoPairs) {
  expectNoLostPairs(backendName(), base(60, 0.5, 10, 2.0), "60 spheres, 2 strain units");
}

// ---------------------------------------------------------------------------------------------
// The engine's guards

namespace {

// A backend whose operator is a small dense matrix (identity preconditioner): drives the CG's
// failure detection with operators no physical backend would produce.
class MatrixBackend final : public Backend {
 public:
  MatrixBackend(Eigen::MatrixXd A, Eigen::VectorXd b) : A_(std::move(A)), b_(std::move(b)) {
    for (auto& v : v_) v = Eigen::MatrixXd::Zero(A_.rows(), 2);
    v_[1].col(0) = b_;
    v_[1].col(1) = b_;
  }
  bool frozen = false;  // updateIterate reports no progress (a stalled iteration)
  std::string name() const override { return "matrix"; }
  void configure(const PhysicsParameters&) override {}
  void upload(const SimulationState&) override {}
  void download(SimulationState&) override {}
  void updatePairs(bool) override {}
  PairStatistics pairStatistics() override { return {}; }
  void computeRhs() override {}
  void prepareOperator() override {}
  void applyResistance(SolverVector in, SolverVector out) override { at(out) = A_ * at(in); }
  PerColumn dot(SolverVector a, SolverVector b) override {
    return {at(a).col(0).dot(at(b).col(0)), at(a).col(1).dot(at(b).col(1))};
  }
  void zero(SolverVector v) override { at(v).setZero(); }
  void scale(SolverVector v, const PerColumn& f) override {
    at(v).col(0) *= f[0];
    at(v).col(1) *= f[1];
  }
  PerColumn startResidual() override {
    at(SolverVector::R) = at(SolverVector::B) - at(SolverVector::Q);
    at(SolverVector::Z) = at(SolverVector::R);
    at(SolverVector::P) = at(SolverVector::Z);
    return dot(SolverVector::R, SolverVector::Z);
  }
  std::array<PerColumn, 2> updateIterate(const PerColumn& alpha) override {
    for (int c = 0; c < 2; ++c) {
      at(SolverVector::X).col(c) += alpha[c] * at(SolverVector::P).col(c);
      at(SolverVector::R).col(c) -= alpha[c] * at(SolverVector::Q).col(c);
    }
    at(SolverVector::Z) = at(SolverVector::R);
    // Frozen: the residual reported stays at |b|^2 (its starting value from X = 0).
    const PerColumn rr = frozen ? PerColumn{b_.squaredNorm(), b_.squaredNorm()} : dot(SolverVector::R, SolverVector::R);
    return {rr, rr};
  }
  void updateDirection(const PerColumn& beta) override {
    for (int c = 0; c < 2; ++c)
      at(SolverVector::P).col(c) = at(SolverVector::Z).col(c) + beta[c] * at(SolverVector::P).col(c);
  }
  StressSplit stresslets() override { return {}; }
  double maxVelocity(double) override { return 1; }
  void beginStep() override {}
  void predictorMove(double, double, double) override {}
  void correctorMove(double, double, double) override {}
  std::size_t slot(std::size_t p) const override { return p; }
  std::vector<double> readVector(SolverVector) const override { return {}; }
  void writeVector(SolverVector, const std::vector<double>&) override {}
  ListedPairs listedPairs() const override { return {}; }
  const LeesEdwardsBox& box() const override { return box_; }
  RunSummary& counters() override { return counters_; }

 private:
  Eigen::MatrixXd& at(SolverVector v) { return v_[static_cast<int>(v)]; }
  Eigen::MatrixXd A_;
  Eigen::VectorXd b_;
  Eigen::MatrixXd v_[6];
  LeesEdwardsBox box_;
  RunSummary counters_;
};

}  // namespace

// A fake backend (a dense matrix) drives the solver's failure detection: independent of the
// physical backends, so it runs once.
TEST(ConjugateGradientGuards, ReportWhyTheSolveFailed) {
  const int n = 6;
  Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(n, 1, 2);
  CgOptions options;
  options.tolerance = 1e-12;
  {  // SPD: converges, the history starts at 1 and ends at the tolerance.
    Eigen::MatrixXd A = Eigen::MatrixXd::Identity(n, n) * 3 + Eigen::MatrixXd::Ones(n, n);
    MatrixBackend m(A, b);
    const CgResult r = conjugateGradient(m, options);
    EXPECT_TRUE(r.converged);
    EXPECT_EQ(r.failure, CgFailure::None);
    EXPECT_EQ(r.history.front()[0], 1.0);
    EXPECT_LE(r.history.back()[0], 1e-12);
    EXPECT_EQ(r.history.size(), static_cast<std::size_t>(r.iterations + 1));
  }
  {  // Indefinite: p.A p <= 0 is detected at once instead of iterating to the limit.
    Eigen::MatrixXd A = Eigen::MatrixXd::Identity(n, n);
    A(0, 0) = -50;
    MatrixBackend m(A, Eigen::VectorXd::Ones(n));
    const CgResult r = conjugateGradient(m, options);
    EXPECT_FALSE(r.converged);
    EXPECT_EQ(r.failure, CgFailure::NotPositiveDefinite);
    EXPECT_LT(r.iterations, 3);
  }
  {  // A NaN in the right-hand side.
    Eigen::VectorXd bad = b;
    bad[2] = std::nan("");
    MatrixBackend m(Eigen::MatrixXd::Identity(n, n), bad);
    const CgResult r = conjugateGradient(m, options);
    EXPECT_FALSE(r.converged);
    EXPECT_EQ(r.failure, CgFailure::NonFinite);
    EXPECT_EQ(r.iterations, 0);
  }
  {  // An iteration that makes no progress is a stall after stallIterations.
    MatrixBackend m(Eigen::MatrixXd::Identity(n, n) * 2 + Eigen::MatrixXd::Ones(n, n), b);
    m.frozen = true;
    options.stallIterations = 30;
    const CgResult r = conjugateGradient(m, options);
    EXPECT_EQ(r.failure, CgFailure::Stalled);
    EXPECT_EQ(r.iterations, 30);
  }
}

namespace {

SimulationState downloaded(Backend& b) {
  SimulationState s;
  b.download(s);
  return s;
}

void expectSameState(const SimulationState& a, const SimulationState& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t p = 0; p < a.size(); ++p) {
    EXPECT_EQ(a.position[p].x, b.position[p].x) << p;
    EXPECT_EQ(a.position[p].y, b.position[p].y) << p;
    EXPECT_EQ(a.position[p].z, b.position[p].z) << p;
  }
  EXPECT_EQ(a.box.shift, b.box.shift);
  ASSERT_EQ(a.contacts.size(), b.contacts.size());
  for (std::size_t k = 0; k < a.contacts.size(); ++k) {
    EXPECT_EQ(a.contacts[k].i, b.contacts[k].i);
    EXPECT_EQ(a.contacts[k].xi.x, b.contacts[k].xi.x);
    EXPECT_EQ(a.contacts[k].sticking, b.contacts[k].sticking);
  }
}

}  // namespace

// A failed step leaves the backend at the start of that step (the last good state), whether it
// failed before the move (CG iteration limit) or after it (revertStep).
TEST_P(RobustnessGuards, FailedStepsLeaveTheLastGoodState) {
  const Scene scene = sceneOf(base(60, 0.52, 10, 1.0));
  SimulationState s = initialState(scene);
  const auto owned = makeBackend();
  Backend& backend = *owned;
  densus::testing::startBackend(backend, physicsFromScene(scene), s);
  ControlSettings c = controlFromScene(scene);
  Stepper stepper(backend, c);
  for (int k = 0; k < 20; ++k) stepper.step(1.0, "warm up");
  ASSERT_GT(backend.pairStatistics().contacts, 0);
  const SimulationState before = downloaded(backend);

  // The predictor solve fails: nothing has moved.
  c.cg.maxIterations = 1;
  c.cg.warmStart = false;
  Stepper failing(backend, c);
  try {
    failing.step(1.0, "step 20");
    FAIL() << "a one-iteration CG converged";
  } catch (const NumericalError& e) {
    EXPECT_NE(std::string(e.what()).find("did not converge"), std::string::npos) << e.what();
    EXPECT_NE(e.detail().find("residual history"), std::string::npos) << e.detail();
    EXPECT_TRUE(e.stateIsGood());
  }
  {
    SCOPED_TRACE("after the failed predictor solve");
    expectSameState(before, downloaded(backend));
  }

  // A move, then revertStep: the state of the step start comes back, contact stretches included.
  Stepper ok(backend, controlFromScene(scene));
  ok.evaluate();
  backend.beginStep();
  const SimulationState atStart = downloaded(backend);
  backend.predictorMove(1.0, 0.5, 0.5 * backend.box().L);
  backend.updatePairs(false);
  ASSERT_TRUE(backend.revertStep());
  SCOPED_TRACE("after revertStep");
  expectSameState(atStart, downloaded(backend));
}

// The collapse guard: steps far below the typical one for collapseSteps steps stop the run with
// a diagnostic; the state is the start of the step that tripped it. (The fraction is set above
// 1 so that ordinary steps count as small.)
TEST_P(RobustnessGuards, TimeStepCollapseStopsTheRun) {
  const Scene scene = sceneOf(base(40, 0.45, 1, 1.0));
  SimulationState s = initialState(scene);
  const auto owned = makeBackend();
  Backend& backend = *owned;
  densus::testing::startBackend(backend, physicsFromScene(scene), s);
  ControlSettings c = controlFromScene(scene);
  c.collapseFraction = 100;
  c.collapseSteps = 5;
  Stepper stepper(backend, c);
  int steps = 0;
  SimulationState before;
  try {
    for (; steps < 20; ++steps) {
      before = downloaded(backend);
      stepper.step(1.0, "step " + std::to_string(steps));
    }
  } catch (const NumericalError& e) {
    EXPECT_NE(std::string(e.what()).find("time step collapsed"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("a smaller integrator.epsilon"), std::string::npos) << e.what();
    EXPECT_TRUE(e.stateIsGood());
  }
  EXPECT_EQ(steps, 5) << "one step to learn the typical dt, then 5 small ones";
  expectSameState(before, downloaded(backend));
  EXPECT_EQ(stepper.timeStepState().smallSteps, 5);
}

// ---------------------------------------------------------------------------------------------
// Long cases (ctest label `long`)

TEST_P(RobustnessLong, NearJammingLarger) {
  for (const JammingCase& c : {JammingCase{"spheres_phi060_tau0.1_N500", "sphere", 0.60, 0.1},
                               JammingCase{"spheres_phi060_tau100_N500", "sphere", 0.60, 100},
                               JammingCase{"dimers15_phi058_tau100_ND250", "dimer", 0.58, 100}}) {
    const bool dimer = std::string(c.shape) == "dimer";
    const Scene scene = sceneOf(base(dimer ? 250 : 500, c.phi, c.tau, 0.02, c.shape));
    expectStable(c.name, scene, shearScene(backendName(), scene), Bounds{});
  }
}

TEST_P(RobustnessLong, FiftyStrainUnitsManyWrapsNoDriftNoLostPairs) {
  expectNoLostPairs(backendName(), base(100, 0.5, 10, 50.0), "100 spheres, 50 strain units");
}
