#include "cpu_backend.hpp"

#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/backend_accounting.hpp"
#include "physics/dimer_bond_terms.hpp"
#include "physics/pair_state.hpp"
#include "physics/pair_stress.hpp"
#include "physics/pair_terms.hpp"
#include "physics/predictor_corrector.hpp"
#include "core/spatial_order.hpp"

namespace densus::cpu {
namespace {

constexpr std::size_t kStride = 12;  // two columns of six values per particle
constexpr std::size_t kBlock = 256;  // fixed reduction blocks: sums independent of threads

template <class T, class RangeSum>
T deterministicSum(WorkTeam& team, std::size_t n, RangeSum&& rangeSum) {
  std::vector<T> partial((n + kBlock - 1) / kBlock);
  team.forChunks(n, kBlock, [&](std::size_t begin, std::size_t end) { partial[begin / kBlock] = rangeSum(begin, end); });
  T total{};
  for (const T& t : partial) total += t;
  return total;
}

struct Sums2 {
  PerColumn a{0, 0}, b{0, 0};
  Sums2& operator+=(const Sums2& o) {
    for (int c = 0; c < 2; ++c) { a[c] += o.a[c]; b[c] += o.b[c]; }
    return *this;
  }
};

// Per-column sums over the 12 values of unknowns [begin, end): add(idx, c, sums).
template <class Add>
Sums2 blockSums(std::size_t begin, std::size_t end, Add&& add) {
  Sums2 t;
  for (std::size_t p = begin; p < end; ++p)
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 6; ++k) add(p * kStride + c * 6 + k, c, t);
  return t;
}

// The same over n unknowns in fixed blocks.
template <class Add>
Sums2 columnSums(WorkTeam& team, std::size_t n, Add&& add) {
  return deterministicSum<Sums2>(team, n, [&](std::size_t begin, std::size_t end) { return blockSums(begin, end, add); });
}

void store(std::vector<double>& v, std::size_t p, int column, const Vec6& x) {
  double* d = v.data() + p * kStride + column * 6;
  d[0] = x.lin.x; d[1] = x.lin.y; d[2] = x.lin.z; d[3] = x.ang.x; d[4] = x.ang.y; d[5] = x.ang.z;
}

class Timer {
 public:
  Timer() : start_(omp_get_wtime()) {}
  double seconds() const { return omp_get_wtime() - start_; }
 private:
  double start_;
};

}  // namespace

void CpuBackend::configure(const PhysicsParameters& parameters) {
  // The CPU is the double-precision reference; the scene rejects solver.precision = "mixed" here.
  if (parameters.mixedPrecision)
    throw std::invalid_argument("CpuBackend: mixed precision is a CUDA option (solver.precision)");
  params_ = parameters;
  blocksFresh_ = false;  // the blocks depend on the laws (contact dashpots)
}

WorkTeam& CpuBackend::team() const {
  team_.setThreads(omp_get_max_threads());
  return team_;
}

void CpuBackend::computeSpatialOrder(const SimulationState& state) {
  order_ = spatialOrder(state.position, state.box.L);
  slot_.resize(n_);
  for (std::size_t p = 0; p < n_; ++p) slot_[order_[p]] = static_cast<std::uint32_t>(p);
}

void CpuBackend::upload(const SimulationState& state) {
  n_ = state.size();
  computeSpatialOrder(state);
  position_.resize(n_);
  radius_.resize(n_);
  partner_.assign(n_, -1);
  lastVelocity_.assign(n_, Vec6{});
  for (std::size_t p = 0; p < n_; ++p) {
    const std::uint32_t e = order_[p];
    position_[p] = state.position[e];
    radius_[p] = state.radius[e];
    if (!state.partner.empty() && state.partner[e] >= 0) partner_[p] = static_cast<int>(slot_[state.partner[e]]);
    if (state.velocity.size() == n_) lastVelocity_[p] = state.velocity[e];
  }
  box_ = state.box;
  // The uploaded contacts become the "old" list that the first rebuild merges from. A pair whose
  // order flips gets the opposite stretch (n and u_t change sign with the order).
  pairs_ = PairList{};
  flags_.clear();
  stretch_.clear();
  rollStretch_.clear();
  if (params_.contact) {
    for (const ContactRecord& c : renumberContacts(state.contacts, slot_)) {
      pairs_.i.push_back(c.i);
      pairs_.j.push_back(c.j);
      flags_.push_back(InContact | (c.sticking ? Sticking : 0));
      if (frictional()) stretch_.push_back(c.xi);
      if (rolls()) rollStretch_.push_back(c.xiRoll);
    }
  }
  // Bonds keep their orientation (i -> j), so their stretches need no change.
  bonds_ = state.bonds;
  for (DimerBond& b : bonds_) {
    b.i = slot_[b.i];
    b.j = slot_[b.j];
  }
  bondOf_.clear();
  if (!bonds_.empty()) {
    bondOf_.assign(n_, -1);
    for (std::size_t b = 0; b < bonds_.size(); ++b)
      bondOf_[bonds_[b].i] = bondOf_[bonds_[b].j] = static_cast<int>(b);
  }
  recordBondStorage(counters_, bonds_.size(), n_);
  buildBodies();
  for (auto& v : vectors_) v.assign(unknowns_ * kStride, 0.0);
  listValid_ = false;
}

