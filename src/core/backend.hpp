#pragma once
// The Backend interface: the only thing the time loop talks to (DESIGN.md). A backend owns the
// particle and pair arrays where it computes; the host state is synchronised only for output.
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "box.hpp"
#include "io/summary.hpp"
#include "observables.hpp"
#include "physics/contact.hpp"
#include "physics/dimer_bond.hpp"
#include "physics/repulsion.hpp"
#include "state.hpp"

namespace densus {

// Physics switched on by the scene, in code units. An effect that is off is never computed.
struct PhysicsParameters {
  bool lubrication = true, contact = true, repulsion = true;
  double delta = 1e-2;            // roughness
  double lubricationRange = 0.2;  // h_lub
  contact::ContactLaw contactLaw;
  repulsion::RepulsionLaw repulsionLaw;
  dimer::BondLaw bondLaw;         // dimer springs and dashpots (used when bonds are uploaded)
  bool dimerStressDoubleCount = false;  // compat (§8)
  bool rigidDimers = false;       // dimers move as rigid bodies (no bond springs)
  double skin = 0.4;              // Verlet skin
  bool stressletRotationUsesYM = false;
  bool dashpotTorqueFromForce = false;
  // "stored": pair blocks computed once per solve; "recompute": from the geometry at every apply.
  bool storedResistance = true;
  bool blockJacobi = true;
  bool mixedPrecision = false;    // CUDA: stored pair blocks in float, sums in double

  // Largest reduced gap at which any enabled effect acts: the interaction range of §2.5.
  double interactionRange() const {
    double h = 0;
    if (lubrication) h = lubricationRange;
    if (repulsion && repulsionLaw.cutoff > h) h = repulsionLaw.cutoff;
    return h;
  }
};

// The solver's work vectors: each holds two columns of 6N values, column 0 for the
// rate-proportional problem (gamma_dot = 1), column 1 for the rate-independent one (§9.1).
enum class SolverVector { X, B, R, Z, P, Q };
using Pair2 = std::array<double, 2>;

struct CgOptions;  // conjugate_gradient.hpp
struct CgResult;

struct PairStatistics {
  int pairs = 0, lubricated = 0, contacts = 0, frictional = 0, sliding = 0, repulsive = 0;
  double minGap = 0;  // smallest reduced gap over listed pairs (large if none)
  int bonds = 0;
  double maxBondStretch = 0;  // max | |r_ij| / s - 1 | over dimer bonds
};

// Stress of the two parts of the split, per effect, divided by V; prop is per unit gamma_dot.
struct StressSplit {
  StressByEffect prop, indep;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;

  // May be called again between steps with the same switches and new law parameters (a
  // protocol stage changes the stiffnesses with the applied stress).
  virtual void configure(const PhysicsParameters& parameters) = 0;
  virtual void upload(const SimulationState& state) = 0;
  // Positions, box, contact records and the last non-affine velocities.
  virtual void download(SimulationState& state) = 0;

  // Pairs and their geometry at the current positions: rebuilds the neighbour list when the
  // skin requires it, then classifies each pair and creates, destroys, projects and caps contacts.
  // No rebuild is allowed in the middle of a step (per-pair saved states refer to the list).
  virtual void updatePairs(bool allowRebuild) = 0;
  virtual PairStatistics pairStatistics() = 0;

  // Right-hand sides of §9.1 into B, then the stored pair blocks and the preconditioner.
  virtual void computeRhs() = 0;
  virtual void prepareOperator() = 0;

  // Vector operations of the Jacobi-preconditioned CG (conjugate_gradient.cpp drives them).
  virtual void applyResistance(SolverVector in, SolverVector out) = 0;  // out = R_FU in
  virtual Pair2 dot(SolverVector a, SolverVector b) = 0;
  virtual void zero(SolverVector v) = 0;
  virtual void scale(SolverVector v, const Pair2& factor) = 0;  // per column
  // R = B - Q; Z = M^-1 R; P = Z. Returns (R.Z) per column.
  virtual Pair2 startResidual() = 0;
  // X += alpha P; R -= alpha Q; Z = M^-1 R. Returns (R.Z) and (R.R) per column.
  virtual std::array<Pair2, 2> updateIterate(const Pair2& alpha) = 0;
  // P = Z + beta P.
  virtual void updateDirection(const Pair2& beta) = 0;
  // A device backend may run the whole CG loop on its device (no host round trip per iteration)
  // and return true; it must then give conjugate_gradient.cpp's result bitwise. The default
  // returns false: conjugate_gradient.cpp drives the operations above from the host.
  virtual bool runConjugateGradient(const CgOptions& options, CgResult& result) {
    (void)options;
    (void)result;
    return false;
  }

  // Stresslets of both parts from the current solution X (§9.2).
  virtual StressSplit stresslets() = 0;

  // With V = gamma_dot X0 + X1: the velocity bound of §10.2 (max over particles of |v|, over
  // interacting pairs of the total normal relative speed, over frictional contacts of |u_t|).
  virtual double maxVelocity(double gammaDot) = 0;

  // Predictor-corrector (§10.1), with V = gamma_dot X0 + X1 the current solution.
  // beginStep saves positions, shift and spring states. predictorMove moves from the saved state
  // by U^- dt and advances the stretches with their rates at the saved geometry. correctorMove
  // moves from the saved state by the average of both displacements and advances the saved
  // stretches with the average of both rates. shiftDisplacement is measured from the saved shift.
  virtual void beginStep() = 0;
  virtual void predictorMove(double gammaDot, double dt, double shiftDisplacement) = 0;
  virtual void correctorMove(double gammaDot, double dt, double shiftDisplacement) = 0;

  // Checkpoints (io/checkpoint.hpp). The solver's solution X (the CG warm start) in the state's
  // particle order, 12 values per particle (two columns of six; rigid bodies: the body's values
  // on each member). The default exports nothing, and setSolution of an empty vector leaves X as
  // upload set it (zero), so a resumed run then starts its first solve cold.
  virtual std::vector<double> solution() { return {}; }
  virtual void setSolution(const std::vector<double>& x) { (void)x; }
  // After a failed step: puts back the state saved by beginStep (positions, shift, contact and
  // bond states) with its pair geometry, so that download() gives the last good state. Returns
  // false if the backend cannot.
  virtual bool revertStep() { return false; }

  virtual const LeesEdwardsBox& box() const = 0;
  virtual RunSummary& counters() = 0;
};

}  // namespace densus
