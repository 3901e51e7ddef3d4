// Flow protocols: shear reversal (docs/physics/shear_reversal.md) and oscillatory shear
// (docs/physics/oscillatory_shear.md). The first-harmonic moduli against analytic signals, the
// Lees–Edwards box under a negative rate, the mirror symmetry of a reversed run, runs with a
// reversal and with oscillations (their HDF5 output), and their checkpoints resumed bit for bit.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "backend_instances.hpp"
#include "backends/registry.hpp"
#include "core/initial_state.hpp"
#include "core/io/checkpoint.hpp"
#include "core/oscillatory_shear.hpp"
#include "core/scene.hpp"
#include "core/shear_protocol.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"
#include "scratch_directory.hpp"

namespace fs = std::filesystem;
using namespace densus;

namespace {

constexpr double kPi = units::pi;

// Feeds one cycle [0, 2 pi/omega] of analytic stress and rate signals to FirstHarmonics in
// steps of uneven length (as an adaptive run takes them).
FirstHarmonics::Moduli project(double omega, const std::function<double(double)>& stress,
                               const std::function<double(double)>& rate, int steps = 4000) {
  FirstHarmonics h(omega);
  const double T = 2 * kPi / omega;
  std::vector<double> t{0};
  double total = 0;
  for (int k = 0; k < steps; ++k) total += 1 + 0.5 * std::sin(1.7 * k);  // uneven weights
  double s = 0;
  for (int k = 0; k < steps; ++k) {
    s += 1 + 0.5 * std::sin(1.7 * k);
    t.push_back(k + 1 == steps ? T : T * s / total);
  }
  for (int k = 0; k < steps; ++k)
    h.addStep(t[k], t[k + 1], stress(t[k]), stress(t[k + 1]), rate(t[k]), rate(t[k + 1]), 0, 0);
  return h.moduli();
}

}  // namespace

TEST(OscillationObservables, ViscousResponseIsAllLoss) {
  const double omega = 2.5, gamma0 = 0.3, eta = 0.7;
  auto rate = [&](double t) { return gamma0 * omega * std::cos(omega * t); };
  const auto m = project(omega, [&](double t) { return eta * rate(t); }, rate);
  // The stress and the rate go through the same quadrature: G' = 0 to round-off.
  EXPECT_NEAR(m.storage, 0, 1e-12 * eta * omega);
  EXPECT_NEAR(m.loss, eta * omega, 1e-12 * eta * omega);
  EXPECT_NEAR(m.strainSin, gamma0, 1e-6 * gamma0);
  EXPECT_NEAR(m.strainCos, 0, 1e-6 * gamma0);
}

TEST(OscillationObservables, ElasticResponseIsAllStorage) {
  const double omega = 0.8, gamma0 = 0.05, G = 40;
  const auto m = project(omega, [&](double t) { return G * gamma0 * std::sin(omega * t); },
                         [&](double t) { return gamma0 * omega * std::cos(omega * t); });
  EXPECT_NEAR(m.storage, G, 1e-6 * G);
  EXPECT_NEAR(m.loss, 0, 1e-6 * G);
  EXPECT_NEAR(m.stressSin, G * gamma0, 1e-6 * G * gamma0);
}

TEST(OscillationObservables, PhaseLagSplitsIntoStorageAndLoss) {
  const double omega = 1.3, gamma0 = 0.2, sigma0 = 3, delta = 0.6;
  const auto m = project(omega, [&](double t) { return 1.5 + sigma0 * std::sin(omega * t + delta); },
                         [&](double t) { return gamma0 * omega * std::cos(omega * t); });
  EXPECT_NEAR(m.storage, sigma0 / gamma0 * std::cos(delta), 1e-6 * sigma0 / gamma0);
  EXPECT_NEAR(m.loss, sigma0 / gamma0 * std::sin(delta), 1e-6 * sigma0 / gamma0);
  EXPECT_NEAR(m.meanStress, 1.5, 1e-6);  // the offset drops out of the harmonics
}

