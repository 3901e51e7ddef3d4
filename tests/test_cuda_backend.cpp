// The CUDA backend against the CPU reference backend: kernel by kernel on random dense
// bidisperse configurations (overlaps allowed, random Lees–Edwards shifts), then a whole
// stress-controlled trajectory. Compiled only in builds with DENSUS_CUDA=ON; every test that needs
// a GPU skips when none is present (CI has nvcc but no device).
//
// Tolerances. The kernels evaluate the same shared formulas in the same order as the CPU loops
// (per-particle gathers in pair order), so pair lists, flags and contact states must be identical
// and gathered vectors agree to round-off: the only differences left are the device's log/exp
// (1 ulp), FMA contraction when built with DENSUS_CUDA_FMAD=ON, the 6x6 Cholesky inverse (Eigen's
// operation order differs) and the order of global sums (CUB's tree vs the CPU's 256-blocks).
// Vectors are compared column by column to kTight relative to the column's largest |value| (a
// component that cancels to ~0 is compared at the magnitude of the terms that cancelled).
// Both backends store particles in the shared spatial order, so vectors and pair indices are
// compared as stored; positions, velocities and contacts through download().
#ifdef DENSUS_HAVE_CUDA

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "backends/cpu/cpu_backend.hpp"
#include "backends/cuda/cuda_backend.hpp"
#include "backends/cuda/device_memory.hpp"
#include "backends/registry.hpp"
#include "core/conjugate_gradient.hpp"
#include "core/initial_state.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/spatial_order.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "test_support.hpp"

using namespace densus;

namespace {

constexpr double kTight = 1e-12;
const char* const kComponent[6] = {"lin.x", "lin.y", "lin.z", "ang.x", "ang.y", "ang.z"};

const double kTau = units::stressToCode(1.0);  // 1/(6 pi)

// Every effect on, with friction, stiffnesses of the trajectory test.
PhysicsParameters allEffects() {
  PhysicsParameters p;
  p.contactLaw.kn = 5000 * kTau;
  p.contactLaw.kt = 2500 * kTau;
  p.contactLaw.mu = 0.5;
  return p;
}

// Both backends on the same state and parameters, pairs up to date.
struct Twin {
  cpu::CpuBackend cpu;
  cuda::CudaBackend gpu;
  SimulationState state;
  Twin(const SimulationState& s, const PhysicsParameters& p) : state(s) {
    for (Backend* b : {static_cast<Backend*>(&cpu), static_cast<Backend*>(&gpu)}) {
      b->configure(p);
      b->upload(state);
      b->updatePairs(true);
    }
  }
  // The same vector on both sides.
  void set(SolverVector v, const std::vector<double>& values) {
    cpu.vector(v) = values;
    gpu.writeVector(v, values);
  }
};

std::vector<double> randomVector(std::size_t n, unsigned seed, double amplitude = 1.0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  std::vector<double> v(12 * n);
  for (double& x : v) x = u(rng);
  return v;
}

// The worst relative difference seen per quantity, printed after the suite (for the record).
std::map<std::string, double>& observed() {
  static std::map<std::string, double> table;
  return table;
}
void observe(const std::string& what, double relative) {
  double& worst = observed()[what];
  worst = std::max(worst, relative);
}
class ReportObserved : public ::testing::Environment {
 public:
  void TearDown() override {
    for (const auto& [what, worst] : observed())
      std::printf("[ cuda     ] worst relative CPU/GPU difference of %-28s %.3g\n", what.c_str(), worst);
  }
};
::testing::Environment* const kReport = ::testing::AddGlobalTestEnvironment(new ReportObserved);

// Column-wise relative comparison of two solver vectors; names the first mismatches.
::testing::AssertionResult vectorsAgree(const std::vector<double>& cpu,
                                        const std::vector<double>& gpu, double tolerance,
                                        const std::string& what) {
  if (cpu.size() != gpu.size())
    return ::testing::AssertionFailure()
           << "sizes differ: cpu " << cpu.size() << ", gpu " << gpu.size();
  const std::size_t n = cpu.size() / 12;
  double scale[2] = {0, 0};
  for (std::size_t k = 0; k < cpu.size(); ++k)
    scale[(k % 12) / 6] = std::max(scale[(k % 12) / 6], std::fabs(cpu[k]));
  std::ostringstream msg;
  int bad = 0;
  double worst = 0;
  for (std::size_t p = 0; p < n; ++p)
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 6; ++k) {
        const std::size_t idx = p * 12 + c * 6 + k;
        const double diff = std::fabs(cpu[idx] - gpu[idx]);
        const double allowed = tolerance * scale[c];
        if (scale[c] > 0) worst = std::max(worst, diff / scale[c]);
        if (!(diff <= allowed)) {  // also catches NaN
          if (bad < 8)
            msg << "\n  particle " << p << " column " << c << " " << kComponent[k]
                << ": cpu " << cpu[idx] << ", gpu " << gpu[idx] << ", |diff| " << diff
                << " > " << allowed << " (column scale " << scale[c] << ")";
          ++bad;
        }
      }
  observe(what, worst);
  if (bad == 0) return ::testing::AssertionSuccess() << "worst relative difference " << worst;
  return ::testing::AssertionFailure() << bad << " values differ beyond " << tolerance
                                       << " relative (worst " << worst << "):" << msg.str();
}

