// Known answers on small systems (PHYSICS.md §4-10, JSON keys 3-6, 13), the operator's algebra
// and the neighbour list, written once and run on every built backend (backend_instances.hpp:
// instances .../cpu and .../cuda; the CUDA ones skip without a GPU). The CUDA backend agrees with
// the CPU to round-off, not bitwise: where the CPU is exact its assertion stays exact and the
// GPU's tolerance is stated next to it. Last, what is about the CPU backend alone: its cell list
// against the brute-force search, and thread independence of its OpenMP loops.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Dense>
#include <set>

#include "backend_instances.hpp"
#include "backends/cpu/cpu_backend.hpp"
#include "core/conjugate_gradient.hpp"
#include "core/initial_state.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "dense_check.hpp"
#include "test_support.hpp"

using namespace densus;
using densus::testing::reference;
using densus::testing::unit;
using densus::testing::vec3;

namespace {

const double s2 = 1 / std::sqrt(2.0);

PhysicsParameters hydrodynamicsOnly() {
  PhysicsParameters p;
  p.contact = false;
  p.repulsion = false;
  return p;
}

ControlSettings rateControl(double gammaDot, double tolerance = 1e-13) {
  ControlSettings c;
  c.stressControl = false;
  c.target = gammaDot;
  c.cg.tolerance = tolerance;
  c.cg.maxIterations = 10000;
  return c;
}

using Rig = densus::testing::BackendRig;

class KnownAnswers : public densus::testing::BackendTest {
 protected:
  Rig start(const SimulationState& s, const PhysicsParameters& p) const { return Rig(makeBackend(), s, p); }
};
class ResistanceOperator : public KnownAnswers {};
class NeighbourList : public KnownAnswers {};
class StressControl : public KnownAnswers {};

// n frictional spheres (size ratio 1.4) relaxed to no overlap, and contact stiffnesses for the
// stress tau (code units).
std::pair<SimulationState, PhysicsParameters> relaxedFrictionalSpheres(int n, double phi,
                                                                       std::uint64_t seed, double tau) {
  SimulationState s = randomSpheres(n, phi, 1.4, seed);
  relaxOverlaps(s, 1e-3, 100000);
  PhysicsParameters p;
  p.contactLaw.kn = 5000 * tau;
  p.contactLaw.kt = 2500 * tau;
  return {s, p};
}

// The positions (and the box's shift, last) after `steps` stress-controlled steps of 150 frictional
// spheres at φ = 0.5, τ/σ_r = 1, with the pair blocks stored or recomputed at every apply.
std::vector<Vec3> stressControlledTrajectory(std::unique_ptr<Backend> backend, bool storedBlocks, int steps) {
  const double tau = units::stressToCode(1.0);
  auto [s, p] = relaxedFrictionalSpheres(150, 0.5, 11, tau);
  p.storedResistance = storedBlocks;
  Rig rig(std::move(backend), s, p);
  ControlSettings c;
  c.stressControl = true;
  c.target = tau;
  c.epsilon = 1e-3;
  c.cg.tolerance = 1e-8;
  Stepper stepper(rig.backend, c);
  for (int k = 0; k < steps; ++k) stepper.step(100.0, "test");
  SimulationState out;
  rig.backend.download(out);
  std::vector<Vec3> r = out.position;
  r.push_back({out.box.shift, 0, 0});
  return r;
}

void expectBitwiseEqual(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size());
  int differing = 0;
  for (std::size_t p = 0; p < a.size(); ++p)
    if (a[p].x != b[p].x || a[p].y != b[p].y || a[p].z != b[p].z) ++differing;
  EXPECT_EQ(differing, 0) << what << ": entries (positions, then the shift) not bitwise equal, of " << a.size();
}

}  // namespace

INSTANTIATE_TEST_SUITE_P(Backends, KnownAnswers, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, ResistanceOperator, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, NeighbourList, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);
INSTANTIATE_TEST_SUITE_P(Backends, StressControl, ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);

