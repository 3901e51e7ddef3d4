// Dimer bonds on the device (PHYSICS.md §7, §8), one thread per bond, mirroring
// src/backends/cpu/dimer_bonds.cpp: springs in the rate-independent right-hand side, dashpots in
// the rate-proportional one, the bond virial, the rates of the two integrated stretches and the
// velocity bound. A particle has at most one bond, so a bond thread owns the rows of its two
// particles and adds to them without races, after the pair passes, as the CPU does.
#include "launchers.cuh"

namespace densus::cuda {
namespace {

using detail::threadIndex;
using namespace device;

__global__ void bondGeometryKernel(std::size_t count, ParticleView pt, LeesEdwardsBox box,
                                   BondView bv, Vec3* vector) {
  const std::size_t b = threadIndex();
  if (b < count) vector[b] = box.minimumImage(pt.position[bv.j[b]] - pt.position[bv.i[b]]);
}

__device__ void addRow(double* B, std::uint32_t p, const Vec6& rate, const Vec6& indep) {
  double* d = B + p * kStride;
  const double add0[6] = {rate.lin.x, rate.lin.y, rate.lin.z, rate.ang.x, rate.ang.y, rate.ang.z};
  const double add1[6] = {indep.lin.x, indep.lin.y, indep.lin.z, indep.ang.x, indep.ang.y, indep.ang.z};
  for (int k = 0; k < 6; ++k) {
    d[k] += add0[k];
    d[6 + k] += add1[k];
  }
}

__global__ void bondRhsKernel(std::size_t count, BondView bv, dimer::BondLaw law, bool dashpots,
                              double* B) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  const Vec3 r = bv.vector[b];
  const auto spring = dimer::springForce(law, r, bv.xiT[b], bv.xiA[b]);
  const Vec6 onI{spring.Fi, spring.Ti}, onJ{-1.0 * spring.Fi, spring.Tj};
  Vec6 dashI{}, dashJ{};
  if (dashpots) {  // -R^D U^inf, i's affine velocity taken as 0 (rigid modes are null)
    const Vec6 Ui{{}, unitVorticity()}, Uj{{r.y, 0, 0}, unitVorticity()};
    dashI = -1.0 * dimer::applyDashpotRow(law, r, true, Ui, Uj);
    dashJ = -1.0 * dimer::applyDashpotRow(law, r, false, Ui, Uj);
  }
  addRow(B, bv.i[b], dashI, onI);
  addRow(B, bv.j[b], dashJ, onJ);
}

// Rates of the stretches from V (non-affine velocities) at the bond geometry of the sub-step.
__global__ void bondRateKernel(std::size_t count, BondView bv, const Vec6* V, double gammaDot,
                               Vec3* rateT, Vec3* rateA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  const std::uint32_t i = bv.i[b], j = bv.j[b];
  const Vec3 r = bv.vector[b];
  const Vec3 spin = gammaDot * unitVorticity();
  rateT[b] = dimer::bondRelativeVelocity(r, V[i].lin, V[j].lin + Vec3{gammaDot * r.y, 0, 0},
                                         V[i].ang + spin, V[j].ang + spin);
  rateA[b] = V[j].ang - V[i].ang;
}

__global__ void bondPredictorKernel(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                                    const Vec3* rateT, const Vec3* rateA, double dt, Vec3* xiT,
                                    Vec3* xiA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  xiT[b] = savedT[b] + dt * rateT[b];
  xiA[b] = savedA[b] + dt * rateA[b];
}

__global__ void bondCorrectorKernel(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                                    const Vec3* rateT0, const Vec3* rateA0, const Vec3* rateT1,
                                    const Vec3* rateA1, double dt, Vec3* xiT, Vec3* xiA) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  xiT[b] = savedT[b] + (0.5 * dt) * (rateT0[b] + rateT1[b]);
  xiA[b] = savedA[b] + (0.5 * dt) * (rateA0[b] + rateA1[b]);
}

struct BondSpeedItem {  // max(|u_D,t|, a |dw|) with a = 1, as bondMaxVelocity
  BondView bv;
  const Vec6* V;
  double gammaDot;
  __device__ double operator()(std::size_t b) const {
    const std::uint32_t i = bv.i[b], j = bv.j[b];
    const Vec3 r = bv.vector[b];
    const Vec3 spin = gammaDot * unitVorticity();
    const Vec3 t = dimer::bondRelativeVelocity(r, V[i].lin, V[j].lin + Vec3{gammaDot * r.y, 0, 0},
                                               V[i].ang + spin, V[j].ang + spin);
    const double a = norm(t), w = norm(V[j].ang - V[i].ang);
    return a < w ? w : a;
  }
};

struct BondStretchItem {  // | |r_ij| / s - 1 |
  BondView bv;
  __device__ double operator()(std::size_t b) const {
    return bv.rest[b] > 0 ? fabs(norm(bv.vector[b]) / bv.rest[b] - 1) : 0.0;
  }
};

struct BondVirials {
  Sym3 prop, indep;
};
__host__ __device__ inline BondVirials operator+(const BondVirials& a, const BondVirials& b) {
  return {a.prop + b.prop, a.indep + b.indep};
}

struct BondVirialItem {  // bondStress: the virial of both parts of one bond
  BondView bv;
  dimer::BondLaw law;
  bool dashpots, twice;
  const double* X;
  __device__ BondVirials operator()(std::size_t b) const {
    const std::uint32_t i = bv.i[b], j = bv.j[b];
    const Vec3 r = bv.vector[b];
    BondVirials out;
    Vec3 f = dimer::springForce(law, r, bv.xiT[b], bv.xiA[b]).Fi;
    if (dashpots) {
      const Vec6 vi0 = loadVec6(X, i, 0), vj0 = loadVec6(X, j, 0);
      const Vec6 Ui{vi0.lin, vi0.ang + unitVorticity()};
      const Vec6 Uj{vj0.lin + Vec3{r.y, 0, 0}, vj0.ang + unitVorticity()};
      out.prop = dimer::bondVirial(r, dimer::dashpotForce(law, r, Ui, Uj).Fi, twice);
      f += dimer::dashpotForce(law, r, loadVec6(X, i, 1), loadVec6(X, j, 1)).Fi;
    }
    out.indep = dimer::bondVirial(r, f, twice);
    return out;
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
