#pragma once
// Electrostatic-like repulsion (PHYSICS.md §6), reference convention: Derjaguin prefactor a_red,
// dimensional gap in the exponent, constant below contact, sharp cut-off on the reduced gap.
#include <cmath>

#include "vec3.hpp"

namespace densus::repulsion {

struct RepulsionLaw {
  double amplitude = 1;   // A_R (the force unit in stress control)
  double length = 0.02;   // lambda_R, in units of a
  double cutoff = 0.14;   // reduced gap beyond which the force is zero
};

// Magnitude |f_R| (the force on i is -magnitude * n).
DENSUS_HD double magnitude(const RepulsionLaw& law, double ai, double aj, double r) {
  const double abar = 0.5 * (ai + aj);
  const double g = r - ai - aj;
  const double h = g / abar;
  // h comes from r, so h = cutoff exactly may read 1 ulp above it: keep the boundary inside.
  if (h > law.cutoff + 1e-12) return 0.0;
  const double ared = ai * aj / (ai + aj);
  return h <= 0 ? law.amplitude * ared : law.amplitude * ared * exp(-g / law.length);
}

DENSUS_HD Vec3 forceOnI(const RepulsionLaw& law, double ai, double aj, double r, Vec3 n) {
  return (-magnitude(law, ai, aj, r)) * n;
}

}  // namespace densus::repulsion
