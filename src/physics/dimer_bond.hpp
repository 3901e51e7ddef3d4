#pragma once
// Dimer bond (PHYSICS.md §7): translational and angular springs on integrated stretches, their
// dashpots (the R^D block of §7.3), the bond virial (§8) and the dimer geometry (§2.2, §12).
// Everything is per bond and allocation-free.
#include <cmath>

#include "vec3.hpp"

namespace densus::dimer {

// Code units (§7.2-7.3): kt force/length, ka torque per radian, gammaT = kt t_D, gammaA = ka t_D.
struct BondLaw {
  double kt = 0, ka = 0;
  double gammaT = 0, gammaA = 0;
};

// u_D,t of §7.1 from total velocities: u_j - u_i - (w_i + w_j)/2 x r_ij (zero for rigid motion).
DENSUS_HD Vec3 bondRelativeVelocity(Vec3 rij, Vec3 ui, Vec3 uj, Vec3 wi, Vec3 wj) {
  return uj - ui - cross(0.5 * (wi + wj), rij);
}

struct BondForce {
  Vec3 Fi;      // on i; on j it is -Fi
  Vec3 Ti, Tj;  // r_ij/2 x Fi +- t_a (§7.2)
};

// Torques of a bond force f on i acting at the midpoint plus the angular part t_a (§7.2).
DENSUS_HD BondForce bondForce(Vec3 rij, Vec3 f, Vec3 ta) {
  const Vec3 lever = cross(0.5 * rij, f);
  return {f, lever + ta, lever - ta};
}

// Springs only: f = kt xi_t, t_a = ka xi_a (§7.2).
DENSUS_HD BondForce springForce(const BondLaw& law, Vec3 rij, Vec3 xiT, Vec3 xiA) {
  return bondForce(rij, law.kt * xiT, law.ka * xiA);
}

// Dashpots only, from total velocities (U = (u, w)): f = gammaT u_D,t, t_a = gammaA (w_j - w_i).
DENSUS_HD BondForce dashpotForce(const BondLaw& law, Vec3 rij, Vec6 Ui, Vec6 Uj) {
  const Vec3 uD = bondRelativeVelocity(rij, Ui.lin, Uj.lin, Ui.ang, Uj.ang);
  return bondForce(rij, law.gammaT * uD, law.gammaA * (Uj.ang - Ui.ang));
}

// Row of particle p (i when first, else j) of +R^D·U, written from the matrix of §7.3 with
// q = r_ij/2, Q w = q x w, Pi w = |q|^2 w - q (q.w). The dashpot force on p is minus this.
DENSUS_HD Vec6 applyDashpotRow(const BondLaw& law, Vec3 rij, bool first, Vec6 Ui, Vec6 Uj) {
  const double g = law.gammaT, ga = law.gammaA;
  const Vec3 q = 0.5 * rij;
  const Vec3 du = Ui.lin - Uj.lin;                 // u_i - u_j
  const Vec3 ws = Ui.ang + Uj.ang;                 // w_i + w_j
  const Vec3 dw = Ui.ang - Uj.ang;                 // w_i - w_j
  const Vec3 Piws = dot(q, q) * ws - dot(q, ws) * q;
  const double sign = first ? 1.0 : -1.0;
  Vec6 out;
  out.lin = sign * (g * du - g * cross(q, ws));
  out.ang = g * cross(q, du) + g * Piws + (sign * ga) * dw;
  return out;
}

// The 6x6 diagonal block of p in R^D, row-major, order (F, T) x (v, w), added to block36.
DENSUS_HD void addDashpotSelfBlock(const BondLaw& law, Vec3 rij, bool first, double* block36) {
  const double g = law.gammaT, ga = law.gammaA;
  const double q[3] = {0.5 * rij.x, 0.5 * rij.y, 0.5 * rij.z};
  const double qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
  // [q]x: ([q]x)_{kl} = -eps_{klm} q_m
  const double Q[3][3] = {{0, -q[2], q[1]}, {q[2], 0, -q[0]}, {-q[1], q[0], 0}};
  const double sign = first ? 1.0 : -1.0;
  for (int k = 0; k < 3; ++k) {
    for (int l = 0; l < 3; ++l) {
      const double delta = k == l ? 1.0 : 0.0;
      block36[k * 6 + l] += g * delta;                                      // F from v
      block36[k * 6 + 3 + l] += -sign * g * Q[k][l];                        // F from w
      block36[(3 + k) * 6 + l] += sign * g * Q[k][l];                       // T from v
      block36[(3 + k) * 6 + 3 + l] += g * (qq * delta - q[k] * q[l]) + ga * delta;  // T from w
    }
  }
}

// Total virial of the bond, sym(r_ij, F_i) (§8 Decision); doubled with
// compat.dimer_stress_double_count (the reference adds it to each sphere).
DENSUS_HD Sym3 bondVirial(Vec3 rij, Vec3 Fi, bool doubleCount = false) {
  return (doubleCount ? 2.0 : 1.0) * sym(rij, Fi);
}

// ---- geometry (§2.2, §12)

// Rest separation s = 2 a_D (alpha - 1).
DENSUS_HD double restSeparation(double radius, double alpha) { return 2 * radius * (alpha - 1); }

// Overlap lens of two spheres of radius a at centre distance s: pi/12 (4a + s)(2a - s)^2, s < 2a.
DENSUS_HD double lensVolume(double a, double s) {
  const double pi = 3.14159265358979323846;
  return s < 2 * a ? pi / 12 * (4 * a + s) * (2 * a - s) * (2 * a - s) : 0.0;
}

// Volume of the union of the two spheres (the dimer volume of §2.2).
DENSUS_HD double unionVolume(double a, double s) {
  const double pi = 3.14159265358979323846;
  return 2 * (4.0 / 3.0) * pi * a * a * a - lensVolume(a, s);
}

// alpha_meas = 1 + |r_ij| / (a_i + a_j) (§12).
DENSUS_HD double measuredAspectRatio(Vec3 rij, double ai, double aj) {
  return 1 + norm(rij) / (ai + aj);
}

}  // namespace densus::dimer
