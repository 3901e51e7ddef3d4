// Dimer suspensions (PHYSICS.md §2.2, §7, §8, §11.2): initial states, the Jeffery orbit of an
// isolated bonded dimer, the bond stress, and the operator with dashpots. The backend tests are
// written once and run on every built backend (backend_instances.hpp), rigid dimers included.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>

#include "backend_instances.hpp"
#include "backends/cpu/cell_list.hpp"
#include "core/conjugate_gradient.hpp"
#include "core/initial_state.hpp"
#include "core/io/configuration_io.hpp"
#include "core/scene.hpp"
#include "core/order_parameter.hpp"
#include "physics/dimer_bond.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "dense_check.hpp"
#include "test_support.hpp"

using namespace densus;
using densus::testing::startBackend;

namespace {

SimulationState isolatedDimer(double a, double alpha, Vec3 n, double L = 30) {
  SimulationState s;
  s.box.L = L;
  const double rest = dimer::restSeparation(a, alpha);
  const Vec3 c{0.5 * L, 0.5 * L, 0.5 * L};
  s.position = {c - (0.5 * rest) * n, c + (0.5 * rest) * n};
  s.radius = {a, a};
  s.partner = {1, 0};
  s.velocity.assign(2, Vec6{});
  s.bonds = {{0, 1, rest, {}, {}}};
  return s;
}

ControlSettings rateControl(double gammaDot) {
  ControlSettings c;
  c.stressControl = false;
  c.target = gammaDot;
  c.cg.tolerance = 1e-12;
  return c;
}

// Angle of the bond in the x-y (shear) plane.
double bondAngle(Backend& backend) {
  SimulationState scratch;
  backend.download(scratch);
  const Vec3 r = scratch.box.minimumImage(scratch.position[1] - scratch.position[0]);
  return std::atan2(r.y, r.x);
}

class DimerJeffery : public densus::testing::BackendTest {};
class DimerStress : public densus::testing::BackendTest {};
class DimerRigid : public densus::testing::BackendTest {};
class DimerOperator : public densus::testing::BackendTest {};

}  // namespace

INSTANTIATE_TEST_SUITE_P(Backends, DimerJeffery, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, DimerStress, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, DimerRigid, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, DimerOperator, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);

namespace {

// Every pair's reduced gap above -maxOverlap and every bond at its rest separation.
void expectRelaxed(const SimulationState& s, double maxOverlap) {
  const auto pairs = cpu::bruteForcePairList(s.position, s.radius, s.partner, s.box, 0.0, 0.0);
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const Vec3 d = s.box.minimumImage(s.position[pairs.j[k]] - s.position[pairs.i[k]]);
    const double sum = s.radius[pairs.i[k]] + s.radius[pairs.j[k]];
    EXPECT_GT(2 * (norm(d) - sum) / sum, -maxOverlap) << pairs.i[k] << " " << pairs.j[k];
  }
  for (const DimerBond& b : s.bonds)
    EXPECT_NEAR(norm(s.box.minimumImage(s.position[b.j] - s.position[b.i])), b.rest, maxOverlap);
}

}  // namespace

// The initial state and the brute-force overlap check touch no backend.
TEST(DimerInitialState, NoOverlapsBondsAtRestAndTheUnionVolumeFraction) {
  for (double alpha : {1.05, 1.5, 2.0}) {
    SimulationState s = randomDimers(150, 0.5, alpha, 1.4, 9);
    ASSERT_EQ(s.size(), 300u);
    relaxOverlaps(s, 1e-3, 200000);
    SCOPED_TRACE("alpha " + std::to_string(alpha));
    expectRelaxed(s, 1e-3);
    double volume = 0;
    for (const DimerBond& b : s.bonds) {
      const Vec3 r = s.box.minimumImage(s.position[b.j] - s.position[b.i]);
      // The stretch starts as the length mismatch along the bond (§7.1).
      EXPECT_NEAR(norm(b.xiT), std::fabs(norm(r) - b.rest), 1e-12);
      volume += dimer::unionVolume(s.radius[b.i], b.rest);
    }
    EXPECT_NEAR(volume / std::pow(s.box.L, 3), 0.5, 1e-12) << "alpha " << alpha;
  }
}

