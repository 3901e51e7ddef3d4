// The whole of conjugate_gradient.cpp (set-up and loop) in one launch on one thread-block
// cluster (Hopper), for small systems. At N = 1000 an iteration of the kernel-per-step loop is 8
// small kernels and a solve reads its state back every few iterations; here the blocks of one
// cluster each own a contiguous range of particles, and the cluster barrier replaces the kernel
// boundaries: three barriers per iteration, one launch and one read-back per solve. With 16 runs
// sharing an H100 this gave 1.3x the strain units per hour of the kernel loop (bench/RESULTS.md).
//
// Same row formula, preconditioner and scalar logic as the kernel-per-step loop
// (operator_rows.cuh); the global sums run in another fixed order (each thread's values, a warp
// shuffle tree, warps in order, blocks in rank order), so the result equals that loop's to
// round-off and is run-to-run deterministic.
#include <cooperative_groups.h>

#include "launchers.cuh"
#include "operator_rows.cuh"
#include "physics/rigid_body.hpp"

namespace densus::cuda {
namespace {

namespace cg = cooperative_groups;
using rows::columnOf;
using rows::kRowLanes;
using namespace device;

constexpr unsigned kMaxClusterBlocks = 8;  // the portable cluster size
constexpr unsigned kMaxWarps = 16;

// Sum over the cluster of each thread's K values; on thread 0 of every block `out` then holds
// the same K totals, summed in a fixed order (shuffle tree, warps, blocks by rank). `slots` (this
// block's shared memory, two buffers used in turn so that a block may write its next partial
// while another still reads this one) carry the block partials; the first blocks x K threads
// fetch the remote partials at once (one distributed-shared-memory latency, not blocks x K).
template <int K>
__device__ void clusterSum(const cg::cluster_group& cluster, double (&v)[K], double (*slots)[4],
                           int& buffer, double (*warpSums)[4], double (*gathered)[4], double* out) {
  const unsigned lane = threadIdx.x % 32, warp = threadIdx.x / 32, warps = blockDim.x / 32;
  const unsigned blocks = cluster.num_blocks();
  for (int k = 0; k < K; ++k)
    for (unsigned offset = 16; offset > 0; offset /= 2)
      v[k] += __shfl_xor_sync(0xffffffffu, v[k], offset);
  if (lane == 0)
    for (int k = 0; k < K; ++k) warpSums[warp][k] = v[k];
  __syncthreads();
  if (threadIdx.x == 0)
    for (int k = 0; k < K; ++k) {
      double s = 0;
      for (unsigned w = 0; w < warps; ++w) s += warpSums[w][k];
      slots[buffer][k] = s;
    }
  cluster.sync();  // release/acquire at cluster scope: the partials and every global write
  if (threadIdx.x < blocks * K) {
    const unsigned r = threadIdx.x / K, k = threadIdx.x % K;
    gathered[r][k] = cluster.map_shared_rank(&slots[buffer][0], r)[k];
  }
  __syncthreads();
  if (threadIdx.x == 0)
    for (int k = 0; k < K; ++k) {
      double s = 0;
      for (unsigned r = 0; r < blocks; ++r) s += gathered[r][k];
      out[k] = s;
    }
  buffer ^= 1;
}

// The vectors only a block's own particles use (X, R, Z, Q and its own part of P) live in its
// shared memory, 5 x 12 doubles per particle; P also goes to global memory, where the other
// blocks' rows read it with plain loads: the cluster barrier's acquire makes their writes
// visible (loads through L2 only, ld.global.cg, were 2x slower). The operator's arrays and M are
// read through the read-only path.
constexpr unsigned kSharedVectors = 5;

// Rigid bodies (Bodies = true): a block owns a range of bodies (the unknowns) and computes the
// rows of their members, reading every sphere's velocity through its body's (U, Omega) in the
// global P (rows::MemberVelocities: Pi P is never stored); the members' forces go to shared
// memory (2 x 12 doubles per body more) and each body sums its own. So an iteration has the
// particles' three barriers: a body's members are rows of its own block.
//
// Indices are 32-bit here (the host keeps 12 n below 2^31): cheaper index arithmetic in the
// vector loops.
template <unsigned Threads, bool Bodies>
__global__ void __launch_bounds__(Threads)
    clusterCgKernel(ParticleView pt, PairView pv, OperatorView hv, LeesEdwardsBox box,
                    PhysicsParameters prm, const double* M, const double* B, CgVectors v,
                    CgSetup setup, BodyProjection projection, CgControl* control) {
  static_assert(Threads % 32 == 0 && Threads / 32 <= kMaxWarps, "whole warps, at most 16");
  const cg::cluster_group cluster = cg::this_cluster();
  const unsigned rank = cluster.block_rank(), blocks = cluster.num_blocks();
  __shared__ CgControl ctl;
  __shared__ double slots[2][4], warpSums[kMaxWarps][4], gathered[kMaxClusterBlocks][4], total[4];
  extern __shared__ double own[];
  int buffer = 0;
  // This block's unknowns [p0, p1): particles, or bodies.
  const unsigned n = static_cast<unsigned>(Bodies ? projection.bodies.count : pt.n);
  const unsigned p0 = static_cast<unsigned>(std::size_t(n) * rank / blocks);
  const unsigned p1 = static_cast<unsigned>(std::size_t(n) * (rank + 1) / blocks);
  const unsigned v0 = p0 * unsigned(kStride), count = (p1 - p0) * unsigned(kStride);
  double *sX = own, *sR = own + count, *sZ = own + 2 * count, *sQ = own + 3 * count,
         *sP = own + 4 * count;
  double* sMembers = own + kSharedVectors * count;  // rigid bodies: the members' rows
  double* history = rank == 0 ? v.history : nullptr;
  double *X = v.X, *P = v.P;
  // Loops over this block's values (local index l, global v0 + l) and over its particles' row
  // lanes (uniform trip counts: every lane of a warp reaches the row's shuffles).
  auto eachValue = [&](auto&& f) {
    for (unsigned l = threadIdx.x; l < count; l += Threads) f(l, v0 + l);
  };
  const unsigned laneCount = (p1 - p0) * kRowLanes;
  // y = R_FU x on this block's rows into shared memory; x . y per column added to xy.
  auto applyRows = [&](const double* x, double* y, double (&xy)[2]) {
    for (unsigned base = 0; base < laneCount; base += Threads) {
      const unsigned t = base + threadIdx.x, local = t / kRowLanes;
      const rows::RowResult row = rows::resistanceRow(t < laneCount, p0 + local,
                                                            t % kRowLanes, pt, pv, hv, box, prm, x);
      if (row.owner) {
        storeVec6(y, local, 0, row.y[0]);
        storeVec6(y, local, 1, row.y[1]);
        xy[0] += row.xy[0];
        xy[1] += row.xy[1];
      }
    }
  };
  // Rigid bodies: y = Pi^T R_FU Pi x for this block's bodies (shared, local index), x the bodies'
  // vector in global memory (whole: after a cluster barrier), xOwn this block's part of it;
  // x . y per column added to xy. Member k of local body l is row slot 2 l + k (empty for a
  // free sphere's second); the eight lanes of a slot share its member, so `valid` is uniform
  // over a row's lanes.
  const BodyView& bv = projection.bodies;
  const rows::MemberVelocities members{nullptr, bv.of, bv.arm};
  auto applyBodies = [&](const double* x, const double* xOwn, double* y, double (&xy)[2]) {
    rows::MemberVelocities velocities = members;
    velocities.body = x;
    const unsigned slotLanes = 2 * (p1 - p0) * kRowLanes;
    for (unsigned base = 0; base < slotLanes; base += Threads) {
      const unsigned t = base + threadIdx.x, slot = t / kRowLanes, body = p0 + slot / 2;
      const int m = t >= slotLanes ? -1 : slot % 2 ? bv.second[body] : bv.first[body];
      const rows::RowResult row = rows::resistanceRowOf(m >= 0, m >= 0 ? unsigned(m) : 0u,
                                                        t % kRowLanes, pt, pv, hv, box, prm, velocities);
      if (row.owner) {
        storeVec6(sMembers, slot, 0, row.y[0]);
        storeVec6(sMembers, slot, 1, row.y[1]);
      }
    }
    __syncthreads();
    for (unsigned local = threadIdx.x; local < p1 - p0; local += Threads) {
      const int first = bv.first[p0 + local], second = bv.second[p0 + local];
      for (int c = 0; c < 2; ++c) {  // members in order, as reduceKernel
        Vec6 total{};
        addMemberWrench(total, loadVec6(sMembers, 2 * local, c), bv.arm[first]);
        if (second >= 0) addMemberWrench(total, loadVec6(sMembers, 2 * local + 1, c), bv.arm[second]);
        storeVec6(y, local, c, total);
        const Vec6 own6 = loadVec6(xOwn, local, c);
        xy[c] += dot(own6.lin, total.lin) + dot(own6.ang, total.ang);
      }
    }
    __syncthreads();
  };
  // z = M r for value l from the shared r.
  auto precondition = [&](unsigned l, const double* r) {
    const int a = static_cast<int>(l % 6);
    return rows::preconditionValue(p0 + l / unsigned(kStride), a, prm.blockJacobi, M, r + (l - a));
  };

  // Set-up: X (zero or the warm start, columns with B = 0 zeroed), R = B - R_FU X, Z = M R, P = Z.
  if (!setup.warmStart) eachValue([&](unsigned, unsigned idx) { X[idx] = 0.0; });
  double bb[2] = {0, 0};
  eachValue([&](unsigned, unsigned idx) {
    const double b = __ldg(B + idx);
    bb[columnOf(idx)] += b * b;
  });
  clusterSum<2>(cluster, bb, slots, buffer, warpSums, gathered, total);
  if (threadIdx.x == 0) {
    ctl.bb[0] = total[0];
    ctl.bb[1] = total[1];
  }
  __syncthreads();
  if (ctl.bb[0] == 0 || ctl.bb[1] == 0)
    eachValue([&](unsigned, unsigned idx) { X[idx] *= ctl.bb[columnOf(idx)] > 0 ? 1.0 : 0.0; });
  cluster.sync();  // X whole before any row reads it
  double unused[2] = {0, 0};
  if constexpr (Bodies) {
    applyBodies(X, X + v0, sQ, unused);
  } else {
    applyRows(X, sQ, unused);
    __syncthreads();
  }
  eachValue([&](unsigned l, unsigned idx) {
    sX[l] = X[idx];
    sR[l] = __ldg(B + idx) - sQ[l];
  });
  __syncthreads();
  double sums[4] = {0, 0, 0, 0};  // (R.Z)_0, (R.Z)_1, (R.R)_0, (R.R)_1
  eachValue([&](unsigned l, unsigned idx) {
    const double r = sR[l], z = precondition(l, sR);
    sZ[l] = z;
    sP[l] = z;
    P[idx] = z;
    sums[columnOf(l)] += r * z;
    sums[2 + columnOf(l)] += r * r;
  });
  clusterSum<4>(cluster, sums, slots, buffer, warpSums, gathered, total);  // also publishes P
  if (threadIdx.x == 0) {
    const double bbStart[2] = {ctl.bb[0], ctl.bb[1]};
    ctl = cgStart(setup.limits, bbStart, total, total + 2);
    if (history != nullptr) recordResidual(ctl, history);
  }
  __syncthreads();

  while (ctl.active) {
    double pq[2] = {0, 0};
    // Q = R_FU P (particles: P.Q per particle on the rows' lane 0), or Pi^T R_FU Pi P
    if constexpr (Bodies) applyBodies(P, sP, sQ, pq);
    else applyRows(P, sQ, pq);
    clusterSum<2>(cluster, pq, slots, buffer, warpSums, gathered, total);  // also orders sQ
    if (threadIdx.x == 0) {
      ctl.pq[0] = total[0];
      ctl.pq[1] = total[1];
      cgAlpha(ctl);
    }
    __syncthreads();
    if (!ctl.active) break;
    const double alpha[2] = {ctl.alpha[0], ctl.alpha[1]};
    eachValue([&](unsigned l, unsigned) {
      const double a = alpha[columnOf(l)];
      sX[l] += a * sP[l];
      sR[l] -= a * sQ[l];
    });
    __syncthreads();
    double rz[4] = {0, 0, 0, 0};
    eachValue([&](unsigned l, unsigned) {
      const double r = sR[l], z = precondition(l, sR);
      sZ[l] = z;
      rz[columnOf(l)] += r * z;
      rz[2 + columnOf(l)] += r * r;
    });
    clusterSum<4>(cluster, rz, slots, buffer, warpSums, gathered, total);
    if (threadIdx.x == 0) {
      for (int k = 0; k < 4; ++k) ctl.sums[k] = total[k];
      cgAdvance(ctl);
      if (history != nullptr) recordResidual(ctl, history);
    }
    __syncthreads();
    const double beta[2] = {ctl.beta[0], ctl.beta[1]};
    eachValue([&](unsigned l, unsigned idx) {
      const double d = sZ[l] + beta[columnOf(l)] * sP[l];
      sP[l] = d;
      P[idx] = d;
    });
    cluster.sync();  // P whole before the next rows read it
  }
  eachValue([&](unsigned l, unsigned idx) { X[idx] = sX[l]; });
  if (rank == 0 && threadIdx.x == 0) *control = ctl;
  cluster.sync();  // no block leaves while another may still read its shared memory
}

template <unsigned Threads, bool Bodies>
void launchCluster(cudaLaunchConfig_t& config, const ParticleView& pt, const PairView& pv,
                   const OperatorView& hv, const LeesEdwardsBox& box, const PhysicsParameters& prm,
                   const double* M, const double* B, const CgVectors& v, const CgSetup& setup,
                   const BodyProjection& projection, CgControl* control) {
  DENSUS_CUDA_CHECK(cudaFuncSetAttribute(clusterCgKernel<Threads, Bodies>,
                                         cudaFuncAttributeMaxDynamicSharedMemorySize,
                                         static_cast<int>(config.dynamicSmemBytes)));
  DENSUS_CUDA_CHECK(cudaLaunchKernelEx(&config, clusterCgKernel<Threads, Bodies>, pt, pv, hv, box,
                                       prm, M, B, v, setup, projection, control));
}

template <unsigned Threads>
void launchCluster(cudaLaunchConfig_t& config, const ParticleView& pt, const PairView& pv,
                   const OperatorView& hv, const LeesEdwardsBox& box, const PhysicsParameters& prm,
                   const double* M, const double* B, const CgVectors& v, const CgSetup& setup,
                   const BodyProjection* projection, CgControl* control) {
  if (projection != nullptr)
    launchCluster<Threads, true>(config, pt, pv, hv, box, prm, M, B, v, setup, *projection, control);
  else
    launchCluster<Threads, false>(config, pt, pv, hv, box, prm, M, B, v, setup, BodyProjection{}, control);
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

unsigned clusterCgBlocks(std::size_t n, const ClusterShape& shape) {
  // shape is checked by CudaBackend::setCgClusterShape (1 to 8 blocks, at least 1 particle).
  const std::size_t wanted = (n + shape.particlesPerBlock - 1) / shape.particlesPerBlock;
  return static_cast<unsigned>(wanted < 1 ? 1 : wanted > shape.maxBlocks ? shape.maxBlocks : wanted);
}

std::size_t clusterCgSharedBytes(std::size_t n, const ClusterShape& shape, std::size_t bodies) {
  const std::size_t blocks = clusterCgBlocks(n, shape);
  if (bodies > 0)  // the five vectors per body and its two members' rows
    return (kSharedVectors + 2) * kStride * sizeof(double) * ((bodies + blocks - 1) / blocks);
  return kSharedVectors * kStride * sizeof(double) * ((n + blocks - 1) / blocks);
}

bool clusterCgFits(std::size_t n, const ClusterShape& shape, std::size_t bodies) {
  int device = 0, most = 0;
  if (cudaGetDevice(&device) != cudaSuccess ||
      cudaDeviceGetAttribute(&most, cudaDevAttrMaxSharedMemoryPerBlockOptin, device) != cudaSuccess) {
    cudaGetLastError();
    return false;
  }
  constexpr std::size_t kStaticBytes = 2048;  // control block and reduction slots, rounded up
  return clusterCgSharedBytes(n, shape, bodies) + kStaticBytes <= static_cast<std::size_t>(most);
}

void clusterConjugateGradient(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                              const LeesEdwardsBox& box, const PhysicsParameters& prm,
                              const double* M, const double* B, const CgVectors& v,
                              const CgSetup& setup, const ClusterShape& shape, CgControl* control,
                              cudaStream_t stream, const BodyProjection* projection) {
  if (pt.n * kStride >= (std::size_t(1) << 31))
    throw std::runtime_error("cluster CG: too many particles for 32-bit indices");
  const unsigned blocks = clusterCgBlocks(pt.n, shape);
  cudaLaunchAttribute attribute[1];
  attribute[0].id = cudaLaunchAttributeClusterDimension;
  attribute[0].val.clusterDim.x = blocks;
  attribute[0].val.clusterDim.y = 1;
  attribute[0].val.clusterDim.z = 1;
  cudaLaunchConfig_t config = {};
  config.gridDim = dim3(blocks);
  config.blockDim = dim3(shape.threads);
  config.dynamicSmemBytes =
      clusterCgSharedBytes(pt.n, shape, projection != nullptr ? projection->bodies.count : 0);
  config.stream = stream;
  config.attrs = attribute;
  config.numAttrs = 1;
  switch (shape.threads) {
    case 128: launchCluster<128>(config, pt, pv, hv, box, prm, M, B, v, setup, projection, control); break;
    case 256: launchCluster<256>(config, pt, pv, hv, box, prm, M, B, v, setup, projection, control); break;
    case 512: launchCluster<512>(config, pt, pv, hv, box, prm, M, B, v, setup, projection, control); break;
    default:
      throw std::invalid_argument("cluster CG: threads per block must be 128, 256 or 512, not " +
                                  std::to_string(shape.threads));
  }
  detail::checkLaunch("clusterCgKernel", stream);
}

}  // namespace densus::cuda
