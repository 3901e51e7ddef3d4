#include "registry.hpp"

#include "backends/cpu/cpu_backend.hpp"
#ifdef DENSUS_HAVE_CUDA
#include "backends/cuda/cuda_backend.hpp"
#endif

namespace densus {
namespace {

#ifdef DENSUS_HAVE_CUDA
constexpr bool kCudaBuilt = true;
#else
constexpr bool kCudaBuilt = false;
#endif

// A scene setting that not every backend can run: the field, its value, whether the scene uses
// it, and the capability it needs (nullptr: every backend). Rows of one field list its values.
struct Setting {
  const char* field;
  const char* value;
  bool (*used)(const Scene&);
  bool BackendCapabilities::*needs;
};

bool isDimer(const Scene& s) { return s.particles.shape == "dimer"; }

const Setting kSettings[] = {
    {"particles.shape", "sphere", [](const Scene& s) { return s.particles.shape == "sphere"; },
     &BackendCapabilities::spheres},
    {"dimer.bond", "spring", [](const Scene& s) { return isDimer(s) && s.dimer.bond == "spring"; },
     &BackendCapabilities::springDimers},
    {"dimer.bond", "rigid", [](const Scene& s) { return isDimer(s) && s.dimer.bond == "rigid"; },
     &BackendCapabilities::rigidDimers},
    {"solver.precision", "double", [](const Scene& s) { return s.solver.precision == "double"; }, nullptr},
    {"solver.precision", "mixed", [](const Scene& s) { return s.solver.precision == "mixed"; },
     &BackendCapabilities::mixedPrecision},
};

bool canRun(const BackendInfo& backend, const Setting& setting) {
  return setting.needs == nullptr || backend.can.*setting.needs;
}

std::string quoted(const std::string& s) { return "\"" + s + "\""; }

const BackendInfo* find(const std::string& name) {
  for (const BackendInfo& b : knownBackends())
    if (b.name == name) return &b;
  return nullptr;
}

std::string knownNames() {
  std::string out;
  for (const BackendInfo& b : knownBackends()) out += (out.empty() ? "" : ", ") + b.name;
  return out;
}

// `solver.precision = "mixed": not available with backend.name = "cpu" (allowed there: "double";
// or use backend.name = "cuda")`.
std::string refusal(const BackendInfo& backend, const Setting& setting) {
  std::string allowed, others;
  for (const Setting& s : kSettings)
    if (std::string(s.field) == setting.field && canRun(backend, s))
      allowed += (allowed.empty() ? "" : ", ") + quoted(s.value);
  for (const BackendInfo& b : knownBackends())
    if (canRun(b, setting)) others += (others.empty() ? "" : " or ") + quoted(b.name);
  std::string out = std::string(setting.field) + " = " + quoted(setting.value) +
                    ": not available with backend.name = " + quoted(backend.name) + " (allowed there: " +
                    (allowed.empty() ? "none" : allowed);
  if (!others.empty()) out += "; or use backend.name = " + others;
  return out + ")";
}

}  // namespace

const std::vector<BackendInfo>& knownBackends() {
  static const std::vector<BackendInfo> backends = {
      {"cpu", true, {true, true, true, false}},
      // Rigid dimers on cuda: their CPU-comparison tests passed on an H100
      // (bench/logs/2026-12-22_cuda_tests_H100.log).
      {"cuda", kCudaBuilt, {true, true, true, true}},
  };
  return backends;
}

void checkSceneRunnable(const Scene& scene, const std::string& origin) {
  const std::string prefix = origin.empty() ? "" : origin + ": ";
  const BackendInfo* backend = find(scene.backend.name);
  if (backend == nullptr)
    throw InputError(prefix + "backend.name = " + quoted(scene.backend.name) + ": allowed values are " +
                     knownNames());
  for (const Setting& setting : kSettings)
    if (setting.used(scene) && !canRun(*backend, setting)) throw InputError(prefix + refusal(*backend, setting));
}

void checkBackendAvailable(const std::string& name) {
  const BackendInfo* backend = find(name);
  if (backend == nullptr)
    throw InputError("backend.name = " + quoted(name) + ": allowed values are " + knownNames());
  if (!backend->built)
    throw InputError("backend.name = " + quoted(name) + ": this build has no CUDA backend "
                     "(configure with -DDENSUS_CUDA=ON on a machine with nvcc); allowed here: cpu");
#ifdef DENSUS_HAVE_CUDA
  if (name == "cuda" && !cuda::deviceAvailable())
    throw InputError("backend.name = \"cuda\": no CUDA device is available");
#endif
}

std::unique_ptr<Backend> makeBackend(const std::string& name, int device) {
  checkBackendAvailable(name);
#ifdef DENSUS_HAVE_CUDA
  if (name == "cuda") return std::make_unique<cuda::CudaBackend>(device);
#endif
  (void)device;
  return std::make_unique<cpu::CpuBackend>();
}

namespace {

// The backend a scene asks for, on a device, with the scene's backend options applied.
std::unique_ptr<Backend> makeBackendForScene(const Scene& scene, int device) {
  checkSceneRunnable(scene);
  std::unique_ptr<Backend> backend = makeBackend(scene.backend.name, device);
#ifdef DENSUS_HAVE_CUDA
  if (auto* gpu = dynamic_cast<cuda::CudaBackend*>(backend.get())) gpu->setPhaseTiming(scene.backend.time_phases);
#endif
  return backend;
}

}  // namespace

std::unique_ptr<Backend> makeBackendFor(const Scene& scene) { return makeBackendForScene(scene, 0); }

BackendFactory backendFactoryOnDevice(int device) {
  return [device](const Scene& scene) { return makeBackendForScene(scene, device); };
}

int cudaDeviceCount() {
#ifdef DENSUS_HAVE_CUDA
  return cuda::deviceCount();
#else
  return 0;
#endif
}

}  // namespace densus