TEST(OscillationObservables, StressControlledMaxwellFluid) {
  // sigma = sigma0 sin(omega t) imposed on a Maxwell fluid: gamma_dot = sigma_dot/G + sigma/eta,
  // plus a steady drift rate (a net flow), which the rate projection ignores.
  // G* = G (omega tau)^2/(1 + (omega tau)^2) + i G omega tau/(1 + (omega tau)^2), tau = eta/G.
  const double omega = 2, sigma0 = 0.5, G = 3, eta = 1.2, drift = 0.37, tau = eta / G;
  auto sigma = [&](double t) { return sigma0 * std::sin(omega * t); };
  auto rate = [&](double t) { return sigma0 * omega * std::cos(omega * t) / G + sigma(t) / eta + drift; };
  const auto m = project(omega, sigma, rate);
  const double wt = omega * tau, d = 1 + wt * wt;
  EXPECT_NEAR(m.storage, G * wt * wt / d, 1e-6 * G);
  EXPECT_NEAR(m.loss, G * wt / d, 1e-6 * G);
}

TEST(OscillationObservables, SamplingPhasesAndCycles) {
  OscillationSettings s;
  s.amplitude = 0.1;
  s.omega = 4;
  s.cycles = 2;
  s.samples = 8;
  OscillatoryShear osc(s);
  EXPECT_NEAR(osc.target(0.3), 0.1 * 4 * std::cos(1.2), 1e-15);  // gamma_dot = gamma0 omega cos
  EXPECT_NEAR(osc.period(), kPi / 2, 1e-15);
  double t = 0;
  int cycles = 0;
  while (!osc.done()) {
    const TimeDependentControl c = osc.control(t);
    ASSERT_GT(c.until, t);
    EXPECT_EQ(c.maxDt, 5e-4 / (0.1 * 4));
    // Two steps per sampling interval, the second one landing on it.
    for (const double t1 : {0.5 * (t + c.until), c.until}) {
      StepResult r;
      r.predictor.gammaDot = osc.target(t), r.corrector.gammaDot = osc.target(t1);
      r.predictor.stress.xy = 2 * r.predictor.gammaDot, r.corrector.stress.xy = 2 * r.corrector.gammaDot;
      const auto cycle = osc.addStep(t, t1, r, 0.1 * std::sin(4 * t1));
      t = t1;
      if (!cycle) continue;
      EXPECT_EQ(cycle->index, cycles++);
      ASSERT_EQ(cycle->lissajous.size(), 8u * kLissajousColumns);
      for (int j = 0; j < 8; ++j) {
        const double* row = &cycle->lissajous[j * kLissajousColumns];
        EXPECT_NEAR(row[0], 2 * kPi * (j + 1) / 8, 1e-14);          // phase in the cycle
        EXPECT_NEAR(row[2], 0.4 * std::cos(row[0]), 1e-12);        // the imposed rate
        EXPECT_NEAR(row[3], 2 * row[2], 1e-15);                    // the stress given
      }
      EXPECT_NEAR(cycle->moduli.storage, 0, 1e-12);
      EXPECT_NEAR(cycle->moduli.loss, 2 * 4, 1e-12);
      EXPECT_NEAR(cycle->moduli.duration, kPi / 2, 1e-12);
    }
  }
  EXPECT_EQ(cycles, 2);
  EXPECT_NEAR(t, osc.endTime(), 1e-14);
}

TEST(OscillationObservables, StateRestoresMidCycle) {
  OscillationSettings s;
  s.stressControl = true;
  s.amplitude = 0.2;
  s.samples = 4;
  s.cycles = 3;
  OscillatoryShear a(s), b(s);
  double t = 0;
  for (int k = 0; k < 6; ++k) {  // a cycle and a half
    const TimeDependentControl c = a.control(t);
    StepResult r;
    r.predictor.gammaDot = 1 + k, r.corrector.gammaDot = 2 + k;
    r.corrector.stress.xy = 0.5 * k;
    a.addStep(t, c.until, r, 0.01 * k);
    t = c.until;
  }
  b.restore(a.state(), "test");
  EXPECT_EQ(a.state(), b.state());
  EXPECT_EQ(a.control(t).until, b.control(t).until);
  EXPECT_THROW(b.restore({}, "test"), InputError);
  std::vector<double> wrong = a.state();
  wrong.pop_back();
  EXPECT_THROW(b.restore(wrong, "test"), InputError);
}

