// The whole of conjugate_gradient.cpp (set-up and loop) in one launch on one thread-block
// cluster (Hopper), for small systems. At N = 1000 an iteration of the kernel-per-step loop is 8
// small kernels, and with several runs sharing the GPU the rate at which it retires kernels
// (about 10^6 per second) bounded the throughput. Here the blocks of one cluster each own a
// contiguous range of particles, and the cluster barrier replaces the kernel boundaries: three
// barriers per iteration, no launch, no host round trip during the solve.
//
// Same row formula, preconditioner and scalar logic as the kernel-per-step loop
// (operator_rows.cuh); the global sums run in another fixed order (each thread's values, a warp
// shuffle tree, warps in order, blocks in rank order), so the result equals that loop's to
// round-off and is run-to-run deterministic.
#include <cooperative_groups.h>

#include "kernels.cuh"
#include "operator_rows.cuh"

namespace densus::cuda {
namespace {

namespace cg = cooperative_groups;
using rows::columnOf;
using rows::kRowLanes;

constexpr unsigned kClusterThreads = 512;
constexpr unsigned kWarps = kClusterThreads / 32;
constexpr unsigned kMaxClusterBlocks = 8;   // the portable cluster size
constexpr std::size_t kParticlesPerBlock = 128;

// Sum over the cluster of each thread's K values; on thread 0 of every block `out` then holds
// the same K totals. `slots` (this block's shared memory, two buffers used in turn so that a
// block may write its next partial while another still reads this one) carry the block partials.
template <int K>
__device__ void clusterSum(const cg::cluster_group& cluster, double (&v)[K], double (*slots)[4],
                           int& buffer, double (*warpSums)[4], double* out) {
  const unsigned lane = threadIdx.x % 32, warp = threadIdx.x / 32;
  for (int k = 0; k < K; ++k)
    for (unsigned offset = 16; offset > 0; offset /= 2)
      v[k] += __shfl_xor_sync(0xffffffffu, v[k], offset);
  if (lane == 0)
    for (int k = 0; k < K; ++k) warpSums[warp][k] = v[k];
  __syncthreads();
  if (threadIdx.x == 0)
    for (int k = 0; k < K; ++k) {
      double s = 0;
      for (unsigned w = 0; w < kWarps; ++w) s += warpSums[w][k];
      slots[buffer][k] = s;
    }
  cluster.sync();  // release/acquire at cluster scope: the partials and every global write
  if (threadIdx.x == 0)
    for (int k = 0; k < K; ++k) {
      double s = 0;
      for (unsigned r = 0; r < cluster.num_blocks(); ++r)
        s += cluster.map_shared_rank(&slots[buffer][0], r)[k];
      out[k] = s;
    }
  buffer ^= 1;
}

__global__ void __launch_bounds__(kClusterThreads)
    clusterCgKernel(ParticleView pt, PairView pv, HydroView hv, LeesEdwardsBox box,
                    PhysicsParameters prm, const double* M, const double* B, CgVectors v,
                    CgSetup setup, CgControl* control) {
  const cg::cluster_group cluster = cg::this_cluster();
  const unsigned rank = cluster.block_rank(), blocks = cluster.num_blocks();
  __shared__ CgControl ctl;
  __shared__ double slots[2][4], warpSums[kWarps][4], total[4];
  int buffer = 0;
  const std::size_t p0 = pt.n * rank / blocks, p1 = pt.n * (rank + 1) / blocks;
  const std::size_t v0 = p0 * kStride, v1 = p1 * kStride;
  double* history = rank == 0 ? v.history : nullptr;
  // Loops over this block's values and over its particles' row lanes (uniform trip counts:
  // every lane of a warp reaches the row's shuffles).
  auto eachValue = [&](auto&& f) {
    for (std::size_t idx = v0 + threadIdx.x; idx < v1; idx += blockDim.x) f(idx);
  };
  const std::size_t laneCount = (p1 - p0) * kRowLanes;
  auto applyRows = [&](const double* x, double* y) {
    for (std::size_t base = 0; base < laneCount; base += blockDim.x) {
      const std::size_t t = base + threadIdx.x;
      rows::resistanceRow(t < laneCount, p0 + t / kRowLanes, static_cast<unsigned>(t % kRowLanes),
                          pt, pv, hv, box, prm, x, y);
    }
  };

  // Set-up: X (zero or the warm start, columns with B = 0 zeroed), R = B - R_FU X, Z = M R, P = Z.
  if (!setup.warmStart) eachValue([&](std::size_t idx) { v.X[idx] = 0.0; });
  double bb[2] = {0, 0};
  eachValue([&](std::size_t idx) { bb[columnOf(idx)] += B[idx] * B[idx]; });
  clusterSum<2>(cluster, bb, slots, buffer, warpSums, total);
  if (threadIdx.x == 0) {
    ctl.bb[0] = total[0];
    ctl.bb[1] = total[1];
  }
  __syncthreads();
  if (ctl.bb[0] == 0 || ctl.bb[1] == 0)
    eachValue([&](std::size_t idx) { v.X[idx] *= ctl.bb[columnOf(idx)] > 0 ? 1.0 : 0.0; });
  cluster.sync();  // X whole before any row reads it
  applyRows(v.X, v.Q);
  __syncthreads();
  eachValue([&](std::size_t idx) { v.R[idx] = B[idx] - v.Q[idx]; });
  __syncthreads();
  double sums[4] = {0, 0, 0, 0};  // (R.Z)_0, (R.Z)_1, (R.R)_0, (R.R)_1
  eachValue([&](std::size_t idx) {
    const double z = rows::preconditionValue(idx, prm.blockJacobi, M, v.R);
    v.Z[idx] = z;
    v.P[idx] = z;
    sums[columnOf(idx)] += v.R[idx] * z;
    sums[2 + columnOf(idx)] += v.R[idx] * v.R[idx];
  });
  clusterSum<4>(cluster, sums, slots, buffer, warpSums, total);  // also publishes P
  if (threadIdx.x == 0) {
    ctl.tol2 = setup.tol2;
    ctl.maxIterations = setup.maxIterations;
    ctl.stallIterations = setup.stallIterations;
    const double bbStart[2] = {ctl.bb[0], ctl.bb[1]};
    rows::cgStart(ctl, bbStart, total, total + 2, history);
  }
  __syncthreads();

  while (ctl.active) {
    applyRows(v.P, v.Q);
    __syncthreads();
    double pq[2] = {0, 0};
    eachValue([&](std::size_t idx) { pq[columnOf(idx)] += v.P[idx] * v.Q[idx]; });
    clusterSum<2>(cluster, pq, slots, buffer, warpSums, total);
    if (threadIdx.x == 0) {
      ctl.pq[0] = total[0];
      ctl.pq[1] = total[1];
      rows::cgAlpha(ctl);
    }
    __syncthreads();
    if (!ctl.active) break;
    eachValue([&](std::size_t idx) {
      const double alpha = ctl.alpha[columnOf(idx)];
      v.X[idx] += alpha * v.P[idx];
      v.R[idx] -= alpha * v.Q[idx];
    });
    __syncthreads();
    double rz[4] = {0, 0, 0, 0};
    eachValue([&](std::size_t idx) {
      const double z = rows::preconditionValue(idx, prm.blockJacobi, M, v.R);
      v.Z[idx] = z;
      rz[columnOf(idx)] += v.R[idx] * z;
      rz[2 + columnOf(idx)] += v.R[idx] * v.R[idx];
    });
    clusterSum<4>(cluster, rz, slots, buffer, warpSums, total);
    if (threadIdx.x == 0) {
      for (int k = 0; k < 4; ++k) ctl.sums[k] = total[k];
      rows::cgControl(ctl, history);
    }
    __syncthreads();
    eachValue([&](std::size_t idx) { v.P[idx] = v.Z[idx] + ctl.beta[columnOf(idx)] * v.P[idx]; });
    cluster.sync();  // P whole before the next rows read it
  }
  if (rank == 0 && threadIdx.x == 0) *control = ctl;
  cluster.sync();  // no block leaves while another may still read its shared memory
}

}  // namespace

bool clusterCgSupported() {
  int device = 0, supported = 0;
  if (cudaGetDevice(&device) != cudaSuccess ||
      cudaDeviceGetAttribute(&supported, cudaDevAttrClusterLaunch, device) != cudaSuccess) {
    cudaGetLastError();
    return false;
  }
  return supported != 0;
}

unsigned clusterCgBlocks(std::size_t n) {
  const std::size_t blocks = (n + kParticlesPerBlock - 1) / kParticlesPerBlock;
  return static_cast<unsigned>(blocks < 1 ? 1 : blocks > kMaxClusterBlocks ? kMaxClusterBlocks : blocks);
}

void clusterConjugateGradient(const ParticleView& pt, const PairView& pv, const HydroView& hv,
                              const LeesEdwardsBox& box, const PhysicsParameters& prm,
                              const double* M, const double* B, const CgVectors& v,
                              const CgSetup& setup, CgControl* control, cudaStream_t stream) {
  const unsigned blocks = clusterCgBlocks(pt.n);
  cudaLaunchAttribute attribute[1];
  attribute[0].id = cudaLaunchAttributeClusterDimension;
  attribute[0].val.clusterDim.x = blocks;
  attribute[0].val.clusterDim.y = 1;
  attribute[0].val.clusterDim.z = 1;
  cudaLaunchConfig_t config = {};
  config.gridDim = dim3(blocks);
  config.blockDim = dim3(kClusterThreads);
  config.dynamicSmemBytes = 0;
  config.stream = stream;
  config.attrs = attribute;
  config.numAttrs = 1;
  DENSUS_CUDA_CHECK(cudaLaunchKernelEx(&config, clusterCgKernel, pt, pv, hv, box, prm, M, B, v,
                                       setup, control));
  detail::checkLaunch("clusterCgKernel", stream);
}

}  // namespace densus::cuda
