// Dimer bonds on the CPU backend (PHYSICS.md §7, §8): springs in the rate-independent
// right-hand side, dashpots in R_FU and in the rate-proportional right-hand side, the bond
// virial, and the rates of the two integrated stretches.
#include <algorithm>
#include <cmath>

#include "physics/dimer_bond.hpp"
#include "cpu_backend.hpp"

namespace densus::cpu {
namespace {

const Vec3 kUnitVorticity{0, 0, -0.5};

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
  const auto& law = params_.bondLaw;
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const DimerBond& bond = bonds_[b];
    const Vec3 r = bondVector_[b];
    const auto spring = dimer::springForce(law, r, bond.xiT, bond.xiA);
    const Vec6 onI{spring.Fi, spring.Ti}, onJ{-spring.Fi, spring.Tj};
    Vec6 dashI{}, dashJ{};
    if (bondDashpots()) {  // -R^D U^inf, i's affine velocity taken as 0 (rigid modes are null)
      const Vec6 Ui{{}, kUnitVorticity}, Uj{{r.y, 0, 0}, kUnitVorticity};
      dashI = -1.0 * dimer::applyDashpotRow(law, r, true, Ui, Uj);
      dashJ = -1.0 * dimer::applyDashpotRow(law, r, false, Ui, Uj);
    }
    for (int side = 0; side < 2; ++side) {
      double* d = B.data() + (side == 0 ? bond.i : bond.j) * 12;
      const Vec6 rate = side == 0 ? dashI : dashJ, indep = side == 0 ? onI : onJ;
      const double add0[6] = {rate.lin.x, rate.lin.y, rate.lin.z, rate.ang.x, rate.ang.y, rate.ang.z};
      const double add1[6] = {indep.lin.x, indep.lin.y, indep.lin.z, indep.ang.x, indep.ang.y, indep.ang.z};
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
  const auto& law = params_.bondLaw;
  const auto& X = vectors_[static_cast<int>(SolverVector::X)];
  const bool twice = params_.dimerStressDoubleCount;
  Sym3 prop, indep;
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const DimerBond& bond = bonds_[b];
    const Vec3 r = bondVector_[b];
    Vec3 f = dimer::springForce(law, r, bond.xiT, bond.xiA).Fi;
    if (bondDashpots()) {
      const Vec6 vi0 = column(X, bond.i, 0), vj0 = column(X, bond.j, 0);
      const Vec6 Ui{vi0.lin, vi0.ang + kUnitVorticity};
      const Vec6 Uj{vj0.lin + Vec3{r.y, 0, 0}, vj0.ang + kUnitVorticity};
      prop += dimer::bondVirial(r, dimer::dashpotForce(law, r, Ui, Uj).Fi, twice);
      f += dimer::dashpotForce(law, r, column(X, bond.i, 1), column(X, bond.j, 1)).Fi;
    }
    indep += dimer::bondVirial(r, f, twice);
  }
  const double inverseVolume = 1.0 / (box_.L * box_.L * box_.L);
  split.prop.bond = inverseVolume * prop;
  split.indep.bond = inverseVolume * indep;
}

void CpuBackend::bondRates(const std::vector<Vec6>& V, double gammaDot, std::vector<Vec3>& rateT,
                           std::vector<Vec3>& rateA) const {
  rateT.resize(bonds_.size());
  rateA.resize(bonds_.size());
  const Vec3 spin = gammaDot * kUnitVorticity;
  for (std::size_t b = 0; b < bonds_.size(); ++b) {
    const std::uint32_t i = bonds_[b].i, j = bonds_[b].j;
    const Vec3 r = bondVector_[b];
    rateT[b] = dimer::bondRelativeVelocity(r, V[i].lin, V[j].lin + Vec3{gammaDot * r.y, 0, 0},
                                           V[i].ang + spin, V[j].ang + spin);
    rateA[b] = V[j].ang - V[i].ang;
  }
}

double CpuBackend::bondMaxVelocity(const std::vector<Vec6>& V, double gammaDot) const {
  std::vector<Vec3> rateT, rateA;
  bondRates(V, gammaDot, rateT, rateA);
  double vmax = 0;
  for (std::size_t b = 0; b < bonds_.size(); ++b)
    vmax = std::max({vmax, norm(rateT[b]), norm(rateA[b])});  // a |delta omega| with a = 1
  return vmax;
}

}  // namespace densus::cpu
