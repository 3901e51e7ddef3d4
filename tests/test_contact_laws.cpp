// The contact laws of docs/physics: critical-load friction, rolling resistance and cohesion.
// Pair values against the hand-derived tables at the end of each docs/physics file, two-particle
// checks on every built backend (backend_instances.hpp: .../cpu and .../cuda), conservation, the
// limits in which a law reduces to the base model, and that a law that is off changes nothing.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "backend_instances.hpp"
#include "backends/cpu/cell_list.hpp"
#include "core/initial_state.hpp"
#include "core/io/checkpoint.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "physics/pair_state.hpp"
#include "physics/pair_stress.hpp"
#include "physics/pair_terms.hpp"
#include "test_support.hpp"

using namespace densus;

namespace {

constexpr double kHandDigits = 5e-6;  // the tables print 6-7 significant digits

void expectVec(Vec3 got, Vec3 want, double tol, const std::string& what) {
  EXPECT_NEAR(got.x, want.x, tol) << what;
  EXPECT_NEAR(got.y, want.y, tol) << what;
  EXPECT_NEAR(got.z, want.z, tol) << what;
}

// The contact of the docs' tables: a_i = 1, a_j = 1.4, n = z, h = -0.0025, kn = 5000, kt = 2500.
struct TablePair {
  double ai = 1, aj = 1.4, h = -0.0025;
  Vec3 n{0, 0, 1};
  Vec3 separation() const { return ((ai + aj) * (1 + 0.5 * h)) * n; }
  double gap() const { return reducedGap(norm(separation()), ai, aj); }
};

PhysicsParameters tableContactLaw(double mu) {
  PhysicsParameters p;
  p.repulsion = false;
  p.contactLaw.kn = 5000;
  p.contactLaw.kt = 2500;
  p.contactLaw.mu = mu;
  return p;
}

const Vec3 kStoredStretch{0.001, 0.002, 0.0005};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Critical-load friction: docs/physics/critical_load_friction.md

TEST(CriticalLoadPair, FrictionOnlyAboveTheCriticalLoad) {
  const TablePair c;
  struct Case {
    const char* name;
    bool clm;
    double load, mu;
    Vec3 stretch, ft, Ti, Tj;
    bool frictionless;
  };
  const Case cases[] = {
      {"off", false, 0, 0.5, {0.001, 0.002, 0}, {3, 6, 0}, {-6, 3, 0}, {-8.4, 4.2, 0}, false},
      {"F_CL=10", true, 10, 0.5, {0.001, 0.002, 0}, {3, 6, 0}, {-6, 3, 0}, {-8.4, 4.2, 0}, false},
      {"F_CL=20", true, 20, 0.5, {}, {}, {}, {}, true},
      {"F_CL=10,mu=0.2", true, 10, 0.2, {5.366563e-4, 10.733126e-4, 0}, {1.609969, 3.219938, 0},
       {-3.219938, 1.609969, 0}, {-4.507913, 2.253957, 0}, false},
  };
  for (const Case& k : cases) {
    PhysicsParameters p = tableContactLaw(k.mu);
    p.criticalLoad = k.clm;
    p.criticalLoadLaw.load = k.load;
    EXPECT_NEAR(contact::normalLoad(p.contactLaw, c.ai, c.aj, c.gap()), 18.0, 1e-9);
    Vec3 xi = kStoredStretch;
    const std::uint8_t f = updatePairState(p, true, c.ai, c.aj, c.separation(), c.gap(),
                                           InContact | Sticking, xi);
    EXPECT_TRUE(f & InContact) << k.name;
    EXPECT_EQ((f & BelowCriticalLoad) != 0, k.frictionless) << k.name;
    expectVec(xi, k.stretch, 1e-10, std::string(k.name) + " stretch");
    const auto spring = contact::springForce(p.contactLaw, c.ai, c.aj, c.gap(), c.n, xi);
    expectVec(spring.Fi, k.ft + Vec3{0, 0, -18}, kHandDigits, std::string(k.name) + " force");
    expectVec(spring.Ti, k.Ti, kHandDigits, std::string(k.name) + " T_i");
    expectVec(spring.Tj, k.Tj, kHandDigits, std::string(k.name) + " T_j");
    // A frictionless contact is not counted as frictional.
    EXPECT_EQ(countPair(f, c.gap(), true).frictional, k.frictionless ? 0 : 1) << k.name;
  }
}

TEST(CriticalLoadPair, SpringVirialLosesItsTangentialPartBelowTheLoad) {
  const TablePair c;
  const double r = 2.397;
  for (double load : {10.0, 20.0}) {
    PhysicsParameters p = tableContactLaw(0.5);
    p.criticalLoad = true;
    p.criticalLoadLaw.load = load;
    Vec3 xi = kStoredStretch;
    updatePairState(p, true, c.ai, c.aj, c.separation(), c.gap(), InContact | Sticking, xi);
    const PairStress s = pairStress(p, false, true, false, c.ai, c.aj, c.separation(), c.gap(),
                                    {}, {}, {}, {}, xi);
    EXPECT_NEAR(s.indepContact.zz, -18 * r, 1e-6);
    EXPECT_NEAR(s.indepContact.xz, load < 18 ? 1.5 * r : 0.0, 1e-6) << load;
    EXPECT_NEAR(s.indepContact.yz, load < 18 ? 3 * r : 0.0, 1e-6) << load;
    EXPECT_EQ(s.indepContact.xx, 0.0);
    EXPECT_EQ(s.indepContact.xy, 0.0);
  }
}

// A load that rises again above F_CL starts a fresh spring: the stretch lost below is not back.
TEST(CriticalLoadPair, AContactThatDropsBelowTheLoadForgetsItsStretch) {
  const TablePair c;
  PhysicsParameters p = tableContactLaw(0.5);
  p.criticalLoad = true;
  p.criticalLoadLaw.load = 10;
  Vec3 xi = kStoredStretch;
  const TablePair light{1, 1.4, -0.001};  // N = 7.2 <= 10
  std::uint8_t f = updatePairState(p, true, light.ai, light.aj, light.separation(), light.gap(),
                                   InContact | Sticking, xi);
  EXPECT_TRUE(f & BelowCriticalLoad);
  EXPECT_EQ(norm(xi), 0.0);
  f = updatePairState(p, true, c.ai, c.aj, c.separation(), c.gap(), f, xi);
  EXPECT_FALSE(f & BelowCriticalLoad);
  EXPECT_EQ(norm(xi), 0.0);
}

// ---------------------------------------------------------------------------------------------
// Cohesion: docs/physics/cohesion.md

TEST(CohesionPair, ForceAndVirialOfTheTable) {
  PhysicsParameters p;
  p.contact = false;
  p.repulsion = false;
  p.lubrication = false;
  p.cohesion = true;
  p.cohesionLaw.amplitude = 0.3;
  p.cohesionLaw.range = 0.05;
  const Vec3 n{0.6, 0, 0.8};
  struct Case {
    double ai, aj, h;
    Vec3 n, f;
    Sym3 virial;
  };
  const Case cases[] = {
      {1, 1, 0.03, n, {0.09, 0, 0.12}, {0.10962, 0, 0.19488, 0, 0.14616, 0}},
      {1, 1, -0.002, n, {0.09, 0, 0.12}, {0.107892, 0, 0.191808, 0, 0.143856, 0}},
      {1, 1, 0.06, n, {}, {}},
      {1, 1.4, 0.03, {0, 0, 1}, {0, 0, 0.175}, {0, 0, 0.4263, 0, 0, 0}},
  };
  for (const Case& k : cases) {
    const std::string name = "a_j=" + std::to_string(k.aj) + " h=" + std::to_string(k.h);
    const Vec3 d = ((k.ai + k.aj) * (1 + 0.5 * k.h)) * k.n;
    const double h = reducedGap(norm(d), k.ai, k.aj);
    Vec3 none;
    const std::uint8_t f = updatePairState(p, false, k.ai, k.aj, d, h, 0, none);
    const bool attracts = k.h <= 0.05;
    EXPECT_EQ((f & Cohesive) != 0, attracts) << name;
    EXPECT_EQ(interacts(f), attracts) << name;
    if (!attracts) continue;
    const ColumnTerms ti = cohesionRhs(p, k.ai, k.aj, d, true), tj = cohesionRhs(p, k.ai, k.aj, d, false);
    expectVec(ti.indep.lin, k.f, 1e-12, name + " on i");
    expectVec(tj.indep.lin, -1.0 * k.f, 1e-12, name + " on j");
    EXPECT_EQ(norm(ti.indep.ang) + norm(tj.indep.ang) + norm(ti.rate.lin) + norm(ti.rate.ang), 0.0);
    const PairStress s = pairStress(p, false, false, false, k.ai, k.aj, d, h, {}, {}, {}, {}, {}, true);
    EXPECT_NEAR(s.indepCohesion.xx, k.virial.xx, 1e-9) << name;
    EXPECT_NEAR(s.indepCohesion.yy, k.virial.yy, 1e-9) << name;
    EXPECT_NEAR(s.indepCohesion.zz, k.virial.zz, 1e-9) << name;
    EXPECT_NEAR(s.indepCohesion.xy, k.virial.xy, 1e-9) << name;
    EXPECT_NEAR(s.indepCohesion.xz, k.virial.xz, 1e-9) << name;
    EXPECT_NEAR(s.indepCohesion.yz, k.virial.yz, 1e-9) << name;
  }
}

TEST(CohesionPair, WidensTheInteractionRangeOnlyWhenOn) {
  PhysicsParameters p;
  const double base = p.interactionRange();
  p.cohesionLaw.range = 0.5;
  EXPECT_EQ(p.interactionRange(), base);
  p.cohesion = true;
  EXPECT_EQ(p.interactionRange(), 0.5);
}

// ---------------------------------------------------------------------------------------------
// Rolling resistance: docs/physics/rolling_resistance.md

TEST(RollingPair, HoldsBelowTheLimitAndRollsAboveIt) {
  const TablePair c;
  struct Case {
    const char* name;
    double muR, load;
    Vec3 stretch, fr, Ti;
  };
  const Case cases[] = {
      {"mu_r=0.5", 0.5, 0, {0.001, 0.002, 0}, {3, 6, 0}, {-3.5, 1.75, 0}},
      {"mu_r=0.1", 0.1, 0, {2.683282e-4, 5.366563e-4, 0}, {0.804984, 1.609969, 0}, {-0.939149, 0.469574, 0}},
      {"mu_r=0.5,F_CL=20", 0.5, 20, {}, {}, {}},
  };
  for (const Case& k : cases) {
    PhysicsParameters p = tableContactLaw(0.5);
    p.rolling = true;
    p.rollingLaw.kr = 2500;
    p.rollingLaw.mu = k.muR;
    p.criticalLoad = k.load > 0;
    p.criticalLoadLaw.load = k.load;
    Vec3 xi;  // no sliding stretch
    Vec3 xr = kStoredStretch;
    updatePairState(p, true, c.ai, c.aj, c.separation(), c.gap(), InContact | Sticking, xi, &xr);
    expectVec(xr, k.stretch, 1e-10, std::string(k.name) + " stretch");
    expectVec(rolling::quasiForce(p.rollingLaw, c.ai, c.aj, xr), k.fr, kHandDigits, std::string(k.name) + " f_r");
    const auto t = rolling::torques(p.rollingLaw, c.ai, c.aj, c.n, xr);
    expectVec(t.Ti, k.Ti, kHandDigits, std::string(k.name) + " T_i");
    expectVec(t.Tj, -1.0 * k.Ti, kHandDigits, std::string(k.name) + " T_j");
    // The torque never exceeds a_red mu_r N (= 5.25 and 1.05 here).
    EXPECT_LE(norm(t.Ti), 7.0 / 12.0 * k.muR * 18 * (1 + 1e-12)) << k.name;
    // A couple: no force on either particle.
    const ColumnTerms on = rollingRhs(p, c.ai, c.aj, c.separation(), xr, true);
    EXPECT_EQ(norm(on.indep.lin) + norm(on.rate.lin) + norm(on.rate.ang), 0.0) << k.name;
  }
}

TEST(RollingPair, GearsRollAndCoRotationSlides) {
  const Vec3 n{1, 0, 0}, up{0, 0, 1}, down{0, 0, -1};
  expectVec(rolling::rollingVelocity(n, up, down, 1, 1), {0, -1, 0}, 1e-15, "gears u_r");
  expectVec(contact::slidingVelocity(n, {}, up, down, 1, 1), {}, 1e-15, "gears u_t");
  expectVec(rolling::rollingVelocity(n, up, up, 1, 1), {}, 1e-15, "co-rotation u_r");
  expectVec(contact::slidingVelocity(n, {}, up, up, 1, 1), {0, -2, 0}, 1e-15, "co-rotation u_t");
  // Exchanging i and j (n -> -n) leaves u_r as it is: the stored stretch keeps its sign.
  const Vec3 wi{0.3, -0.2, 0.9}, wj{-0.4, 0.5, 0.1}, m = densus::testing::unit({0.2, 0.7, -0.3});
  expectVec(rolling::rollingVelocity(m, wi, wj, 1, 1.4), rolling::rollingVelocity(-1.0 * m, wj, wi, 1.4, 1), 1e-15,
            "exchange");
}

// The couple's work on the spins is minus the rate of the spring's energy (it resists rolling).
TEST(RollingPair, TheCoupleDoesMinusTheSpringsPower) {
  rolling::RollingLaw law{2500, 1};
  const Vec3 n = densus::testing::unit({0.2, 0.7, -0.3});
  Vec3 xi{0.001, -0.002, 0.0005};
  xi = xi - dot(xi, n) * n;
  const Vec3 wi{0.3, -0.2, 0.9}, wj{-0.4, 0.5, 0.1};
  const double ai = 1, aj = 1.4;
  const auto t = rolling::torques(law, ai, aj, n, xi);
  const double work = dot(t.Ti, wi) + dot(t.Tj, wj);
  const double power = dot(rolling::quasiForce(law, ai, aj, xi), rolling::rollingVelocity(n, wi, wj, ai, aj));
  EXPECT_NEAR(work, -power, 1e-14);
  EXPECT_GT(std::fabs(power), 1e-3);
}

// ---------------------------------------------------------------------------------------------
// Two particles on every backend

namespace {

using Rig = densus::testing::BackendRig;

class ContactLawPairs : public densus::testing::BackendTest {
 protected:
  Rig start(const SimulationState& s, const PhysicsParameters& p) const { return Rig(makeBackend(), s, p); }
};
class ContactLawTrajectories : public ContactLawPairs {};

// The table's contact with its stored stretch, uploaded as a contact record.
SimulationState tableContact() {
  const TablePair c;
  SimulationState s = densus::testing::twoSpheres(c.ai, c.aj, c.h, c.n);
  ContactRecord record;
  record.i = 0;
  record.j = 1;
  record.xi = kStoredStretch;
  s.contacts = {record};
  return s;
}

}  // namespace

INSTANTIATE_TEST_SUITE_P(Backends, ContactLawPairs, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, ContactLawTrajectories,
                         ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);

TEST_P(ContactLawPairs, CriticalLoadSpringForcesAndTorques) {
  struct Case { bool clm; double load; bool frictional; };
  for (const Case& k : {Case{false, 0, true}, Case{true, 10, true}, Case{true, 20, false}}) {
    PhysicsParameters p = tableContactLaw(0.5);
    p.criticalLoad = k.clm;
    p.criticalLoadLaw.load = k.load;
    Rig rig = start(tableContact(), p);
    const PairStatistics stats = rig.backend.pairStatistics();
    ASSERT_EQ(stats.contacts, 1);
    EXPECT_EQ(stats.frictional, k.frictional ? 1 : 0) << k.load;
    rig.backend.computeRhs();
    const Vec6 bi = rig.read(SolverVector::B, 1, 0), bj = rig.read(SolverVector::B, 1, 1);
    const Vec3 ft = k.frictional ? Vec3{3, 6, 0} : Vec3{};
    const std::string what = "F_CL=" + std::to_string(k.load);
    expectVec(bi.lin, ft + Vec3{0, 0, -18}, kHandDigits, what + " F_i");
    expectVec(bj.lin, -1.0 * (ft + Vec3{0, 0, -18}), kHandDigits, what + " F_j");
    expectVec(bi.ang, k.frictional ? Vec3{-6, 3, 0} : Vec3{}, kHandDigits, what + " T_i");
    expectVec(bj.ang, k.frictional ? Vec3{-8.4, 4.2, 0} : Vec3{}, kHandDigits, what + " T_j");
  }
}

// docs/physics/cohesion.md: at h* = -A_A a_red / (kn abar^2) the normal spring balances the
// attraction; inside the range the attraction alone acts, beyond it nothing.
TEST_P(ContactLawPairs, CohesionPairForcesAndEquilibriumOverlap) {
  PhysicsParameters p;
  p.repulsion = false;
  p.contactLaw.kn = 100;
  p.contactLaw.kt = 0;
  p.contactLaw.mu = 0;
  p.cohesion = true;
  p.cohesionLaw.amplitude = 0.3;
  p.cohesionLaw.range = 0.05;
  const Vec3 n = densus::testing::unit({0.6, -0.48, 0.64});
  struct Case { double h; double force; };  // force on i along n
  for (const Case& k : {Case{-0.0015, 0.0}, Case{0.03, 0.15}, Case{0.06, 0.0}}) {
    Rig rig = start(densus::testing::twoSpheres(1, 1, k.h, n), p);
    EXPECT_EQ(rig.backend.pairStatistics().contacts, k.h <= 0 ? 1 : 0);
    rig.backend.computeRhs();
    const Vec6 bi = rig.read(SolverVector::B, 1, 0), bj = rig.read(SolverVector::B, 1, 1);
    expectVec(bi.lin, k.force * n, 1e-12, "F_i at h=" + std::to_string(k.h));
    expectVec(bj.lin, -k.force * n, 1e-12, "F_j at h=" + std::to_string(k.h));
    EXPECT_LT(norm(bi.ang) + norm(bj.ang), 1e-15);
  }
}

// Pairwise equal and opposite: the attraction of a random packing sums to zero force and adds no
// torque; its virial is the sum over the pairs in range of A_A a_red r n n, from the positions.
TEST_P(ContactLawPairs, CohesionConservesForceAndItsVirialIsThePairSum) {
  PhysicsParameters p;
  p.lubrication = false;
  p.contact = false;
  p.repulsion = false;
  p.cohesion = true;
  p.cohesionLaw.amplitude = 0.7;
  p.cohesionLaw.range = 0.3;
  const SimulationState s = densus::testing::randomDense(80, 9.0, 17, 2.5);
  Rig rig = start(s, p);
  rig.backend.computeRhs();
  Vec3 force, torque;
  for (std::size_t q = 0; q < s.size(); ++q) {
    const Vec6 b = rig.read(SolverVector::B, 1, q);
    force += b.lin;
    torque += b.ang;
    EXPECT_EQ(norm(rig.read(SolverVector::B, 0, q).lin), 0.0);
  }
  EXPECT_LT(norm(force), 1e-12);
  EXPECT_EQ(norm(torque), 0.0);

  Sym3 want;
  int pairs = 0;
  const auto list = cpu::bruteForcePairList(s.position, s.radius, s.partner, s.box, 0.3, 0.0);
  for (std::size_t k = 0; k < list.size(); ++k) {
    const std::uint32_t i = list.i[k], j = list.j[k];
    const Vec3 d = s.box.minimumImage(s.position[j] - s.position[i]);
    const double r = norm(d), ai = s.radius[i], aj = s.radius[j];
    if (2 * (r - ai - aj) / (ai + aj) > 0.3) continue;
    ++pairs;
    const Vec3 e = (1.0 / r) * d;
    const double c = 0.7 * ai * aj / (ai + aj) * r;
    want += Sym3{c * e.x * e.x, c * e.y * e.y, c * e.z * e.z, c * e.x * e.y, c * e.x * e.z, c * e.y * e.z};
  }
  ASSERT_GT(pairs, 20);
  const double V = s.box.L * s.box.L * s.box.L;
  const Sym3 got = V * rig.backend.stresslets().indep.cohesion;
  const double tol = 1e-10 * (std::fabs(want.xx) + std::fabs(want.yy) + std::fabs(want.zz));
  EXPECT_NEAR(got.xx, want.xx, tol);
  EXPECT_NEAR(got.yy, want.yy, tol);
  EXPECT_NEAR(got.zz, want.zz, tol);
  EXPECT_NEAR(got.xy, want.xy, tol);
  EXPECT_NEAR(got.xz, want.xz, tol);
  EXPECT_NEAR(got.yz, want.yz, tol);
  EXPECT_GT(trace(got), 0);  // attraction is tensile
}

// ---------------------------------------------------------------------------------------------
// Trajectories

namespace {

struct Trajectory {
  std::vector<Vec3> position;
  double shift = 0, strain = 0;
  RunSummary counters;
  int frictional = 0;
};

SimulationState packing() {
  SimulationState s = randomSpheres(100, 0.52, 1.4, 23);
  relaxOverlaps(s, 1e-3, 100000);
  return s;
}

Trajectory run(std::unique_ptr<Backend> backend, const SimulationState& start, const PhysicsParameters& p,
               double tauHat, int steps) {
  Rig rig(std::move(backend), start, p);
  ControlSettings c;
  c.stressControl = true;
  c.target = units::stressToCode(tauHat);
  c.epsilon = 2e-3;
  c.cg.tolerance = 1e-9;
  Stepper stepper(rig.backend, c);
  Trajectory t;
  for (int k = 0; k < steps; ++k) t.strain += stepper.step(100.0, "test").strainIncrement;
  t.frictional = rig.backend.pairStatistics().frictional;
  SimulationState out;
  rig.backend.download(out);
  t.position = out.position;
  t.shift = out.box.shift;
  t.counters = rig.backend.counters();
  return t;
}

// Particles whose positions differ in any bit.
int differing(const Trajectory& a, const Trajectory& b) {
  int differ = 0;
  for (std::size_t q = 0; q < a.position.size(); ++q)
    if (a.position[q].x != b.position[q].x || a.position[q].y != b.position[q].y ||
        a.position[q].z != b.position[q].z)
      ++differ;
  return differ;
}

void expectBitwise(const Trajectory& a, const Trajectory& b, const std::string& what) {
  ASSERT_EQ(a.position.size(), b.position.size());
  EXPECT_EQ(differing(a, b), 0) << what;
  EXPECT_EQ(a.shift, b.shift) << what;
  EXPECT_EQ(a.strain, b.strain) << what;
}

PhysicsParameters stressScaled(const Scene& scene) { return physicsFromScene(scene); }

const char* kBase = "[particles]\ncount = 100\nphi = 0.52\n[control]\nvalue = 10\n";

}  // namespace

// Each law's table present but off (rolling enabled with mu_r = 0) gives the trajectory of the
// scene without the tables, bit for bit, and costs no effect pass and no storage.
TEST_P(ContactLawTrajectories, LawsThatAreOffChangeNothing) {
  const char* const tables[] = {
      "[critical_load]\nenabled = false\nload = 3\n",
      "[rolling]\nenabled = true\nfriction = 0\nkr = 777\n",
      "[rolling]\nenabled = false\nfriction = 0.4\n",
      "[cohesion]\nenabled = false\namplitude = 2\nrange = 0.4\n",
      "[critical_load]\nenabled = false\nload = 3\n[rolling]\nenabled = true\nfriction = 0\n"
      "[cohesion]\nenabled = false\namplitude = 2\nrange = 0.4\n"};
  const SimulationState s = packing();
  const Trajectory absent = run(makeBackend(), s, stressScaled(parseScene(kBase)), 10, 60);
  for (const char* table : tables) {
    const Trajectory off = run(makeBackend(), s, stressScaled(parseScene(std::string(kBase) + table)), 10, 60);
    expectBitwise(absent, off, table);
    for (const char* effect : {"cohesion", "rolling"}) {
      EXPECT_EQ(off.counters.effects.count(effect), 0u) << effect << " with " << table;
      EXPECT_EQ(off.counters.storage_bytes.count(effect), 0u) << effect << " with " << table;
    }
  }
}

// The critical load's two limits are the base model's two friction laws, bit for bit: a load
// above every contact's is frictionless contacts (mu_p = 0), a zero load is plain Coulomb.
TEST_P(ContactLawTrajectories, CriticalLoadLimitsAreFrictionlessAndCoulomb) {
  const Scene base = parseScene(kBase);
  const SimulationState s = packing();
  PhysicsParameters coulomb = stressScaled(base), frictionless = coulomb;
  frictionless.contactLaw.mu = 0;
  PhysicsParameters huge = coulomb, zero = coulomb;
  huge.criticalLoad = zero.criticalLoad = true;
  huge.criticalLoadLaw.load = 1e30;
  zero.criticalLoadLaw.load = 0;
  const Trajectory withCoulomb = run(makeBackend(), s, coulomb, 10, 60);
  const Trajectory withoutFriction = run(makeBackend(), s, frictionless, 10, 60);
  const Trajectory clmHuge = run(makeBackend(), s, huge, 10, 60);
  const Trajectory clmZero = run(makeBackend(), s, zero, 10, 60);
  ASSERT_GT(withCoulomb.frictional, 0);
  ASSERT_GT(differing(withCoulomb, withoutFriction), 0);  // the two limits are distinct runs
  expectBitwise(clmHuge, withoutFriction, "F_CL above every load");
  expectBitwise(clmZero, withCoulomb, "F_CL = 0");
  EXPECT_EQ(clmHuge.frictional, 0);
  EXPECT_EQ(clmZero.frictional, withCoulomb.frictional);
}

// docs/physics/rolling_resistance.md: the couples of the table on both particles, no force
// beyond the normal spring, and the pair's virial that of the normal spring alone.
TEST_P(ContactLawPairs, RollingTorquesOfTheTable) {
  struct Case { double muR, load; Vec3 Ti; };
  for (const Case& k : {Case{0.5, 0, {-3.5, 1.75, 0}}, Case{0.1, 0, {-0.939149, 0.469574, 0}},
                        Case{0.5, 20, {}}}) {
    PhysicsParameters p = tableContactLaw(0.5);
    p.rolling = true;
    p.rollingLaw.kr = 2500;
    p.rollingLaw.mu = k.muR;
    p.criticalLoad = k.load > 0;
    p.criticalLoadLaw.load = k.load;
    SimulationState s = tableContact();
    s.contacts[0].xi = Vec3{};
    s.contacts[0].xiRoll = kStoredStretch;
    Rig rig = start(s, p);
    rig.backend.computeRhs();
    const Vec6 bi = rig.read(SolverVector::B, 1, 0), bj = rig.read(SolverVector::B, 1, 1);
    const std::string what = "mu_r=" + std::to_string(k.muR) + " F_CL=" + std::to_string(k.load);
    expectVec(bi.lin, {0, 0, -18}, kHandDigits, what + " F_i");
    expectVec(bj.lin, {0, 0, 18}, kHandDigits, what + " F_j");
    expectVec(bi.ang, k.Ti, kHandDigits, what + " T_i");
    expectVec(bj.ang, -1.0 * k.Ti, kHandDigits, what + " T_j");
    const double V = s.box.L * s.box.L * s.box.L;
    const Sym3 virial = V * rig.backend.stresslets().indep.contact;
    EXPECT_NEAR(virial.zz, -43.146, 1e-6) << what;
    EXPECT_NEAR(virial.xz, 0.0, 1e-12) << what;
    EXPECT_NEAR(virial.yz, 0.0, 1e-12) << what;
  }
}

// A sheared packing with rolling resistance: the contacts' rolling stretches leave the backend
// with the state, come back with an upload, and pass through a checkpoint file.
TEST_P(ContactLawTrajectories, RollingStretchesTravelWithTheState) {
  const Scene scene = parseScene(std::string(kBase) + "[rolling]\nenabled = true\nfriction = 0.5\n");
  const PhysicsParameters p = physicsFromScene(scene);
  ASSERT_TRUE(p.rolling);
  const SimulationState start = packing();
  Rig rig(makeBackend(), start, p);
  ControlSettings c;
  c.target = units::stressToCode(10);
  c.epsilon = 2e-3;
  c.cg.tolerance = 1e-9;
  Stepper stepper(rig.backend, c);
  for (int k = 0; k < 40; ++k) stepper.step(100.0, "test");
  SimulationState out = start;  // download fills the dynamic state; radii and partners stay
  rig.backend.download(out);
  int rolling = 0;
  for (const ContactRecord& r : out.contacts) rolling += norm(r.xiRoll) > 0;
  ASSERT_GT(rolling, 0);
  EXPECT_GT(rig.backend.counters().effects.count("rolling"), 0u);
  EXPECT_GT(rig.backend.counters().storage_bytes["rolling"], 0);

  Rig again(makeBackend(), out, p);
  SimulationState back = out;
  back.contacts.clear();
  again.backend.download(back);
  ASSERT_EQ(back.contacts.size(), out.contacts.size());
  // The upload re-projects each stretch on its tangent plane: equal to round-off.
  for (std::size_t k = 0; k < out.contacts.size(); ++k)
    EXPECT_LT(norm(back.contacts[k].xiRoll - out.contacts[k].xiRoll), 1e-14 * norm(out.contacts[k].xiRoll) + 1e-20) << k;

  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("densus_rolling_" + std::to_string(::getpid()) + "_" + backendName());
  std::filesystem::create_directories(dir);
  Checkpoint cp;
  cp.sceneToml = sceneToToml(scene);
  cp.state = out;
  const std::string path = (dir / "checkpoint.bin").string();
  writeCheckpoint(path, cp);
  const Checkpoint read = readCheckpoint(path);
  std::filesystem::remove_all(dir);
  ASSERT_EQ(read.state.contacts.size(), out.contacts.size());
  for (std::size_t k = 0; k < out.contacts.size(); ++k) {
    EXPECT_EQ(read.state.contacts[k].xiRoll.x, out.contacts[k].xiRoll.x) << k;
    EXPECT_EQ(read.state.contacts[k].xiRoll.y, out.contacts[k].xiRoll.y) << k;
  }
}

// Rolling resistance acts: the same packing with mu_r > 0 takes another path than without.
TEST_P(ContactLawTrajectories, RollingResistanceChangesTheFlow) {
  const SimulationState s = packing();
  const PhysicsParameters without = physicsFromScene(parseScene(kBase));
  const PhysicsParameters with =
      physicsFromScene(parseScene(std::string(kBase) + "[rolling]\nenabled = true\nfriction = 0.5\n"));
  const Trajectory a = run(makeBackend(), s, without, 10, 40), b = run(makeBackend(), s, with, 10, 40);
  EXPECT_GT(differing(a, b), 0);
  EXPECT_EQ(a.counters.effects.count("rolling"), 0u);
  EXPECT_GT(b.counters.effects.count("rolling"), 0u);
}

// ---------------------------------------------------------------------------------------------
// Scenes

TEST(ContactLawScenes, ParseRoundTripAndUnits) {
  const Scene s = parseScene(
      "[critical_load]\nenabled = true\nload = 2.5\n"
      "[rolling]\nenabled = true\nfriction = 0.3\nkr = 1000\n"
      "[cohesion]\nenabled = true\namplitude = 0.25\nrange = 0.1\n[control]\nvalue = 6\n");
  EXPECT_TRUE(s.critical_load.enabled);
  EXPECT_EQ(s.critical_load.load, 2.5);
  EXPECT_EQ(s.rolling.friction, 0.3);
  EXPECT_EQ(s.rolling.kr, 1000.0);
  EXPECT_EQ(s.cohesion.amplitude, 0.25);
  EXPECT_EQ(s.cohesion.range, 0.1);
  const Scene again = parseScene(sceneToToml(s));
  EXPECT_EQ(sceneToToml(again), sceneToToml(s));
  EXPECT_EQ(again.critical_load.load, 2.5);
  EXPECT_EQ(again.cohesion.range, 0.1);
  const PhysicsParameters p = physicsFromScene(s);
  EXPECT_TRUE(p.criticalLoad && p.rolling && p.cohesion);
  EXPECT_EQ(p.criticalLoadLaw.load, 2.5);      // units of A_R = the force unit
  EXPECT_EQ(p.cohesionLaw.amplitude, 0.25);
  EXPECT_EQ(p.cohesionLaw.range, 0.1);
  EXPECT_DOUBLE_EQ(p.rollingLaw.kr, 1000 * units::stressToCode(6));  // scaled as kt
  EXPECT_EQ(p.rollingLaw.mu, 0.3);
  // Defaults: every law off.
  const PhysicsParameters d = physicsFromScene(parseScene(""));
  EXPECT_FALSE(d.criticalLoad || d.rolling || d.cohesion);
  // mu_r = 0 is rolling off.
  EXPECT_FALSE(physicsFromScene(parseScene("[rolling]\nenabled = true\nfriction = 0\n")).rolling);
}

TEST(ContactLawScenes, BadInputNamesFieldValueAndWhatIsAllowed) {
  const auto message = [](const std::string& text) {
    try {
      parseScene(text);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  const auto has = [](const std::string& m, const std::string& part) { return m.find(part) != std::string::npos; };
  std::string m = message("[critical_load]\nload = 0\n");
  EXPECT_TRUE(has(m, "critical_load.load = 0") && has(m, "> 0")) << m;
  m = message("[critical_load]\nenabled = true\n[contact]\nfriction = 0\n");
  EXPECT_TRUE(has(m, "critical_load.enabled = true") && has(m, "contact.friction > 0")) << m;
  m = message("[critical_load]\nenabled = true\n[contact]\nenabled = false\n");
  EXPECT_TRUE(has(m, "critical_load.enabled = true") && has(m, "contact.enabled = true")) << m;
  m = message("[rolling]\nenabled = true\n[contact]\nenabled = false\n");
  EXPECT_TRUE(has(m, "rolling.enabled = true") && has(m, "contact.enabled = true")) << m;
  m = message("[rolling]\nfriction = -1\n");
  EXPECT_TRUE(has(m, "rolling.friction = -1") && has(m, "in [0, 10]")) << m;
  m = message("[cohesion]\namplitude = -0.5\n");
  EXPECT_TRUE(has(m, "cohesion.amplitude = -0.5") && has(m, ">= 0")) << m;
  m = message("[cohesion]\nrange = 3\n");
  EXPECT_TRUE(has(m, "cohesion.range = 3") && has(m, "in [0, 2]")) << m;
  m = message("[cohesion]\nstrength = 1\n");
  EXPECT_TRUE(has(m, "cohesion.strength") && has(m, "amplitude")) << m;
}