void CpuBackend::download(SimulationState& state) {
  state.position.resize(n_);
  state.velocity.resize(n_);
  for (std::size_t p = 0; p < n_; ++p) {
    state.position[order_[p]] = position_[p];
    state.velocity[order_[p]] = lastVelocity_[p];
  }
  state.box = box_;
  state.bonds = bonds_;
  for (DimerBond& b : state.bonds) {
    b.i = order_[b.i];
    b.j = order_[b.j];
  }
  state.contacts.clear();
  if (!params_.contact) return;
  std::vector<ContactRecord> stored;
  for (std::size_t k = 0; k < pairs_.size(); ++k)
    if (flags_[k] & InContact)
      stored.push_back({pairs_.i[k], pairs_.j[k], stretchOf(k), (flags_[k] & Sticking) != 0,
                        rollingStretchOf(k)});
  state.contacts = renumberContacts(std::move(stored), order_);
}

void CpuBackend::tally(const char* phase, double seconds) {
  PhaseCounter& c = counters_.phases[phase];
  ++c.calls;
  c.seconds += seconds;
}

void CpuBackend::tallyEffect(const char* effect, double seconds) {
  PhaseCounter& c = counters_.effects[effect];
  ++c.calls;
  c.seconds += seconds;
}

// ---------------------------------------------------------------------------------------------
// Pairs

void CpuBackend::rebuildPairList() {
  Timer timer;
  PairList fresh = buildPairList(position_, radius_, partner_, box_, params_.interactionRange(), params_.skin,
                                 [this](std::size_t n, const std::function<void(std::size_t)>& row) {
                                   team().parallelFor(n, row);
                                 });
  std::vector<std::uint8_t> flags(fresh.size(), 0);
  std::vector<Vec3> stretch(frictional() ? fresh.size() : 0);
  std::vector<Vec3> rollStretch(rolls() ? fresh.size() : 0);
  // Contact history survives the rebuild: merge on the sorted key (i, j).
  if (params_.contact) {
    std::size_t o = 0;
    for (std::size_t k = 0; k < fresh.size(); ++k) {
      const auto key = [](std::uint32_t i, std::uint32_t j) {
        return (static_cast<std::uint64_t>(i) << 32) | j;
      };
      const std::uint64_t want = key(fresh.i[k], fresh.j[k]);
      while (o < pairs_.size() && key(pairs_.i[o], pairs_.j[o]) < want) ++o;
      if (o < pairs_.size() && key(pairs_.i[o], pairs_.j[o]) == want) {
        flags[k] = flags_[o] & (InContact | Sticking);
        if (frictional()) stretch[k] = stretch_[o];
        if (rolls()) rollStretch[k] = rollStretch_[o];
      }
    }
  }
  pairs_ = std::move(fresh);
  flags_ = std::move(flags);
  stretch_ = std::move(stretch);
  rollStretch_ = std::move(rollStretch);
  separation_.assign(pairs_.size(), Vec3{});
  gap_.assign(pairs_.size(), 0.0);
  if (frictional()) {
    ratePredictor_.assign(pairs_.size(), Vec3{});
    rateCorrector_.assign(pairs_.size(), Vec3{});
  }
  if (rolls()) {
    rollRatePredictor_.assign(pairs_.size(), Vec3{});
    rollRateCorrector_.assign(pairs_.size(), Vec3{});
  }

  rowStart_.assign(n_ + 1, 0);
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    ++rowStart_[pairs_.i[k] + 1];
    ++rowStart_[pairs_.j[k] + 1];
  }
  for (std::size_t p = 0; p < n_; ++p) rowStart_[p + 1] += rowStart_[p];
  rowPairs_.resize(rowStart_[n_]);
  std::vector<std::size_t> fill(rowStart_.begin(), rowStart_.end() - 1);
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    rowPairs_[fill[pairs_.i[k]]++] = static_cast<std::uint32_t>(k << 1);
    rowPairs_[fill[pairs_.j[k]]++] = static_cast<std::uint32_t>(k << 1 | 1);
  }
  displacementSinceBuild_.assign(n_, Vec3{});
  strainSinceBuild_ = 0;
  listValid_ = true;
  tally("neighbour_search", timer.seconds());
}