TEST(LeesEdwards, NegativeRateShiftWrapsAndKeepsTheAffineImage) {
  // A pair across the y boundary moved affinely by a negative rate: its minimum image follows
  // d(t) = d(0) + gamma_dot t d_y(0) x exactly as long as it stays the nearest image.
  const double L = 10, rate = -0.7, dt = 0.01;
  LeesEdwardsBox box{L, 0.2};
  Vec3 ri{3.0, 9.6, 5.0}, rj{3.5, 0.3, 5.1};
  const Vec3 d0 = box.minimumImage(rj - ri);
  EXPECT_NEAR(d0.y, 0.7, 1e-14);
  double shiftDown = 0;
  for (int k = 1; k <= 100; ++k) {
    ri.x += rate * ri.y * dt;
    rj.x += rate * rj.y * dt;
    const double before = box.shift;
    box.advanceShift(rate * L * dt);
    if (box.shift > before) shiftDown += 1;  // wrapped below 0 into [0, L)
    ASSERT_GE(box.shift, 0);
    ASSERT_LT(box.shift, L);
    ri = box.wrap(ri);
    rj = box.wrap(rj);
    const Vec3 d = box.minimumImage(rj - ri);
    EXPECT_NEAR(d.x, d0.x + rate * k * dt * d0.y, 1e-12) << k;
    EXPECT_NEAR(d.y, d0.y, 1e-12);
  }
  EXPECT_EQ(shiftDown, 1) << "the shift went below 0 once";
  // Shifting by -delta is the box shifted by L - delta.
  LeesEdwardsBox a{L, 1.0}, b{L, 1.0};
  a.advanceShift(-2.5);
  b.advanceShift(L - 2.5);
  EXPECT_NEAR(a.shift, b.shift, 1e-14);
  EXPECT_NEAR(a.shift, 8.5, 1e-14);
}

namespace {

// The reflection x -> -x of a state (docs/physics/shear_reversal.md, "Mirror symmetry").
SimulationState mirrored(SimulationState s) {
  auto flip = [&](double x) { return s.box.wrapCoordinate(-x); };
  for (Vec3& r : s.position) r.x = flip(r.x);
  s.box.shift = flip(s.box.shift);
  for (Vec6& v : s.velocity) {
    v.lin.x = -v.lin.x;       // polar
    v.ang.y = -v.ang.y;       // axial
    v.ang.z = -v.ang.z;
  }
  for (ContactRecord& c : s.contacts) c.xi.x = -c.xi.x;
  s.strain = -s.strain;
  return s;
}

struct Trajectory {
  SimulationState state;
  std::vector<StepResult> steps;
};

// `steps` steps from `start` on a fresh backend `backendName` (no warm start carried over).
Trajectory advance(const std::string& backendName, const Scene& scene, const SimulationState& start,
                   double value, int steps) {
  Trajectory t;
  const std::unique_ptr<Backend> made = densus::testing::makeTestBackend(backendName);
  Backend& backend = *made;
  backend.configure(physicsFromScene(scene, value));
  backend.upload(start);
  backend.updatePairs(true);
  Stepper stepper(backend, controlFromScene(scene));
  stepper.setTarget(scene.control.mode == "stress" ? units::stressToCode(value) : value);
  for (int k = 0; k < steps; ++k) t.steps.push_back(stepper.step(1e9, "step " + std::to_string(k)));
  t.state = start;  // radii and partners; download brings the rest
  backend.download(t.state);
  return t;
}

// `slack` scales the tolerances: 1 on the CPU, whose mirrored arithmetic is the same sums with
// flipped signs; larger on the GPU, whose reductions group the sums differently (mirrored terms
// need not cancel in the same order).
void expectMirrorSymmetry(const std::string& backendName, const std::string& mode, double value,
                          double slack) {
  const Scene scene = parseScene("[particles]\ncount = 60\nphi = 0.5\nseed = 5\n[control]\nmode = \"" + mode +
                                 "\"\n[integrator]\nepsilon = 2e-3\n[solver]\ntolerance = 1e-12\n");
  // A sheared state with contacts and stretches, then both continuations from it.
  const SimulationState start = advance(backendName, scene, initialState(scene), value, 150).state;
  ASSERT_FALSE(start.contacts.empty()) << "the test needs contacts with stretches";
  const Trajectory forward = advance(backendName, scene, start, value, 100);
  const Trajectory reversed = advance(backendName, scene, mirrored(start), -value, 100);
  const double L = start.box.L;
  double worstStress = 0, worstPosition = 0;
  for (std::size_t k = 0; k < forward.steps.size(); ++k) {
    const StepResult &a = forward.steps[k], &b = reversed.steps[k];
    worstStress = std::max(worstStress, std::fabs(b.corrector.stress.xy + a.corrector.stress.xy) /
                                            std::fabs(a.corrector.stress.xy));
    ASSERT_NEAR(b.dt, a.dt, slack * 1e-10 * a.dt) << mode << " step " << k;
    EXPECT_NEAR(b.strainIncrement, -a.strainIncrement, slack * 1e-10 * std::fabs(a.strainIncrement));
    const Sym3 &sa = a.corrector.stress, &sb = b.corrector.stress;
    const double scale = slack * (std::fabs(sa.xy) + std::fabs(sa.xx));
    EXPECT_NEAR(sb.xy, -sa.xy, 1e-10 * scale) << mode << " step " << k;
    EXPECT_NEAR(sb.xz, -sa.xz, 1e-10 * scale);
    EXPECT_NEAR(sb.xx, sa.xx, 1e-10 * scale);
    EXPECT_NEAR(sb.yy, sa.yy, 1e-10 * scale);
    EXPECT_NEAR(sb.zz, sa.zz, 1e-10 * scale);
    EXPECT_NEAR(sb.yz, sa.yz, 1e-10 * scale);
  }
  const SimulationState image = mirrored(forward.state);
  for (std::size_t p = 0; p < image.size(); ++p) {
    double dx = reversed.state.position[p].x - image.position[p].x;
    dx -= L * std::nearbyint(dx / L);
    worstPosition = std::max(worstPosition, std::fabs(dx));
    EXPECT_NEAR(dx, 0, slack * 1e-11) << mode << " particle " << p;
    EXPECT_NEAR(reversed.state.position[p].y, image.position[p].y, slack * 1e-11);
    EXPECT_NEAR(reversed.state.position[p].z, image.position[p].z, slack * 1e-11);
  }
  ASSERT_EQ(reversed.state.contacts.size(), image.contacts.size());
  std::printf("%s, %s control: %zu contacts; reversed run against the mirrored run: largest relative "
              "difference of Sigma_xy %.2g, of a position %.2g a\n",
              backendName.c_str(), mode.c_str(), start.contacts.size(), worstStress, worstPosition);
}

}  // namespace

