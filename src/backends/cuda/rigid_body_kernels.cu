// Rigid dimers on the device (dimer.bond = "rigid"), one thread per body, scheduling the
// per-body kinematics of physics/rigid_body.hpp as src/backends/cpu/rigid_bodies.cpp does: the
// solver's unknowns are the bodies' (U, Omega); the resistance operator is applied to their
// members' velocities (expand, apply, reduce), the preconditioner is the projected block, the
// internal bond force follows from the first member's force balance, and the bodies move by
// exact rotations. A sphere belongs to one body, so a body thread owns its members' rows.
#include "launchers.cuh"
#include "physics/dimer_bond_terms.hpp"
#include "physics/rigid_body.hpp"
#include "operator_rows.cuh"

namespace densus::cuda {
namespace {

using detail::threadIndex;
using namespace device;

__global__ void bodyArmKernel(std::size_t count, BodyView bv, const Vec3* position,
                              LeesEdwardsBox box, Vec3* arm) {
  const std::size_t b = threadIndex();
  if (b >= count || bv.second[b] < 0) return;
  const int f = bv.first[b], s = bv.second[b];
  const Vec3 r = box.minimumImage(position[s] - position[f]);
  arm[f] = -0.5 * r;
  arm[s] = 0.5 * r;
}

__global__ void expandKernel(std::size_t count, BodyView bv, const double* body, bool strainOffset,
                             double* sphere, const int* active) {
  const std::size_t b = threadIndex();
  if (b >= count || (active != nullptr && *active == 0)) return;
  const int members[2] = {bv.first[b], bv.second[b]};
  for (int c = 0; c < 2; ++c) {
    const Vec6 X = loadVec6(body, b, c);
    for (int p : members)
      if (p >= 0) storeVec6(sphere, p, c, memberVelocity(X, bv.arm[p], strainOffset && c == 0));
  }
}

__global__ void reduceKernel(std::size_t count, BodyView bv, const double* a, const double* b2,
                             double* body, const int* active) {
  const std::size_t b = threadIndex();
  if (b >= count || (active != nullptr && *active == 0)) return;
  const int members[2] = {bv.first[b], bv.second[b]};
  for (int c = 0; c < 2; ++c) {
    Vec6 total{};
    for (int p : members) {
      if (p < 0) continue;
      Vec6 f = loadVec6(a, p, c);
      if (b2 != nullptr) {  // elementwise first, as the CPU sums B + R e before reducing
        const Vec6 g = loadVec6(b2, p, c);
        f = Vec6{f.lin + g.lin, f.ang + g.ang};
      }
      addMemberWrench(total, f, bv.arm[p]);
    }
    storeVec6(body, b, c, total);
  }
}

__global__ void strainOffsetKernel(std::size_t n, const Vec3* arm, double* sphere) {
  const std::size_t p = threadIndex();
  if (p >= n) return;
  storeVec6(sphere, p, 0, Vec6{strainTimes(arm[p]), {}});
  storeVec6(sphere, p, 1, Vec6{});
}

__global__ void bodyPreconditionerKernel(std::size_t count, BodyView bv, const double* sphereBlocks,
                                         bool blockJacobi, double* out) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  double block[36] = {0};
  const int members[2] = {bv.first[b], bv.second[b]};
  for (int p : members)
    if (p >= 0) addProjectedBlock(sphereBlocks + std::size_t(p) * 36, bv.arm[p], block);
  rows::invertBlock(blockJacobi, block, out + b * (blockJacobi ? 36 : 6));
}

struct RigidVirialItem {
  BodyView bv;
  const double* resistanceForce;
  const double* rhs;
  bool twice;
  __device__ BondVirials operator()(std::size_t b) const {
    BondVirials v;
    if (bv.second[b] < 0) return v;
    const int f = bv.first[b], s = bv.second[b];
    v.prop = rigidBondVirial(bv.arm[f], bv.arm[s], loadVec6(resistanceForce, f, 0).lin,
                             loadVec6(rhs, f, 0).lin, twice);
    v.indep = rigidBondVirial(bv.arm[f], bv.arm[s], loadVec6(resistanceForce, f, 1).lin,
                              loadVec6(rhs, f, 1).lin, twice);
    return v;
  }
};

__global__ void moveBodiesKernel(std::size_t count, BodyView bv, const double* X,
                                 const Vec3* savedPosition, LeesEdwardsBox savedBox,
                                 LeesEdwardsBox box, double gammaDot, double dt, bool predictor,
                                 Vec3* velocityPredictor, Vec3* spinPredictor, Vec3* position) {
  const std::size_t b = threadIndex();
  if (b >= count || bv.second[b] < 0) return;
  const int f = bv.first[b], s = bv.second[b];
  BodyMotion stored{velocityPredictor[b], spinPredictor[b]};
  const MemberPositions moved =
      stepBody(savedBox, box, savedPosition[f], savedPosition[s],
               velocityOf(gammaDot, loadVec6(X, b, 0), loadVec6(X, b, 1)), gammaDot, dt, predictor, stored);
  velocityPredictor[b] = stored.velocity;
  spinPredictor[b] = stored.spin;
  position[f] = moved.first;
  position[s] = moved.second;
}

}  // namespace

void bodyArms(const BodyView& bv, const Vec3* position, const LeesEdwardsBox& box, Vec3* arm,
              cudaStream_t stream) {
  DENSUS_LAUNCH(bodyArmKernel, bv.count, stream, bv, position, box, arm);
}

void expandBodies(const BodyView& bv, const double* body, bool strainOffset, double* sphere,
                  cudaStream_t stream, const int* active) {
  DENSUS_LAUNCH(expandKernel, bv.count, stream, bv, body, strainOffset, sphere, active);
}

void reduceBodies(const BodyView& bv, const double* a, const double* b, double* body,
                  cudaStream_t stream, const int* active) {
  DENSUS_LAUNCH(reduceKernel, bv.count, stream, bv, a, b, body, active);
}

void strainOffsets(std::size_t n, const Vec3* arm, double* sphere, cudaStream_t stream) {
  DENSUS_LAUNCH(strainOffsetKernel, n, stream, arm, sphere);
}

void bodyPreconditioner(const BodyView& bv, const double* sphereBlocks, bool blockJacobi,
                        double* out, cudaStream_t stream) {
  DENSUS_LAUNCH(bodyPreconditionerKernel, bv.count, stream, bv, sphereBlocks, blockJacobi, out);
}

std::array<Sym3, 2> rigidBondVirials(const BodyView& bv, const double* resistanceForce,
                                     const double* rhs, bool twice, Workspace& ws) {
  const BondVirials s = detail::transformReduce(
      bv.count, RigidVirialItem{bv, resistanceForce, rhs, twice}, detail::SumOp{}, BondVirials{}, ws);
  return {s.prop, s.indep};
}

void moveBodies(const BodyView& bv, const double* X, const Vec3* savedPosition,
                const LeesEdwardsBox& savedBox, const LeesEdwardsBox& box, double gammaDot,
                double dt, bool predictor, Vec3* velocityPredictor, Vec3* spinPredictor,
                Vec3* position, cudaStream_t stream) {
  DENSUS_LAUNCH(moveBodiesKernel, bv.count, stream, bv, X, savedPosition, savedBox, box, gammaDot,
                dt, predictor, velocityPredictor, spinPredictor, position);
}

}  // namespace densus::cuda