void CpuBackend::computeGeometry() {
  const auto count = static_cast<std::ptrdiff_t>(pairs_.size());
  team().parallelFor(count, [&](std::ptrdiff_t k) {
    const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
    const Vec3 d = box_.minimumImage(position_[j] - position_[i]);
    separation_[k] = d;
    gap_[k] = reducedGap(norm(d), radius_[i], radius_[j]);
  });
}

void CpuBackend::updateContacts() {
  Timer timer;
  const auto count = static_cast<std::ptrdiff_t>(pairs_.size());
  const bool friction = frictional();
  const bool roll = rolls();
  team().parallelFor(count, [&](std::ptrdiff_t k) {
    Vec3 none;
    Vec3& stretch = friction ? stretch_[k] : none;
    flags_[k] = updatePairState(params_, friction, radius_[pairs_.i[k]], radius_[pairs_.j[k]],
                                separation_[k], gap_[k], flags_[k], stretch,
                                roll ? &rollStretch_[k] : nullptr);
  });
  if (friction) tallyEffect("friction", timer.seconds());
}

void CpuBackend::buildOperatorRows() {
  operatorPairs_.clear();
  std::vector<std::uint32_t> blockOf(pairs_.size(), 0);
  for (std::size_t k = 0; k < pairs_.size(); ++k)
    if (inOperator(flags_[k])) {
      blockOf[k] = static_cast<std::uint32_t>(operatorPairs_.size());
      operatorPairs_.push_back(static_cast<std::uint32_t>(k));
    }
  operatorStart_.assign(n_ + 1, 0);
  for (std::uint32_t k : operatorPairs_) {
    ++operatorStart_[pairs_.i[k] + 1];
    ++operatorStart_[pairs_.j[k] + 1];
  }
  for (std::size_t p = 0; p < n_; ++p) operatorStart_[p + 1] += operatorStart_[p];
  operatorRows_.resize(operatorStart_[n_]);
  std::vector<std::size_t> fill(operatorStart_.begin(), operatorStart_.end() - 1);
  for (std::uint32_t k : operatorPairs_) {
    operatorRows_[fill[pairs_.i[k]]++] = {k, blockOf[k], true};
    operatorRows_[fill[pairs_.j[k]]++] = {k, blockOf[k], false};
  }
}

void CpuBackend::updatePairs(bool allowRebuild) {
  bool rebuild = !listValid_;
  if (!rebuild && allowRebuild) {
    double maxDisplacement = 0;
    for (const Vec3& d : displacementSinceBuild_) maxDisplacement = std::max(maxDisplacement, norm(d));
    const double amax = n_ ? *std::max_element(radius_.begin(), radius_.end()) : 1.0;
    rebuild = verletListExpired(maxDisplacement, strainSinceBuild_, amax, params_.interactionRange(),
                                params_.skin);
  }
  if (rebuild) rebuildPairList();
  Timer timer;
  computeGeometry();
  blocksFresh_ = false;
  if (dimers()) bondGeometry();
  if (rigid()) bodyGeometry();
  updateContacts();
  buildOperatorRows();
  tally("pair_geometry", timer.seconds());
}

PairStatistics CpuBackend::pairStatistics() {
  PairCounts c;
  c.minGap = std::numeric_limits<double>::infinity();
  const bool friction = params_.contactLaw.mu > 0;
  for (std::size_t k = 0; k < pairs_.size(); ++k) c = combine(c, countPair(flags_[k], gap_[k], friction));
  PairStatistics s = densus::pairStatistics(c);
  s.bonds = static_cast<int>(bonds_.size());
  for (std::size_t b = 0; b < bonds_.size(); ++b)
    s.maxBondStretch = std::max(s.maxBondStretch, bondStretchDeviation(bondVector_[b], bonds_[b].rest));
  return s;
}

// ---------------------------------------------------------------------------------------------
// Right-hand sides (§9.1): column 0 = R_FE:E^ - R^C U^inf (gamma_dot = 1), column 1 = springs
// and repulsion. Each particle gathers its own rows; each effect is its own pass.

Vec6 CpuBackend::particleVelocity(const std::vector<double>& v, std::size_t p, int column) const {
  const double* d = v.data() + p * kStride + column * 6;
  return {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}};
}