::testing::AssertionResult pairsAgree(double cpu, double gpu, double tolerance, const char* what) {
  const double diff = std::fabs(cpu - gpu);
  if (cpu != 0) observe(what, diff / std::fabs(cpu));
  if (diff <= tolerance * std::max(std::fabs(cpu), 1e-300)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << what << ": cpu " << cpu << ", gpu " << gpu
                                       << ", relative difference " << diff / std::fabs(cpu);
}

::testing::AssertionResult tensorsAgree(const Sym3& cpu, const Sym3& gpu, double tolerance,
                                        const std::string& what) {
  const double a[6] = {cpu.xx, cpu.yy, cpu.zz, cpu.xy, cpu.xz, cpu.yz};
  const double b[6] = {gpu.xx, gpu.yy, gpu.zz, gpu.xy, gpu.xz, gpu.yz};
  const char* names[6] = {"xx", "yy", "zz", "xy", "xz", "yz"};
  double scale = 0;
  for (double x : a) scale = std::max(scale, std::fabs(x));
  std::ostringstream msg;
  bool ok = true;
  for (int c = 0; c < 6; ++c)
    if (scale > 0) observe("stresslets", std::fabs(a[c] - b[c]) / scale);
  for (int c = 0; c < 6; ++c)
    if (!(std::fabs(a[c] - b[c]) <= tolerance * scale)) {
      ok = false;
      msg << "\n  " << what << "." << names[c] << ": cpu " << a[c] << ", gpu " << b[c]
          << ", |diff| " << std::fabs(a[c] - b[c]) << " (tensor scale " << scale << ")";
    }
  if (ok) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "stress components differ beyond " << tolerance
                                       << " relative:" << msg.str();
}

::testing::AssertionResult listsAgree(const cpu::PairList& cpu, const ListedPairs& gpu) {
  const std::size_t common = std::min(cpu.size(), gpu.size());
  for (std::size_t k = 0; k < common; ++k)
    if (cpu.i[k] != gpu.i[k] || cpu.j[k] != gpu.j[k])
      return ::testing::AssertionFailure()
             << "pair " << k << " differs: cpu (" << cpu.i[k] << ", " << cpu.j[k] << "), gpu ("
             << gpu.i[k] << ", " << gpu.j[k] << ") of " << cpu.size() << " / " << gpu.size();
  if (cpu.size() != gpu.size())
    return ::testing::AssertionFailure() << "sizes differ: cpu " << cpu.size() << ", gpu "
                                         << gpu.size() << " (first " << common << " agree)";
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult statisticsAgree(const PairStatistics& a, const PairStatistics& b) {
  std::ostringstream msg;
  auto field = [&](const char* name, int x, int y) {
    if (x != y) msg << "\n  " << name << ": cpu " << x << ", gpu " << y;
  };
  field("pairs", a.pairs, b.pairs);
  field("lubricated", a.lubricated, b.lubricated);
  field("contacts", a.contacts, b.contacts);
  field("frictional", a.frictional, b.frictional);
  field("sliding", a.sliding, b.sliding);
  field("repulsive", a.repulsive, b.repulsive);
  if (!(std::fabs(a.minGap - b.minGap) <= 1e-14 * std::max(1.0, std::fabs(a.minGap))) &&
      !(std::isinf(a.minGap) && a.minGap == b.minGap))
    msg << "\n  minGap: cpu " << a.minGap << ", gpu " << b.minGap;
  if (msg.str().empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "pair statistics differ:" << msg.str();
}

// Contact records (i, j, sticking exactly; stretch to tolerance relative to its size or 1e-300).
::testing::AssertionResult contactsAgree(const std::vector<ContactRecord>& cpu,
                                         const std::vector<ContactRecord>& gpu, double tolerance) {
  if (cpu.size() != gpu.size())
    return ::testing::AssertionFailure() << "contact counts differ: cpu " << cpu.size()
                                         << ", gpu " << gpu.size();
  double scale = 0;
  for (const ContactRecord& c : cpu) scale = std::max(scale, norm(c.xi));
  for (std::size_t k = 0; k < cpu.size(); ++k) {
    const ContactRecord &a = cpu[k], &b = gpu[k];
    if (scale > 0) observe("contact stretches", norm(a.xi - b.xi) / scale);
    if (a.i != b.i || a.j != b.j || a.sticking != b.sticking)
      return ::testing::AssertionFailure()
             << "contact " << k << ": cpu (" << a.i << ", " << a.j << ", sticking " << a.sticking
             << "), gpu (" << b.i << ", " << b.j << ", sticking " << b.sticking << ")";
    if (!(norm(a.xi - b.xi) <= tolerance * scale))
      return ::testing::AssertionFailure()
             << "contact " << k << " (" << a.i << ", " << a.j << ") stretch: cpu (" << a.xi.x
             << ", " << a.xi.y << ", " << a.xi.z << "), gpu (" << b.xi.x << ", " << b.xi.y << ", "
             << b.xi.z << ")";
  }
  // Rolling stretches (rolling resistance; zero without it), to their own scale.
  double rollScale = 0;
  for (const ContactRecord& c : cpu) rollScale = std::max(rollScale, norm(c.xiRoll));
  for (std::size_t k = 0; k < cpu.size(); ++k)
    if (!(norm(cpu[k].xiRoll - gpu[k].xiRoll) <= tolerance * rollScale))
      return ::testing::AssertionFailure() << "contact " << k << " rolling stretch differs by "
                                           << norm(cpu[k].xiRoll - gpu[k].xiRoll);
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult positionsAgree(const SimulationState& cpu, const SimulationState& gpu,
                                          double tolerance) {
  if (cpu.box.shift != gpu.box.shift)
    return ::testing::AssertionFailure() << "shift: cpu " << cpu.box.shift << ", gpu "
                                         << gpu.box.shift;
  for (std::size_t p = 0; p < cpu.size(); ++p) {
    const double d = norm(cpu.position[p] - gpu.position[p]);
    observe("positions (relative to L)", d / cpu.box.L);
    if (!(d <= tolerance * cpu.box.L))
      return ::testing::AssertionFailure()
             << "particle " << p << ": cpu (" << cpu.position[p].x << ", " << cpu.position[p].y
             << ", " << cpu.position[p].z << "), gpu (" << gpu.position[p].x << ", "
             << gpu.position[p].y << ", " << gpu.position[p].z << ")";
  }
  return ::testing::AssertionSuccess();
}

// Dense bidisperse spheres at the number density of 500 in L = 16 (heavy overlaps), some placed
// on the y boundaries, the Lees–Edwards shift given.
SimulationState denseState(int count, unsigned seed, double shift) {
  const double L = 16 * std::cbrt(count / 500.0);
  SimulationState s = densus::testing::randomDense(count, L, seed, shift * L);
  for (int p = 0; p < count / 20; ++p) s.position[p].y = p % 2 ? 1e-9 : L - 1e-9;
  return s;
}

// The state in the backends' storage order (core/spatial_order.hpp): pair indices refer to it.
SimulationState storedOrder(const SimulationState& s) {
  const std::vector<std::uint32_t> order = spatialOrder(s.position, s.box.L);
  std::vector<int> slot(order.size());
  for (std::size_t p = 0; p < order.size(); ++p) slot[order[p]] = static_cast<int>(p);
  SimulationState t = s;
  for (std::size_t p = 0; p < order.size(); ++p) {
    t.position[p] = s.position[order[p]];
    t.radius[p] = s.radius[order[p]];
    t.partner[p] = s.partner[order[p]] >= 0 ? slot[s.partner[order[p]]] : -1;
  }
  t.contacts.clear();
  return t;
}

// Contact history for the state: overlapping pairs and some barely separated ones (destroyed at
// the first update), random stretches of up to twice the Coulomb limit (some slide), random flags.
void addContactHistory(SimulationState& s, const PhysicsParameters& p, unsigned seed) {
  const cpu::PairList near = cpu::buildPairList(s.position, s.radius, s.partner, s.box, 0.05, 0.0);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  s.contacts.clear();
  for (std::size_t k = 0; k < near.size(); ++k) {
    const std::uint32_t i = near.i[k], j = near.j[k];
    const double ai = s.radius[i], aj = s.radius[j];
    const double h = 2 * (norm(s.box.minimumImage(s.position[j] - s.position[i])) - ai - aj) / (ai + aj);
    if (h > 0 && u(rng) < 0.5) continue;
    const double abar = 0.5 * (ai + aj);
    const double limit = p.contactLaw.mu * p.contactLaw.kn * abar * std::fabs(h) / p.contactLaw.kt;
    const Vec3 xi{limit * u(rng), limit * u(rng), limit * u(rng)};
    s.contacts.push_back({i, j, xi, u(rng) > 0});
  }
}

// Every effect with dimer bonds of stiffness 1e4 tau, with or without dashpots.
PhysicsParameters dimerEffects(bool dashpots) {
  PhysicsParameters p = allEffects();
  p.bondLaw.kt = p.bondLaw.ka = 1e4 * kTau;
  p.bondLaw.gammaT = p.bondLaw.gammaA = dashpots ? 0.01 * p.bondLaw.kt : 0.0;
  return p;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Neighbour list

// A card whose memory is full is named with what was asked, what it had and what to change
// (cudaMalloc's own error said "out of memory" at a line of device_support.cuh). No GPU needed.
TEST(CudaDeviceMemory, FullMessageSaysWhatWasAskedWhatWasFreeAndWhatToChange) {
  const std::string m = densus::cuda::deviceMemoryFullMessage(1.6e9, 2.1e8, 7.96e10, 1, "NVIDIA H100");
  EXPECT_EQ(m.rfind("GPU out of memory: 1.6 GB more were asked of device 1 (NVIDIA H100), which had 0.21 of 79.6 GB "
                    "free; run fewer particles, or fewer runs on one GPU (densus sweep --runs-per-gpu N",
                    0),
            0u)
      << m;
  const std::string unknown = densus::cuda::deviceMemoryFullMessage(3e9, -1, -1, 0, "");
  EXPECT_EQ(unknown.rfind("GPU out of memory: 3 GB more were asked of device 0; run fewer particles", 0), 0u) << unknown;
}

// The allocation a run makes meets that message when the card cannot hold it (a petabyte), and
// the card stays usable afterwards: the failed allocation's error is cleared. (The buffer asks a
// quarter more than its size, 1.25 * 2^50 bytes = 1.41e6 GB.)
TEST(CudaDeviceMemory, AnAllocationBeyondTheCardThrowsTheMessageAndLeavesTheCardUsable) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  try {
    densus::cuda::allocateAndFree(std::size_t(1) << 50);
    ADD_FAILURE() << "a petabyte was allocated";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("GPU out of memory: 1.41e+06 GB more were asked of device ", 0), 0u) << e.what();
  }
  EXPECT_NO_THROW(densus::cuda::allocateAndFree(std::size_t(1) << 20));
}

TEST(CudaBackend, PairListIsTheCpuListUnderAnyShift) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000})
    for (double shift : {0.0, 0.37, 0.81, 1 - 1e-10}) {
      SimulationState s = denseState(count, 7 + count, shift);
      // Dimer partners are never listed.
      for (int p = 100; p < 160; p += 2) s.partner[p] = p + 1, s.partner[p + 1] = p;
      Twin t(s, PhysicsParameters{});
      for (int q = 0; q < count; ++q) ASSERT_EQ(t.cpu.slot(q), t.gpu.slot(q)) << "particle " << q;
      const PhysicsParameters p;
      const SimulationState stored = storedOrder(s);
      const cpu::PairList want = cpu::buildPairList(stored.position, stored.radius, stored.partner,
                                                    s.box, p.interactionRange(), p.skin);
      ASSERT_GT(want.size(), 3u * count);
      EXPECT_TRUE(listsAgree(want, t.gpu.listedPairs())) << count << " spheres, shift " << shift;
      EXPECT_TRUE(listsAgree(t.cpu.pairList(), t.gpu.listedPairs()));
    }
}

TEST(CudaBackend, SmallBoxesUseTheBruteForceSearchAndTooSmallOnesThrow) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  // L = 7.5 holds 2 cells of width 3.48: the O(N^2) kernel.
  SimulationState s = densus::testing::randomDense(40, 7.5, 1, 2.3);
  Twin t(s, PhysicsParameters{});
  EXPECT_TRUE(listsAgree(t.cpu.pairList(), t.gpu.listedPairs()));
  EXPECT_GT(t.cpu.pairList().size(), 40u);
  SimulationState tiny = densus::testing::randomDense(10, 6.0, 2);
  cuda::CudaBackend gpu;
  gpu.configure(PhysicsParameters{});
  gpu.upload(tiny);
  EXPECT_THROW(gpu.updatePairs(true), std::runtime_error);
}

// ---------------------------------------------------------------------------------------------
// Pair state: flags, gaps, contact creation/destruction/projection/Coulomb, history merge

TEST(CudaBackend, FlagsGapsAndContactStatesMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000}) {
    const PhysicsParameters p = allEffects();
    SimulationState s = denseState(count, 3 * count, 0.41);
    addContactHistory(s, p, 5);
    Twin t(s, p);
    const SimulationState stored = storedOrder(s);
    const PairStatistics a = t.cpu.pairStatistics(), b = t.gpu.pairStatistics();
    EXPECT_TRUE(statisticsAgree(a, b)) << count << " spheres";
    EXPECT_GT(a.contacts, count);
    EXPECT_GT(a.sliding, 10);
    EXPECT_LT(a.sliding, a.contacts);
    EXPECT_GT(a.lubricated, count / 2);
    // Gaps against the host formula (bitwise without FMA contraction), flags against the
    // thresholds of updateContacts applied to the device's own gaps.
    const ListedPairs list = t.gpu.listedPairs();
    const std::vector<double>& gap = list.gap;
    const std::vector<std::uint8_t>& flags = list.flags;
    ASSERT_EQ(gap.size(), list.size());
    ASSERT_EQ(flags.size(), list.size());
    for (std::size_t k = 0; k < list.size(); ++k) {
      const std::uint32_t i = list.i[k], j = list.j[k];
      const double ai = stored.radius[i], aj = stored.radius[j];
      const double h =
          2 * (norm(s.box.minimumImage(stored.position[j] - stored.position[i])) - ai - aj) / (ai + aj);
      ASSERT_NEAR(gap[k], h, 1e-13) << "pair " << k << " (" << i << ", " << j << ")";
      const bool contact = flags[k] & 2, lubricated = flags[k] & 1, repulsive = flags[k] & 4;
      ASSERT_EQ(contact, gap[k] <= 0) << "pair " << k << " (" << i << ", " << j << ") h " << gap[k];
      ASSERT_EQ(lubricated, gap[k] > 0 && gap[k] <= p.lubricationRange)
          << "pair " << k << " (" << i << ", " << j << ") h " << gap[k];
      ASSERT_EQ(repulsive, gap[k] <= p.repulsionLaw.cutoff)
          << "pair " << k << " (" << i << ", " << j << ") h " << gap[k];
    }
    SimulationState outCpu, outGpu;
    t.cpu.download(outCpu);
    t.gpu.download(outGpu);
    EXPECT_TRUE(contactsAgree(outCpu.contacts, outGpu.contacts, kTight)) << count << " spheres";
  }
}

// ---------------------------------------------------------------------------------------------
// Right-hand sides, operator, preconditioner, CG vector operations

