#pragma once
// What one dimer bond adds to the right-hand sides, the stress and the velocity bound, and the
// rates of its two integrated stretches (PHYSICS.md §7, §8, §10.2): one source for every
// backend's per-bond loop. The spring and dashpot formulas are in dimer_bond.hpp.
#include "dimer_bond.hpp"
#include "pair_terms.hpp"
#include "vec3.hpp"

namespace densus {

// The bond's terms on the rows of i and j, both columns: column 0 the dashpot on the affine
// motion, -R^D U^inf (i's affine velocity taken as 0: rigid modes are null), when there are
// dashpots; column 1 the springs.
struct BondRhs {
  ColumnTerms onI, onJ;
};
DENSUS_HD BondRhs bondRhs(const dimer::BondLaw& law, Vec3 r, Vec3 xiT, Vec3 xiA, bool dashpots) {
  const auto spring = dimer::springForce(law, r, xiT, xiA);
  BondRhs t;
  t.onI.indep = Vec6{spring.Fi, spring.Ti};
  t.onJ.indep = Vec6{-spring.Fi, spring.Tj};
  if (dashpots) {
    const Vec6 Ui{{}, unitVorticity()}, Uj{{r.y, 0, 0}, unitVorticity()};
    t.onI.rate = -1.0 * dimer::applyDashpotRow(law, r, true, Ui, Uj);
    t.onJ.rate = -1.0 * dimer::applyDashpotRow(law, r, false, Ui, Uj);
  }
  return t;
}

// Rates of the translational and angular stretches from the non-affine velocities (§7.2).
struct BondRates {
  Vec3 translational, angular;
};
DENSUS_HD BondRates bondRates(Vec3 r, Vec6 Vi, Vec6 Vj, double gammaDot) {
  const Vec3 spin = gammaDot * unitVorticity();
  return {dimer::bondRelativeVelocity(r, Vi.lin, Vj.lin + Vec3{gammaDot * r.y, 0, 0},
                                      Vi.ang + spin, Vj.ang + spin),
          Vj.ang - Vi.ang};
}

// The bond's part of the velocity bound (§10.2): max(|u_D,t|, a |delta omega|) with a = 1.
DENSUS_HD double bondSpeedBound(const BondRates& rates) {
  const double t = norm(rates.translational), w = norm(rates.angular);
  return t < w ? w : t;
}

// | |r_ij| / s - 1 |, the bond's deviation from its rest length (0 for s = 0).
DENSUS_HD double bondStretchDeviation(Vec3 r, double rest) {
  return rest > 0 ? fabs(norm(r) / rest - 1) : 0.0;
}

// The bond virial of both parts of the split (§8), from the solution columns x*0 (per unit
// rate) and x*1 of i and j; counted twice with the reference's compat switch.
struct BondVirials {
  Sym3 prop, indep;
};
DENSUS_HD BondVirials bondVirials(const dimer::BondLaw& law, Vec3 r, Vec3 xiT, Vec3 xiA,
                                  bool dashpots, bool twice, Vec6 xi0, Vec6 xj0, Vec6 xi1,
                                  Vec6 xj1) {
  BondVirials v;
  Vec3 f = dimer::springForce(law, r, xiT, xiA).Fi;
  if (dashpots) {
    const Vec6 Ui{xi0.lin, xi0.ang + unitVorticity()};
    const Vec6 Uj{xj0.lin + Vec3{r.y, 0, 0}, xj0.ang + unitVorticity()};
    v.prop = dimer::bondVirial(r, dimer::dashpotForce(law, r, Ui, Uj).Fi, twice);
    f += dimer::dashpotForce(law, r, xi1, xj1).Fi;
  }
  v.indep = dimer::bondVirial(r, f, twice);
  return v;
}
DENSUS_HD BondVirials operator+(const BondVirials& a, const BondVirials& b) {
  return {a.prop + b.prop, a.indep + b.indep};
}

}  // namespace densus