void CpuBackend::computeRhs() {
  Timer timer;
  // Rigid dimers: the spheres' right-hand sides first, then projected on the bodies.
  std::vector<double>& B = rigid() ? sphereRhs_ : vectors_[static_cast<int>(SolverVector::B)];
  B.assign(n_ * kStride, 0.0);
  const auto n = static_cast<std::ptrdiff_t>(n_);

  // Each pass adds one effect's rows: `term(k, first)` returns both columns' terms on p.
  auto gather = [&](std::uint8_t flag, const char* effect, auto&& term) {
    Timer t;
    team().parallelFor(n, [&](std::ptrdiff_t p) {
      Vec6 c0 = particleVelocity(B, p, 0), c1 = particleVelocity(B, p, 1);
      for (std::size_t e = rowStart_[p]; e < rowStart_[p + 1]; ++e) {
        const std::uint32_t k = rowPairs_[e] >> 1;
        if (!(flags_[k] & flag)) continue;
        const ColumnTerms t = term(k, (rowPairs_[e] & 1) == 0);
        c0 += t.rate;
        c1 += t.indep;
      }
      store(B, p, 0, c0);
      store(B, p, 1, c1);
    });
    tallyEffect(effect, t.seconds());
  };
  auto radii = [&](std::uint32_t k) { return std::pair{radius_[pairs_.i[k]], radius_[pairs_.j[k]]}; };
  if (params_.lubrication)
    gather(Lubricated, "lubrication", [&](std::uint32_t k, bool first) {
      const auto [ai, aj] = radii(k);
      return lubricationRhs(params_, ai, aj, separation_[k], gap_[k], first);
    });
  if (params_.contact)
    gather(InContact, "contact", [&](std::uint32_t k, bool first) {
      const auto [ai, aj] = radii(k);
      return contactRhs(params_, ai, aj, separation_[k], gap_[k], stretchOf(k), first);
    });
  if (params_.repulsion)
    gather(Repulsive, "repulsion", [&](std::uint32_t k, bool first) {
      const auto [ai, aj] = radii(k);
      return repulsionRhs(params_, ai, aj, separation_[k], first);
    });
  if (rolls())
    gather(InContact, "rolling", [&](std::uint32_t k, bool first) {
      const auto [ai, aj] = radii(k);
      return rollingRhs(params_, ai, aj, separation_[k], rollStretch_[k], first);
    });
  if (params_.cohesion)
    gather(Cohesive, "cohesion", [&](std::uint32_t k, bool first) {
      const auto [ai, aj] = radii(k);
      return cohesionRhs(params_, ai, aj, separation_[k], first);
    });
  if (dimers() && !rigid()) {
    Timer t;
    bondRhs(B);
    tallyEffect("bond", t.seconds());
  }
  if (rigid()) {
    buildBlocks();  // R e^ needs the operator of this configuration
    bodyRhs();
  }
  tally("rhs", timer.seconds());
}

// ---------------------------------------------------------------------------------------------
// Resistance operator (§4.1): drag plus the pair blocks of lubricated pairs and contacts.

lubrication::PairResistance CpuBackend::resistanceOf(std::uint32_t k) const {
  const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
  return pairResistance(params_, flags_[k] & InContact, radius_[i], radius_[j],
                        box_.minimumImage(position_[j] - position_[i]));
}

void CpuBackend::buildBlocks() {
  if (blocksFresh_ || !params_.storedResistance) return;
  blocks_.resize(operatorPairs_.size());
  const auto count = static_cast<std::ptrdiff_t>(operatorPairs_.size());
  team().parallelFor(count, [&](std::ptrdiff_t b) { blocks_[b] = resistanceOf(operatorPairs_[b]); });
  blocksFresh_ = true;
}

void CpuBackend::prepareOperator() {
  Timer timer;
  const bool stored = params_.storedResistance;
  buildBlocks();
  const int per = params_.blockJacobi ? 36 : 6;
  preconditioner_.resize(unknowns_ * per);
  if (rigid()) sphereBlocks_.resize(n_ * 36);
  const auto n = static_cast<std::ptrdiff_t>(n_);
  team().parallelFor(n, [&](std::ptrdiff_t p) {
    double local[36] = {0};
    double* block = rigid() ? sphereBlocks_.data() + p * 36 : local;
    setDragBlock(radius_[p], block);
    for (std::size_t e = operatorStart_[p]; e < operatorStart_[p + 1]; ++e) {
      const OperatorEntry& h = operatorRows_[e];
      lubrication::addSelfBlock(stored ? blocks_[h.block] : resistanceOf(h.pair), h.first, block);
    }
    if (bondDashpots() && !rigid()) addBondSelfBlock(p, block);
    if (!rigid()) invertPreconditionerBlock(block, preconditioner_.data() + p * per);
  });
  if (rigid()) bodyPreconditioner();
  // Storage per effect (peak), for the summary.
  PairStorage storage;
  for (std::uint32_t k : operatorPairs_) (flags_[k] & InContact ? storage.contactBlocks : storage.lubricatedBlocks)++;
  storage.blockBytes = stored ? sizeof(lubrication::PairResistance) : 0;
  storage.contactStateBytes = static_cast<std::int64_t>(savedFlags_.capacity());
  storage.frictionBytes = static_cast<std::int64_t>(
      (stretch_.capacity() + savedStretch_.capacity() + ratePredictor_.capacity() + rateCorrector_.capacity()) *
      sizeof(Vec3));
  storage.rollingBytes = static_cast<std::int64_t>((rollStretch_.capacity() + savedRollStretch_.capacity() +
                                                    rollRatePredictor_.capacity() + rollRateCorrector_.capacity()) *
                                                   sizeof(Vec3));
  recordPairStorage(counters_, params_, frictional(), storage);
  tally("prepare_operator", timer.seconds());
}