TEST(CudaBackend, RightHandSidesMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  struct Case {
    const char* name;
    PhysicsParameters p;
  };
  std::vector<Case> cases;
  cases.push_back({"all effects", allEffects()});
  cases.push_back({"dashpot torque from force", allEffects()});
  cases.back().p.dashpotTorqueFromForce = true;
  cases.push_back({"normal relaxation time", allEffects()});
  cases.back().p.contactLaw.normalRelaxationTime = 0.01;
  cases.push_back({"frictionless", allEffects()});
  cases.back().p.contactLaw.mu = 0;
  cases.push_back({"no contacts", allEffects()});
  cases.back().p.contact = false;
  cases.push_back({"no lubrication", allEffects()});
  cases.back().p.lubrication = false;
  for (int count : {500, 3000})
    for (const Case& c : cases) {
      SimulationState s = denseState(count, 11 * count, 0.13);
      addContactHistory(s, c.p, 9);
      Twin t(s, c.p);
      t.cpu.computeRhs();
      t.gpu.computeRhs();
      EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::B), t.gpu.readVector(SolverVector::B), kTight, "B (right-hand sides)"))
          << c.name << ", " << count << " spheres";
    }
}

TEST(CudaBackend, ResistanceOperatorMatchesInBothModes) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000})
    for (bool stored : {true, false})
      for (bool block : {true, false}) {
        PhysicsParameters p = allEffects();
        p.storedResistance = stored;
        p.blockJacobi = block;
        SimulationState s = denseState(count, 13 * count, 0.77);
        addContactHistory(s, p, 3);
        Twin t(s, p);
        t.cpu.prepareOperator();
        t.gpu.prepareOperator();
        for (unsigned seed : {1u, 2u}) {
          t.set(SolverVector::P, randomVector(count, seed));
          t.cpu.applyResistance(SolverVector::P, SolverVector::Q);
          t.gpu.applyResistance(SolverVector::P, SolverVector::Q);
          EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::Q), t.gpu.readVector(SolverVector::Q), kTight, "Q = R_FU P"))
              << count << " spheres, stored " << stored << ", block " << block << ", seed " << seed;
        }
        EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes);
      }
}

TEST(CudaBackend, PreconditionerAndCgVectorOperationsMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000})
    for (bool stored : {true, false})
      for (bool block : {true, false}) {
        PhysicsParameters p = allEffects();
        p.storedResistance = stored;
        p.blockJacobi = block;
        SimulationState s = denseState(count, 17 * count, 0.5);
        addContactHistory(s, p, 4);
        Twin t(s, p);
        t.cpu.prepareOperator();
        t.gpu.prepareOperator();
        const std::string where = std::to_string(count) + " spheres, stored " +
                                  std::to_string(stored) + ", block " + std::to_string(block);
        auto same = [&](SolverVector v, const char* name) {
          EXPECT_TRUE(vectorsAgree(t.cpu.vector(v), t.gpu.readVector(v), kTight, name)) << name << ", " << where;
        };
        // startResidual: R = B - Q, Z = M^-1 R, P = Z, returns R.Z.
        t.set(SolverVector::B, randomVector(count, 1));
        t.set(SolverVector::Q, randomVector(count, 2, 0.5));
        const PerColumn rzCpu = t.cpu.startResidual(), rzGpu = t.gpu.startResidual();
        same(SolverVector::R, "R");
        same(SolverVector::Z, "Z = M^-1 R");
        same(SolverVector::P, "P");
        for (int c = 0; c < 2; ++c) EXPECT_TRUE(pairsAgree(rzCpu[c], rzGpu[c], kTight, "R.Z")) << where;
        // updateIterate: X += alpha P, R -= alpha Q, Z = M^-1 R, returns (R.Z, R.R).
        t.set(SolverVector::X, randomVector(count, 3));
        t.set(SolverVector::Q, randomVector(count, 4));
        const PerColumn alpha{0.3, -0.7};
        const auto sumsCpu = t.cpu.updateIterate(alpha), sumsGpu = t.gpu.updateIterate(alpha);
        same(SolverVector::X, "X");
        same(SolverVector::R, "R");
        same(SolverVector::Z, "Z");
        for (int c = 0; c < 2; ++c) {
          EXPECT_TRUE(pairsAgree(sumsCpu[0][c], sumsGpu[0][c], kTight, "R.Z")) << where;
          EXPECT_TRUE(pairsAgree(sumsCpu[1][c], sumsGpu[1][c], kTight, "R.R")) << where;
        }
        // updateDirection, dot, scale, zero.
        t.cpu.updateDirection({0.2, 1.5});
        t.gpu.updateDirection({0.2, 1.5});
        same(SolverVector::P, "P = Z + beta P");
        const PerColumn dCpu = t.cpu.dot(SolverVector::X, SolverVector::P);
        const PerColumn dGpu = t.gpu.dot(SolverVector::X, SolverVector::P);
        for (int c = 0; c < 2; ++c) EXPECT_TRUE(pairsAgree(dCpu[c], dGpu[c], 1e-11, "X.P")) << where;
        t.cpu.scale(SolverVector::X, {2.0, 0.0});
        t.gpu.scale(SolverVector::X, {2.0, 0.0});
        same(SolverVector::X, "scaled X");
        t.cpu.zero(SolverVector::Q);
        t.gpu.zero(SolverVector::Q);
        same(SolverVector::Q, "zeroed Q");
      }
}

// The device-resident CG loop against conjugate_gradient.cpp's host-driven loop on the same
// backend: same kernels, same reductions, so X, the iteration count, the residual history and the
// failure must be bitwise equal, also when the loop stops on the iteration limit or a stall.
// Three ways of running the same loop: the device loop as CUDA graphs of a few iterations (the
// default), the device loop as separate launches, and the host-driven loop. Spheres, and rigid
// dimers (the unknowns are the bodies; the operator is applied through their members).
TEST(CudaBackend, DeviceCgLoopIsTheHostDrivenLoopBitwise) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000, -300, -1500})  // negative: that many rigid dimers
    for (int limit : {5000, 7}) {
      const bool rigid = count < 0;
      PhysicsParameters p = rigid ? dimerEffects(false) : allEffects();
      p.rigidDimers = rigid;
      SimulationState s = rigid ? randomDimers(-count, 0.5, 1.5, 1.4, 13 * -count)
                                : denseState(count, 29 * count, 0.5);
      addContactHistory(s, p, 4);
      const int unknowns = static_cast<int>(s.size() - s.bonds.size());
      cuda::CudaBackend gpu;
      gpu.setCgClusterLimit(0);  // the kernel-per-step loop; the cluster solve is tested below
      densus::testing::startBackend(gpu, p, s);
      gpu.computeRhs();
      gpu.prepareOperator();
      const std::vector<double> guess = randomVector(unknowns, 5, 1e-3);
      CgOptions options;
      options.tolerance = 1e-10;
      options.maxIterations = limit;
      options.stallIterations = limit == 7 ? 3 : options.stallIterations;
      CgResult result[3];
      std::vector<double> x[3];
      for (int mode = 0; mode < 3; ++mode) {  // graph, launches, host
        gpu.setDeviceLoop(mode < 2);
        gpu.setCgGraph(mode == 0);
        gpu.writeVector(SolverVector::X, guess);
        result[mode] = conjugateGradient(gpu, options);
        x[mode] = gpu.readVector(SolverVector::X);
      }
      for (int mode = 1; mode < 3; ++mode) {
        const std::string where = std::to_string(std::abs(count)) + (rigid ? " rigid dimers" : " spheres") +
                                  ", limit " + std::to_string(limit) +
                                  (mode == 1 ? ", graph vs launches" : ", graph vs host loop");
        EXPECT_EQ(result[0].iterations, result[mode].iterations) << where;
        EXPECT_EQ(result[0].converged, result[mode].converged) << where;
        EXPECT_EQ(result[0].failure, result[mode].failure) << where;
        EXPECT_EQ(result[0].residual, result[mode].residual) << where;
        EXPECT_EQ(result[0].history, result[mode].history) << where;
        EXPECT_EQ(x[0], x[mode]) << where;
      }
      if (limit == 5000) EXPECT_TRUE(result[0].converged);
      else EXPECT_FALSE(result[0].converged);
    }
}

// ---------------------------------------------------------------------------------------------
// Stresslets and the velocity bound

TEST(CudaBackend, StressletsMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000})
    for (bool ym : {false, true}) {
      PhysicsParameters p = allEffects();
      p.stressletRotationUsesYM = ym;
      SimulationState s = denseState(count, 19 * count, 0.29);
      addContactHistory(s, p, 6);
      Twin t(s, p);
      t.set(SolverVector::X, randomVector(count, 8, 0.3));
      const StressSplit a = t.cpu.stresslets(), b = t.gpu.stresslets();
      const std::string where = std::to_string(count) + " spheres, YM " + std::to_string(ym);
      EXPECT_TRUE(tensorsAgree(a.prop.solvent, b.prop.solvent, kTight, "prop.solvent")) << where;
      EXPECT_TRUE(tensorsAgree(a.prop.hydrodynamic, b.prop.hydrodynamic, kTight, "prop.hydrodynamic")) << where;
      EXPECT_TRUE(tensorsAgree(a.prop.contact, b.prop.contact, kTight, "prop.contact")) << where;
      EXPECT_TRUE(tensorsAgree(a.indep.hydrodynamic, b.indep.hydrodynamic, kTight, "indep.hydrodynamic")) << where;
      EXPECT_TRUE(tensorsAgree(a.indep.contact, b.indep.contact, kTight, "indep.contact")) << where;
      EXPECT_TRUE(tensorsAgree(a.indep.repulsion, b.indep.repulsion, kTight, "indep.repulsion")) << where;
      EXPECT_TRUE(tensorsAgree(a.prop.total(), b.prop.total(), kTight, "prop.total")) << where;
      EXPECT_TRUE(tensorsAgree(a.indep.total(), b.indep.total(), kTight, "indep.total")) << where;
    }
}

TEST(CudaBackend, MaxVelocityMatches) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000})
    for (double mu : {0.0, 0.5}) {
      PhysicsParameters p = allEffects();
      p.contactLaw.mu = mu;
      SimulationState s = denseState(count, 23 * count, 0.61);
      addContactHistory(s, p, 7);
      Twin t(s, p);
      t.set(SolverVector::X, randomVector(count, 9, 0.2));
      for (double gammaDot : {1.3, -0.4, 0.0}) {
        const double a = t.cpu.maxVelocity(gammaDot), b = t.gpu.maxVelocity(gammaDot);
        EXPECT_TRUE(pairsAgree(a, b, kTight, "max velocity"))
            << count << " spheres, mu " << mu << ", gamma_dot " << gammaDot;
      }
    }
}