namespace {

// A spring run's final configuration has its bonds stretched; read for rigid dimers, which keep
// the separation they start with, each dimer is set to its rest separation about its centre and
// along its axis (the scene's aspect ratio exactly), while spring dimers keep the file's
// positions and start with the file's stretch. One dimer straddles the sheared boundary y = L.
TEST(DimerInitialState, RigidDimersReadFromAFileTakeTheirRestSeparation) {
  const double a = 1, alpha = 1.5, L = 20, rest = dimer::restSeparation(a, alpha);
  TextConfiguration file;
  file.Lx = file.Ly = file.Lz = L;
  file.shift = 3.25;
  const Vec3 axisA = (1 / std::sqrt(3.0)) * Vec3{1, 1, 1}, axisB{0, 1, 0};
  const double stretchA = 1.004, stretchB = 0.997;  // within 0.01 of alpha, as a saved run's
  const Vec3 centreA{5, 6, 7}, centreB{12, L - 0.1, 9};
  file.position = {centreA - (0.5 * rest * stretchA) * axisA, centreA + (0.5 * rest * stretchA) * axisA,
                   centreB - (0.5 * rest * stretchB) * axisB, centreB + (0.5 * rest * stretchB) * axisB};
  file.radius = {a, a, a, a};
  file.partner = {1, 0, 3, 2};
  SimulationState box;
  box.box.L = L;
  box.box.shift = file.shift;
  for (Vec3& r : file.position) r = box.box.wrap(r);  // the second dimer's upper sphere wraps
  const std::string path = ::testing::TempDir() + "densus_rigid_from_file.conf";
  writeConfiguration(path, file, true);
  Scene scene;
  scene.particles.shape = "dimer";
  scene.particles.aspect_ratio = alpha;
  scene.particles.configuration = path;
  const std::vector<Vec3> centres{centreA, centreB}, axes{axisA, axisB};
  const std::vector<double> stretches{stretchA, stretchB};
  for (const std::string bond : {"rigid", "spring"}) {
    SCOPED_TRACE("dimer.bond = " + bond);
    scene.dimer.bond = bond;
    const SimulationState s = initialState(scene);
    ASSERT_EQ(s.bonds.size(), 2u);
    for (std::size_t k = 0; k < 2; ++k) {
      const DimerBond& b = s.bonds[k];
      const Vec3 r = s.box.minimumImage(s.position[b.j] - s.position[b.i]);
      const double want = bond == "rigid" ? rest : rest * stretches[k];
      EXPECT_NEAR(norm(r), want, 1e-12) << "dimer " << k;
      EXPECT_NEAR(norm(b.xiT), std::fabs(want - rest), 1e-12) << "dimer " << k;
      // The axis and the centre (as an image of the file's) stay.
      EXPECT_NEAR(dot((1 / norm(r)) * r, axes[k]), 1.0, 1e-12) << "dimer " << k;
      const Vec3 centre = s.position[b.i] + 0.5 * r;
      EXPECT_LT(norm(s.box.minimumImage(centre - centres[k])), 1e-12) << "dimer " << k;
    }
    if (bond == "spring")
      for (std::size_t p = 0; p < 4; ++p) EXPECT_EQ(norm(s.position[p] - file.position[p]), 0.0) << p;
  }
  std::remove(path.c_str());
}

// Two alpha = 2 dimers crossed in an X in the plane z = 10: each sphere of one is pushed by both
// of the other's along its own axis, its bond pulls back, and no force leaves the plane.
SimulationState crossedDimers() {
  SimulationState s;
  s.box.L = 20;
  s.position = {{9, 10, 10}, {11, 10, 10}, {10, 9, 10}, {10, 11, 10}};
  s.radius.assign(4, 1.0);
  s.partner = {1, 0, 3, 2};
  s.velocity.assign(4, Vec6{});
  const double rest = dimer::restSeparation(1.0, 2.0);
  s.bonds = {{0, 1, rest, {}, {}}, {2, 3, rest, {}, {}}};
  return s;
}

}  // namespace

