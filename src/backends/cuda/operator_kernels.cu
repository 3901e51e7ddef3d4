// The resistance operator R_FU on the device (drag plus the pair blocks of lubricated pairs and
// contacts), its block-Jacobi or Jacobi preconditioner, and the vector operations of the CG.
// Each particle gathers its own row in pair order, as cpu_backend.cpp does.
#include "launchers.cuh"
#include "operator_rows.cuh"

namespace densus::cuda {
namespace {

using detail::threadIndex;
using namespace device;

__global__ void blockKernel(std::size_t count, ParticleView pt, PairView pv, LeesEdwardsBox box,
                            PhysicsParameters prm, const std::uint32_t* operatorPairs,
                            lubrication::PairResistance* blocks) {
  const std::size_t b = threadIndex();
  if (b < count) blocks[b] = resistanceOf(pt, pv, box, prm, operatorPairs[b]);
}

__global__ void blockKernelF(std::size_t count, ParticleView pt, PairView pv, LeesEdwardsBox box,
                             PhysicsParameters prm, const std::uint32_t* operatorPairs,
                             PairResistanceF* blocks) {
  const std::size_t b = threadIndex();
  if (b < count) blocks[b] = narrow(resistanceOf(pt, pv, box, prm, operatorPairs[b]));
}

// Per particle: its 6x6 diagonal block, then its inverse (block Jacobi) or the inverse of its
// diagonal into `out`.
__global__ void preconditionerKernel(std::size_t n, ParticleView pt, PairView pv, OperatorView hv,
                                     LeesEdwardsBox box, PhysicsParameters prm, double* out) {
  const std::size_t p = threadIndex();
  if (p >= n) return;
  double block[36];
  rows::diagonalBlock(p, pt, pv, hv, box, prm, block);
  rows::invertBlock(prm.blockJacobi, block, out + p * (prm.blockJacobi ? 36 : 6));
}

using rows::kRowLanes;
using rows::columnOf;

__global__ void applyResistanceKernel(std::size_t count, ParticleView pt, PairView pv, OperatorView hv,
                                      LeesEdwardsBox box, PhysicsParameters prm, const double* x,
                                      double* y, const int* active) {
  if (active != nullptr && *active == 0) return;  // uniform over the grid
  // No early return below: every lane of the warp takes part in the shuffles.
  const std::size_t idx = threadIndex();
  const std::size_t p = idx / kRowLanes;
  const rows::RowResult row = rows::resistanceRow(
      idx < count, p, static_cast<unsigned>(idx % kRowLanes), pt, pv, hv, box, prm, x);
  if (row.owner) {
    storeVec6(y, p, 0, row.y[0]);
    storeVec6(y, p, 1, row.y[1]);
  }
}

// z = M r with one thread per value (12 per particle: column c, row a), so that the threads of a
// warp read neighbouring rows of M and r: one thread per particle read 288 strided bytes of M
// each, which at N = 1e6 cost more than the operator itself.
__global__ void preconditionKernel(std::size_t size, bool blockJacobi, const double* M,
                                   const double* r, double* z, const int* active) {
  const std::size_t idx = threadIndex();
  if (idx >= size || (active != nullptr && *active == 0)) return;
  const int a = static_cast<int>(idx % 6);
  z[idx] = rows::preconditionValue(idx / kStride, a, blockJacobi, M, r + (idx - a));
}

// Element-wise kernels over the 12 n values.

__global__ void scaleKernel(std::size_t size, double f0, double f1, double* v) {
  const std::size_t idx = threadIndex();
  if (idx < size) v[idx] *= columnOf(idx) == 0 ? f0 : f1;
}

__global__ void subtractKernel(std::size_t size, const double* b, const double* q, double* r) {
  const std::size_t idx = threadIndex();
  if (idx < size) r[idx] = b[idx] - q[idx];
}

__global__ void advanceIterateKernel(std::size_t size, double a0, double a1, const double* P,
                                     const double* Q, double* X, double* R) {
  const std::size_t idx = threadIndex();
  if (idx >= size) return;
  const double alpha = columnOf(idx) == 0 ? a0 : a1;
  X[idx] += alpha * P[idx];
  R[idx] -= alpha * Q[idx];
}

__global__ void directionKernel(std::size_t size, double b0, double b1, const double* Z, double* P) {
  const std::size_t idx = threadIndex();
  if (idx >= size) return;
  P[idx] = Z[idx] + (columnOf(idx) == 0 ? b0 : b1) * P[idx];
}

// ---- device-resident CG: the control's scalar steps (core/cg_control.hpp), on one thread ----

__global__ void cgAlphaKernel(std::size_t, CgControl* ctl) {
  if (threadIndex() == 0 && ctl->active != 0) cgAlpha(*ctl);
}

__global__ void cgAdvanceKernel(std::size_t size, const CgControl* ctl, const double* P,
                                const double* Q, double* X, double* R) {
  const std::size_t idx = threadIndex();
  if (idx >= size || ctl->active == 0) return;
  const double alpha = ctl->alpha[columnOf(idx)];
  X[idx] += alpha * P[idx];
  R[idx] -= alpha * Q[idx];
}

__global__ void cgControlKernel(std::size_t, CgControl* ctl, double* history) {
  if (threadIndex() != 0 || ctl->active == 0) return;
  cgAdvance(*ctl);
  recordResidual(*ctl, history);
}

// P = Z + beta P; beta is 0 for done columns, as on the host.
__global__ void cgDirectionKernel(std::size_t size, const CgControl* ctl, const double* Z,
                                  double* P) {
  const std::size_t idx = threadIndex();
  if (idx >= size) return;
  P[idx] = Z[idx] + ctl->beta[columnOf(idx)] * P[idx];
}

// ---- reduction items ----

struct Sum2 {
  double c[2];
};
__host__ __device__ inline Sum2 operator+(const Sum2& a, const Sum2& b) {
  return {{a.c[0] + b.c[0], a.c[1] + b.c[1]}};
}
struct Sum4 {
  double c[4];  // (R.Z)_0, (R.Z)_1, (R.R)_0, (R.R)_1
};
__host__ __device__ inline Sum4 operator+(const Sum4& a, const Sum4& b) {
  return {{a.c[0] + b.c[0], a.c[1] + b.c[1], a.c[2] + b.c[2], a.c[3] + b.c[3]}};
}

// Reduction items over the 12 n values (coalesced reads; the column of value idx is
// (idx % 12) / 6), not over particles: a per-particle item read 12 strided values per array.
struct DotItem {
  const double* a;
  const double* b;
  __device__ Sum2 operator()(std::size_t idx) const {
    Sum2 s{{0, 0}};
    s.c[columnOf(idx)] = a[idx] * b[idx];
    return s;
  }
};

struct ResidualItem {
  const double* R;
  const double* Z;
  __device__ Sum4 operator()(std::size_t idx) const {
    Sum4 s{{0, 0, 0, 0}};
    const int c = columnOf(idx);
    s.c[c] = R[idx] * Z[idx];
    s.c[2 + c] = R[idx] * R[idx];
    return s;
  }
};

}  // namespace

void computeBlocks(const ParticleView& pt, const PairView& pv, const LeesEdwardsBox& box,
                   const PhysicsParameters& prm, const std::uint32_t* operatorPairs, std::size_t count,
                   lubrication::PairResistance* blocks, PairResistanceF* blocksF,
                   cudaStream_t stream) {
  if (blocksF != nullptr) DENSUS_LAUNCH(blockKernelF, count, stream, pt, pv, box, prm, operatorPairs, blocksF);
  else DENSUS_LAUNCH(blockKernel, count, stream, pt, pv, box, prm, operatorPairs, blocks);
}

void computePreconditioner(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                           const LeesEdwardsBox& box, const PhysicsParameters& prm, double* out,
                           cudaStream_t stream) {
  DENSUS_LAUNCH(preconditionerKernel, pt.n, stream, pt, pv, hv, box, prm, out);
}

void applyResistance(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                     const LeesEdwardsBox& box, const PhysicsParameters& prm, const double* x,
                     double* y, cudaStream_t stream) {
  DENSUS_LAUNCH(applyResistanceKernel, pt.n * kRowLanes, stream, pt, pv, hv, box, prm, x, y,
                static_cast<const int*>(nullptr));
}

void applyPreconditioner(std::size_t n, bool blockJacobi, const double* M, const double* r, double* z,
                         cudaStream_t stream) {
  DENSUS_LAUNCH(preconditionKernel, n * kStride, stream, blockJacobi, M, r, z, static_cast<const int*>(nullptr));
}

PerColumn dotColumns(std::size_t n, const double* a, const double* b, Workspace& ws) {
  const Sum2 s = detail::transformReduce(n * kStride, DotItem{a, b}, detail::SumOp{}, Sum2{{0, 0}}, ws);
  return {s.c[0], s.c[1]};
}

void scaleColumns(std::size_t n, double* v, const PerColumn& factor, cudaStream_t stream) {
  DENSUS_LAUNCH(scaleKernel, n * kStride, stream, factor[0], factor[1], v);
}

void subtract(std::size_t n, const double* b, const double* q, double* r, cudaStream_t stream) {
  DENSUS_LAUNCH(subtractKernel, n * kStride, stream, b, q, r);
}

void advanceIterate(std::size_t n, const PerColumn& alpha, const double* P, const double* Q, double* X,
                    double* R, cudaStream_t stream) {
  DENSUS_LAUNCH(advanceIterateKernel, n * kStride, stream, alpha[0], alpha[1], P, Q, X, R);
}

std::array<PerColumn, 2> residualNorms(std::size_t n, const double* R, const double* Z, Workspace& ws) {
  const Sum4 s =
      detail::transformReduce(n * kStride, ResidualItem{R, Z}, detail::SumOp{}, Sum4{{0, 0, 0, 0}}, ws);
  return {PerColumn{s.c[0], s.c[1]}, PerColumn{s.c[2], s.c[3]}};
}

void updateDirection(std::size_t n, const PerColumn& beta, const double* Z, double* P,
                     cudaStream_t stream) {
  DENSUS_LAUNCH(directionKernel, n * kStride, stream, beta[0], beta[1], Z, P);
}


void reserveCgWorkspace(std::size_t n, Workspace& ws) {
  if (n == 0) return;
  std::size_t bytes2 = 0, bytes4 = 0;
  auto in2 = thrust::make_transform_iterator(thrust::make_counting_iterator<std::size_t>(0),
                                             DotItem{nullptr, nullptr});
  auto in4 = thrust::make_transform_iterator(thrust::make_counting_iterator<std::size_t>(0),
                                             ResidualItem{nullptr, nullptr});
  DENSUS_CUDA_CHECK(cub::DeviceReduce::Reduce(nullptr, bytes2, in2, static_cast<Sum2*>(nullptr), n * kStride,
                                              detail::SumOp{}, Sum2{{0, 0}}, ws.stream));
  DENSUS_CUDA_CHECK(cub::DeviceReduce::Reduce(nullptr, bytes4, in4, static_cast<Sum4*>(nullptr), n * kStride,
                                              detail::SumOp{}, Sum4{{0, 0, 0, 0}}, ws.stream));
  ws.tempFor(bytes2 > bytes4 ? bytes2 : bytes4);
}

void cgIteration(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                 const LeesEdwardsBox& box, const PhysicsParameters& prm, const double* M,
                 const CgVectors& v, CgControl* control, Workspace& ws,
                 const BodyProjection* projection) {
  const std::size_t n = projection != nullptr ? projection->bodies.count : pt.n;
  const int* active = &control->active;
  if (projection != nullptr) {  // Q = Pi^T R_FU Pi P, as CudaBackend::applyResistance does
    applyProjected(pt, pv, hv, box, prm, projection->bodies, v.P, v.Q, ws.stream, active);
  } else {
    DENSUS_LAUNCH(applyResistanceKernel, n * kRowLanes, ws.stream, pt, pv, hv, box, prm, v.P, v.Q, active);
  }
  detail::transformReduceOnDevice(n * kStride, DotItem{v.P, v.Q}, detail::SumOp{}, Sum2{{0, 0}},
                                  reinterpret_cast<Sum2*>(control->pq), ws);
  DENSUS_LAUNCH(cgAlphaKernel, 1, ws.stream, control);
  DENSUS_LAUNCH(cgAdvanceKernel, n * kStride, ws.stream, control, v.P, v.Q, v.X, v.R);
  DENSUS_LAUNCH(preconditionKernel, n * kStride, ws.stream, prm.blockJacobi, M, v.R, v.Z, active);
  detail::transformReduceOnDevice(n * kStride, ResidualItem{v.R, v.Z}, detail::SumOp{}, Sum4{{0, 0, 0, 0}},
                                  reinterpret_cast<Sum4*>(control->sums), ws);
  DENSUS_LAUNCH(cgControlKernel, 1, ws.stream, control, v.history);
  DENSUS_LAUNCH(cgDirectionKernel, n * kStride, ws.stream, control, v.Z, v.P);
}

}  // namespace densus::cuda