TEST_P(KnownAnswers, SingleSphereMovesWithTheFluidAndAddsNoStress) {
  const auto& ref = reference()["5_single_sphere_in_shear"];
  SimulationState s;
  s.box.L = 20;
  s.position = {{3, 7, 11}};
  s.radius = {1.4};
  s.partner = {-1};
  Rig rig = start(s, PhysicsParameters{});
  Stepper stepper(rig.backend, rateControl(1.0));
  const Evaluation e = stepper.evaluate();
  const Vec6 v = rig.solution(0, 0);
  // Exactly zero on the CPU (no pairs: nothing drives a non-affine velocity); the GPU's
  // solve may leave round-off of the unit-size right-hand side terms.
  const double exact = tolerance(0.0, 1e-15);
  EXPECT_NEAR(norm(v.lin), ref["u_minus_uinf"].get<double>(), exact);
  EXPECT_NEAR(norm(v.ang), 0.0, exact);  // omega = Omega^inf = (0, 0, -1/2)
  const Rheology r = rheologyFromStress(e.stress, e.gammaDot);
  EXPECT_NEAR(r.eta_r, ref["eta_r"].get<double>(), 1e-14);
  EXPECT_NEAR(e.stress.xx, 0.0, 1e-16);
}

TEST_P(KnownAnswers, TwoSpheresSqueezedTogether) {
  const auto& ref = reference()["3_squeeze_two_spheres"];
  const std::tuple<const char*, double, double> cases[] = {
      {"lambda=1,h=0.01", 1.0, 0.01}, {"lambda=1.4,h=0.01", 1.4, 0.01}, {"lambda=1,h=0.1", 1.0, 0.1}};
  for (const auto& [key, lambda, h] : cases) {
    Rig rig = start(densus::testing::twoSpheres(1.0, lambda, h, {1, 0, 0}), hydrodynamicsOnly());
    rig.backend.prepareOperator();
    std::vector<double> B(rig.backend.readVector(SolverVector::B).size(), 0.0);
    B[rig.backend.slot(0) * 12] = 1;   // +F n on i (column 0)
    B[rig.backend.slot(1) * 12] = -1;  // -F n on j
    rig.backend.writeVector(SolverVector::B, B);
    CgOptions options;
    options.tolerance = 1e-14;
    ASSERT_TRUE(conjugateGradient(rig.backend, options).converged);
    const double ui = rig.solution(0, 0).lin.x, uj = rig.solution(0, 1).lin.x;
    EXPECT_NEAR(ui, ref[key]["u_i_x"].get<double>(), 1e-12) << key;
    EXPECT_NEAR(uj, ref[key]["u_j_x"].get<double>(), 1e-12) << key;
    EXPECT_NEAR(ui - uj, ref[key]["approach_speed"].get<double>(), 1e-12) << key;
  }
  EXPECT_NEAR(ref["analytic_lambda1_h0.01"].get<double>(), 1.0 / 13.0, 1e-15);
}

