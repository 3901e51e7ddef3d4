// Runs a scene for a fixed number of steps and writes every double the trajectory produced
// (per step: dt, strain increment, gamma_dot, the stress, CG iterations; at the end: positions,
// non-affine velocities, contact stretches, bond stretches) as raw bytes, so that two builds can
// be compared bit for bit (cmp) and a refactoring shown not to change a trajectory.
// Usage: trajectory_fingerprint SCENE STEPS OUT_FILE [--backend NAME] [--set key=value ...]
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "backends/registry.hpp"
#include "core/initial_state.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "core/units.hpp"

using namespace densus;

namespace {

struct Recorder {
  std::vector<double> values;
  void add(double v) { values.push_back(v); }
  void add(const Vec3& v) { add(v.x), add(v.y), add(v.z); }
  void add(const Sym3& s) { add(s.xx), add(s.yy), add(s.zz), add(s.xy), add(s.xz), add(s.yz); }
  // FNV-1a over the bytes: a short name for the whole file in logs.
  std::uint64_t hash() const {
    std::uint64_t h = 14695981039346656037ull;
    const auto* bytes = reinterpret_cast<const unsigned char*>(values.data());
    for (std::size_t k = 0; k < values.size() * sizeof(double); ++k) h = (h ^ bytes[k]) * 1099511628211ull;
    return h;
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s SCENE STEPS OUT_FILE [--backend NAME] [--set key=value ...]\n", argv[0]);
    return 2;
  }
  const std::string scenePath = argv[1], outPath = argv[3];
  const long steps = std::stol(argv[2]);
  std::vector<std::string> overrides;
  std::string backendName;
  for (int a = 4; a + 1 < argc; a += 2) {
    if (std::strcmp(argv[a], "--set") == 0) overrides.push_back(argv[a + 1]);
    else if (std::strcmp(argv[a], "--backend") == 0) backendName = argv[a + 1];
  }
  if (!backendName.empty()) overrides.push_back("backend.name=\"" + backendName + "\"");
  const Scene scene = loadScene(scenePath, overrides);
  SimulationState state = initialState(scene);
  auto backend = makeBackend(scene.backend.name);
  const auto stages = stagesOf(scene);
  backend->configure(physicsFromScene(scene, stages[0].value));
  backend->upload(state);
  Stepper stepper(*backend, controlFromScene(scene));
  backend->updatePairs(true);
  stepper.setTarget(scene.control.mode == "stress" ? units::stressToCode(stages[0].value)
                                                   : stages[0].value);
  Recorder rec;
  double strain = 0;
  for (long s = 0; s < steps; ++s) {
    const StepResult r = stepper.step(1e9, "step " + std::to_string(s));
    strain += r.strainIncrement;
    rec.add(r.dt), rec.add(r.strainIncrement), rec.add(r.corrector.gammaDot);
    rec.add(r.corrector.stress);
    rec.add(static_cast<double>(r.cgIterations));
  }
  backend->download(state);
  for (const Vec3& p : state.position) rec.add(p);
  for (const Vec6& v : state.velocity) rec.add(v.lin), rec.add(v.ang);
  for (const ContactRecord& c : state.contacts) rec.add(double(c.i)), rec.add(double(c.j)), rec.add(c.xi);
  for (const DimerBond& b : state.bonds) rec.add(b.xiT), rec.add(b.xiA);
  std::ofstream out(outPath, std::ios::binary);
  out.write(reinterpret_cast<const char*>(rec.values.data()),
            static_cast<std::streamsize>(rec.values.size() * sizeof(double)));
  std::printf("%s: %ld steps on %s, %zu values, fnv1a %016llx, strain %.17g\n", scenePath.c_str(),
              steps, backend->name().c_str(), rec.values.size(),
              static_cast<unsigned long long>(rec.hash()), strain);
  return out ? 0 : 1;
}