// ---------------------------------------------------------------------------------------------
// Moves: predictor, corrector (Heun stretches), Lees–Edwards wrapping, rebuild and history merge

TEST(CudaBackend, PredictorCorrectorMovesMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000}) {
    const PhysicsParameters p = allEffects();
    SimulationState s = denseState(count, 29 * count, 0.93);
    addContactHistory(s, p, 8);
    Twin t(s, p);
    const double L = s.box.L;
    for (int round = 0; round < 4; ++round) {
      const std::string where = std::to_string(count) + " spheres, round " + std::to_string(round);
      // Large enough moves that particles cross the boundaries and the list is rebuilt.
      const double g1 = 0.8 - 0.3 * round, g2 = g1 + 0.05, dt = round == 2 ? 0.5 : 0.02;
      t.cpu.beginStep();
      t.gpu.beginStep();
      t.set(SolverVector::X, randomVector(count, 31 + round, 0.5));
      t.cpu.predictorMove(g1, dt, g1 * L * dt);
      t.gpu.predictorMove(g1, dt, g1 * L * dt);
      t.cpu.updatePairs(false);
      t.gpu.updatePairs(false);
      SimulationState a, b;
      t.cpu.download(a);
      t.gpu.download(b);
      ASSERT_TRUE(positionsAgree(a, b, kTight)) << "predictor, " << where;
      ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << "predictor, " << where;
      ASSERT_TRUE(contactsAgree(a.contacts, b.contacts, kTight)) << "predictor, " << where;
      t.set(SolverVector::X, randomVector(count, 41 + round, 0.5));
      const double shift = 0.5 * (g1 + g2) * dt * L;
      t.cpu.correctorMove(g2, dt, shift);
      t.gpu.correctorMove(g2, dt, shift);
      t.cpu.updatePairs(true);
      t.gpu.updatePairs(true);
      t.cpu.download(a);
      t.gpu.download(b);
      ASSERT_TRUE(positionsAgree(a, b, kTight)) << "corrector, " << where;
      ASSERT_TRUE(listsAgree(t.cpu.pairList(), t.gpu.listedPairs())) << "corrector, " << where;
      ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << "corrector, " << where;
      ASSERT_TRUE(contactsAgree(a.contacts, b.contacts, kTight)) << "corrector, " << where;
      ASSERT_EQ(a.velocity.size(), b.velocity.size());
      for (std::size_t q = 0; q < a.velocity.size(); ++q)
        ASSERT_LE(norm(a.velocity[q].lin - b.velocity[q].lin) + norm(a.velocity[q].ang - b.velocity[q].ang), 1e-14)
            << "velocity of particle " << q << ", " << where;
    }
    EXPECT_EQ(t.cpu.counters().phases.at("neighbour_search").calls,
              t.gpu.counters().phases.at("neighbour_search").calls);
    EXPECT_GE(t.gpu.counters().phases.at("neighbour_search").calls, 2);
  }
}

// ---------------------------------------------------------------------------------------------
// A whole stress-controlled run on both backends

TEST(CudaBackend, StressControlledTrajectoryFollowsTheCpu) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomSpheres(300, 0.5, 1.4, 17);
  relaxOverlaps(s, 1e-3, 100000);
  const PhysicsParameters p = allEffects();  // kn = 5000 tau, kt = 2500 tau, mu = 0.5
  Twin t(s, p);
  ControlSettings c;
  c.stressControl = true;
  c.target = kTau;
  c.epsilon = 1e-3;
  c.cg.tolerance = 1e-10;
  Stepper onCpu(t.cpu, c), onGpu(t.gpu, c);
  // The dynamics is chaotic and every solve stops at a residual of 1e-10, so round-off
  // differences (1e-16) grow from step to step. Early steps must agree tightly (1e-9 relative
  // over the first 50 steps: an operator, right-hand side or move that differs by more than
  // round-off shows there at once); later steps to 1e-7, room for the growth of round-off and
  // for a CG that stops one iteration earlier on one side (a change of order 1e-10 at that step,
  // amplified afterwards). Contact counts must agree exactly early on. Seen on an H200: 4e-13 over
  // the first 50 steps, 1.2e-12 over all 200, identical contact counts throughout.
  const int steps = 200, early = 50;
  double worstEarly = 0, worstLate = 0, cpuSeconds = 0, gpuSeconds = 0;
  int contactMismatches = 0;
  for (int k = 0; k < steps; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const StepResult a = onCpu.step(100.0, "cpu");
    const auto t1 = std::chrono::steady_clock::now();
    const StepResult b = onGpu.step(100.0, "gpu");
    const auto t2 = std::chrono::steady_clock::now();
    cpuSeconds += std::chrono::duration<double>(t1 - t0).count();
    gpuSeconds += std::chrono::duration<double>(t2 - t1).count();
    const double tolerance = k < early ? 1e-9 : 1e-7;
    auto rel = [](double x, double y) { return std::fabs(x - y) / std::max(std::fabs(x), 1e-300); };
    const double diffs[] = {rel(a.corrector.gammaDot, b.corrector.gammaDot), rel(a.dt, b.dt),
                            rel(a.corrector.stress.xx, b.corrector.stress.xx),
                            rel(a.corrector.stress.yy, b.corrector.stress.yy),
                            rel(a.corrector.stress.xy, b.corrector.stress.xy)};
    const double worst = *std::max_element(std::begin(diffs), std::end(diffs));
    double& window = k < early ? worstEarly : worstLate;
    window = std::max(window, worst);
    ASSERT_LE(worst, tolerance)
        << "step " << k << ": gamma_dot cpu " << a.corrector.gammaDot << " gpu "
        << b.corrector.gammaDot << ", dt cpu " << a.dt << " gpu " << b.dt << ", Sigma_xx cpu "
        << a.corrector.stress.xx << " gpu " << b.corrector.stress.xx << ", Sigma_yy cpu "
        << a.corrector.stress.yy << " gpu " << b.corrector.stress.yy << ", CG iterations cpu "
        << a.cgIterations << " gpu " << b.cgIterations;
    const PairStatistics sa = t.cpu.pairStatistics(), sb = t.gpu.pairStatistics();
    if (k < early) ASSERT_TRUE(statisticsAgree(sa, sb)) << "step " << k;
    else if (sa.contacts != sb.contacts) ++contactMismatches;
  }
  std::printf("[ cuda     ] 300 spheres, %d steps: worst relative difference %.3g (steps < %d), "
              "%.3g (later); later steps with different contact counts: %d\n",
              steps, worstEarly, early, worstLate, contactMismatches);
  std::printf("[ cuda     ] time per step (information only): cpu %.3g ms, gpu %.3g ms\n",
              1e3 * cpuSeconds / steps, 1e3 * gpuSeconds / steps);
  RecordProperty("worst_relative_difference_early", std::to_string(worstEarly));
  RecordProperty("worst_relative_difference_late", std::to_string(worstLate));
  // The same phases, effects and storage accounting as the CPU.
  auto keys = [](const std::map<std::string, PhaseCounter>& m) {
    std::vector<std::string> k;
    for (const auto& [name, counter] : m) k.push_back(name);
    return k;
  };
  // The GPU has one phase more: "cg_loop", the device-resident CG (docs/output.md); solved in one
  // launch on a cluster, that is the whole solve, and the set-up's phases do not appear.
  std::vector<std::string> cpuPhases = keys(t.cpu.counters().phases);
  if (t.gpu.usesClusterCg())
    cpuPhases.erase(std::remove_if(cpuPhases.begin(), cpuPhases.end(),
                                   [](const std::string& k) { return k == "resistance_apply" || k == "cg_vector"; }),
                    cpuPhases.end());
  cpuPhases.push_back("cg_loop");
  std::sort(cpuPhases.begin(), cpuPhases.end());
  EXPECT_EQ(cpuPhases, keys(t.gpu.counters().phases));
  EXPECT_EQ(keys(t.cpu.counters().effects), keys(t.gpu.counters().effects));
  EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes);
  for (const char* phase : {"neighbour_search", "pair_geometry", "rhs", "prepare_operator",
                            "stresslets", "move"})
    EXPECT_EQ(t.cpu.counters().phases.at(phase).calls, t.gpu.counters().phases.at(phase).calls)
        << phase;
}

// With several runs on one card (one process, one stream each), a device allocation or free in
// one run's step synchronises the whole device and stalls the others. Once the arrays have
// grown to the system's pair count, steps (neighbour-list rebuilds included) allocate nothing;
// before the rebuild kept its spare list, each rebuild allocated at least five arrays.
TEST(CudaBackend, StepsAndRebuildsAllocateNothingOnceGrown) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomSpheres(300, 0.5, 1.4, 17);
  relaxOverlaps(s, 1e-3, 100000);
  cuda::CudaBackend gpu;
  gpu.configure(allEffects());
  gpu.upload(s);
  gpu.updatePairs(true);
  ControlSettings c;
  c.stressControl = true;
  c.target = kTau;
  c.epsilon = 1e-3;
  c.cg.tolerance = 1e-8;
  Stepper stepper(gpu, c);
  for (int k = 0; k < 400; ++k) stepper.step(100.0, "gpu");
  const auto rebuilds = [&] { return gpu.counters().phases.at("neighbour_search").calls; };
  const auto rebuildsBefore = rebuilds();
  const std::size_t allocationsBefore = cuda::deviceAllocations();
  for (int k = 0; k < 1000; ++k) stepper.step(100.0, "gpu");
  const auto rebuildsDuring = rebuilds() - rebuildsBefore;
  const std::size_t allocations = cuda::deviceAllocations() - allocationsBefore;
  std::printf("[ cuda     ] 1000 steps after 400: %lld rebuilds, %zu device allocations\n",
              static_cast<long long>(rebuildsDuring), allocations);
  ASSERT_GE(rebuildsDuring, 4) << "too few rebuilds for the count to mean anything";
  EXPECT_LE(4 * allocations, static_cast<std::size_t>(rebuildsDuring))
      << "device allocations in steady steps: " << allocations << " over " << rebuildsDuring
      << " rebuilds";
}