TEST_P(KnownAnswers, FreePairInShear) {
  const auto& ref = reference()["4_free_pair_in_shear"];
  struct Case { const char* key; double lambda; Vec3 n; bool ym; };
  const Case cases[] = {
      {"lambda=1,h=0.01,n=compressional(1,-1,0)/sqrt2", 1.0, {s2, -s2, 0}, false},
      {"lambda=1,h=0.01,n=extensional(1,1,0)/sqrt2", 1.0, {s2, s2, 0}, false},
      {"lambda=1.4,h=0.01,n=compressional", 1.4, {s2, -s2, 0}, false},
      {"lambda=1.4,h=0.01,n=(0.6,-0.48,0.64)", 1.4, {0.6, -0.48, 0.64}, false},
      {"lambda=1.4,h=0.01,n=(0.6,-0.48,0.64),reference_YM_variant", 1.4, {0.6, -0.48, 0.64}, true}};
  for (const Case& c : cases) {
    PhysicsParameters p = hydrodynamicsOnly();
    p.stressletRotationUsesYM = c.ym;
    Rig rig = start(densus::testing::twoSpheres(1.0, c.lambda, 0.01, c.n), p);
    Stepper stepper(rig.backend, rateControl(1.0));
    const Evaluation e = stepper.evaluate();
    const auto& want = ref[c.key];
    const Vec6 vi = rig.solution(0, 0), vj = rig.solution(0, 1);
    EXPECT_NEAR(norm(vj.lin - vi.lin - vec3(want["nonaffine_relative_velocity_j_minus_i"])), 0, 1e-10) << c.key;
    const Vec3 spin{0, 0, -0.5};
    EXPECT_NEAR(norm(vi.ang + spin - vec3(want["omega_i"])), 0, 1e-10) << c.key;
    EXPECT_NEAR(norm(vj.ang + spin - vec3(want["omega_j"])), 0, 1e-10) << c.key;
    const Sym3 S = rig.volume() * e.byEffect.hydrodynamic;
    EXPECT_NEAR(S.xy, want["S_total_xy"].get<double>(), 1e-9) << c.key;
    EXPECT_NEAR(S.xx, want["S_total_xx"].get<double>(), 1e-9) << c.key;
    EXPECT_NEAR(S.yy, want["S_total_yy"].get<double>(), 1e-9) << c.key;
    EXPECT_NEAR(S.zz, want["S_total_zz"].get<double>(), 1e-9) << c.key;
  }
}

TEST_P(KnownAnswers, ContactPairInShear) {
  const auto& ref = reference()["6_contact_pair_in_shear"];
  for (double lambda : {1.0, 1.4}) {
    const char* key = lambda == 1.0 ? "lambda=1,h=-0.005,n=compressional,kn=5000"
                                    : "lambda=1.4,h=-0.005,n=compressional,kn=5000";
    PhysicsParameters p;
    p.repulsion = false;
    p.contactLaw.kn = 5000;
    p.contactLaw.kt = 0;
    p.contactLaw.mu = 0;
    Rig rig = start(densus::testing::twoSpheres(1.0, lambda, -0.005, {s2, -s2, 0}), p);
    ASSERT_EQ(rig.backend.pairStatistics().contacts, 1);
    ASSERT_EQ(rig.backend.pairStatistics().lubricated, 0);
    Stepper stepper(rig.backend, rateControl(1.0));
    const Evaluation e = stepper.evaluate();
    const Sym3 S = rig.volume() * e.byEffect.contact;
    const auto& want = ref[key];
    EXPECT_NEAR(S.xy, want["contact_stress_total_xy"].get<double>(), 1e-9) << key;
    EXPECT_NEAR(S.xx, want["contact_stress_total_xx"].get<double>(), 1e-9) << key;
    EXPECT_NEAR(S.yy, want["contact_stress_total_yy"].get<double>(), 1e-9) << key;
    EXPECT_NEAR(S.zz, want["contact_stress_total_zz"].get<double>(), 1e-9) << key;
    // Relative normal velocity (total) from the solution.
    const Vec6 vi = rig.solution(0, 0), vj = rig.solution(0, 1);
    const Vec6 wi = rig.solution(1, 0), wj = rig.solution(1, 1);
    const double r = (1 + lambda) * (1 - 0.0025);
    const Vec3 n{s2, -s2, 0};
    const Vec3 du = (vj.lin - vi.lin) + (wj.lin - wi.lin) + Vec3{r * n.y, 0, 0};
    EXPECT_NEAR(dot(n, du), want["relative_normal_velocity"].get<double>(), 1e-9) << key;
  }
}