// Steepest descent alone stalls on crossed dimers (the relaxation's iterations before it acts
// end with the overlap); the bodies still overlapping are then placed again and it ends.
TEST(DimerInitialState, CrossedDimersStallTheDescentAndArePlacedAgain) {
  SimulationState stalled = crossedDimers();
  try {
    relaxOverlaps(stalled, 1e-3, 900, 5);
    ADD_FAILURE() << "crossed dimers relaxed without being placed again";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("overlaps remain after relaxation"), std::string::npos) << e.what();
  }
  SimulationState s = crossedDimers();
  const RelaxationReport report = relaxOverlaps(s, 1e-3, 200000, 5);
  EXPECT_GT(report.placedAgain, 0);
  EXPECT_GT(report.minGap, -1e-3);
  expectRelaxed(s, 1e-3);
}

// The generated case that stalled: 2000 alpha = 2 dimers at phi = 0.5, seed 1 (half the seeds of
// 5000 such dimers stalled too), relaxes; relaxations that do not stall on crossed dimers are not
// touched.
TEST(DimerInitialState, GeneratedDimersThatStalledRelaxAndOthersAreUntouched) {
  SimulationState s = randomDimers(2000, 0.5, 2.0, 1.4, 1);
  const RelaxationReport stalledOnce = relaxOverlaps(s, 1e-3, 200000, 1);
  EXPECT_GT(stalledOnce.placedAgain, 0);
  expectRelaxed(s, 1e-3);
  SimulationState plain = randomDimers(150, 0.5, 2.0, 1.4, 9);
  EXPECT_EQ(relaxOverlaps(plain, 1e-3, 200000, 9).placedAgain, 0);
  // A dense packing creeps to its end through long stalls at shallow gaps (about 37 600
  // iterations here): placing dimers again there only scattered new overlaps into it.
  SimulationState dense = randomDimers(500, 0.69, 1.5, 1.4, 1);
  const RelaxationReport crept = relaxOverlaps(dense, 1e-3, 200000, 1);
  EXPECT_EQ(crept.placedAgain, 0);
  EXPECT_GT(crept.iterations, 10000);
  expectRelaxed(dense, 1e-3);
}

// Beyond what the particles pack from a random start the descent is trapped: its best worst gap
// stays deep and improves too slowly to end. It ends once its pace over 20 000 iterations could not
// end it within max_iterations (here 10^6, minutes for a large system), not at max_iterations,
// naming particles.phi, for spheres and for dimers (whose placements again go on there without
// helping).
TEST(RelaxationTrapped, BeyondJammingItEndsEarlyNamingTheVolumeFraction) {
  for (const char* shape : {"sphere", "dimer"}) {
    SCOPED_TRACE(shape);
    Scene scene;
    scene.particles.shape = shape;
    scene.particles.count = std::string(shape) == "dimer" ? 150 : 300;
    scene.particles.aspect_ratio = 2.0;
    scene.particles.phi = 0.7;
    scene.relaxation.max_iterations = 1000000;
    int lastIteration = 0;
    try {
      initialState(scene, nullptr, nullptr, [&](int iteration, double) { lastIteration = iteration; });
      ADD_FAILURE() << "phi = 0.7 relaxed";
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_EQ(message.rfind("particles.phi = 0.7: the relaxation of the random start is trapped", 0), 0u)
          << message;
      EXPECT_NE(message.find("lower particles.phi"), std::string::npos) << message;
    }
    EXPECT_GE(lastIteration, 20000);
    EXPECT_LT(lastIteration, 100000);
  }
}