// A run's CUDA backend times no phase but its CG solve (timing one makes the host wait for the
// card at its end) unless the scene asks for it with backend.time_phases; the calls are counted
// either way.
TEST(CudaBackend, PhasesAreTimedOnlyWhenTheSceneAsks) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomSpheres(300, 0.5, 1.4, 23);
  relaxOverlaps(s, 1e-3, 100000);
  for (const bool timed : {false, true}) {
    Scene scene;
    scene.backend.name = "cuda";
    scene.backend.time_phases = timed;
    std::unique_ptr<Backend> gpu = makeBackendFor(scene);
    gpu->configure(allEffects());
    gpu->upload(s);
    gpu->updatePairs(true);
    ControlSettings c;
    c.stressControl = true;
    c.target = kTau;
    c.epsilon = 1e-3;
    Stepper stepper(*gpu, c);
    for (int k = 0; k < 20; ++k) stepper.step(100.0, "gpu");
    // cg_loop is timed either way: a solve ends by reading its result back, which waits for
    // the card anyway.
    double seconds = 0;
    long long calls = 0;
    for (const auto& [name, phase] : gpu->counters().phases) {
      calls += phase.calls;
      if (name != "cg_loop") seconds += phase.seconds;
    }
    EXPECT_GT(calls, 0);
    EXPECT_GT(gpu->counters().phases.at("cg_loop").seconds, 0.0);
    if (timed)
      EXPECT_GT(seconds, 0.0) << "backend.time_phases = true timed nothing";
    else
      EXPECT_EQ(seconds, 0.0) << "phases timed although backend.time_phases = false";
  }
}

// ---------------------------------------------------------------------------------------------
// The contact laws of docs/physics (critical load, rolling, cohesion), each alone and all three:
// kernel by kernel on a dense random state with contact history, then a stress-controlled
// trajectory, at the tolerances of the base model's tests above.

namespace {

struct LawCase {
  const char* name;
  PhysicsParameters p;
};
std::vector<LawCase> contactLawCases() {
  std::vector<LawCase> cases;
  PhysicsParameters clm = allEffects();
  clm.criticalLoad = true;
  clm.criticalLoadLaw.load = 0.05;  // a fraction of the contacts of denseState above it
  PhysicsParameters roll = allEffects();
  roll.rolling = true;
  roll.rollingLaw.kr = 2500 * kTau;
  roll.rollingLaw.mu = 0.1;
  PhysicsParameters coh = allEffects();
  coh.cohesion = true;
  coh.cohesionLaw.amplitude = 0.4;
  coh.cohesionLaw.range = 0.3;  // beyond the lubrication range: widens the list
  PhysicsParameters all = clm;
  all.rolling = true;
  all.rollingLaw = roll.rollingLaw;
  all.cohesion = true;
  all.cohesionLaw = coh.cohesionLaw;
  cases.push_back({"critical load", clm});
  cases.push_back({"rolling", roll});
  cases.push_back({"cohesion", coh});
  cases.push_back({"all three", all});
  return cases;
}

// Contact history with rolling stretches of either sign up to the rolling limit.
void addRollingHistory(SimulationState& s, const PhysicsParameters& p, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (ContactRecord& c : s.contacts) {
    const double ai = s.radius[c.i], aj = s.radius[c.j], abar = 0.5 * (ai + aj);
    const double h = 2 * (norm(s.box.minimumImage(s.position[c.j] - s.position[c.i])) - ai - aj) / (ai + aj);
    const double limit = p.rollingLaw.mu * p.contactLaw.kn * abar * std::fabs(h) / (p.rollingLaw.kr + 1e-300);
    c.xiRoll = Vec3{limit * u(rng), limit * u(rng), limit * u(rng)};
  }
}

}  // namespace

TEST(CudaBackend, ContactLawKernelsMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (const LawCase& c : contactLawCases())
    for (int count : {500, 3000}) {
      const std::string where = std::string(c.name) + ", " + std::to_string(count) + " spheres";
      SimulationState s = denseState(count, 37 * count, 0.57);
      addContactHistory(s, c.p, 12);
      if (c.p.rolling) addRollingHistory(s, c.p, 13);
      Twin t(s, c.p);
      ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << where;
      ASSERT_TRUE(listsAgree(t.cpu.pairList(), t.gpu.listedPairs())) << where;
      SimulationState a, b;
      t.cpu.download(a);
      t.gpu.download(b);
      ASSERT_TRUE(contactsAgree(a.contacts, b.contacts, kTight)) << where;
      t.cpu.computeRhs();
      t.gpu.computeRhs();
      EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::B), t.gpu.readVector(SolverVector::B), kTight, "B"))
          << where;
      t.set(SolverVector::X, randomVector(count, 14, 0.3));
      const StressSplit sa = t.cpu.stresslets(), sb = t.gpu.stresslets();
      EXPECT_TRUE(tensorsAgree(sa.indep.contact, sb.indep.contact, kTight, "indep.contact")) << where;
      EXPECT_TRUE(tensorsAgree(sa.indep.cohesion, sb.indep.cohesion, kTight, "indep.cohesion")) << where;
      EXPECT_TRUE(tensorsAgree(sa.indep.total(), sb.indep.total(), kTight, "indep.total")) << where;
      EXPECT_TRUE(tensorsAgree(sa.prop.total(), sb.prop.total(), kTight, "prop.total")) << where;
      for (double gammaDot : {1.3, -0.4})
        EXPECT_TRUE(pairsAgree(t.cpu.maxVelocity(gammaDot), t.gpu.maxVelocity(gammaDot), kTight, "max velocity"))
            << where;
      // One predictor-corrector step of the moves and the stretches.
      const double L = s.box.L, g1 = 0.7, g2 = 0.75, dt = 0.02;
      t.cpu.beginStep();
      t.gpu.beginStep();
      t.set(SolverVector::X, randomVector(count, 15, 0.5));
      t.cpu.predictorMove(g1, dt, g1 * L * dt);
      t.gpu.predictorMove(g1, dt, g1 * L * dt);
      t.cpu.updatePairs(false);
      t.gpu.updatePairs(false);
      t.cpu.download(a);
      t.gpu.download(b);
      ASSERT_TRUE(positionsAgree(a, b, kTight)) << "predictor, " << where;
      ASSERT_TRUE(contactsAgree(a.contacts, b.contacts, kTight)) << "predictor, " << where;
      t.set(SolverVector::X, randomVector(count, 16, 0.5));
      t.cpu.correctorMove(g2, dt, 0.5 * (g1 + g2) * dt * L);
      t.gpu.correctorMove(g2, dt, 0.5 * (g1 + g2) * dt * L);
      t.cpu.updatePairs(true);
      t.gpu.updatePairs(true);
      t.cpu.download(a);
      t.gpu.download(b);
      ASSERT_TRUE(positionsAgree(a, b, kTight)) << "corrector, " << where;
      ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << "corrector, " << where;
      ASSERT_TRUE(contactsAgree(a.contacts, b.contacts, kTight)) << "corrector, " << where;
      // The storage is accounted when the operator is prepared: both hold the same per effect.
      t.cpu.prepareOperator();
      t.gpu.prepareOperator();
      EXPECT_FALSE(t.cpu.counters().storage_bytes.empty()) << where;
      EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes) << where;
    }
}

TEST(CudaBackend, ContactLawTrajectoriesFollowTheCpu) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomSpheres(300, 0.5, 1.4, 19);
  relaxOverlaps(s, 1e-3, 100000);
  for (const LawCase& law : contactLawCases()) {
    Twin t(s, law.p);
    ControlSettings c;
    c.stressControl = true;
    c.target = 10 * kTau;
    c.epsilon = 1e-3;
    c.cg.tolerance = 1e-10;
    Stepper onCpu(t.cpu, c), onGpu(t.gpu, c);
    double worst = 0;
    for (int k = 0; k < 50; ++k) {  // the early window of StressControlledTrajectoryFollowsTheCpu
      const StepResult a = onCpu.step(100.0, "cpu"), b = onGpu.step(100.0, "gpu");
      auto rel = [](double x, double y) { return std::fabs(x - y) / std::max(std::fabs(x), 1e-300); };
      worst = std::max({worst, rel(a.corrector.gammaDot, b.corrector.gammaDot), rel(a.dt, b.dt),
                        rel(a.corrector.stress.xx, b.corrector.stress.xx)});
      ASSERT_LE(worst, 1e-9) << law.name << ", step " << k;
      ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << law.name << ", step " << k;
    }
    std::printf("[ cuda     ] %s, 300 spheres, 50 steps: worst relative difference %.3g\n", law.name, worst);
    EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes) << law.name;
  }
}

namespace {

// Stress-controlled steps of the double CPU backend and a mixed-precision GPU backend from the same
// state: the worst relative shear-rate difference, and the worst normal-stress difference relative
// to the shear stress (the normal stresses carry the float blocks' round-off; the shear stress is
// the target on both).
struct MixedPrecisionDrift {
  double rate = 0, normal = 0;
  SimulationState gpuEnd;  // the GPU's state after the steps
};
MixedPrecisionDrift mixedPrecisionDrift(const SimulationState& s, PhysicsParameters p, int steps) {
  cpu::CpuBackend cpu;
  densus::testing::startBackend(cpu, p, s);
  p.mixedPrecision = true;
  cuda::CudaBackend gpu;
  densus::testing::startBackend(gpu, p, s);
  ControlSettings c;
  c.stressControl = true;
  c.target = kTau;
  c.epsilon = 1e-3;
  c.cg.tolerance = 1e-10;
  Stepper onCpu(cpu, c), onGpu(gpu, c);
  MixedPrecisionDrift worst;
  for (int k = 0; k < steps; ++k) {
    const Evaluation a = onCpu.step(100.0, "cpu").corrector, b = onGpu.step(100.0, "gpu").corrector;
    worst.rate = std::max(worst.rate, std::fabs(a.gammaDot - b.gammaDot) / std::fabs(a.gammaDot));
    for (double d : {a.stress.xx - b.stress.xx, a.stress.yy - b.stress.yy, a.stress.zz - b.stress.zz})
      worst.normal = std::max(worst.normal, std::fabs(d) / std::fabs(a.stress.xy));
  }
  gpu.download(worst.gpuEnd);
  return worst;
}

// Each bond's length (a rigid body keeps the one it starts with).
std::vector<double> bondLengths(const SimulationState& s) {
  std::vector<double> length;
  for (const DimerBond& bond : s.bonds)
    length.push_back(norm(s.box.minimumImage(s.position[bond.j] - s.position[bond.i])));
  return length;
}

}  // namespace