// On every built backend: the GPU's Lees-Edwards images and pair kernels at a negative rate too.
class ShearReversalOnBackends : public densus::testing::BackendTest {
 protected:
  double slack() const { return tolerance(1, 1e3); }
};
TEST_P(ShearReversalOnBackends, MirroredRunIsTheMirrorOfTheRunRateControl) {
  expectMirrorSymmetry(backendName(), "rate", 1.0, slack());
}
TEST_P(ShearReversalOnBackends, MirroredRunIsTheMirrorOfTheRunStressControl) {
  expectMirrorSymmetry(backendName(), "stress", 2.0, slack());
}
INSTANTIATE_TEST_SUITE_P(Backends, ShearReversalOnBackends,
                         ::testing::ValuesIn(densus::testing::builtBackends()),
                         densus::testing::backendParamName);

TEST(ShearReversal, DirectionOfStages) {
  const std::vector<Scene::Stage> forward{{1, 1}, {5, 2}}, reversal{{1, 1}, {-1, 2}, {-3, 3}};
  EXPECT_FALSE(hasShearReversal(forward));
  EXPECT_TRUE(hasShearReversal(reversal));
  EXPECT_TRUE(reversesShear(reversal, 1));
  EXPECT_FALSE(reversesShear(reversal, 2));  // same direction, other magnitude
  EXPECT_EQ(shearDirection(reversal[2]), -1.0);
}

TEST(ShearReversal, SceneRoundTripWithReversedStressStages) {
  const Scene s = parseScene("[control]\nmode = \"stress\"\nvalue = 2\n"
                             "[[stages]]\nvalue = 2\nend_strain = 3\n[[stages]]\nvalue = -2\nend_strain = 6\n");
  ASSERT_EQ(s.stages.size(), 2u);
  EXPECT_EQ(s.stages[1].value, -2.0);
  const std::string text = sceneToToml(s);
  const Scene back = parseScene(text);
  ASSERT_EQ(back.stages.size(), 2u);
  EXPECT_EQ(back.stages[1].value, -2.0);
  EXPECT_EQ(back.stages[1].end_strain, 6.0);
  EXPECT_EQ(sceneToToml(back), text);
}