void CpuBackend::invertPreconditionerBlock(double* block, double* out) const {
  if (params_.blockJacobi) {
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> M(block);
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> inverse(out);
    inverse = M.llt().solve(Eigen::Matrix<double, 6, 6>::Identity());
  } else {
    for (int c = 0; c < 6; ++c) out[c] = 1.0 / block[c * 7];
  }
}

void CpuBackend::applyResistance(SolverVector in, SolverVector out) {
  Timer timer;
  if (rigid()) {  // R projected on rigid motions: expand, apply, sum forces and torques
    expandBodies(vectors_[static_cast<int>(in)], sphereX_, false);
    applySpheres(sphereX_, sphereQ_);
    reduceBodies(sphereQ_, vectors_[static_cast<int>(out)]);
  } else {
    applySpheres(vectors_[static_cast<int>(in)], vectors_[static_cast<int>(out)]);
  }
  tally("resistance_apply", timer.seconds());
}

void CpuBackend::applySpheres(const std::vector<double>& x, std::vector<double>& y) const {
  y.resize(n_ * kStride);
  const bool stored = params_.storedResistance;
  const auto n = static_cast<std::ptrdiff_t>(n_);
  team().parallelFor(n, [&](std::ptrdiff_t p) {
    Vec6 y0 = dragRow(radius_[p], particleVelocity(x, p, 0));
    Vec6 y1 = dragRow(radius_[p], particleVelocity(x, p, 1));
    for (std::size_t e = operatorStart_[p]; e < operatorStart_[p + 1]; ++e) {
      const OperatorEntry& h = operatorRows_[e];
      const std::uint32_t i = pairs_.i[h.pair], j = pairs_.j[h.pair];
      const lubrication::PairResistance res = stored ? blocks_[h.block] : resistanceOf(h.pair);
      y0 += lubrication::applyRow(res, h.first, particleVelocity(x, i, 0), particleVelocity(x, j, 0));
      y1 += lubrication::applyRow(res, h.first, particleVelocity(x, i, 1), particleVelocity(x, j, 1));
    }
    if (bondDashpots()) {
      y0 += bondRow(p, x, 0);
      y1 += bondRow(p, x, 1);
    }
    store(y, p, 0, y0);
    store(y, p, 1, y1);
  });
}

void CpuBackend::precondition(const std::vector<double>& r, std::vector<double>& z, std::size_t begin,
                              std::size_t end) const {
  const bool block = params_.blockJacobi;
  for (std::size_t p = begin; p < end; ++p)
    for (int c = 0; c < 2; ++c) {
      const double* rp = r.data() + p * kStride + c * 6;
      double* zp = z.data() + p * kStride + c * 6;
      if (block) {
        const double* M = preconditioner_.data() + p * 36;
        for (int a = 0; a < 6; ++a) {
          double s = 0;
          for (int b = 0; b < 6; ++b) s += M[a * 6 + b] * rp[b];
          zp[a] = s;
        }
      } else {
        const double* d = preconditioner_.data() + p * 6;
        for (int a = 0; a < 6; ++a) zp[a] = d[a] * rp[a];
      }
    }
}

PerColumn CpuBackend::dot(SolverVector a, SolverVector b) {
  const std::vector<double>& x = vectors_[static_cast<int>(a)];
  const std::vector<double>& y = vectors_[static_cast<int>(b)];
  return columnSums(team(), unknowns_, [&](std::size_t idx, int c, Sums2& t) { t.a[c] += x[idx] * y[idx]; }).a;
}

void CpuBackend::zero(SolverVector v) {
  std::vector<double>& x = vectors_[static_cast<int>(v)];
  std::fill(x.begin(), x.end(), 0.0);
}