TEST_P(KnownAnswers, ContactDashpotBackgroundTorque) {
  const auto& ref = reference()["6b_contact_dashpot_background_torque"];
  const Vec3 n{0.6, -0.48, 0.64};
  for (double lambda : {1.0, 1.4})
    for (bool compat : {false, true}) {
      PhysicsParameters p;
      p.repulsion = false;
      p.lubrication = false;
      p.contactLaw.kn = 0;  // springs off: column 0 holds -R^C U^inf alone
      p.contactLaw.mu = 0;
      p.dashpotTorqueFromForce = compat;
      // h slightly negative: in contact; the dashpot does not depend on h.
      Rig rig = start(densus::testing::twoSpheres(1.0, lambda, -1e-12, n), p);
      rig.backend.computeRhs();
      const std::vector<double> B = rig.backend.readVector(SolverVector::B);
      const std::size_t i = rig.backend.slot(0) * 12, j = rig.backend.slot(1) * 12;
      const Vec3 Ti{B[i + 3], B[i + 4], B[i + 5]}, Tj{B[j + 3], B[j + 4], B[j + 5]};
      const auto& want = ref[lambda == 1.0 ? "lambda=1" : "lambda=1.4"];
      EXPECT_NEAR(norm(Ti - vec3(want[compat ? "a_i_n_x_F_i" : "matrix_T_i"])), 0, 1e-9);
      EXPECT_NEAR(norm(Tj - vec3(want[compat ? "a_j_n_x_F_i" : "matrix_T_j"])), 0, 1e-9);
    }
}

TEST_P(KnownAnswers, StressControlToySystemRateAndExactShearStress) {
  const auto& ref = reference()["13_stress_control_toy"];
  PhysicsParameters p;
  p.contact = false;
  p.skin = 0.05;
  // Repulsion amplitude chosen so that the force at h = 0.01 is exactly 0.2 (the toy's f0).
  p.repulsionLaw.length = 0.02;
  p.repulsionLaw.cutoff = 0.2;
  p.repulsionLaw.amplitude = 0.2 / (0.5 * std::exp(-0.01 / 0.02));
  const double L = std::cbrt(100.0);
  for (const char* key : {"tau=0.1", "tau=0"}) {
    const double tau = key[4] == '0' && key[5] == '.' ? 0.1 : 0.0;
    Rig rig = start(densus::testing::twoSpheres(1.0, 1.0, 0.01, {s2, -s2, 0}, L), p);
    ControlSettings c = rateControl(0);
    c.stressControl = true;
    c.target = tau;
    Stepper stepper(rig.backend, c);
    const Evaluation e = stepper.evaluate();
    EXPECT_NEAR(e.split.prop.total().xy, ref[key]["S_prop_xy_per_volume_incl_solvent"].get<double>(), 1e-12);
    EXPECT_NEAR(e.split.indep.total().xy, ref[key]["S_indep_xy_per_volume"].get<double>(), 1e-12);
    EXPECT_NEAR(e.gammaDot, ref[key]["gdot"].get<double>(), 1e-9) << key;
    EXPECT_NEAR(e.stress.xy, tau, 1e-15) << key;  // Sigma_xy = tau to round-off
  }
  EXPECT_LT(ref["tau=0"]["gdot"].get<double>(), 0);  // the negative rate is accepted
}

TEST_P(ResistanceOperator, SymmetricPositiveDefiniteAndCgEqualsDirectSolve) {
  for (unsigned seed : {1u, 2u}) {
    SimulationState s = densus::testing::randomDense(40, 7.5, seed, 2.3);
    PhysicsParameters p;  // lubrication, contacts (dashpots) and repulsion
    Rig rig = start(s, p);
    const auto stats = rig.backend.pairStatistics();
    ASSERT_GT(stats.lubricated, 5);
    ASSERT_GT(stats.contacts, 5);
    rig.backend.computeRhs();
    rig.backend.prepareOperator();
    densus::testing::expectCgEqualsDenseSolve(rig.backend, 40);
  }
}

