#pragma once
// The CUDA backend: the CPU reference backend's algorithms on the GPU, with the same
// pair formulas (src/core/physics, compiled for the device), the same pair list and flags, the
// same row-by-row gathers and the same right-hand sides, operator, preconditioner, stresslets and
// moves. The state stays on the device between steps; download() is the only way back.
// A plain C++ header: no CUDA types here, so g++ translation units (simulation.cpp, tests) use it.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/backend.hpp"

namespace densus::cuda {

// True when the CUDA runtime sees at least one device (false, never an exception, otherwise).
bool deviceAvailable();
// The devices the CUDA runtime lets this process use (CUDA_VISIBLE_DEVICES applies): 0 without
// a driver or a device, never an exception.
int deviceCount();
// Device allocations the CUDA backend has made in this process so far (all backends, all
// threads): each one, with the free that goes with it, synchronises the whole device.
std::size_t deviceAllocations();

class CudaBackend final : public Backend {
 public:
  // Computes on `device`, an index among the visible devices (0 to deviceCount() - 1); throws
  // std::runtime_error when that device cannot be used. The device is made current on the
  // calling thread here and again at the start of every step (beginStep), upload and download,
  // so that backends on different devices can run in threads of one process.
  explicit CudaBackend(int device = 0);
  ~CudaBackend() override;
  CudaBackend(const CudaBackend&) = delete;
  CudaBackend& operator=(const CudaBackend&) = delete;

  std::string name() const override { return "cuda"; }
  // "gpu" (the index), "gpu_name", "gpu_pci_bus_id" (the physical card, whatever the index).
  std::map<std::string, std::string> deviceInfo() const override;
  int device() const;
  void configure(const PhysicsParameters& parameters) override;
  void upload(const SimulationState& state) override;
  void download(SimulationState& state) override;

  void updatePairs(bool allowRebuild) override;
  PairStatistics pairStatistics() override;
  void computeRhs() override;
  void prepareOperator() override;

  void applyResistance(SolverVector in, SolverVector out) override;
  PerColumn dot(SolverVector a, SolverVector b) override;
  void zero(SolverVector v) override;
  void scale(SolverVector v, const PerColumn& factor) override;
  PerColumn startResidual() override;
  std::array<PerColumn, 2> updateIterate(const PerColumn& alpha) override;
  void updateDirection(const PerColumn& beta) override;
  // The CG loop on the device: one host synchronisation per few iterations instead of three per
  // iteration, with conjugate_gradient.cpp's result bitwise. setDeviceLoop(false) (tests) leaves
  // the loop to the host.
  bool runConjugateGradient(const CgOptions& options, CgResult& result) override;
  void setDeviceLoop(bool on);
  // Phase timing drains the stream at the end of every phase; off, phases count calls only
  // (seconds 0) and the host synchronises only where it needs a value (benchmarks).
  void setPhaseTiming(bool on);
  // The device loop's iterations as one CUDA graph of a few iterations (default) or as
  // separate kernel launches (before/after measurements).
  void setCgGraph(bool on);
  // Systems of at most this many particles solve in one launch on a thread-block cluster (where
  // the device has them); 0 keeps every solve on the kernel-per-step loop (before/after, tests).
  static constexpr std::size_t kDefaultCgClusterLimit = 1024;
  void setCgClusterLimit(std::size_t particles);
  // Threads per block (128, 256 or 512), most blocks per cluster (1 to 8), particles per block
  // (benchmarks; the defaults are 512, 8, 128).
  void setCgClusterShape(unsigned threads, unsigned maxBlocks, std::size_t particlesPerBlock);
  bool usesClusterCg() const;

  StressSplit stresslets() override;
  double maxVelocity(double gammaDot) override;

  void beginStep() override;
  void predictorMove(double gammaDot, double dt, double shiftDisplacement) override;
  void correctorMove(double gammaDot, double dt, double shiftDisplacement) override;

  std::vector<double> solution() override;
  void setSolution(const std::vector<double>& x) override;
  bool revertStep() override;

  const LeesEdwardsBox& box() const override;
  RunSummary& counters() override;

  std::size_t slot(std::size_t p) const override;
  std::vector<double> readVector(SolverVector v) const override;
  void writeVector(SolverVector v, const std::vector<double>& values) override;
  ListedPairs listedPairs() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace densus::cuda
