#pragma once
// The reference backend: loops over particles and pairs on its own threads (work_team.hpp, as
// many as OpenMP's thread setting). Every per-particle sum is
// gathered by the particle itself in a fixed order, and every global sum is reduced over fixed
// blocks, so results do not depend on the number of threads.
#include <cstdint>
#include <vector>

#include "cell_list.hpp"
#include "work_team.hpp"
#include "core/backend.hpp"
#include "physics/lubrication.hpp"
#include "physics/pair_state.hpp"

namespace densus::cpu {

class CpuBackend final : public Backend {
 public:
  std::string name() const override { return "cpu"; }
  void configure(const PhysicsParameters& parameters) override;
  void upload(const SimulationState& state) override;
  void download(SimulationState& state) override;

  void updatePairs(bool allowRebuild) override;
  PairStatistics pairStatistics() override;
  void computeRhs() override;
  void prepareOperator() override;

  void applyResistance(SolverVector in, SolverVector out) override;
  PerColumn dot(SolverVector a, SolverVector b) override;
  void zero(SolverVector v) override;
  void scale(SolverVector v, const PerColumn& factor) override;
  PerColumn startResidual() override;
  std::array<PerColumn, 2> updateIterate(const PerColumn& alpha) override;
  void updateDirection(const PerColumn& beta) override;

  StressSplit stresslets() override;
  double maxVelocity(double gammaDot) override;

  void beginStep() override;
  void predictorMove(double gammaDot, double dt, double shiftDisplacement) override;
  void correctorMove(double gammaDot, double dt, double shiftDisplacement) override;

  std::vector<double> solution() override;
  void setSolution(const std::vector<double>& x) override;
  bool revertStep() override;

  std::size_t slot(std::size_t p) const override { return slot_[p]; }
  std::vector<double> readVector(SolverVector v) const override { return vectors_[static_cast<int>(v)]; }
  void writeVector(SolverVector v, const std::vector<double>& values) override;
  ListedPairs listedPairs() const override;

  const LeesEdwardsBox& box() const override { return box_; }
  RunSummary& counters() override { return counters_; }

  // For tests: the vectors are laid out particle by particle in the backend's own (spatial)
  // order, 2 columns of 6 values each; slot(p) is where the state's particle p is stored.
  std::vector<double>& vector(SolverVector v) { return vectors_[static_cast<int>(v)]; }
  const PairList& pairList() const { return pairs_; }

 private:
  struct OperatorEntry {   // one row entry of the compact operator: pair k seen from one side
    std::uint32_t pair;
    std::uint32_t block;  // index into blocks_ (stored mode)
    bool first;
  };

  // Tangential springs exist only with friction: frictionless contacts store no stretch.
  bool frictional() const { return params_.contact && params_.contactLaw.mu > 0; }
  Vec3 stretchOf(std::size_t k) const { return frictional() ? stretch_[k] : Vec3{}; }
  // Rolling springs exist only with rolling resistance on (mu_r > 0).
  bool rolls() const { return params_.rolling; }
  Vec3 rollingStretchOf(std::size_t k) const { return rolls() ? rollStretch_[k] : Vec3{}; }
  void computeSpatialOrder(const SimulationState& state);
  void rebuildPairList();
  void computeGeometry();
  void updateContacts();
  void buildOperatorRows();
  lubrication::PairResistance resistanceOf(std::uint32_t k) const;
  Vec6 particleVelocity(const std::vector<double>& v, std::size_t p, int column) const;
  Vec3 slidingVelocity(std::uint32_t k, const std::vector<Vec6>& V, double gammaDot) const;
  void advanceSprings(const std::vector<Vec6>& V, double gammaDot, std::vector<Vec3>& rate);
  void rollingRates(const std::vector<Vec6>& V, std::vector<Vec3>& rate) const;
  std::vector<Vec6> currentVelocity(double gammaDot);
  void applySpheres(const std::vector<double>& x, std::vector<double>& y) const;
  void buildBlocks();  // stored pair blocks of the current geometry, once per geometry
  void invertPreconditionerBlock(double* block, double* out) const;

