#pragma once
// Device pieces of the resistance operator shared by the kernel-per-step path (operator_kernels.cu)
// and the one-launch solve of small systems (cluster_cg.cu): the row's schedule over lanes, its
// loads and its order of summation (the terms come from src/physics, the CG's scalar logic from
// core/cg_control.hpp).
#include "launchers.cuh"
#include "physics/rigid_body.hpp"

namespace densus::cuda::rows {

using namespace device;

// A particle's row of R_FU runs on kRowLanes threads (lanes of one warp): lane l takes the row's
// entries l, l + kRowLanes, ...; a fixed shuffle tree sums the lanes, and lane 0 adds the drag
// and the bond row. A particle has about six entries: one thread per particle left most of the
// GPU idle at N = 1000 and serialised the dependent loads (entry, pair, block, both velocities).
constexpr unsigned kRowLanes = 8;

__device__ inline double laneSum(double v) {
  for (unsigned offset = kRowLanes / 2; offset > 0; offset /= 2)
    v += __shfl_xor_sync(0xffffffffu, v, offset, kRowLanes);
  return v;
}
__device__ inline Vec3 laneSum(Vec3 v) { return {laneSum(v.x), laneSum(v.y), laneSum(v.z)}; }

// Loads through the read-only data path (ld.global.nc): the operator's arrays do not change
// during a solve, so a persistent kernel keeps them in L1 across iterations.
template <class T>
__device__ inline T loadConstant(const T* p) {
  static_assert(sizeof(T) % 4 == 0, "whole words");
  T value;
  if constexpr (alignof(T) >= 8 && sizeof(T) % 8 == 0) {
    double* out = reinterpret_cast<double*>(&value);
    const double* in = reinterpret_cast<const double*>(p);
    for (std::size_t k = 0; k < sizeof(T) / 8; ++k) out[k] = __ldg(in + k);
  } else {
    unsigned* out = reinterpret_cast<unsigned*>(&value);
    const unsigned* in = reinterpret_cast<const unsigned*>(p);
    for (std::size_t k = 0; k < sizeof(T) / 4; ++k) out[k] = __ldg(in + k);
  }
  return value;
}

// The block of an operator entry (stored in double or single precision, or recomputed), stored
// blocks read through the read-only path.
__device__ inline lubrication::PairResistance rowBlock(const OperatorView& hv, const OperatorEntry& h,
                                                      const ParticleView& pt, const PairView& pv,
                                                      const LeesEdwardsBox& box,
                                                      const PhysicsParameters& prm) {
  if (hv.blocks != nullptr) return loadConstant(hv.blocks + h.block);
  if (hv.blocksF != nullptr) return widen(loadConstant(hv.blocksF + h.block));
  return resistanceOf(pt, pv, box, prm, h.pair);
}

// Particle p's row of y = R_FU x, both columns, and x_p . y_p per column (the CG's P.Q without
// another pass); meaningful on the row's lane 0 when `owner` is set.
struct RowResult {
  Vec6 y[2];
  double xy[2] = {0, 0};
  bool owner = false;
};

// The velocities a row reads: x itself, 12 values per particle...
struct ParticleVelocities {
  const double* x;
  __device__ Vec6 operator()(std::size_t p, int column) const { return loadVec6(x, p, column); }
};
// ... or, with rigid bodies, each sphere's from its body's (U, Omega) and its arm: (Pi x)_p
// without storing Pi x (the strain offset is not part of the operator).
struct MemberVelocities {
  const double* body;
  const int* of;
  const Vec3* arm;
  __device__ Vec6 operator()(std::size_t p, int column) const {
    return memberVelocity(loadVec6(body, __ldg(of + p), column), loadConstant(arm + p), false);
  }
};

// Computed by the kRowLanes lanes of particle p. Every lane of the warp must call it
// (shuffles); `valid` is false for lanes past the last particle.
template <class Velocities>
__device__ inline RowResult resistanceRowOf(bool valid, std::size_t p, unsigned lane,
                                            const ParticleView& pt, const PairView& pv,
                                            const OperatorView& hv, const LeesEdwardsBox& box,
                                            const PhysicsParameters& prm, const Velocities& x) {
  Vec6 y0, y1;
  if (valid) {
    const std::uint32_t end = __ldg(hv.start + p + 1);
    for (std::uint32_t e = __ldg(hv.start + p) + lane; e < end; e += kRowLanes) {
      const OperatorEntry h = loadConstant(hv.rows + e);
      const std::uint32_t i = __ldg(pv.i + h.pair), j = __ldg(pv.j + h.pair);
      const lubrication::PairResistance res = rowBlock(hv, h, pt, pv, box, prm);
      y0 += lubrication::applyRow(res, h.first, x(i, 0), x(j, 0));
      y1 += lubrication::applyRow(res, h.first, x(i, 1), x(j, 1));
    }
  }
  y0 = Vec6{laneSum(y0.lin), laneSum(y0.ang)};
  y1 = Vec6{laneSum(y1.lin), laneSum(y1.ang)};
  RowResult out;
  if (!valid || lane != 0) return out;
  const double radius = __ldg(pt.radius + p);
  const Vec6 x0 = x(p, 0), x1 = x(p, 1);
  y0 = dragRow(radius, x0) + y0;
  y1 = dragRow(radius, x1) + y1;
  if (hv.bondOf != nullptr && __ldg(hv.bondOf + p) >= 0) {  // the bond dashpot row (cpu bondRow)
    const int b = __ldg(hv.bondOf + p);
    const std::uint32_t i = __ldg(hv.bondI + b), j = __ldg(hv.bondJ + b);
    const Vec3 r = loadConstant(hv.bondVector + b);
    y0 += dimer::applyDashpotRow(prm.bondLaw, r, p == i, x(i, 0), x(j, 0));
    y1 += dimer::applyDashpotRow(prm.bondLaw, r, p == i, x(i, 1), x(j, 1));
  }
  out.y[0] = y0;
  out.y[1] = y1;
  out.xy[0] = dot(x0.lin, y0.lin) + dot(x0.ang, y0.ang);
  out.xy[1] = dot(x1.lin, y1.lin) + dot(x1.ang, y1.ang);
  out.owner = true;
  return out;
}

__device__ inline RowResult resistanceRow(bool valid, std::size_t p, unsigned lane,
                                          const ParticleView& pt, const PairView& pv,
                                          const OperatorView& hv, const LeesEdwardsBox& box,
                                          const PhysicsParameters& prm, const double* x) {
  return resistanceRowOf(valid, p, lane, pt, pv, hv, box, prm, ParticleVelocities{x});
}

// Particle p's 6x6 diagonal block of R_FU (row-major): drag plus the self blocks of its pairs, in
// row order, plus its bond dashpot's when hv carries bonds. One thread.
__device__ inline void diagonalBlock(std::size_t p, const ParticleView& pt, const PairView& pv,
                                     const OperatorView& hv, const LeesEdwardsBox& box,
                                     const PhysicsParameters& prm, double* block) {
  setDragBlock(pt.radius[p], block);
  for (std::uint32_t e = hv.start[p]; e < hv.start[p + 1]; ++e) {
    const OperatorEntry h = hv.rows[e];
    lubrication::addSelfBlock(rowBlock(hv, h, pt, pv, box, prm), h.first, block);
  }
  if (hv.bondOf != nullptr && hv.bondOf[p] >= 0) {
    const int b = hv.bondOf[p];
    dimer::addDashpotSelfBlock(prm.bondLaw, hv.bondVector[b], p == hv.bondI[b], block);
  }
}

// Column (0 or 1) of value idx of a 12-per-particle vector (32-bit indices divide faster).
template <class Index>
__device__ inline int columnOf(Index idx) {
  return static_cast<int>((idx % Index(kStride)) / 6);
}

// Value a (0..5) of particle p's column of z = M r, from the column's six values r6: row a of
// p's 6x6 inverse block times r6 (block Jacobi), or the inverse diagonal times r6[a] (Jacobi).
// M through the read-only path (it does not change during a solve).
__device__ inline double preconditionValue(std::size_t p, int a, bool blockJacobi, const double* M,
                                           const double* r6) {
  if (!blockJacobi) return __ldg(M + p * 6 + a) * r6[a];
  const double* m = M + p * 36 + a * 6;
  double s = 0;
  for (int b = 0; b < 6; ++b) s += __ldg(m + b) * r6[b];
  return s;
}

// Inverse of a symmetric positive definite 6x6 matrix (row-major, lower triangle read) by
// Cholesky, L L^T X = I column by column: what the CPU's Eigen llt().solve(I) computes.
__device__ inline void invertSpd6(const double* A, double* inverse) {
  double L[6][6] = {};
  for (int j = 0; j < 6; ++j) {
    double s = A[j * 6 + j];
    for (int k = 0; k < j; ++k) s -= L[j][k] * L[j][k];
    const double d = sqrt(s);
    L[j][j] = d;
    for (int i = j + 1; i < 6; ++i) {
      double t = A[i * 6 + j];
      for (int k = 0; k < j; ++k) t -= L[i][k] * L[j][k];
      L[i][j] = t / d;
    }
  }
  for (int c = 0; c < 6; ++c) {
    double y[6], x[6];
    for (int i = 0; i < 6; ++i) {
      double t = i == c ? 1.0 : 0.0;
      for (int k = 0; k < i; ++k) t -= L[i][k] * y[k];
      y[i] = t / L[i][i];
    }
    for (int i = 5; i >= 0; --i) {
      double t = y[i];
      for (int k = i + 1; k < 6; ++k) t -= L[k][i] * x[k];
      x[i] = t / L[i][i];
    }
    for (int r = 0; r < 6; ++r) inverse[r * 6 + c] = x[r];
  }
}

// The preconditioner of one unknown from its 6x6 block: the inverse (block Jacobi, 36 values)
// or the inverse diagonal (Jacobi, 6 values).
__device__ inline void invertBlock(bool blockJacobi, const double* block, double* out) {
  if (blockJacobi) {
    invertSpd6(block, out);
  } else {
    for (int c = 0; c < 6; ++c) out[c] = 1.0 / block[c * 7];
  }
}

}  // namespace densus::cuda::rows