// Mixed precision (solver.precision = "mixed"): the stored pair blocks in float, every sum in
// double. Against the double CPU operator the difference is float round-off of the blocks: a few
// 1e-8 of the column scale, bounded here by 1e-6; a trajectory then follows the CPU to the
// accuracy of the operator, not of round-off (1e-5 relative over 50 steps, CG tolerance 1e-10).
TEST(CudaBackend, MixedPrecisionOperatorIsTheDoubleOneToFloatRoundOff) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int count : {500, 3000}) {
    PhysicsParameters p = allEffects();
    SimulationState s = denseState(count, 13 * count, 0.77);
    addContactHistory(s, p, 3);
    PhysicsParameters mixed = p;
    mixed.mixedPrecision = true;
    cpu::CpuBackend cpu;
    cuda::CudaBackend gpu;
    densus::testing::startBackend(cpu, p, s);
    densus::testing::startBackend(gpu, mixed, s);
    cpu.prepareOperator();
    gpu.prepareOperator();
    const std::vector<double> x = randomVector(count, 1);
    cpu.vector(SolverVector::P) = x;
    gpu.writeVector(SolverVector::P, x);
    cpu.applyResistance(SolverVector::P, SolverVector::Q);
    gpu.applyResistance(SolverVector::P, SolverVector::Q);
    const std::vector<double> qCpu = cpu.vector(SolverVector::Q), qGpu = gpu.readVector(SolverVector::Q);
    EXPECT_TRUE(vectorsAgree(qCpu, qGpu, 1e-6, "Q = R_FU P (mixed)")) << count << " spheres";
    EXPECT_FALSE(vectorsAgree(qCpu, qGpu, 1e-13, "Q = R_FU P (mixed, must differ)"))
        << "the mixed operator is bitwise the double one: the blocks are not stored in float";
    const auto lubricated = cpu.counters().storage_bytes.at("lubrication");
    EXPECT_EQ(gpu.counters().storage_bytes.at("lubrication") * 2, lubricated) << "float blocks are half the bytes";
  }
  SimulationState s = randomSpheres(300, 0.5, 1.4, 17);
  relaxOverlaps(s, 1e-3, 100000);
  const double worst = mixedPrecisionDrift(s, allEffects(), 50).rate;
  EXPECT_LT(worst, 1e-5);
  std::printf("[ cuda     ] mixed precision, 300 spheres, 50 steps: worst relative shear-rate difference %.3g\n", worst);
}

// ---------------------------------------------------------------------------------------------
// Spring dimers (PHYSICS.md §7): bond geometry, right-hand sides, dashpot rows and self blocks,
// bond virials, the bond velocity bound and the Heun stretch updates, kernel by kernel, then a
// whole stress-controlled trajectory. Dashpots on (relaxation time 0.01) and off.

namespace {

// Random dimers (unrelaxed: overlaps between dimers, none within) with random bond stretches of
// up to 2 % of the rest separation, twins displaced so that the bond lengths differ from s.
SimulationState dimerState(int dimers, unsigned seed) {
  SimulationState s = randomDimers(dimers, 0.5, 1.5, 1.4, seed);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (DimerBond& b : s.bonds) {
    const double amp = 0.02 * b.rest;
    b.xiT = {amp * u(rng), amp * u(rng), amp * u(rng)};
    b.xiA = {0.02 * u(rng), 0.02 * u(rng), 0.02 * u(rng)};
    s.position[b.j] = s.box.wrap(s.position[b.j] + Vec3{amp * u(rng), amp * u(rng), amp * u(rng)});
  }
  return s;
}

// One predictor-corrector step on both backends from the same random solutions (`unknowns` x 12
// values each), pairs updated as the stepper does, then both states downloaded.
void stepBoth(Twin& t, std::size_t unknowns, int round, double L, SimulationState& c, SimulationState& g) {
  const double g1 = 0.6 - 0.5 * round, g2 = g1 + 0.05, dt = 0.02;
  for (Backend* b : {static_cast<Backend*>(&t.cpu), static_cast<Backend*>(&t.gpu)}) b->beginStep();
  t.set(SolverVector::X, randomVector(unknowns, 51 + round, 0.5));
  for (Backend* b : {static_cast<Backend*>(&t.cpu), static_cast<Backend*>(&t.gpu)}) {
    b->predictorMove(g1, dt, g1 * L * dt);
    b->updatePairs(false);
  }
  t.set(SolverVector::X, randomVector(unknowns, 61 + round, 0.5));
  for (Backend* b : {static_cast<Backend*>(&t.cpu), static_cast<Backend*>(&t.gpu)}) {
    b->correctorMove(g2, dt, 0.5 * (g1 + g2) * dt * L);
    b->updatePairs(true);
  }
  t.cpu.download(c);
  t.gpu.download(g);
}

// Stress-controlled steps on both backends from the same state: the worst relative difference of
// gamma_dot, dt and Sigma_yy, each step's within bound(step).
template <class Bound>
double followTheCpu(Twin& t, int steps, Bound&& bound) {
  ControlSettings c;
  c.stressControl = true;
  c.target = kTau;
  c.epsilon = 1e-3;
  c.cg.tolerance = 1e-10;
  Stepper onCpu(t.cpu, c), onGpu(t.gpu, c);
  double worst = 0;
  for (int k = 0; k < steps; ++k) {
    const StepResult a = onCpu.step(100.0, "cpu"), b = onGpu.step(100.0, "gpu");
    auto rel = [](double x, double y) { return std::fabs(x - y) / std::max(std::fabs(x), 1e-300); };
    const double d = std::max({rel(a.corrector.gammaDot, b.corrector.gammaDot), rel(a.dt, b.dt),
                               rel(a.corrector.stress.yy, b.corrector.stress.yy)});
    worst = std::max(worst, d);
    EXPECT_LE(d, bound(k)) << "step " << k << ": gamma_dot cpu " << a.corrector.gammaDot << " gpu "
                           << b.corrector.gammaDot;
    if (d > bound(k)) break;
  }
  return worst;
}

::testing::AssertionResult bondsAgree(const std::vector<DimerBond>& cpu, const std::vector<DimerBond>& gpu,
                                      double tolerance) {
  if (cpu.size() != gpu.size())
    return ::testing::AssertionFailure() << "bond counts differ: cpu " << cpu.size() << ", gpu " << gpu.size();
  double scaleT = 0, scaleA = 0;
  for (const DimerBond& b : cpu) scaleT = std::max(scaleT, norm(b.xiT)), scaleA = std::max(scaleA, norm(b.xiA));
  for (std::size_t k = 0; k < cpu.size(); ++k) {
    const DimerBond &a = cpu[k], &b = gpu[k];
    if (scaleT > 0) observe("bond stretches", norm(a.xiT - b.xiT) / scaleT);
    if (scaleA > 0) observe("bond stretches", norm(a.xiA - b.xiA) / scaleA);
    if (a.i != b.i || a.j != b.j || a.rest != b.rest)
      return ::testing::AssertionFailure() << "bond " << k << ": cpu (" << a.i << ", " << a.j << ", s " << a.rest
                                           << "), gpu (" << b.i << ", " << b.j << ", s " << b.rest << ")";
    if (!(norm(a.xiT - b.xiT) <= tolerance * scaleT) || !(norm(a.xiA - b.xiA) <= tolerance * scaleA))
      return ::testing::AssertionFailure()
             << "bond " << k << " stretches: cpu xi_t (" << a.xiT.x << ", " << a.xiT.y << ", " << a.xiT.z
             << ") xi_a (" << a.xiA.x << ", " << a.xiA.y << ", " << a.xiA.z << "), gpu xi_t (" << b.xiT.x
             << ", " << b.xiT.y << ", " << b.xiT.z << ") xi_a (" << b.xiA.x << ", " << b.xiA.y << ", "
             << b.xiA.z << ")";
  }
  return ::testing::AssertionSuccess();
}

// The solver's kernels on both backends over `unknowns` rows of six (particles, or rigid
// bodies): right-hand sides, R P on the prepared operator, and the preconditioned residual
// Z = M^-1 (B - Q). Returns R.Z of the CPU and of the GPU.
std::pair<PerColumn, PerColumn> expectSolverKernelsAgree(Twin& t, std::size_t unknowns, const std::string& label,
                                                          const std::string& where) {
  t.cpu.computeRhs();
  t.gpu.computeRhs();
  EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::B), t.gpu.readVector(SolverVector::B), kTight,
                           "B (" + label + ")")) << where;
  t.cpu.prepareOperator();
  t.gpu.prepareOperator();
  t.set(SolverVector::P, randomVector(unknowns, 3));
  t.cpu.applyResistance(SolverVector::P, SolverVector::Q);
  t.gpu.applyResistance(SolverVector::P, SolverVector::Q);
  EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::Q), t.gpu.readVector(SolverVector::Q), kTight,
                           "Q = R P (" + label + ")")) << where;
  t.set(SolverVector::B, randomVector(unknowns, 4));
  t.set(SolverVector::Q, randomVector(unknowns, 5, 0.5));
  const PerColumn rzCpu = t.cpu.startResidual(), rzGpu = t.gpu.startResidual();
  EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::Z), t.gpu.readVector(SolverVector::Z), kTight,
                           "Z = M^-1 R (" + label + ")")) << where;
  return {rzCpu, rzGpu};
}

// Stresslets (the bond virials included) at a random solution, and the velocity bound.
void expectStressAndSpeedAgree(Twin& t, std::size_t unknowns, const std::string& label, const std::string& where) {
  t.set(SolverVector::X, randomVector(unknowns, 6, 0.3));
  const StressSplit a = t.cpu.stresslets(), b = t.gpu.stresslets();
  EXPECT_TRUE(tensorsAgree(a.prop.total(), b.prop.total(), kTight, "prop.total (" + label + ")")) << where;
  EXPECT_TRUE(tensorsAgree(a.indep.total(), b.indep.total(), kTight, "indep.total (" + label + ")")) << where;
  EXPECT_TRUE(tensorsAgree(a.prop.bond, b.prop.bond, kTight, "prop.bond (" + label + ")")) << where;
  EXPECT_TRUE(tensorsAgree(a.indep.bond, b.indep.bond, kTight, "indep.bond (" + label + ")")) << where;
  for (double gammaDot : {1.3, -0.4})
    EXPECT_TRUE(pairsAgree(t.cpu.maxVelocity(gammaDot), t.gpu.maxVelocity(gammaDot), kTight,
                           ("max velocity (" + label + ")").c_str())) << where << ", gamma_dot " << gammaDot;
}

}  // namespace