TEST(OscillationScene, ValidationNamesFieldValueAndAllowed) {
  auto error = [](const std::string& text) {
    try {
      parseScene(text, {}, "s.toml");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string on = "[oscillation]\nenabled = true\n";
  EXPECT_EQ(error(on + "amplitude = -1\n"), "s.toml: oscillation.amplitude = -1: must be > 0");
  EXPECT_EQ(error(on + "angular_frequency = 0\n"), "s.toml: oscillation.angular_frequency = 0: must be > 0");
  EXPECT_EQ(error(on + "cycles = 0\n"), "s.toml: oscillation.cycles = 0: must be in [1, 1000000]");
  EXPECT_EQ(error(on + "samples_per_cycle = 3\n"), "s.toml: oscillation.samples_per_cycle = 3: must be in [4, 100000]");
  EXPECT_EQ(error(on + "cycles = 1.5\n"), "s.toml: oscillation.cycles = 1.5: expected an integer");
  EXPECT_NE(error(on + "[[stages]]\nvalue = 1\nend_strain = 2\n").find("oscillation.enabled = true: cannot be combined "
                                                                      "with [[stages]]"),
            std::string::npos);
  EXPECT_EQ(error("[oscillation]\nperiod = 3\n").find("unknown key 'oscillation.period'") != std::string::npos, true);
  // control.value is not used with an oscillation, so 0 (refused without one) is accepted.
  for (const char* mode : {"rate", "stress"}) {
    const std::string control = std::string("[control]\nmode = \"") + mode + "\"\nvalue = 0\n";
    EXPECT_EQ(error(control + on), "no error") << mode;
    EXPECT_NE(error(control).find("control.value = 0: must be nonzero"), std::string::npos) << mode;
  }
  // Off by default; the amplitude's units follow the control mode.
  EXPECT_FALSE(parseScene("").oscillation.enabled);
  Scene s = parseScene("[control]\nmode = \"rate\"\n[oscillation]\nenabled = true\namplitude = 0.2\nangular_frequency = 3\n");
  EXPECT_NEAR(oscillationStiffnessValue(s), 0.6, 1e-15);  // the largest rate gamma0 omega
  s.control.mode = "stress";
  EXPECT_EQ(oscillationStiffnessValue(s), 0.2);
  EXPECT_NEAR(oscillationFromScene(s).amplitude, 0.2 / (6 * kPi), 1e-15);
}

namespace {

// Read access to a run's trajectory.h5 (HDF5 C API).
class Trajectory5 {
 public:
  explicit Trajectory5(const fs::path& path) {
    const hid_t access = H5Pcreate(H5P_FILE_ACCESS);
    H5Pset_file_locking(access, false, true);
    file_ = H5Fopen(path.c_str(), H5F_ACC_RDONLY, access);
    H5Pclose(access);
  }
  ~Trajectory5() {
    if (file_ >= 0) H5Fclose(file_);
  }
  bool has(const std::string& path) const { return file_ >= 0 && H5Lexists(file_, path.c_str(), H5P_DEFAULT) > 0; }
  std::vector<hsize_t> shape(const std::string& path) const {
    const hid_t d = H5Dopen2(file_, path.c_str(), H5P_DEFAULT);
    if (d < 0) return {};
    const hid_t space = H5Dget_space(d);
    std::vector<hsize_t> dims(static_cast<std::size_t>(H5Sget_simple_extent_ndims(space)));
    H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    H5Sclose(space);
    H5Dclose(d);
    return dims;
  }
  std::vector<double> reals(const std::string& path) const {
    std::size_t n = 1;
    for (hsize_t k : shape(path)) n *= k;
    std::vector<double> v(n);
    const hid_t d = H5Dopen2(file_, path.c_str(), H5P_DEFAULT);
    if (d < 0 || H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      ADD_FAILURE() << "cannot read " << path;
    if (d >= 0) H5Dclose(d);
    return v;
  }
  // Every dataset below `group`: path -> raw bytes (for bitwise comparisons).
  void collect(const std::string& group, std::map<std::string, std::string>& out) const {
    const hid_t g = H5Gopen2(file_, group.c_str(), H5P_DEFAULT);
    H5G_info_t info;
    H5Gget_info(g, &info);
    for (hsize_t k = 0; k < info.nlinks; ++k) {
      char name[256];
      H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, name, sizeof name, H5P_DEFAULT);
      const std::string path = group + "/" + name;
      const hid_t object = H5Oopen(file_, path.c_str(), H5P_DEFAULT);
      if (H5Iget_type(object) == H5I_GROUP) {
        collect(path, out);
      } else {
        const hid_t space = H5Dget_space(object), type = H5Dget_type(object);
        std::string bytes(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space)) * H5Tget_size(type), '\0');
        if (!bytes.empty()) H5Dread(object, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data());
        out[path] = bytes;
        H5Tclose(type);
        H5Sclose(space);
      }
      H5Oclose(object);
    }
    H5Gclose(g);
  }

 private:
  hid_t file_ = -1;
};

class ProtocolRunTest : public densus::testing::ScratchDirectoryTest {
 protected:
  ProtocolRunTest() : ScratchDirectoryTest("densus_protocols_") {}
  RunOutcome runScene(const std::string& text, const std::string& out,
                      std::function<void(const RunProgress&)> onProgress = {}) {
    RunOptions o;
    o.outDir = (dir_ / out).string();
    o.makeBackend = makeBackendFor;
    o.onProgress = std::move(onProgress);
    return runSimulation(parseScene(text, {}, "test.toml"), o);
  }
  // Two spheres too far apart to interact: the stress is the solvent's, eta_f gamma_dot.
  std::string isolatedPair() {
    std::ofstream(dir_ / "pair.conf") << "2 40 40 40 0\n10 10 10 1 -1\n30 30 30 1 -1\n";
    return "[particles]\nconfiguration = \"" + (dir_ / "pair.conf").string() + "\"\n";
  }
};

}  // namespace