// A relaxation that ends after a long descent near the spheres' jamming (300 spheres at
// phi = 0.64: 34 987 iterations, its worst gap below -0.05 for the first thousands) is not cut.
TEST(RelaxationTrapped, ALongDescentThatEndsIsNotCut) {
  SimulationState s = randomSpheres(300, 0.64, 1.4, 1);
  const RelaxationReport report = relaxOverlaps(s, 1e-3, 200000, 1);
  EXPECT_GT(report.iterations, 20000);
  expectRelaxed(s, 1e-3);
}

// An isolated dimer with Stokes drag only tumbles on a Jeffery orbit. For two point-drag spheres
// at +-q n (q = s/2) moving rigidly, the torque balance gives
//   dn/dt = Omega x n + B (E n - (n.E.n) n),  B = zeta_t q^2 / (zeta_t q^2 + zeta_r),
// with zeta_t = 6 pi eta a and zeta_r = 8 pi eta a^3 (code units a and 4/3 a^3). In the shear
// plane d theta/dt = -1/2 + (B/2) cos 2 theta: the period is T = 4 pi / sqrt(1 - B^2) (= 2 pi
// (r_e + 1/r_e) with r_e = sqrt((1+B)/(1-B))), and turning from theta = 0 to -pi/2 takes T/4.
namespace {

// The time to turn by a quarter period, for alpha = 1.5 and 2, on the named backend.
void expectJefferyQuarterPeriod(const std::string& backendName, bool rigid) {
  for (double alpha : {1.5, 2.0}) {
    const double a = 1.0, q = dimer::restSeparation(a, alpha) / 2;
    const double B = a * q * q / (a * q * q + 4.0 / 3.0 * a * a * a);
    const double quarter = units::pi / std::sqrt(1 - B * B);

    PhysicsParameters p;
    p.lubrication = p.contact = p.repulsion = false;
    p.bondLaw.kt = p.bondLaw.ka = 1e4;
    // Bond dashpots (t_D = 1e-3) damp the stiff spring modes; rigid motions are their null space,
    // so they leave the orbit alone while letting the time step follow epsilon.
    p.bondLaw.gammaT = p.bondLaw.gammaA = 10;
    p.rigidDimers = rigid;
    const auto backend = densus::testing::makeTestBackend(backendName);
    startBackend(*backend, p, isolatedDimer(a, alpha, {1, 0, 0}));
    ControlSettings c = rateControl(1.0);
    c.epsilon = 1e-3;
    Stepper stepper(*backend, c);
    double time = 0, previous = bondAngle(*backend);
    while (true) {  // until the bond reaches theta = -pi/2, interpolating the last step
      const StepResult r = stepper.step(1e9, "jeffery");
      const double angle = bondAngle(*backend);
      if (angle <= -units::pi / 2) {
        time += r.dt * (previous + units::pi / 2) / (previous - angle);
        break;
      }
      time += r.dt;
      previous = angle;
      ASSERT_LT(time, 2 * quarter);
    }
    EXPECT_NEAR(time, quarter, (rigid ? 5e-4 : 2e-3) * quarter) << "alpha " << alpha << " B " << B;
    // Springs: the lab-frame stretch (§7.1) is not rotated with the bond, so the length drifts at
    // a rate ~ |omega| |xi_t| (~1e-4 per unit time here). Rigid bodies rotate exactly.
    EXPECT_LT(backend->pairStatistics().maxBondStretch, rigid ? 1e-13 : 2e-3);
  }
}

}  // namespace

TEST_P(DimerJeffery, IsolatedSpringDimerTumblesWithTheAnalyticPeriod) {
  expectJefferyQuarterPeriod(backendName(), false);
}

TEST_P(DimerJeffery, IsolatedRigidDimerTumblesWithTheAnalyticPeriod) {
  expectJefferyQuarterPeriod(backendName(), true);
}

