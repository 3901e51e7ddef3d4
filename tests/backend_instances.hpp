#pragma once
// The backends a test suite runs on: "cpu" always, "cuda" when the build has the CUDA backend
// (DENSUS_HAVE_CUDA). A suite written once derives its fixture from BackendTest and is
// instantiated over builtBackends() with backendParamName, so its instances read .../cpu and
// .../cuda. An instance whose backend cannot run here (no GPU) is skipped with the reason.
#include <gtest/gtest.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "backends/cpu/cpu_backend.hpp"
#include "core/backend.hpp"
#include "test_support.hpp"
#ifdef DENSUS_HAVE_CUDA
#include "backends/cuda/cuda_backend.hpp"
#endif

namespace densus::testing {

inline std::vector<std::string> builtBackends() {
#ifdef DENSUS_HAVE_CUDA
  return {"cpu", "cuda"};
#else
  return {"cpu"};
#endif
}

// Empty when the backend can run on this machine, otherwise why not.
inline std::string whyBackendCannotRun(const std::string& name) {
#ifdef DENSUS_HAVE_CUDA
  if (name == "cuda" && !cuda::deviceAvailable())
    return "no CUDA device: the CUDA backend is built but this machine has no GPU";
#endif
  (void)name;
  return "";
}

inline std::unique_ptr<Backend> makeTestBackend(const std::string& name) {
  if (name == "cpu") return std::make_unique<cpu::CpuBackend>();
#ifdef DENSUS_HAVE_CUDA
  if (name == "cuda") return std::make_unique<cuda::CudaBackend>();
#endif
  throw std::invalid_argument("no backend named \"" + name + "\" in this build");
}

// A backend with a state uploaded and its pairs up to date, and readers of its solver vectors.
struct BackendRig {
  std::unique_ptr<Backend> owned;
  Backend& backend;
  SimulationState state;
  BackendRig(std::unique_ptr<Backend> b, const SimulationState& s, const PhysicsParameters& p)
      : owned(std::move(b)), backend(*owned), state(s) {
    startBackend(backend, p, state);
  }
  // Column `column` of vector v for the state's particle p.
  Vec6 read(SolverVector v, int column, std::size_t p) const {
    const std::vector<double> x = backend.readVector(v);
    const double* d = x.data() + backend.slot(p) * 12 + column * 6;
    return {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}};
  }
  Vec6 solution(int column, std::size_t p) const { return read(SolverVector::X, column, p); }
  double volume() const { return state.box.L * state.box.L * state.box.L; }
};

// Instance names: the backend's name.
inline std::string backendParamName(const ::testing::TestParamInfo<std::string>& info) { return info.param; }

// The fixture of a suite run on every built backend: skips an instance that cannot run here.
class BackendTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const std::string why = whyBackendCannotRun(GetParam());
    if (!why.empty()) GTEST_SKIP() << why;
  }
  const std::string& backendName() const { return GetParam(); }
  bool onCuda() const { return GetParam() == "cuda"; }
  std::unique_ptr<Backend> makeBackend() const { return makeTestBackend(GetParam()); }
  // The CPU's tolerance where the CPU is exact or stricter, the CUDA one (round-off of a
  // different summation order, device log/exp) on the GPU.
  double tolerance(double cpu, double cuda) const { return onCuda() ? cuda : cpu; }
};

}  // namespace densus::testing