  // Rigid dimers (rigid_bodies.cpp): the solver's unknowns are the bodies' (U, Omega).
  bool rigid() const { return params_.rigidDimers && dimers(); }
  void buildBodies();
  void bodyGeometry();
  void expandBodies(const std::vector<double>& body, std::vector<double>& sphere, bool strainOffset) const;
  void reduceBodies(const std::vector<double>& sphere, std::vector<double>& body) const;
  void bodyRhs();
  void bodyPreconditioner();
  void bodyBondStress(StressSplit& split);
  void moveBodies(double gammaDot, double dt, bool predictor);
  // z = M^-1 r on unknowns [begin, end).
  void precondition(const std::vector<double>& r, std::vector<double>& z, std::size_t begin, std::size_t end) const;
  // Dimer bonds (dimer_bonds.cpp): present only when the state has bonds.
  bool dimers() const { return !bonds_.empty(); }
  bool bondDashpots() const {
    return dimers() && (params_.bondLaw.gammaT > 0 || params_.bondLaw.gammaA > 0);
  }
  void bondGeometry();
  void bondRhs(std::vector<double>& B);
  Vec6 bondRow(std::size_t p, const std::vector<double>& x, int column) const;
  void addBondSelfBlock(std::size_t p, double* block) const;
  void bondStress(StressSplit& split) const;
  double bondMaxVelocity(const std::vector<Vec6>& V, double gammaDot) const;
  void bondRates(const std::vector<Vec6>& V, double gammaDot, std::vector<Vec3>& rateT,
                 std::vector<Vec3>& rateA) const;
  void tally(const char* phase, double seconds);
  void tallyEffect(const char* effect, double seconds);

  PhysicsParameters params_;
  std::size_t n_ = 0;
  LeesEdwardsBox box_, savedBox_;
  std::vector<std::uint32_t> order_, slot_;  // stored index -> state index, and back
  std::vector<Vec3> position_, savedPosition_;
  std::vector<double> radius_;
  std::vector<int> partner_;

  // Neighbour list and its per-pair geometry and state.
  PairList pairs_;
  std::vector<std::size_t> rowStart_;  // per particle: its Verlet pairs (CSR)
  std::vector<std::uint32_t> rowPairs_;  // pair index << 1 | (particle is j)
  std::vector<Vec3> separation_;         // r_ij (minimum image)
  std::vector<double> gap_;              // reduced gap h
  std::vector<std::uint8_t> flags_;
  std::vector<Vec3> displacementSinceBuild_;
  double strainSinceBuild_ = 0;
  bool listValid_ = false;

  // Contact history: flags with contacts on, stretches and their rates only with friction.
  std::vector<Vec3> stretch_, savedStretch_, ratePredictor_, rateCorrector_;
  std::vector<std::uint8_t> savedFlags_;
  // Rolling stretches, their saved copy and rates, only with rolling resistance.
  std::vector<Vec3> rollStretch_, savedRollStretch_, rollRatePredictor_, rollRateCorrector_;

  // Compact operator rows over lubricated pairs and contacts.
  std::vector<std::size_t> operatorStart_;
  std::vector<OperatorEntry> operatorRows_;
  std::vector<std::uint32_t> operatorPairs_;           // pair index per stored block
  std::vector<lubrication::PairResistance> blocks_;  // stored mode only
  bool blocksFresh_ = false;
  std::vector<double> preconditioner_;               // 36 (block) or 6 (diagonal) per particle

  // Dimer bonds, their geometry, saved states and rates (predictor, corrector).
  std::vector<DimerBond> bonds_, savedBonds_;
  std::vector<int> bondOf_;      // per particle: its bond or -1
  std::vector<Vec3> bondVector_;  // r_ij of each bond (minimum image)
  std::vector<Vec3> bondRateT_[2], bondRateA_[2];

  // Rigid bodies: members (second = -1 for a free sphere), arms r_p - r_c, sphere-space scratch.
  std::size_t unknowns_ = 0;  // particles, or bodies with rigid dimers
  std::vector<std::array<int, 2>> bodyMembers_;
  std::vector<Vec3> arm_, bodyVelocityPredictor_, bodySpinPredictor_;
  std::vector<double> sphereX_, sphereQ_, sphereRhs_, sphereBlocks_;

  std::vector<double> vectors_[6];
  // The threads of every loop: as many as OpenMP's setting for the calling thread (team() syncs).
  WorkTeam& team() const;
  mutable WorkTeam team_;
  std::vector<Vec6> velocityPredictor_;
  std::vector<Vec3> displacementPredictor_;
  std::vector<Vec6> lastVelocity_;
  double lastGammaDot_ = 0;

  RunSummary counters_;
};

}  // namespace densus::cpu
