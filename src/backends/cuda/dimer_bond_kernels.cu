// Dimer bonds on the device (PHYSICS.md §7, §8), one thread per bond, scheduling the per-bond
// terms of physics/dimer_bond_terms.hpp as src/backends/cpu/dimer_bonds.cpp does: springs in the rate-independent right-hand side, dashpots in
// the rate-proportional one, the bond virial, the rates of the two integrated stretches and the
// velocity bound. A particle has at most one bond, so a bond thread owns the rows of its two
// particles and adds to them without races, after the pair passes, as the CPU does.
#include "launchers.cuh"
#include "physics/dimer_bond_terms.hpp"

namespace densus::cuda {
namespace {

using detail::threadIndex;
using namespace device;

__global__ void bondGeometryKernel(std::size_t count, ParticleView pt, LeesEdwardsBox box,
                                   BondView bv, Vec3* vector) {
  const std::size_t b = threadIndex();
  if (b < count) vector[b] = box.minimumImage(pt.position[bv.j[b]] - pt.position[bv.i[b]]);
}

__device__ void addRow(double* B, std::uint32_t p, const ColumnTerms& t) {
  double* d = B + p * kStride;
  const double add0[6] = {t.rate.lin.x, t.rate.lin.y, t.rate.lin.z, t.rate.ang.x, t.rate.ang.y, t.rate.ang.z};
  const double add1[6] = {t.indep.lin.x, t.indep.lin.y, t.indep.lin.z, t.indep.ang.x, t.indep.ang.y, t.indep.ang.z};
  for (int k = 0; k < 6; ++k) {
    d[k] += add0[k];
    d[6 + k] += add1[k];
  }
}

__global__ void bondRhsKernel(std::size_t count, BondView bv, dimer::BondLaw law, bool dashpots,
                              double* B) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  const BondRhs t = densus::bondRhs(law, bv.vector[b], bv.xiT[b], bv.xiA[b], dashpots);
  addRow(B, bv.i[b], t.onI);
  addRow(B, bv.j[b], t.onJ);
}

// Rates of the stretches from V (non-affine velocities) at the bond geometry of the sub-step.
__global__ void bondRateKernel(std::size_t count, BondView bv, const Vec6* V, double gammaDot,
                               Vec3* rateT, Vec3* rateA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  const BondRates r = densus::bondRates(bv.vector[b], V[bv.i[b]], V[bv.j[b]], gammaDot);
  rateT[b] = r.translational;
  rateA[b] = r.angular;
}

__global__ void bondPredictorKernel(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                                    const Vec3* rateT, const Vec3* rateA, double dt, Vec3* xiT,
                                    Vec3* xiA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  xiT[b] = densus::predictorStretch(savedT[b], rateT[b], dt);
  xiA[b] = densus::predictorStretch(savedA[b], rateA[b], dt);
}

__global__ void bondCorrectorKernel(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                                    const Vec3* rateT0, const Vec3* rateA0, const Vec3* rateT1,
                                    const Vec3* rateA1, double dt, Vec3* xiT, Vec3* xiA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  xiT[b] = densus::correctorStretch(savedT[b], rateT0[b], rateT1[b], dt);
  xiA[b] = densus::correctorStretch(savedA[b], rateA0[b], rateA1[b], dt);
}

struct BondSpeedItem {  // max(|u_D,t|, a |dw|) with a = 1, as bondMaxVelocity
  BondView bv;
  const Vec6* V;
  double gammaDot;
  __device__ double operator()(std::size_t b) const {
    return bondSpeedBound(densus::bondRates(bv.vector[b], V[bv.i[b]], V[bv.j[b]], gammaDot));
  }
};

struct BondStretchItem {  // | |r_ij| / s - 1 |
  BondView bv;
  __device__ double operator()(std::size_t b) const {
    return bondStretchDeviation(bv.vector[b], bv.rest[b]);
  }
};

struct BondVirialItem {  // bondStress: the virial of both parts of one bond
  BondView bv;
  dimer::BondLaw law;
  bool dashpots, twice;
  const double* X;
  __device__ BondVirials operator()(std::size_t b) const {
    const std::uint32_t i = bv.i[b], j = bv.j[b];
    return densus::bondVirials(law, bv.vector[b], bv.xiT[b], bv.xiA[b], dashpots, twice, loadVec6(X, i, 0),
                       loadVec6(X, j, 0), loadVec6(X, i, 1), loadVec6(X, j, 1));
  }
};

}  // namespace

void bondGeometry(const ParticleView& pt, const LeesEdwardsBox& box, const BondView& bv,
                  Vec3* vector, cudaStream_t stream) {
  DENSUS_LAUNCH(bondGeometryKernel, bv.count, stream, pt, box, bv, vector);
}

void bondRhs(const BondView& bv, const PhysicsParameters& prm, bool dashpots, double* B,
             cudaStream_t stream) {
  DENSUS_LAUNCH(bondRhsKernel, bv.count, stream, bv, prm.bondLaw, dashpots, B);
}

void bondRates(const BondView& bv, const Vec6* V, double gammaDot, Vec3* rateT, Vec3* rateA,
               cudaStream_t stream) {
  DENSUS_LAUNCH(bondRateKernel, bv.count, stream, bv, V, gammaDot, rateT, rateA);
}

void bondPredictorStretch(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                          const Vec3* rateT, const Vec3* rateA, double dt, Vec3* xiT, Vec3* xiA,
                          cudaStream_t stream) {
  DENSUS_LAUNCH(bondPredictorKernel, count, stream, savedT, savedA, rateT, rateA, dt, xiT, xiA);
}

void bondCorrectorStretch(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                          const Vec3* rateT0, const Vec3* rateA0, const Vec3* rateT1,
                          const Vec3* rateA1, double dt, Vec3* xiT, Vec3* xiA,
                          cudaStream_t stream) {
  DENSUS_LAUNCH(bondCorrectorKernel, count, stream, savedT, savedA, rateT0, rateA0, rateT1, rateA1,
                dt, xiT, xiA);
}

double bondMaxVelocity(const BondView& bv, const Vec6* V, double gammaDot, Workspace& ws) {
  return detail::transformReduce(bv.count, BondSpeedItem{bv, V, gammaDot}, detail::MaxOp{}, 0.0, ws);
}

double bondMaxStretch(const BondView& bv, Workspace& ws) {
  return detail::transformReduce(bv.count, BondStretchItem{bv}, detail::MaxOp{}, 0.0, ws);
}

std::array<Sym3, 2> bondVirials(const BondView& bv, const PhysicsParameters& prm, bool dashpots,
                                const double* X, Workspace& ws) {
  const BondVirials s = detail::transformReduce(
      bv.count, BondVirialItem{bv, prm.bondLaw, dashpots, prm.dimerStressDoubleCount, X},
      detail::SumOp{}, BondVirials{}, ws);
  return {s.prop, s.indep};
}

}  // namespace densus::cuda