TEST_F(ProtocolRunTest, RateReversalReturnsToTheStartStrain) {
  runScene("[particles]\ncount = 60\nphi = 0.45\nseed = 2\n[control]\nmode = \"rate\"\n"
           "[integrator]\nepsilon = 2e-3\n[output]\ninterval = 0.01\n"
           "[[stages]]\nvalue = 1.0\nend_strain = 0.2\n[[stages]]\nvalue = -1.0\nend_strain = 0.4\n",
           "run");
  const Trajectory5 t(dir_ / "run" / "trajectory.h5");
  const auto strain = t.reals("/observables/strain/value");
  const auto since = t.reals("/observables/strain_since_reversal/value");
  const auto stage = t.reals("/observables/stage/value");
  ASSERT_EQ(since.size(), strain.size());
  ASSERT_GT(strain.size(), 30u);
  EXPECT_NEAR(strain.back(), 0, 1e-12);  // 0.2 forward, 0.2 back
  EXPECT_NEAR(since.back(), 0.2, 1e-12);
  for (std::size_t k = 0; k < strain.size(); ++k) {
    if (stage[k] == 0) EXPECT_EQ(since[k], strain[k]);              // from the start, forward
    else EXPECT_NEAR(since[k], 0.2 - strain[k], 1e-12) << k;        // from the reversal, backward
    if (k > 0 && stage[k] == stage[k - 1]) EXPECT_GT(since[k], since[k - 1]);
  }
}

TEST_F(ProtocolRunTest, StressReversalCountsTheStrainInTheNewDirection) {
  runScene("[particles]\ncount = 60\nphi = 0.45\nseed = 2\n[control]\nmode = \"stress\"\nvalue = 1\n"
           "[integrator]\nepsilon = 2e-3\n[output]\ninterval = 0.01\n"
           "[[stages]]\nvalue = 1.0\nend_strain = 0.1\n[[stages]]\nvalue = -1.0\nend_strain = 0.2\n",
           "run");
  const Trajectory5 t(dir_ / "run" / "trajectory.h5");
  const auto strain = t.reals("/observables/strain/value");
  const auto since = t.reals("/observables/strain_since_reversal/value");
  const auto rate = t.reals("/observables/shear_rate/value");
  const auto stage = t.reals("/observables/stage/value");
  ASSERT_GT(strain.size(), 15u);
  EXPECT_NEAR(since.back(), 0.1, 1e-4);  // the stage ends 0.1 strain units after the reversal
  EXPECT_NEAR(strain.back(), 0, 1e-4);   // ... back where the run started
  EXPECT_LT(rate.back(), 0);             // flowing backwards under the reversed stress
  EXPECT_EQ(stage.back(), 1);
}