void CpuBackend::scale(SolverVector v, const PerColumn& factor) {
  std::vector<double>& x = vectors_[static_cast<int>(v)];
  for (std::size_t idx = 0; idx < x.size(); ++idx) x[idx] *= factor[(idx % kStride) / 6];
}

// The vector updates of a CG step are one pass over fixed blocks of unknowns (each block's
// update, preconditioning and partial sums together): one wait per step for the threads.
PerColumn CpuBackend::startResidual() {
  Timer timer;
  const auto& B = vector(SolverVector::B);
  const auto& Q = vector(SolverVector::Q);
  auto& R = vector(SolverVector::R);
  auto& Z = vector(SolverVector::Z);
  auto& P = vector(SolverVector::P);
  R.resize(B.size());
  Z.resize(B.size());
  P.resize(B.size());
  const Sums2 s = deterministicSum<Sums2>(team(), unknowns_, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin * kStride; k < end * kStride; ++k) R[k] = B[k] - Q[k];
    precondition(R, Z, begin, end);
    std::copy(Z.begin() + begin * kStride, Z.begin() + end * kStride, P.begin() + begin * kStride);
    return blockSums(begin, end, [&](std::size_t idx, int c, Sums2& t) { t.a[c] += R[idx] * Z[idx]; });
  });
  tally("cg_vector", timer.seconds());
  return s.a;
}

std::array<PerColumn, 2> CpuBackend::updateIterate(const PerColumn& alpha) {
  Timer timer;
  auto& X = vector(SolverVector::X);
  auto& R = vector(SolverVector::R);
  auto& Z = vector(SolverVector::Z);
  const auto& P = vector(SolverVector::P);
  const auto& Q = vector(SolverVector::Q);
  const Sums2 s = deterministicSum<Sums2>(team(), unknowns_, [&](std::size_t begin, std::size_t end) {
    for (std::size_t p = begin; p < end; ++p)
      for (int c = 0; c < 2; ++c)
        for (int k = 0; k < 6; ++k) {
          const std::size_t idx = p * kStride + c * 6 + k;
          X[idx] += alpha[c] * P[idx];
          R[idx] -= alpha[c] * Q[idx];
        }
    precondition(R, Z, begin, end);
    return blockSums(begin, end, [&](std::size_t idx, int c, Sums2& t) {
      t.a[c] += R[idx] * Z[idx];
      t.b[c] += R[idx] * R[idx];
    });
  });
  tally("cg_vector", timer.seconds());
  return {s.a, s.b};
}

void CpuBackend::updateDirection(const PerColumn& beta) {
  Timer timer;
  auto& P = vector(SolverVector::P);
  const auto& Z = vector(SolverVector::Z);
  const auto n = static_cast<std::ptrdiff_t>(unknowns_);
  team().parallelFor(n, [&](std::ptrdiff_t p) {
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 6; ++k) {
        const std::size_t idx = p * kStride + c * 6 + k;
        P[idx] = Z[idx] + beta[c] * P[idx];
      }
  });
  tally("cg_vector", timer.seconds());
}

// ---------------------------------------------------------------------------------------------
// Stresslets (§4.6, §8, §9.2), each pair once, reduced over fixed blocks of pairs.

StressSplit CpuBackend::stresslets() {
  Timer timer;
  if (rigid()) expandBodies(vector(SolverVector::X), sphereX_, true);
  const auto& X = rigid() ? sphereX_ : vector(SolverVector::X);
  const PairStress s = deterministicSum<PairStress>(team(), pairs_.size(), [&](std::size_t b, std::size_t e) {
    PairStress t;
    for (std::size_t k = b; k < e; ++k) {
      const std::uint8_t f = flags_[k];
      if (!interacts(f)) continue;
      const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
      t += pairStress(params_, f & Lubricated, f & InContact, f & Repulsive, radius_[i], radius_[j],
                      separation_[k], gap_[k], particleVelocity(X, i, 0), particleVelocity(X, j, 0),
                      particleVelocity(X, i, 1), particleVelocity(X, j, 1), stretchOf(k),
                      f & Cohesive);
    }
    return t;
  });
  StressSplit split = pairStressSplit(s, box_.L);
  if (dimers() && !rigid()) bondStress(split);
  if (rigid()) bodyBondStress(split);
  tally("stresslets", timer.seconds());
  return split;
}

// ---------------------------------------------------------------------------------------------
// Time stepping

