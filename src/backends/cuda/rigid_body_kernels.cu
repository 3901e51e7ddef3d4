// Rigid dimers on the device (dimer.bond = "rigid"), scheduling the per-body kinematics of
// physics/rigid_body.hpp as src/backends/cpu/rigid_bodies.cpp does: the solver's unknowns are
// the bodies' (U, Omega); the projected operator is applied in one kernel, the members' rows on
// 2 x 8 lanes per body reading their velocities through the body's, the preconditioner is the
// projected block, the internal bond force follows from the first member's force balance, and
// the bodies move by exact rotations (one thread per body). A sphere belongs to one body, so a
// body owns its members' rows.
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

// The second member's row (kRowLanes lanes up) on the first member's lanes of a body.
__device__ inline Vec3 shuffleDown(Vec3 v) {
  constexpr unsigned kBodyLanes = 2 * rows::kRowLanes;
  return {__shfl_down_sync(0xffffffffu, v.x, rows::kRowLanes, kBodyLanes),
          __shfl_down_sync(0xffffffffu, v.y, rows::kRowLanes, kBodyLanes),
          __shfl_down_sync(0xffffffffu, v.z, rows::kRowLanes, kBodyLanes)};
}
// f + add_p (column c), or f when there is nothing to add; the sum as the CPU's B + R e.
__device__ inline Vec6 plus(Vec6 f, const double* add, int p, int c) {
  if (add == nullptr) return f;
  const Vec6 a = loadVec6(add, p, c);
  return {a.lin + f.lin, a.ang + f.ang};
}

// Velocities for the right-hand side's R e: each member's e = E^.arm in column 0, none in 1.
struct StrainOffsetVelocities {
  const Vec3* arm;
  __device__ Vec6 operator()(std::size_t p, int column) const {
    return column == 0 ? Vec6{strainTimes(rows::loadConstant(arm + p)), {}} : Vec6{};
  }
};

// y = Pi^T (add + R_FU v) per body, v the members' velocities (Pi x read through the bodies, or
// e), `add` a sphere vector or null. A body's two members are two rows of kRowLanes lanes each,
// consecutive lanes of one warp: the second member's row comes to the first's lane 0 by a
// shuffle, and that lane sums the wrench in member order (as the CPU's reduceBodies). One launch
// for what was expand, apply and reduce, with no sphere vector in between.
template <class Velocities>
__global__ void projectedRowsKernel(std::size_t lanes, ParticleView pt, PairView pv, OperatorView hv,
                                    LeesEdwardsBox box, PhysicsParameters prm, BodyView bv,
                                    Velocities v, const double* add, double* y, const int* active) {
  if (active != nullptr && *active == 0) return;  // uniform over the grid
  // No early return before the shuffles: every lane of the warp takes part.
  constexpr unsigned kBodyLanes = 2 * rows::kRowLanes;
  const std::size_t idx = threadIndex(), b = idx / kBodyLanes;
  const unsigned lane = static_cast<unsigned>(idx % kBodyLanes);
  const int m = idx >= lanes ? -1 : lane >= rows::kRowLanes ? bv.second[b] : bv.first[b];
  const rows::RowResult row = rows::resistanceRowOf(m >= 0, m >= 0 ? unsigned(m) : 0u,
                                                    lane % rows::kRowLanes, pt, pv, hv, box, prm, v);
  Vec6 other[2];
  for (int c = 0; c < 2; ++c) {
    other[c].lin = shuffleDown(row.y[c].lin);
    other[c].ang = shuffleDown(row.y[c].ang);
  }
  if (lane != 0 || m < 0) return;
  const int second = bv.second[b];
  for (int c = 0; c < 2; ++c) {
    Vec6 total{};
    addMemberWrench(total, plus(row.y[c], add, m, c), bv.arm[m]);
    if (second >= 0) addMemberWrench(total, plus(other[c], add, second, c), bv.arm[second]);
    storeVec6(y, b, c, total);
  }
}

// Per body: the projected sum of its members' 6x6 diagonal blocks (hv without the bond
// dashpots, as the CPU), inverted (block Jacobi) or its inverse diagonal (Jacobi).
__global__ void bodyPreconditionerKernel(std::size_t count, ParticleView pt, PairView pv,
                                         OperatorView hv, LeesEdwardsBox box, PhysicsParameters prm,
                                         BodyView bv, double* out) {
  const std::size_t b = threadIndex();
  if (b >= count) return;
  double block[36] = {0}, member[36];
  const int members[2] = {bv.first[b], bv.second[b]};
  for (int p : members) {
    if (p < 0) continue;
    rows::diagonalBlock(std::size_t(p), pt, pv, hv, box, prm, member);
    addProjectedBlock(member, bv.arm[p], block);
  }
  rows::invertBlock(prm.blockJacobi, block, out + b * (prm.blockJacobi ? 36 : 6));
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

// V = gamma_dot X0 + X1 of each sphere from its body's (U, Omega) and its arm, Pi X - e in the
// rate-proportional column: what expandKernel then currentVelocityKernel give, in one pass.
__global__ void memberCurrentVelocityKernel(std::size_t n, BodyView bv, const double* X,
                                            double gammaDot, Vec6* V) {
  const std::size_t p = threadIndex();
  if (p >= n) return;
  const int b = bv.of[p];
  V[p] = velocityOf(gammaDot, memberVelocity(loadVec6(X, b, 0), bv.arm[p], true),
                    memberVelocity(loadVec6(X, b, 1), bv.arm[p], false));
}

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

void memberCurrentVelocity(std::size_t n, const BodyView& bv, const double* X, double gammaDot,
                           Vec6* V, cudaStream_t stream) {
  DENSUS_LAUNCH(memberCurrentVelocityKernel, n, stream, bv, X, gammaDot, V);
}

void applyProjected(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                    const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                    const double* x, double* y, cudaStream_t stream, const int* active) {
  const rows::MemberVelocities v{x, bv.of, bv.arm};
  DENSUS_LAUNCH(projectedRowsKernel<rows::MemberVelocities>, bv.count * 2 * rows::kRowLanes, stream,
                pt, pv, hv, box, prm, bv, v, static_cast<const double*>(nullptr), y, active);
}

void projectedStrainRhs(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                        const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                        const double* sphereRhs, double* B, cudaStream_t stream) {
  DENSUS_LAUNCH(projectedRowsKernel<StrainOffsetVelocities>, bv.count * 2 * rows::kRowLanes, stream,
                pt, pv, hv, box, prm, bv, StrainOffsetVelocities{bv.arm}, sphereRhs, B,
                static_cast<const int*>(nullptr));
}

void bodyPreconditioner(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                        const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                        double* out, cudaStream_t stream) {
  DENSUS_LAUNCH(bodyPreconditionerKernel, bv.count, stream, pt, pv, hv, box, prm, bv, out);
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