TEST_F(ProtocolRunTest, OscillationOfAnIsolatedPairIsPurelyViscous) {
  for (const std::string mode : {"rate", "stress"}) {
    const double gamma0 = 0.1, omega = 2;
    runScene(isolatedPair() + "[control]\nmode = \"" + mode + "\"\n[integrator]\nepsilon = 1e-3\nmax_dt = 0.01\n" +
                 "[oscillation]\nenabled = true\namplitude = " + (mode == "rate" ? "0.1" : "1.0") +
                 "\nangular_frequency = 2\ncycles = 2\nsamples_per_cycle = 32\n",
             mode);
    const Trajectory5 t(dir_ / mode / "trajectory.h5");
    const auto storage = t.reals("/oscillation/storage_modulus/value");
    const auto loss = t.reals("/oscillation/loss_modulus/value");
    ASSERT_EQ(storage.size(), 2u) << mode;
    for (int c = 0; c < 2; ++c) {
      // Only the solvent stresses: G* = i eta_f omega (PHYSICS.md §1.3: no single-sphere stresslet).
      EXPECT_NEAR(loss[c], units::eta_f * omega, 1e-10 * units::eta_f * omega) << mode;
      EXPECT_NEAR(storage[c], 0, 1e-10 * units::eta_f * omega) << mode;
    }
    EXPECT_EQ(t.shape("/oscillation/lissajous/value"), (std::vector<hsize_t>{2, 32, 5}));
    const auto lissajous = t.reals("/oscillation/lissajous/value");
    const auto times = t.reals("/oscillation/cycle/time");
    EXPECT_NEAR(times[1], 2 * (2 * kPi / omega), 1e-12);  // two exact periods
    for (int j = 0; j < 64; ++j) {
      const double* row = &lissajous[j * 5];
      const double phase = 2 * kPi * (j % 32 + 1) / 32;
      EXPECT_NEAR(row[0], phase, 1e-13);
      EXPECT_NEAR(row[3], units::eta_f * row[2], 1e-12) << mode << " sample " << j;  // Sigma_xy = eta_f gamma_dot
      if (mode == "rate") {
        EXPECT_NEAR(row[2], gamma0 * omega * std::cos(phase), 1e-12);  // the imposed rate
        EXPECT_NEAR(row[1], gamma0 * std::sin(phase), 1e-5 * gamma0);   // and its strain
      } else {  // gamma_dot = tau(t)/eta_f = sin(omega t) for tau/sigma_r = 1
        EXPECT_NEAR(row[2], std::sin(phase), 1e-12);
        EXPECT_NEAR(row[1], (1 - std::cos(phase)) / omega, 1e-5);
      }
    }
  }
}

TEST_F(ProtocolRunTest, RateOscillationOfASmallSuspensionWritesModuliAndLissajous) {
  runScene("[particles]\ncount = 60\nphi = 0.45\nseed = 4\n[control]\nmode = \"rate\"\n"
           "[integrator]\nepsilon = 2e-3\n[output]\ninterval = 0.02\n"
           "[oscillation]\nenabled = true\namplitude = 0.05\nangular_frequency = 1\ncycles = 2\n"
           "samples_per_cycle = 16\n",
           "run");
  const Trajectory5 t(dir_ / "run" / "trajectory.h5");
  for (const char* name : {"cycle", "storage_modulus", "loss_modulus", "stress_amplitude", "strain_amplitude",
                           "mean_stress", "mean_pressure"})
    EXPECT_EQ(t.shape(std::string("/oscillation/") + name + "/value"), (std::vector<hsize_t>{2})) << name;
  EXPECT_EQ(t.shape("/oscillation/stress_harmonics/value"), (std::vector<hsize_t>{2, 2}));
  EXPECT_EQ(t.shape("/oscillation/lissajous/value"), (std::vector<hsize_t>{2, 16, 5}));
  const auto loss = t.reals("/oscillation/loss_modulus/value");
  const auto strainAmplitude = t.reals("/oscillation/strain_amplitude/value");
  for (int c = 0; c < 2; ++c) {
    EXPECT_GT(loss[c], 0) << "a cycle dissipates";
    // The imposed amplitude, to the trapezoid rule's error on steps up to epsilon/(gamma0 omega)
    // long: (omega dt)^2/12 relative (docs/physics/oscillatory_shear.md), twice that allowed.
    EXPECT_NEAR(strainAmplitude[c], 0.05, 0.05 * std::pow(2e-3 / 0.05, 2) / 6) << "the imposed amplitude";
  }
  const auto lissajous = t.reals("/oscillation/lissajous/value");
  bool stressVaries = false;
  for (int j = 0; j < 32; ++j) {
    EXPECT_TRUE(std::isfinite(lissajous[j * 5 + 3]));
    EXPECT_NEAR(lissajous[j * 5 + 2], 0.05 * std::cos(lissajous[j * 5]), 1e-12);
    stressVaries = stressVaries || lissajous[j * 5 + 3] != lissajous[3];
  }
  EXPECT_TRUE(stressVaries);
  // The records go on as before, on the strain traversed (8 gamma_0 over two cycles).
  const auto strain = t.reals("/observables/strain/value");
  EXPECT_GE(strain.size(), 19u);
  EXPECT_FALSE(t.has("/observables/strain_since_reversal"));
}