std::vector<Vec6> CpuBackend::currentVelocity(double gammaDot) {
  if (rigid()) expandBodies(vectors_[static_cast<int>(SolverVector::X)], sphereX_, true);
  const auto& X = rigid() ? sphereX_ : vectors_[static_cast<int>(SolverVector::X)];
  std::vector<Vec6> V(n_);
  for (std::size_t p = 0; p < n_; ++p)
    V[p] = velocityOf(gammaDot, particleVelocity(X, p, 0), particleVelocity(X, p, 1));
  return V;
}

Vec3 CpuBackend::slidingVelocity(std::uint32_t k, const std::vector<Vec6>& V, double gammaDot) const {
  const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
  return contactSlidingVelocity(separation_[k], radius_[i], radius_[j], V[i], V[j], gammaDot);
}

double CpuBackend::maxVelocity(double gammaDot) {
  const std::vector<Vec6> V = currentVelocity(gammaDot);
  double vmax = 0;
  for (const Vec6& v : V) vmax = std::max(vmax, norm(v.lin));
  const double range = params_.interactionRange();
  const bool friction = frictional();
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
    vmax = std::max(vmax, pairSpeedBound(range, friction, flags_[k], gap_[k], separation_[k],
                                         radius_[i], radius_[j], V[i], V[j], gammaDot, rolls()));
  }
  if (dimers() && !rigid()) vmax = std::max(vmax, bondMaxVelocity(V, gammaDot));
  return vmax;
}

void CpuBackend::advanceSprings(const std::vector<Vec6>& V, double gammaDot, std::vector<Vec3>& rate) {
  for (std::size_t k = 0; k < pairs_.size(); ++k)
    rate[k] = (flags_[k] & InContact)
                  ? slidingVelocity(static_cast<std::uint32_t>(k), V, gammaDot)
                  : Vec3{};
}

void CpuBackend::rollingRates(const std::vector<Vec6>& V, std::vector<Vec3>& rate) const {
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    const std::uint32_t i = pairs_.i[k], j = pairs_.j[k];
    rate[k] = (flags_[k] & InContact)
                  ? contactRollingVelocity(separation_[k], radius_[i], radius_[j], V[i], V[j])
                  : Vec3{};
  }
}

void CpuBackend::beginStep() {
  savedPosition_ = position_;
  savedBox_ = box_;
  if (params_.contact) savedFlags_ = flags_;
  if (frictional()) savedStretch_ = stretch_;
  if (rolls()) savedRollStretch_ = rollStretch_;
  if (dimers()) savedBonds_ = bonds_;
}

void CpuBackend::predictorMove(double gammaDot, double dt, double shiftDisplacement) {
  Timer timer;
  velocityPredictor_ = currentVelocity(gammaDot);
  displacementPredictor_.resize(n_);
  for (std::size_t p = 0; p < n_; ++p)
    displacementPredictor_[p] = predictorDisplacement(velocityPredictor_[p], savedPosition_[p], gammaDot, dt);
  if (frictional()) {
    advanceSprings(velocityPredictor_, gammaDot, ratePredictor_);
    for (std::size_t k = 0; k < pairs_.size(); ++k)
      if (flags_[k] & InContact) stretch_[k] = predictorStretch(savedStretch_[k], ratePredictor_[k], dt);
  }
  if (rolls()) {
    rollingRates(velocityPredictor_, rollRatePredictor_);
    for (std::size_t k = 0; k < pairs_.size(); ++k)
      if (flags_[k] & InContact)
        rollStretch_[k] = predictorStretch(savedRollStretch_[k], rollRatePredictor_[k], dt);
  }
  if (dimers() && !rigid()) {
    bondRates(velocityPredictor_, gammaDot, bondRateT_[0], bondRateA_[0]);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      bonds_[b].xiT = predictorStretch(savedBonds_[b].xiT, bondRateT_[0][b], dt);
      bonds_[b].xiA = predictorStretch(savedBonds_[b].xiA, bondRateA_[0][b], dt);
    }
  }
  box_ = savedBox_;
  box_.advanceShift(shiftDisplacement);
  for (std::size_t p = 0; p < n_; ++p) position_[p] = box_.wrap(savedPosition_[p] + displacementPredictor_[p]);
  if (rigid()) moveBodies(gammaDot, dt, true);
  tally("move", timer.seconds());
}

