#pragma once
// Cubic periodic box with Lees–Edwards boundaries in y (PHYSICS.md §2.3, §2.4).
// x flow, y gradient, z vorticity; shift = x-offset of the image above, in [0, L).
#include <cmath>

#include "vec3.hpp"

namespace densus {

struct LeesEdwardsBox {
  double L = 1;
  double shift = 0;

  DENSUS_HD double wrapCoordinate(double c) const {
    c -= L * floor(c / L);
    return c >= L ? c - L : c;  // floor can round up to L for tiny negative c
  }

  // Brings a position into [0, L)^3, crossing the y boundary with the shift.
  DENSUS_HD Vec3 wrap(Vec3 r) const {
    while (r.y >= L) { r.y -= L; r.x -= shift; }
    while (r.y < 0) { r.y += L; r.x += shift; }
    return {wrapCoordinate(r.x), r.y, wrapCoordinate(r.z)};
  }

  // Minimum image of d = r_j - r_i under the shift.
  DENSUS_HD Vec3 minimumImage(Vec3 d) const {
    if (d.y > 0.5 * L) { d.y -= L; d.x -= shift; }
    else if (d.y < -0.5 * L) { d.y += L; d.x += shift; }
    d.x -= L * nearbyint(d.x / L);
    d.z -= L * nearbyint(d.z / L);
    return d;
  }

  // Advances the shift by the affine displacement of the image above (dx = gamma_dot L dt).
  DENSUS_HD void advanceShift(double dx) { shift = wrapCoordinate(shift + dx); }
};

}  // namespace densus
