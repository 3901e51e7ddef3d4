#pragma once
// Host-side launchers of the CUDA backend's kernels, grouped by the file that defines them.
// Each launcher mirrors one loop of src/backends/cpu (named in its comment) and is asynchronous on
// ws.stream / `stream` unless it returns a value computed on the device.
#include <array>
#include <cstddef>
#include <cstdint>

#include "core/cg_control.hpp"
#include "physics/pair_stress.hpp"
#include "device_model.cuh"
#include "device_support.cuh"

namespace densus::cuda {

using detail::DeviceBuffer;
using detail::Workspace;

// ---------------------------------------------------------------------------------------------
// neighbour_search.cu

struct NeighbourScratch {
  DeviceBuffer<int> cell, cellSorted, cellStart;
  DeviceBuffer<std::uint32_t> order, members, count, jSorted, kIndex, kSorted, jStart;
};

// core/pair_search.cpp buildPairList (cell list, or brute force under 3 cells a side): all pairs i < j,
// not partners, with |r_ij| < (a_i + a_j)(1 + hRange/2) + skin, sorted by (i, j). start has n + 1
// entries: particle i's pairs (as the first index) are [start[i], start[i+1]). Throws like the CPU
// when the box is too small for the range.
void buildPairList(const Vec3* position, const double* radius, const int* partner, std::size_t n,
                   const LeesEdwardsBox& box, double hRange, double skin, double maxRadius,
                   NeighbourScratch& scratch, DeviceBuffer<std::uint32_t>& pairI,
                   DeviceBuffer<std::uint32_t>& pairJ, DeviceBuffer<std::uint32_t>& start,
                   Workspace& ws);

// cpu_backend.cpp rebuildPairList, history merge: each new pair looks its key (i, j) up in the
// old sorted list and keeps InContact | Sticking and the stretch (stretch pointers null without
// friction). flags must be zeroed by the caller.
void mergeContactHistory(const std::uint32_t* freshI, const std::uint32_t* freshJ, std::size_t count,
                         const std::uint32_t* oldI, const std::uint32_t* oldJ,
                         const std::uint8_t* oldFlags, const Vec3* oldStretch, std::size_t oldCount,
                         std::uint8_t* flags, Vec3* stretch, cudaStream_t stream);

// cpu_backend.cpp rebuildPairList, rowStart_/rowPairs_ (n + 1 and 2 * count entries).
void buildVerletRows(const std::uint32_t* pairI, const std::uint32_t* pairJ,
                     const std::uint32_t* start, std::size_t count, std::size_t n,
                     NeighbourScratch& scratch, DeviceBuffer<std::uint32_t>& rowStart,
                     DeviceBuffer<std::uint32_t>& rowPairs, Workspace& ws);

// ---------------------------------------------------------------------------------------------
// pair_kernels.cu

// computeGeometry: separation (minimum image) and reduced gap of every pair.
void computeGeometry(const ParticleView& pt, const LeesEdwardsBox& box, const std::uint32_t* pairI,
                     const std::uint32_t* pairJ, std::size_t count, Vec3* separation, double* gap,
                     cudaStream_t stream);

// updateContacts: contact creation/destruction, projection and Coulomb, then the effect flags.
void updateContacts(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                    bool friction, std::uint8_t* flags, Vec3* stretch, cudaStream_t stream,
                    Vec3* rollStretch = nullptr);

struct OperatorScratch {
  DeviceBuffer<std::uint32_t> mark, blockOf, rowCount;
};
struct OperatorCounts {
  std::size_t blocks = 0, lubricated = 0, contacts = 0;
};
// buildOperatorRows: the pairs with Lubricated | InContact in pair order (one block each) and the
// per-particle rows over them (CPU's operatorPairs_, operatorStart_, operatorRows_).
OperatorCounts buildOperatorRows(const PairView& pv, std::size_t n, OperatorScratch& scratch,
                           DeviceBuffer<std::uint32_t>& operatorPairs,
                           DeviceBuffer<std::uint32_t>& operatorStart,
                           DeviceBuffer<OperatorEntry>& operatorRows, Workspace& ws);

PairStatistics pairStatistics(const PairView& pv, double mu, Workspace& ws);

// computeRhs passes: each adds one effect's rows to B (column 0 and column 1), particle by
// particle in Verlet-row order.
void rhsLubrication(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                    double* B, cudaStream_t stream);
void rhsContact(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm, double* B,
                cudaStream_t stream);
void rhsRepulsion(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                  double* B, cudaStream_t stream);
void rhsRolling(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                double* B, cudaStream_t stream);
void rhsCohesion(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                 double* B, cudaStream_t stream);

// Pair stresslet sums of stresslets(), not yet divided by the volume.
// One pair's stresslet contributions, the shared assembly of core/pair_stress.hpp.
using StressSums = PairStress;
StressSums stressletSums(const ParticleView& pt, const PairView& pv, const PhysicsParameters& prm,
                         const double* X, Workspace& ws);

// currentVelocity: V = gammaDot X0 + X1 per particle.
void currentVelocity(std::size_t n, const double* X, double gammaDot, Vec6* V, cudaStream_t stream);

// maxVelocity over particles and pairs, with V from currentVelocity.
double maxVelocity(const ParticleView& pt, const PairView& pv, const Vec6* V, double gammaDot,
                   double range, bool friction, Workspace& ws, bool rolls = false);

// advanceSprings: the sliding velocity of every contact (zero for other pairs).
void slidingRates(const ParticleView& pt, const PairView& pv, const Vec6* V, double gammaDot,
                  Vec3* rate, cudaStream_t stream);
// The rolling velocity of every contact (zero for other pairs), rolling resistance only.
void rollingRates(const ParticleView& pt, const PairView& pv, const Vec6* V, Vec3* rate,
                  cudaStream_t stream);
// correctorMove's Heun update of the rolling stretches; runs before correctorContacts restores
// the flags (the current flags say whether the contact held at the predictor geometry).
void correctorRolling(std::size_t count, const std::uint8_t* flags, const std::uint8_t* savedFlags,
                      const Vec3* savedStretch, const Vec3* ratePredictor, const Vec3* rateCorrector,
                      double dt, Vec3* stretch, cudaStream_t stream);

// predictorMove: displacement U^- dt (affine part from the saved y) and the wrapped position.
void predictorParticles(std::size_t n, const Vec6* V, const Vec3* savedPosition, double gammaDot,
                        double dt, const LeesEdwardsBox& box, Vec3* displacement, Vec3* position,
                        cudaStream_t stream);
// predictorMove: xi = xi_saved + dt rate for contacts.
void predictorStretch(std::size_t count, const std::uint8_t* flags, const Vec3* savedStretch,
                      const Vec3* rate, double dt, Vec3* stretch, cudaStream_t stream);
// correctorMove: flags restored from the step's start, Heun update of the saved stretches.
void correctorContacts(std::size_t count, std::uint8_t* flags, const std::uint8_t* savedFlags,
                       bool friction, const Vec3* savedStretch, const Vec3* ratePredictor,
                       const Vec3* rateCorrector, double dt, Vec3* stretch, cudaStream_t stream);
// correctorMove: positions from the saved ones by the mean displacement; displacement since the
// last list build.
void correctorParticles(std::size_t n, const Vec6* V, const Vec6* velocityPredictor,
                        const Vec3* savedPosition, const Vec3* displacementPredictor,
                        double gammaDot, double dt, const LeesEdwardsBox& box, Vec3* position,
                        Vec3* displacementSinceBuild, cudaStream_t stream);

// updatePairs: max over particles of |displacement since the build|.
double maxNorm(const Vec3* v, std::size_t n, Workspace& ws);

// ---------------------------------------------------------------------------------------------
// operator_kernels.cu

// prepareOperator, stored mode: one PairResistance per operator pair, into blocksF (single
// precision) when that is given, else into blocks.
void computeBlocks(const ParticleView& pt, const PairView& pv, const LeesEdwardsBox& box,
                   const PhysicsParameters& prm, const std::uint32_t* operatorPairs, std::size_t count,
                   lubrication::PairResistance* blocks, PairResistanceF* blocksF,
                   cudaStream_t stream);
// prepareOperator: the inverse 6x6 diagonal block (36 values) or the inverse diagonal (6).
void computePreconditioner(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                           const LeesEdwardsBox& box, const PhysicsParameters& prm, double* out,
                           cudaStream_t stream);
// applyResistance: y = R_FU x, both columns.
void applyResistance(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                     const LeesEdwardsBox& box, const PhysicsParameters& prm, const double* x,
                     double* y, cudaStream_t stream);
// applyPreconditioner: z = M^-1 r.
void applyPreconditioner(std::size_t n, bool blockJacobi, const double* M, const double* r, double* z,
                         cudaStream_t stream);

// dimer_bond_kernels.cu (cpu/dimer_bonds.cpp)
void bondGeometry(const ParticleView& pt, const LeesEdwardsBox& box, const BondView& bv,
                  Vec3* vector, cudaStream_t stream);
void bondRhs(const BondView& bv, const PhysicsParameters& prm, bool dashpots, double* B,
             cudaStream_t stream);
void bondRates(const BondView& bv, const Vec6* V, double gammaDot, Vec3* rateT, Vec3* rateA,
               cudaStream_t stream);
void bondPredictorStretch(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                          const Vec3* rateT, const Vec3* rateA, double dt, Vec3* xiT, Vec3* xiA,
                          cudaStream_t stream);
void bondCorrectorStretch(std::size_t count, const Vec3* savedT, const Vec3* savedA,
                          const Vec3* rateT0, const Vec3* rateA0, const Vec3* rateT1,
                          const Vec3* rateA1, double dt, Vec3* xiT, Vec3* xiA,
                          cudaStream_t stream);
double bondMaxVelocity(const BondView& bv, const Vec6* V, double gammaDot, Workspace& ws);
double bondMaxStretch(const BondView& bv, Workspace& ws);
// (prop, indep) bond virial sums, not yet divided by the volume.
std::array<Sym3, 2> bondVirials(const BondView& bv, const PhysicsParameters& prm, bool dashpots,
                                const double* X, Workspace& ws);

PerColumn dotColumns(std::size_t n, const double* a, const double* b, Workspace& ws);
void scaleColumns(std::size_t n, double* v, const PerColumn& factor, cudaStream_t stream);
void subtract(std::size_t n, const double* b, const double* q, double* r, cudaStream_t stream);
// X += alpha P, R -= alpha Q (per column).
void advanceIterate(std::size_t n, const PerColumn& alpha, const double* P, const double* Q, double* X,
                    double* R, cudaStream_t stream);
// (R.Z, R.R) per column.
std::array<PerColumn, 2> residualNorms(std::size_t n, const double* R, const double* Z, Workspace& ws);
// P = Z + beta P.
void updateDirection(std::size_t n, const PerColumn& beta, const double* Z, double* P,
                     cudaStream_t stream);

// Rigid bodies (rigid_body_kernels.cu): a body's members are first[b] and second[b] (-1 for a
// free sphere), arm[p] = r_p - r_c (0 for a free sphere).
struct BodyView {
  std::size_t count = 0;
  const int* first = nullptr;
  const int* second = nullptr;
  const Vec3* arm = nullptr;
  const int* of = nullptr;  // per sphere: its body
};
// With rigid bodies the CG's operator is Pi^T R_FU Pi on the bodies' (U, Omega) (applyProjected).
struct BodyProjection {
  BodyView bodies;
};

// The CG's control state (core/cg_control.hpp) lives on the device during a kernel-loop or
// cluster solve, so that an iteration needs no host round trip.
struct CgVectors {
  double *X, *R, *Z, *P, *Q;
  double* history;  // 2 values (relative residual per column) per iteration, maxIterations + 1
};
// One iteration of conjugate_gradient.cpp's loop with the same kernels and reductions, so that
// X, the residual history and the failure are bitwise the host-driven ones. `projection` (rigid
// bodies; null for particles): the unknowns are the bodies and the operator the projected one.
void cgIteration(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                 const LeesEdwardsBox& box, const PhysicsParameters& prm, const double* M,
                 const CgVectors& v, CgControl* control, Workspace& ws,
                 const BodyProjection* projection = nullptr);
// Grows the CUB scratch to what cgIteration's reductions need for n unknowns (at most), so that
// the iteration allocates nothing (a CUDA graph captures the scratch pointer).
void reserveCgWorkspace(std::size_t n, Workspace& ws);

// ---------------------------------------------------------------------------------------------
// rigid_body_kernels.cu (cpu/rigid_bodies.cpp): one thread per body (BodyView above).

// bodyGeometry: the arms of the members from the current positions.
void bodyArms(const BodyView& bv, const Vec3* position, const LeesEdwardsBox& box, Vec3* arm,
              cudaStream_t stream);
// Pi X: members' velocities from their bodies' (both columns), the strain offset -E^.arm in
// column 0 when strainOffset. With `active` (the device CG loop's flag) a no-op once it is 0.
void expandBodies(const BodyView& bv, const double* body, bool strainOffset, double* sphere,
                  cudaStream_t stream, const int* active = nullptr);
// currentVelocity with rigid bodies: each of the n spheres' V = gamma_dot X0 + X1 from its body's
// (U, Omega) (the strain offset -E^.arm in column 0), without the expanded sphere vector.
void memberCurrentVelocity(std::size_t n, const BodyView& bv, const double* X, double gammaDot,
                           Vec6* V, cudaStream_t stream);
// y = Pi^T R_FU Pi x on the bodies' (U, Omega), both columns, in one launch: each member's row
// reads its velocity through its body's, and a body sums its members' forces and torques. With
// `active` (the device CG loop's flag) a no-op once it is 0.
void applyProjected(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                    const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                    const double* x, double* y, cudaStream_t stream, const int* active = nullptr);
// The bodies' right-hand side Pi^T (B + R_FU e) from the members' B (sphereRhs), e = E^.arm in
// column 0, in one launch.
void projectedStrainRhs(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                        const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                        const double* sphereRhs, double* B, cudaStream_t stream);
// The bodies' preconditioner: the projected sum of the members' 6x6 diagonal blocks of hv,
// inverted (block Jacobi) or its inverse diagonal (Jacobi).
void bodyPreconditioner(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                        const LeesEdwardsBox& box, const PhysicsParameters& prm, const BodyView& bv,
                        double* out, cudaStream_t stream);
// (prop, indep) sums of the internal bond virials, from the first member's force balance
// f = (R V)_first - B_first per column; not yet divided by the volume.
std::array<Sym3, 2> rigidBondVirials(const BodyView& bv, const double* resistanceForce,
                                     const double* rhs, bool twice, Workspace& ws);
// The bodies' moves from the saved positions (saved box): predictor (stores the motion) or
// corrector (Heun with the stored predictor motion), exact rotations.
void moveBodies(const BodyView& bv, const double* X, const Vec3* savedPosition,
                const LeesEdwardsBox& savedBox, const LeesEdwardsBox& box, double gammaDot,
                double dt, bool predictor, Vec3* velocityPredictor, Vec3* spinPredictor,
                Vec3* position, cudaStream_t stream);

// ---------------------------------------------------------------------------------------------
// cluster_cg.cu

// conjugate_gradient.cpp's options as the one-launch solve reads them.
struct CgSetup {
  CgLimits limits;
  bool warmStart;
};
// Whether this device launches thread-block clusters (sm_90 and later).
bool clusterCgSupported();
// Threads per block (128, 256 or 512), the most blocks of a cluster (1 to 8) and the particles
// a block takes before another block joins.
struct ClusterShape {
  unsigned threads = 512, maxBlocks = 8;
  std::size_t particlesPerBlock = 128;
};
unsigned clusterCgBlocks(std::size_t n, const ClusterShape& shape);
// Dynamic shared memory of one block for n particles (or, `bodies` > 0, that many rigid bodies
// of n spheres), and whether the device can give it.
std::size_t clusterCgSharedBytes(std::size_t n, const ClusterShape& shape, std::size_t bodies = 0);
bool clusterCgFits(std::size_t n, const ClusterShape& shape, std::size_t bodies = 0);
// The whole CG solve (set-up and loop) in one launch on one thread-block cluster, for small
// systems: X, the residual history and *control (iterations, residuals, done, failure) as the
// kernel-per-step loop leaves them, to round-off (its sums run in another fixed order). R, Z and
// Q live in shared memory during the solve: their global arrays are scratch afterwards.
// `projection` (rigid bodies; null for particles): the unknowns are the bodies and the
// operator the projected one (the rows read the bodies' velocities);
// the blocks are as many as for the spheres, each with its share of the bodies.
void clusterConjugateGradient(const ParticleView& pt, const PairView& pv, const OperatorView& hv,
                              const LeesEdwardsBox& box, const PhysicsParameters& prm,
                              const double* M, const double* B, const CgVectors& v,
                              const CgSetup& setup, const ClusterShape& shape, CgControl* control,
                              cudaStream_t stream, const BodyProjection* projection = nullptr);

}  // namespace densus::cuda