void CpuBackend::correctorMove(double gammaDot, double dt, double shiftDisplacement) {
  Timer timer;
  const std::vector<Vec6> V = currentVelocity(gammaDot);
  if (frictional()) advanceSprings(V, gammaDot, rateCorrector_);
  if (rolls()) rollingRates(V, rollRateCorrector_);
  if (params_.contact) {
    for (std::size_t k = 0; k < pairs_.size(); ++k) {
      const bool atPredictor = flags_[k] & InContact;
      flags_[k] = savedFlags_[k];
      if (!(savedFlags_[k] & InContact)) continue;  // new contacts: next step
      if (frictional())
        stretch_[k] = correctorContactStretch(savedStretch_[k], ratePredictor_[k], rateCorrector_[k],
                                              atPredictor, dt);
      if (rolls())
        rollStretch_[k] = correctorContactStretch(savedRollStretch_[k], rollRatePredictor_[k],
                                                  rollRateCorrector_[k], atPredictor, dt);
    }
  }
  if (dimers() && !rigid()) {  // Heun: the average of the predictor and corrector rates (§10.1)
    bondRates(V, gammaDot, bondRateT_[1], bondRateA_[1]);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      bonds_[b].xiT = correctorStretch(savedBonds_[b].xiT, bondRateT_[0][b], bondRateT_[1][b], dt);
      bonds_[b].xiA = correctorStretch(savedBonds_[b].xiA, bondRateA_[0][b], bondRateA_[1][b], dt);
    }
  }
  box_ = savedBox_;
  box_.advanceShift(shiftDisplacement);
  for (std::size_t p = 0; p < n_; ++p) {
    position_[p] = box_.wrap(savedPosition_[p] + correctorDisplacement(V[p], savedPosition_[p],
                                                                       displacementPredictor_[p], gammaDot, dt));
    displacementSinceBuild_[p] += nonAffineDisplacement(velocityPredictor_[p], V[p], dt);
  }
  if (rigid()) moveBodies(gammaDot, dt, false);
  strainSinceBuild_ += std::fabs(shiftDisplacement) / box_.L;
  lastVelocity_ = V;
  lastGammaDot_ = gammaDot;
  tally("move", timer.seconds());
}

// ---------------------------------------------------------------------------------------------
// Checkpoints and failed steps

std::vector<double> CpuBackend::solution() {
  const auto& X = vectors_[static_cast<int>(SolverVector::X)];
  std::vector<double> out(n_ * kStride, 0.0);
  auto copyRow = [&](std::size_t from, std::size_t particle) {
    std::copy(X.begin() + from * kStride, X.begin() + (from + 1) * kStride,
              out.begin() + order_[particle] * kStride);
  };
  if (rigid()) {
    for (std::size_t b = 0; b < bodyMembers_.size(); ++b)
      for (int p : bodyMembers_[b])
        if (p >= 0) copyRow(b, static_cast<std::size_t>(p));
  } else {
    for (std::size_t p = 0; p < n_; ++p) copyRow(p, p);
  }
  return out;
}

void CpuBackend::setSolution(const std::vector<double>& x) {
  if (x.empty()) return;
  if (x.size() != n_ * kStride)
    throw std::invalid_argument("setSolution: expected " + std::to_string(n_ * kStride) + " values");
  auto& X = vectors_[static_cast<int>(SolverVector::X)];
  auto copyRow = [&](std::size_t particle, std::size_t to) {
    const auto from = x.begin() + order_[particle] * kStride;
    std::copy(from, from + kStride, X.begin() + to * kStride);
  };
  if (rigid()) {
    for (std::size_t b = 0; b < bodyMembers_.size(); ++b) copyRow(static_cast<std::size_t>(bodyMembers_[b][0]), b);
  } else {
    for (std::size_t p = 0; p < n_; ++p) copyRow(p, p);
  }
}

void CpuBackend::writeVector(SolverVector v, const std::vector<double>& values) {
  std::vector<double>& x = vectors_[static_cast<int>(v)];
  if (values.size() != x.size())
    throw std::invalid_argument("CpuBackend::writeVector: " + std::to_string(values.size()) +
                                " values, expected " + std::to_string(x.size()));
  x = values;
}

ListedPairs CpuBackend::listedPairs() const {
  ListedPairs list;
  list.i = pairs_.i;
  list.j = pairs_.j;
  list.gap = gap_;
  list.flags = flags_;
  return list;
}

bool CpuBackend::revertStep() {
  // No rebuild happens inside a step, so the saved per-pair arrays still match the list.
  if (savedPosition_.size() != n_ || (params_.contact && savedFlags_.size() != pairs_.size()))
    return false;
  position_ = savedPosition_;
  box_ = savedBox_;
  if (params_.contact) flags_ = savedFlags_;
  if (frictional()) stretch_ = savedStretch_;
  if (rolls()) rollStretch_ = savedRollStretch_;
  if (dimers()) bonds_ = savedBonds_;
  computeGeometry();
  if (!params_.contact) updateContacts();  // only the lubrication and repulsion flags
  blocksFresh_ = false;
  if (dimers()) bondGeometry();
  if (rigid()) bodyGeometry();
  buildOperatorRows();
  return true;
}

}  // namespace densus::cpu