TEST_F(ProtocolRunTest, ProtocolRunsResumeBitForBit) {
  const std::string scenes[] = {
      "[particles]\ncount = 60\nphi = 0.45\nseed = 4\n[control]\nmode = \"rate\"\n"
      "[integrator]\nepsilon = 2e-3\n[output]\ninterval = 0.01\ncheckpoint_interval = 0.07\n"
      "[oscillation]\nenabled = true\namplitude = 0.05\nangular_frequency = 1\ncycles = 2\nsamples_per_cycle = 16\n",
      "[particles]\ncount = 60\nphi = 0.45\nseed = 2\n[control]\nmode = \"stress\"\n"
      "[integrator]\nepsilon = 2e-3\n[output]\ninterval = 0.01\ncheckpoint_interval = 0.03\n"
      "[[stages]]\nvalue = 1.0\nend_strain = 0.05\n[[stages]]\nvalue = -1.0\nend_strain = 0.15\n",
  };
  int n = 0;
  for (const std::string& text : scenes) {
    const std::string a = "a" + std::to_string(n), b = "b" + std::to_string(n++);
    runScene(text, a);
    // The second run stops abruptly (as if killed) at a record after its second checkpoint.
    struct Killed {};
    int checkpointsSeen = 0;
    double lastCheckpoint = -1;
    try {
      runScene(text, b, [&](const RunProgress& p) {
        const fs::path ck = dir_ / b / kCheckpointFile;
        if (p.event != RunProgress::Event::Record || !fs::exists(ck)) return;
        const double at = readCheckpoint(ck.string()).state.time;
        if (at != lastCheckpoint) ++checkpointsSeen, lastCheckpoint = at;
        if (checkpointsSeen == 2) throw Killed{};
      });
      FAIL() << "the run was not stopped";
    } catch (const Killed&) {
    }
    RunOptions o;
    o.outDir = (dir_ / b).string();
    o.makeBackend = makeBackendFor;
    resumeSimulation(o);
    std::map<std::string, std::string> da, db;
    Trajectory5(dir_ / a / "trajectory.h5").collect("/observables", da);
    Trajectory5(dir_ / b / "trajectory.h5").collect("/observables", db);
    if (text.find("oscillation") != std::string::npos) {
      Trajectory5(dir_ / a / "trajectory.h5").collect("/oscillation", da);
      Trajectory5(dir_ / b / "trajectory.h5").collect("/oscillation", db);
      EXPECT_TRUE(da.count("/oscillation/lissajous/value"));
    } else {
      EXPECT_TRUE(da.count("/observables/strain_since_reversal/value"));
    }
    ASSERT_EQ(da.size(), db.size());
    for (const auto& [path, bytes] : da) EXPECT_TRUE(db[path] == bytes) << path << " differs after the resume";
    std::ifstream fa(dir_ / a / "final.conf"), fb(dir_ / b / "final.conf");
    EXPECT_EQ(std::string(std::istreambuf_iterator<char>(fa), {}), std::string(std::istreambuf_iterator<char>(fb), {}));
  }
}