namespace {

// A solver vector in the state's particle order (12 values per particle), so that backends with
// different storage orders compare value by value.
std::vector<double> inStateOrder(const Backend& b, SolverVector v, std::size_t particles) {
  const std::vector<double> stored = b.readVector(v);
  std::vector<double> out(stored.size());
  for (std::size_t p = 0; p < particles; ++p)
    std::copy_n(stored.begin() + b.slot(p) * 12, 12, out.begin() + p * 12);
  return out;
}

}  // namespace

// Every variant of the operator (stored or recomputed pair blocks, block or diagonal Jacobi) on
// this backend solves to the CPU reference's stored, block-Jacobi solution.
TEST_P(ResistanceOperator, StoredRecomputedAndPreconditionersAgree) {
  SimulationState s = densus::testing::randomDense(60, 8.5, 5, 1.1);
  const std::vector<double> reference = [&] {
    Rig cpu(std::make_unique<cpu::CpuBackend>(), s, PhysicsParameters{});
    Stepper(cpu.backend, rateControl(1.0, 1e-12)).evaluate();
    return inStateOrder(cpu.backend, SolverVector::X, s.size());
  }();
  for (bool stored : {true, false})
    for (bool block : {true, false}) {
      PhysicsParameters p;
      p.storedResistance = stored;
      p.blockJacobi = block;
      Rig rig = start(s, p);
      Stepper stepper(rig.backend, rateControl(1.0, 1e-12));
      stepper.evaluate();
      const std::vector<double> X = inStateOrder(rig.backend, SolverVector::X, s.size());
      ASSERT_EQ(X.size(), reference.size());
      double diff = 0, size = 0;
      for (std::size_t k = 0; k < X.size(); ++k) {
        diff += (X[k] - reference[k]) * (X[k] - reference[k]);
        size += reference[k] * reference[k];
      }
      EXPECT_LT(std::sqrt(diff / size), 1e-10) << "stored " << stored << " block " << block;
    }
}

// Stored and recomputed blocks come from one function of the same positions and flags
// (physics/pair_terms.hpp pairResistance), in the same order: a trajectory must not depend on
// which is chosen, to the last bit, on every backend (the map reads the recomputed operator's
// cost against the stored one's on the same trajectory).
TEST_P(ResistanceOperator, StoredAndRecomputedBlocksGiveTheSameTrajectoryBitwise) {
  const int steps = 300;
  const auto stored = stressControlledTrajectory(makeBackend(), true, steps);
  const auto recomputed = stressControlledTrajectory(makeBackend(), false, steps);
  expectBitwiseEqual(stored, recomputed, "recomputed blocks");
  // ...of a state that moved: a run that never stepped would agree trivially.
  const auto initial = stressControlledTrajectory(makeBackend(), true, 0);
  ASSERT_EQ(initial.size(), stored.size());
  int moved = 0;
  for (std::size_t p = 0; p + 1 < stored.size(); ++p) moved += norm(stored[p] - initial[p]) > 1e-6;
  EXPECT_GT(moved, static_cast<int>(stored.size()) / 2);
  EXPECT_GT(stored.back().x, initial.back().x);  // the box sheared
}