TEST_P(DimerStress, BondStressCountedOnceByDefaultTwiceWithTheSwitch) {
  Sym3 once, twice;
  for (bool doubleCount : {false, true}) {
    PhysicsParameters p;
    p.lubrication = p.contact = p.repulsion = false;
    p.bondLaw.kt = p.bondLaw.ka = 100;
    p.dimerStressDoubleCount = doubleCount;
    SimulationState s = isolatedDimer(1.0, 1.5, densus::testing::unit({1, 1, 0}));
    s.bonds[0].xiT = Vec3{0.01, 0.01, 0};  // stretched along the bond
    const auto backend = makeBackend();
    startBackend(*backend, p, s);
    Stepper stepper(*backend, rateControl(0.0));
    const Evaluation e = stepper.evaluate();
    (doubleCount ? twice : once) = e.split.indep.bond;
  }
  // sym(r_ij, f_i) / V with f_i = k xi (towards j: tensile, positive along the bond).
  const double V = 30.0 * 30.0 * 30.0;
  const Vec3 r = 1.0 * densus::testing::unit({1, 1, 0});
  const Sym3 expected = (1.0 / V) * sym(r, Vec3{1, 1, 0});
  EXPECT_NEAR(once.xy, expected.xy, 1e-15);
  EXPECT_NEAR(once.xx, expected.xx, 1e-15);
  EXPECT_GT(once.xy, 0);
  EXPECT_NEAR(twice.xy, 2 * once.xy, 1e-16);
}

// Rigid dimers: the projected operator Pi^T R Pi is symmetric positive definite and CG solves
// it to a dense solve's answer, and stepping keeps every bond length.
TEST_P(DimerRigid, ProjectedOperatorSolvedAndSpheresMoveRigidly) {
  SimulationState s = randomDimers(20, 0.45, 1.5, 1.4, 6);
  relaxOverlaps(s, 1e-3, 100000);
  PhysicsParameters p;
  p.rigidDimers = true;
  p.contactLaw.kn = 100;
  p.contactLaw.kt = 50;
  const auto owned = makeBackend();
  Backend& backend = *owned;
  startBackend(backend, p, s);
  Stepper stepper(backend, rateControl(1.0));
  const Evaluation e = stepper.evaluate();
  // Body-space vectors: 20 dimers, 12 values each; Pi^T R Pi is SPD and CG solves it.
  EXPECT_EQ(backend.readVector(SolverVector::X).size(), 20u * 12);
  backend.computeRhs();
  backend.prepareOperator();
  densus::testing::expectCgEqualsDenseSolve(backend, 20);
  // Rigid motion keeps every bond length (the relaxed start is within 1e-3 of rest), also for
  // dimers that straddle the Lees-Edwards boundary while the shift advances.
  SimulationState before;
  backend.download(before);
  for (int k = 0; k < 100; ++k) stepper.step(1e9, "rigid");
  SimulationState after;
  backend.download(after);
  for (std::size_t b = 0; b < before.bonds.size(); ++b) {
    auto length = [](const SimulationState& st, const DimerBond& bond) {
      return norm(st.box.minimumImage(st.position[bond.j] - st.position[bond.i]));
    };
    EXPECT_NEAR(length(after, after.bonds[b]), length(before, before.bonds[b]), 1e-12) << "bond " << b;
  }
  EXPECT_GT(after.box.shift, 0.0);
  EXPECT_TRUE(std::isfinite(e.stress.xy));
  EXPECT_GT(e.split.prop.total().xy, 0);
}

TEST_P(DimerOperator, WithDashpotsSymmetricPositiveDefiniteAndCgEqualsDirectSolve) {
  SimulationState s = randomDimers(20, 0.45, 1.5, 1.4, 4);
  PhysicsParameters p;
  p.bondLaw.kt = p.bondLaw.ka = 50;
  p.bondLaw.gammaT = p.bondLaw.gammaA = 0.7;
  for (DimerBond& b : s.bonds) b.xiT = Vec3{1e-3, -2e-3, 5e-4};
  const auto backend = makeBackend();
  startBackend(*backend, p, s);
  backend->computeRhs();
  backend->prepareOperator();
  densus::testing::expectCgEqualsDenseSolve(*backend, s.size());
}
