// Dimer bonds on the CPU backend (PHYSICS.md §7, §8): springs in the rate-independent
// right-hand side, dashpots in R_FU and in the rate-proportional right-hand side, the bond
// virial, and the rates of the two integrated stretches.
#include <algorithm>
#include <cmath>

#include "cpu_backend.hpp"
#include "physics/dimer_bond_terms.hpp"

namespace densus::cpu {
namespace {

Vec6 column(const std::vector<double>& v, std::size_t p, int c) {
  const double* d = v.data() + p * 12 + c * 6;
  return {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}};
}

}  // namespace

void CpuBackend::bondGeometry() {
  bondVector_.resize(bonds_.size());
  for (std::size_t b = 0; b < bonds_.size(); ++b)
    bondVector_[b] = box_.minimumImage(position_[bonds_[b].j] - position_[bonds_[b].i]);
}

void CpuBackend::bondRhs(std::vector<double>& B) {
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const DimerBond& bond = bonds_[b];
    const BondRhs t = densus::bondRhs(params_.bondLaw, bondVector_[b], bond.xiT, bond.xiA, bondDashpots());
    for (int side = 0; side < 2; ++side) {
      double* d = B.data() + (side == 0 ? bond.i : bond.j) * 12;
      const ColumnTerms& c = side == 0 ? t.onI : t.onJ;
      const double add0[6] = {c.rate.lin.x, c.rate.lin.y, c.rate.lin.z, c.rate.ang.x, c.rate.ang.y, c.rate.ang.z};
      const double add1[6] = {c.indep.lin.x, c.indep.lin.y, c.indep.lin.z, c.indep.ang.x, c.indep.ang.y, c.indep.ang.z};
      for (int k = 0; k < 6; ++k) {
        d[k] += add0[k];
        d[6 + k] += add1[k];
      }
    }
  }
}

Vec6 CpuBackend::bondRow(std::size_t p, const std::vector<double>& x, int c) const {
  const int b = bondOf_[p];
  if (b < 0) return {};
  const DimerBond& bond = bonds_[b];
  return dimer::applyDashpotRow(params_.bondLaw, bondVector_[b], p == bond.i, column(x, bond.i, c),
                                column(x, bond.j, c));
}

void CpuBackend::addBondSelfBlock(std::size_t p, double* block) const {
  const int b = bondOf_[p];
  if (b >= 0) dimer::addDashpotSelfBlock(params_.bondLaw, bondVector_[b], p == bonds_[b].i, block);
}

void CpuBackend::bondStress(StressSplit& split) const {
  const auto& X = vectors_[static_cast<int>(SolverVector::X)];
  BondVirials sum;
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const DimerBond& bond = bonds_[b];
    const BondVirials v = bondVirials(params_.bondLaw, bondVector_[b], bond.xiT, bond.xiA,
                                      bondDashpots(), params_.dimerStressDoubleCount,
                                      column(X, bond.i, 0), column(X, bond.j, 0),
                                      column(X, bond.i, 1), column(X, bond.j, 1));
    sum.prop += v.prop;
    sum.indep += v.indep;
  }
  const double inverseVolume = 1.0 / (box_.L * box_.L * box_.L);
  split.prop.bond = inverseVolume * sum.prop;
  split.indep.bond = inverseVolume * sum.indep;
}

void CpuBackend::bondRates(const std::vector<Vec6>& V, double gammaDot, std::vector<Vec3>& rateT,
                           std::vector<Vec3>& rateA) const {
  rateT.resize(bonds_.size());
  rateA.resize(bonds_.size());
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const BondRates r = densus::bondRates(bondVector_[b], V[bonds_[b].i], V[bonds_[b].j], gammaDot);
    rateT[b] = r.translational;
    rateA[b] = r.angular;
  }
}

double CpuBackend::bondMaxVelocity(const std::vector<Vec6>& V, double gammaDot) const {
  double vmax = 0;
  for (std::size_t b = 0; b < bonds_.size(); ++b)
    vmax = std::max(vmax, bondSpeedBound(densus::bondRates(bondVector_[b], V[bonds_[b].i],
                                                            V[bonds_[b].j], gammaDot)));
  return vmax;
}

}  // namespace densus::cpu