// The backend's pair list after a rebuild is the brute-force set (the host search is the oracle),
// each pair with its reduced gap and the flags the gap implies on a fresh start (PHYSICS.md §2.5,
// §5.1): in contact at h <= 0, lubricated for 0 < h <= h_lub, repulsive for h <= the cutoff.
TEST_P(NeighbourList, TheBruteForcePairsWithTheirGapsAndFlagsUnderAnyShift) {
  const double L = 16;
  PhysicsParameters p;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> shift(0, L);
  for (int trial = 0; trial < 4; ++trial) {
    const double dx = trial == 0 ? 0.0 : (trial == 3 ? L - 1e-9 : shift(rng));
    SimulationState s = densus::testing::randomDense(500, L, 30 + trial, dx);
    for (int q = 0; q < 40; ++q) s.position[q].y = q % 2 ? 1e-9 : L - 1e-9;  // at the y boundaries
    Rig rig = start(s, p);
    const auto truth = cpu::bruteForcePairList(s.position, s.radius, s.partner, s.box, p.interactionRange(), p.skin);
    const ListedPairs listed = rig.backend.listedPairs();
    ASSERT_EQ(listed.size(), truth.size()) << "shift " << dx;
    std::vector<std::uint32_t> stateOf(s.size());
    for (std::size_t q = 0; q < s.size(); ++q) stateOf[rig.backend.slot(q)] = static_cast<std::uint32_t>(q);
    std::set<std::pair<std::uint32_t, std::uint32_t>> expected, found;
    for (std::size_t k = 0; k < truth.size(); ++k) expected.insert({truth.i[k], truth.j[k]});
    int badGaps = 0, badFlags = 0;
    for (std::size_t k = 0; k < listed.size(); ++k) {
      ASSERT_LT(listed.i[k], listed.j[k]);
      if (k > 0) ASSERT_LT(std::make_pair(listed.i[k - 1], listed.j[k - 1]), std::make_pair(listed.i[k], listed.j[k]));
      const std::uint32_t i = stateOf[listed.i[k]], j = stateOf[listed.j[k]];
      found.insert({std::min(i, j), std::max(i, j)});
      const double sum = s.radius[i] + s.radius[j];
      const double h = 2 * (norm(s.box.minimumImage(s.position[j] - s.position[i])) - sum) / sum;
      if (std::fabs(listed.gap[k] - h) > 1e-12) ++badGaps;
      const double g = listed.gap[k];
      const std::uint8_t want = (g <= 0 ? 2 : 0) | (g > 0 && g <= p.lubricationRange ? 1 : 0) |
                                (g <= p.repulsionLaw.cutoff ? 4 : 0);
      if ((listed.flags[k] & 7) != want) ++badFlags;
    }
    EXPECT_EQ(found, expected) << "shift " << dx;
    EXPECT_EQ(badGaps, 0) << "shift " << dx;
    EXPECT_EQ(badFlags, 0) << "shift " << dx;
  }
}

// A dilute box (1000 a a side, 400 spheres in close pairs: 1.6·10^8 cells of the interaction's
// width) is searched with at most 8 cells per particle (cellsPerSide), and the list is still the
// brute-force one, pairs across the y boundary included.
TEST_P(NeighbourList, ADiluteBoxListsTheSamePairsOnAGridCappedByTheParticleCount) {
  const double L = 1000;
  PhysicsParameters p;
  const double reach = 2 * 1.4 * (1 + 0.5 * p.interactionRange()) + p.skin;
  const int m = cellsPerSide(L, reach, 400);
  EXPECT_GE(m, 3);
  EXPECT_LE(static_cast<double>(m) * m * m, 8.0 * 400);
  EXPECT_GT(static_cast<double>(m + 1) * (m + 1) * (m + 1), 8.0 * 400);
  EXPECT_EQ(cellsPerSide(16, reach, 500), static_cast<int>(std::floor(16 / reach)));  // dense: not capped
  EXPECT_EQ(cellsPerSide(1e6, 1, 125), 10);  // 8n = 1000 exactly: the cube root's rounding either way
  SimulationState s = densus::testing::randomDense(400, L, 8, 377.5);
  for (int q = 1; q < 400; q += 2) {  // each odd sphere just off its even neighbour, some across y = 0
    const Vec3 offset{0.3, q % 10 == 1 ? -2.3 : 2.3, 0.1};
    s.position[q - 1].y = q % 10 == 1 ? 1.0 : s.position[q - 1].y;
    s.position[q] = s.box.wrap(s.position[q - 1] + offset);
  }
  Rig rig = start(s, p);
  const auto truth = cpu::bruteForcePairList(s.position, s.radius, s.partner, s.box, p.interactionRange(), p.skin);
  ASSERT_GE(truth.size(), 200u);
  const ListedPairs listed = rig.backend.listedPairs();
  ASSERT_EQ(listed.size(), truth.size());
  std::vector<std::uint32_t> stateOf(s.size());
  for (std::size_t q = 0; q < s.size(); ++q) stateOf[rig.backend.slot(q)] = static_cast<std::uint32_t>(q);
  std::set<std::pair<std::uint32_t, std::uint32_t>> expected, found;
  for (std::size_t k = 0; k < truth.size(); ++k) expected.insert({truth.i[k], truth.j[k]});
  for (std::size_t k = 0; k < listed.size(); ++k) {
    const std::uint32_t i = stateOf[listed.i[k]], j = stateOf[listed.j[k]];
    found.insert({std::min(i, j), std::max(i, j)});
  }
  EXPECT_EQ(found, expected);
}