TEST(CudaBackend, SpringDimerKernelsMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int dimers : {300, 1500})
    for (bool dashpots : {false, true})
      for (bool stored : {true, false}) {
        PhysicsParameters p = dimerEffects(dashpots);
        p.storedResistance = stored;
        SimulationState s = dimerState(dimers, 37 * dimers + dashpots);
        addContactHistory(s, p, 5);
        const std::size_t n = s.size();
        Twin t(s, p);
        const std::string where = std::to_string(dimers) + " dimers, dashpots " + std::to_string(dashpots) +
                                  ", stored " + std::to_string(stored);
        ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << where;
        const PairStatistics ps = t.cpu.pairStatistics(), gs = t.gpu.pairStatistics();
        EXPECT_EQ(ps.bonds, gs.bonds) << where;
        EXPECT_TRUE(pairsAgree(ps.maxBondStretch, gs.maxBondStretch, kTight, "max bond stretch")) << where;
        EXPECT_GT(ps.maxBondStretch, 0.0) << where;
        // Right-hand sides (spring forces in the independent column, dashpots of the affine flow),
        // the operator with the dashpot rows, the preconditioner with the dashpot self blocks;
        // then the bond virials in the stresslets and the velocity bound with the bond rates.
        expectSolverKernelsAgree(t, n, "dimers", where);
        expectStressAndSpeedAgree(t, n, "dimers", where);
        // Predictor and corrector: positions and both stretches (Heun on the bond rates).
        for (int round = 0; round < 2; ++round) {
          SimulationState c, g;
          stepBoth(t, n, round, s.box.L, c, g);
          ASSERT_TRUE(positionsAgree(c, g, kTight)) << where << ", round " << round;
          ASSERT_TRUE(bondsAgree(c.bonds, g.bonds, kTight)) << where << ", round " << round;
          ASSERT_TRUE(contactsAgree(c.contacts, g.contacts, kTight)) << where << ", round " << round;
          EXPECT_TRUE(pairsAgree(t.cpu.pairStatistics().maxBondStretch, t.gpu.pairStatistics().maxBondStretch,
                                 kTight, "max bond stretch")) << where;
        }
        EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes) << where;
      }
}

TEST(CudaBackend, SpringDimerTrajectoryFollowsTheCpu) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomDimers(150, 0.5, 1.5, 1.4, 21);
  relaxOverlaps(s, 1e-3, 100000);
  const PhysicsParameters p = dimerEffects(true);
  Twin t(s, p);
  // As StressControlledTrajectoryFollowsTheCpu: round-off grows along a chaotic trajectory.
  const double worst = followTheCpu(t, 150, [](int k) { return k < 50 ? 1e-9 : 1e-7; });
  SimulationState a, b;
  t.cpu.download(a);
  t.gpu.download(b);
  EXPECT_TRUE(bondsAgree(a.bonds, b.bonds, 1e-6));
  EXPECT_TRUE(pairsAgree(t.cpu.pairStatistics().maxBondStretch, t.gpu.pairStatistics().maxBondStretch, 1e-6,
                         "max bond stretch (trajectory)"));
  std::printf("[ cuda     ] 150 spring dimers, 150 steps: worst relative difference %.3g\n", worst);
}

// The one-launch cluster solve of small systems against the kernel-per-step device loop and the
// CPU backend's host loop on the same operator: the same algorithm with sums in another order, so
// equal to round-off. Converged solves (tolerance 1e-10) must give X to 1e-8 of the column scale
// (the solution differs by at most the condition number times the tolerance; the kernels agree to
// 1e-12) and the same iteration count within one; a solve stopped after 7 iterations (or by a
// stall within 3) the same failure, count and residual history to 1e-9 relative. Spheres,
// spring dimers with dashpots and rigid dimers (the bodies' CG, with a free sphere), a zero
// column, cold and warm starts.
TEST(CudaBackend, ClusterCgSolveIsTheKernelLoopToRoundOff) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  struct Case {
    std::string name;
    PhysicsParameters p;
    SimulationState s;
  };
  std::vector<Case> cases;
  for (int count : {100, 1000, 3000}) {
    PhysicsParameters p = allEffects();
    SimulationState s = denseState(count, 31 * count, 0.5);
    addContactHistory(s, p, 4);
    cases.push_back({std::to_string(count) + " spheres", p, s});
  }
  {
    PhysicsParameters p = dimerEffects(true);
    SimulationState s = dimerState(400, 77);
    addContactHistory(s, p, 6);
    cases.push_back({"400 dimers with dashpots", p, s});
  }
  for (int dimers : {50, 500}) {  // rigid: the bodies' CG on the projected operator
    PhysicsParameters p = dimerEffects(false);
    p.rigidDimers = true;
    SimulationState s = randomDimers(dimers, 0.5, 1.5, 1.4, 19 * dimers);
    addContactHistory(s, p, 6);
    s.position.push_back({1.0, 0.5 * s.box.L, 1.0});  // and a free sphere (a body of one)
    s.radius.push_back(1.0);
    s.partner.push_back(-1);
    s.velocity.push_back({});
    cases.push_back({std::to_string(dimers) + " rigid dimers", p, s});
  }
  for (const Case& c : cases)
    for (int variant = 0; variant < 4; ++variant) {  // converged, limit 7, zero column, cold start
      const std::size_t n = c.s.size(), unknowns = c.p.rigidDimers ? n - c.s.bonds.size() : n;
      Twin t(c.s, c.p);
      t.gpu.setCgClusterLimit(n);  // the cluster solve at every size here, not only the default's
      ASSERT_TRUE(t.gpu.usesClusterCg()) << c.name << ": Hopper launches clusters";
      for (Backend* b : {static_cast<Backend*>(&t.cpu), static_cast<Backend*>(&t.gpu)}) {
        b->computeRhs();
        b->prepareOperator();
      }
      if (variant == 2) {  // column 1 of B zero: its solution is zero, column 0 unaffected
        std::vector<double> B = t.cpu.vector(SolverVector::B);
        for (std::size_t k = 0; k < B.size(); ++k)
          if ((k % 12) >= 6) B[k] = 0.0;
        t.set(SolverVector::B, B);
      }
      CgOptions options;
      options.tolerance = 1e-10;
      options.warmStart = variant != 3;
      if (variant == 1) {
        options.maxIterations = 7;
        options.stallIterations = 3;
      }
      const std::vector<double> guess = randomVector(unknowns, 5, 1e-3);
      const std::string where = c.name + ", variant " + std::to_string(variant);
      CgResult result[3];
      std::vector<double> x[3];
      for (int mode = 0; mode < 3; ++mode) {  // cluster, kernel loop, CPU
        if (mode < 2) {
          t.gpu.setCgClusterLimit(mode == 0 ? n : 0);
          EXPECT_EQ(t.gpu.usesClusterCg(), mode == 0) << where;
          t.gpu.writeVector(SolverVector::X, guess);
          result[mode] = conjugateGradient(t.gpu, options);
          x[mode] = t.gpu.readVector(SolverVector::X);
        } else {
          t.cpu.vector(SolverVector::X) = guess;
          result[mode] = conjugateGradient(t.cpu, options);
          x[mode] = t.cpu.vector(SolverVector::X);
        }
      }
      for (int mode = 1; mode < 3; ++mode) {
        const std::string against = where + (mode == 1 ? ", cluster vs kernel loop" : ", cluster vs CPU");
        EXPECT_EQ(result[0].converged, result[mode].converged) << against;
        EXPECT_EQ(result[0].failure, result[mode].failure) << against;
        EXPECT_LE(std::abs(result[0].iterations - result[mode].iterations), variant == 1 ? 0 : 1) << against;
        EXPECT_TRUE(vectorsAgree(x[mode], x[0], variant == 1 ? 1e-9 : 1e-8, "X (cluster CG)")) << against;
        if (variant == 1) {
          ASSERT_EQ(result[0].history.size(), result[mode].history.size()) << against;
          for (std::size_t k = 0; k < result[0].history.size(); ++k)
            for (int col = 0; col < 2; ++col)
              EXPECT_TRUE(pairsAgree(result[mode].history[k][col], result[0].history[k][col], 1e-9,
                                     "CG residual history (cluster)")) << against << ", iteration " << k;
        }
      }
      if (variant == 1) EXPECT_FALSE(result[0].converged) << where;
      else EXPECT_TRUE(result[0].converged) << where << ": " << describe(result[0].failure);
      if (variant == 2) {
        EXPECT_EQ(result[0].residual[1], 0.0) << where;
        for (std::size_t k = 0; k < x[0].size(); ++k)
          if ((k % 12) >= 6) ASSERT_EQ(x[0][k], 0.0) << where << ", value " << k;
      }
    }
}