TEST_P(StressControl, ShearStressEqualsTargetAtEveryEvaluation) {
  const double tau = units::stressToCode(10.0);
  const auto [s, p] = relaxedFrictionalSpheres(120, 0.52, 21, tau);
  Rig rig = start(s, p);
  ControlSettings c;
  c.target = tau;
  c.epsilon = 2e-3;
  c.cg.tolerance = 1e-8;
  Stepper stepper(rig.backend, c);
  for (int k = 0; k < 100; ++k) {
    const StepResult r = stepper.step(100.0, "test");
    ASSERT_NEAR(r.corrector.stress.xy, tau, 1e-13 * tau) << "step " << k;
    ASSERT_NEAR(r.corrector.byEffect.total().xy, tau, 1e-13 * tau) << "step " << k;
  }
}

// ---------------------------------------------------------------------------------------------
// The CPU backend alone

// The CPU backend's cell list (cpu::buildPairList) against the brute-force search; the backend
// test above checks what every backend lists.
TEST(CpuCellList, ExactlyTheBruteForcePairsUnderAnyShift) {
  for (unsigned seed : {3u, 4u, 5u}) {
    const double L = 16;
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> shift(0, L);
    for (int trial = 0; trial < 4; ++trial) {
      const double dx = trial == 0 ? 0.0 : (trial == 3 ? L - 1e-9 : shift(rng));
      SimulationState s = densus::testing::randomDense(500, L, seed * 10 + trial, dx);
      // Put some particles right at the y boundaries.
      for (int p = 0; p < 40; ++p) s.position[p].y = p % 2 ? 1e-9 : L - 1e-9;
      const auto fast = cpu::buildPairList(s.position, s.radius, s.partner, s.box, 0.2, 0.4);
      const auto slow = cpu::bruteForcePairList(s.position, s.radius, s.partner, s.box, 0.2, 0.4);
      ASSERT_EQ(fast.size(), slow.size()) << "shift " << dx;
      std::set<std::pair<unsigned, unsigned>> unique;
      for (std::size_t k = 0; k < fast.size(); ++k) {
        EXPECT_EQ(fast.i[k], slow.i[k]);
        EXPECT_EQ(fast.j[k], slow.j[k]);
        unique.insert({fast.i[k], fast.j[k]});
      }
      EXPECT_EQ(unique.size(), fast.size());  // no duplicates
    }
  }
}

TEST(Determinism, OneAndTwoThreadsGiveTheSameTrajectory) {
  const int steps = 300;
  // OpenMP thread counts are a property of the CPU backend.
  omp_set_num_threads(1);
  const auto one = stressControlledTrajectory(std::make_unique<cpu::CpuBackend>(), true, steps);
  omp_set_num_threads(2);
  const auto two = stressControlledTrajectory(std::make_unique<cpu::CpuBackend>(), true, steps);
  expectBitwiseEqual(one, two, "two threads");  // bitwise: every reduction has a fixed order
}