// Rigid dimers (dimer.bond = "rigid"): the unknowns are the bodies' (U, Omega). Kernel by kernel
// against the CPU's rigid model: the projected right-hand side (with R e), the projected operator,
// the projected block-Jacobi preconditioner, the stresslets with the internal bond force, the
// velocity bound, the checkpointed solution and the body moves (exact rotations: the bond length
// stays the rest separation).
TEST(CudaBackend, RigidDimerKernelsMatch) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (int dimers : {300, 1500})
    for (bool jacobi : {false, true})
      for (bool stored : {true, false}) {
        PhysicsParameters p = dimerEffects(false);
        p.rigidDimers = true;
        p.storedResistance = stored;
        p.blockJacobi = !jacobi;
        SimulationState s = randomDimers(dimers, 0.5, 1.5, 1.4, 41 * dimers + jacobi);
        addContactHistory(s, p, 9);
        // A few free spheres among the bodies (bodies of one member).
        // Spaced beyond contact from each other (they may still touch a dimer).
        for (int k = 0; k < 7; ++k) {
          s.position.push_back({2.3 * k + 1, 0.5 * s.box.L, 0.11 * k + 1});
          s.radius.push_back(1.0);
          s.partner.push_back(-1);
          s.velocity.push_back({});
        }
        const std::size_t n = s.size(), bodies = n - s.bonds.size();
        Twin t(s, p);
        const std::string where = std::to_string(dimers) + " rigid dimers, jacobi " + std::to_string(jacobi) +
                                  ", stored " + std::to_string(stored);
        ASSERT_TRUE(statisticsAgree(t.cpu.pairStatistics(), t.gpu.pairStatistics())) << where;
        ASSERT_EQ(t.gpu.readVector(SolverVector::X).size(), bodies * 12) << where;
        const auto [rzCpu, rzGpu] = expectSolverKernelsAgree(t, bodies, "rigid bodies", where);
        for (int c = 0; c < 2; ++c) EXPECT_TRUE(pairsAgree(rzCpu[c], rzGpu[c], kTight, "R.Z (bodies)")) << where;
        // A whole solve on both (the bodies' CG: on the GPU the cluster solve at 300 dimers, the
        // device kernel loop at 1500).
        t.cpu.computeRhs();
        t.gpu.computeRhs();
        CgOptions options;
        options.tolerance = 1e-10;
        const CgResult a = conjugateGradient(t.cpu, options), b = conjugateGradient(t.gpu, options);
        EXPECT_TRUE(a.converged && b.converged) << where;
        EXPECT_LE(std::abs(a.iterations - b.iterations), 1) << where;
        EXPECT_TRUE(vectorsAgree(t.cpu.vector(SolverVector::X), t.gpu.readVector(SolverVector::X), 1e-8,
                                 "X (rigid solve)")) << where;
        // Stresslets (the bond force from the first member's balance) and the velocity bound.
        expectStressAndSpeedAgree(t, bodies, "rigid", where);
        // The checkpointed solution: the body's values on each member, in the state's order.
        EXPECT_EQ(t.cpu.solution(), t.gpu.solution()) << where;
        for (int round = 0; round < 2; ++round) {
          SimulationState c, g;
          stepBoth(t, bodies, round, s.box.L, c, g);
          ASSERT_TRUE(positionsAgree(c, g, kTight)) << where << ", round " << round;
          ASSERT_TRUE(contactsAgree(c.contacts, g.contacts, kTight)) << where << ", round " << round;
          for (const DimerBond& bond : g.bonds)
            ASSERT_NEAR(norm(g.box.minimumImage(g.position[bond.j] - g.position[bond.i])), bond.rest, 1e-12)
                << where << ", round " << round;
        }
        // A failed step puts the bodies back.
        t.gpu.beginStep();
        SimulationState before;
        t.gpu.download(before);
        t.set(SolverVector::X, randomVector(bodies, 71, 0.5));
        t.gpu.predictorMove(0.5, 0.02, 0.5 * s.box.L * 0.02);
        ASSERT_TRUE(t.gpu.revertStep()) << where;
        SimulationState after;
        t.gpu.download(after);
        EXPECT_TRUE(positionsAgree(before, after, 0.0)) << where;
        EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes) << where;
      }
}

TEST(CudaBackend, RigidDimerTrajectoryFollowsTheCpu) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomDimers(150, 0.5, 1.5, 1.4, 23);
  relaxOverlaps(s, 1e-3, 100000);
  // The relaxation leaves bonds within its tolerance of the rest length; a rigid body keeps the
  // length it starts with.
  const std::vector<double> length = bondLengths(s);
  PhysicsParameters p = dimerEffects(false);
  p.rigidDimers = true;
  Twin t(s, p);
  // 1000 steps: round-off grows along a chaotic trajectory, the bound grows with it.
  const double worst = followTheCpu(t, 1000, [](int k) { return k < 50 ? 1e-9 : k < 300 ? 1e-7 : 1e-4; });
  SimulationState a, b;
  t.cpu.download(a);
  t.gpu.download(b);
  const std::vector<double> after = bondLengths(b);
  for (std::size_t k = 0; k < length.size(); ++k) EXPECT_NEAR(after[k], length[k], 1e-10) << "bond " << k;
  std::printf("[ cuda     ] 150 rigid dimers, 1000 steps: worst relative difference %.3g\n", worst);
}

// Mixed precision with rigid bodies: the right-hand side's R e and the bond force R V - B use
// the float blocks, so the bond stress carries float round-off; the trajectory must still follow
// the double CPU run to the same bound as spheres, and the bodies keep their lengths.
TEST(CudaBackend, RigidDimersInMixedPrecisionFollowTheDoubleCpu) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomDimers(150, 0.5, 1.5, 1.4, 29);
  relaxOverlaps(s, 1e-3, 100000);
  const std::vector<double> length = bondLengths(s);
  PhysicsParameters p = dimerEffects(false);
  p.rigidDimers = true;
  const MixedPrecisionDrift worst = mixedPrecisionDrift(s, p, 50);
  EXPECT_LT(worst.rate, 1e-5);
  EXPECT_LT(worst.normal, 1e-4);
  const std::vector<double> after = bondLengths(worst.gpuEnd);
  for (std::size_t k = 0; k < length.size(); ++k) EXPECT_NEAR(after[k], length[k], 1e-10) << "bond " << k;
  std::printf("[ cuda     ] mixed precision, 150 rigid dimers, 50 steps: worst relative shear-rate difference %.3g, "
              "normal stresses %.3g of the shear stress\n", worst.rate, worst.normal);
}

TEST(CudaBackend, EffectsThatAreOffAllocateNothing) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  SimulationState s = randomSpheres(120, 0.5, 1.4, 3);
  relaxOverlaps(s, 1e-3, 100000);
  for (int variant = 0; variant < 3; ++variant) {
    PhysicsParameters p = allEffects();
    if (variant == 0) p.contactLaw.mu = 0;  // frictionless: no stretches
    if (variant == 1) p.contact = false;    // no contacts: no flags saved, no dashpots
    if (variant == 2) p.lubrication = false, p.storedResistance = false;
    Twin t(s, p);
    ControlSettings c;
    c.target = kTau;
    c.epsilon = 1e-3;
    c.cg.tolerance = 1e-8;
    Stepper onCpu(t.cpu, c), onGpu(t.gpu, c);
    for (int k = 0; k < 5; ++k) {
      onCpu.step(100.0, "cpu");
      onGpu.step(100.0, "gpu");
    }
    EXPECT_EQ(t.cpu.counters().storage_bytes, t.gpu.counters().storage_bytes) << "variant " << variant;
    const auto& gpuStorage = t.gpu.counters().storage_bytes;
    const auto& gpuEffects = t.gpu.counters().effects;
    if (variant == 0) {
      EXPECT_EQ(gpuStorage.count("friction"), 0u);
      EXPECT_EQ(gpuEffects.count("friction"), 0u);
    }
    if (variant == 1) {
      EXPECT_EQ(gpuStorage.count("contact"), 0u);
      EXPECT_EQ(gpuEffects.count("contact"), 0u);
      EXPECT_EQ(gpuStorage.count("friction"), 0u);
    }
    if (variant == 2) {
      EXPECT_EQ(gpuStorage.count("lubrication"), 0u);
      EXPECT_EQ(gpuEffects.count("lubrication"), 0u);
    }
  }
}

// The one test that runs without a device: the factory names the problem.
TEST(CudaBackend, FactoryGivesTheCudaBackendOrSaysWhyNot) {
  if (densus::cuda::deviceAvailable()) {
    EXPECT_EQ(makeBackend("cuda")->name(), "cuda");
  } else {
    try {
      makeBackend("cuda");
      ADD_FAILURE() << "makeBackend(\"cuda\") did not throw without a device";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("no CUDA device is available"), std::string::npos) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Device choice (densus sweep places points on every visible GPU)

TEST(CudaBackend, RunsOnTheDeviceItIsGivenAndSaysWhich) {
  if (!densus::cuda::deviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const int count = densus::cuda::deviceCount();
  ASSERT_GE(count, 1);
  EXPECT_EQ(densus::cudaDeviceCount(), count);  // the registry asks the same runtime
  std::vector<std::string> busIds;
  for (int d = 0; d < std::min(count, 8); ++d) {
    cuda::CudaBackend b(d);
    EXPECT_EQ(b.device(), d);
    const auto info = b.deviceInfo();
    EXPECT_EQ(info.at("gpu"), std::to_string(d));
    EXPECT_FALSE(info.at("gpu_name").empty());
    busIds.push_back(info.at("gpu_pci_bus_id"));
    EXPECT_FALSE(busIds.back().empty());
    EXPECT_EQ(makeBackend("cuda", d)->deviceInfo().at("gpu"), std::to_string(d));
  }
  std::sort(busIds.begin(), busIds.end());
  EXPECT_EQ(std::unique(busIds.begin(), busIds.end()), busIds.end()) << "two indices, one card";
  for (int bad : {count, -1}) {
    try {
      cuda::CudaBackend b(bad);
      ADD_FAILURE() << "device " << bad << " of " << count << ": no error";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("device " + std::to_string(bad) + " is not visible"), std::string::npos)
          << e.what();
    }
  }
  EXPECT_TRUE(cpu::CpuBackend().deviceInfo().empty());
}

// Backends on two GPUs driven in turn from one thread: each makes its device current, so the
// two give the same pair list for the same state.
TEST(CudaBackend, BackendsOnTwoGpusInOneThreadAgree) {
  if (densus::cuda::deviceCount() < 2) GTEST_SKIP() << "fewer than 2 CUDA devices";
  const SimulationState s = denseState(500, 11, 0.37);
  cuda::CudaBackend first(0), second(densus::cuda::deviceCount() - 1);
  for (cuda::CudaBackend* b : {&first, &second}) b->configure(PhysicsParameters{});
  first.upload(s);
  second.upload(s);
  first.updatePairs(true);
  second.updatePairs(true);
  SimulationState a = s, b = s;
  first.download(a);
  second.download(b);
  const ListedPairs pa = first.listedPairs(), pb = second.listedPairs();
  ASSERT_GT(pa.size(), 0u);
  EXPECT_EQ(pa.i, pb.i);
  EXPECT_EQ(pa.j, pb.j);
  EXPECT_EQ(pa.gap, pb.gap);
  EXPECT_EQ(pa.flags, pb.flags);
  for (std::size_t p = 0; p < s.size(); ++p) ASSERT_EQ(a.position[p].x, b.position[p].x) << p;
}

#endif  // DENSUS_HAVE_CUDA
