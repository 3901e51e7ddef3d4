#pragma once
// Pair lubrication (PHYSICS.md §4): leading singular terms of the Jeffrey–Onishi resistance
// functions, regularised by the roughness delta. Everything here is per pair and allocation-free.
#include <cmath>

#include "vec3.hpp"

namespace densus::lubrication {

// g(lambda) of §4.3.
DENSUS_HD double gXA(double l) { return 2 * l * l / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYA(double l) { return 4.0 / 15 * l * (2 + l + 2 * l * l) / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYB(double l) { return -0.2 * l * (4 + l) / ((1 + l) * (1 + l)); }
DENSUS_HD double gYC11(double l) { return 0.4 * l / (1 + l); }
DENSUS_HD double gYC12(double l) { return 0.8 * l * l / ((1 + l) * (1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gXG(double l) { return 3 * l * l / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYG(double l) { return 0.1 * l * (4 - l + 7 * l * l) / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYH11(double l) { return 0.1 * l * (2 - l) / ((1 + l) * (1 + l)); }
DENSUS_HD double gYH12(double l) { return 0.05 * l * l * (1 + 7 * l) / ((1 + l) * (1 + l)); }
DENSUS_HD double gXM11(double l) { return 1.2 * l * l / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gXM12(double l) { return 1.2 * l * l * l / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYM11(double l) { return 0.24 * l * (1 - l + 4 * l * l) / ((1 + l) * (1 + l) * (1 + l)); }
DENSUS_HD double gYM12(double l) {
  return 0.06 * l * l * (7 - 10 * l + 7 * l * l) / ((1 + l) * (1 + l) * (1 + l));
}

// Code-unit prefactors c_{11,12,21,22} of every function for the ordered pair (i, j), §4.3 table.
// Index 0 = "11", 1 = "12", 2 = "21", 3 = "22"; first index receives the force.
struct Prefactors {
  double XA[4], YA[4], YB[4], YC[4], XG[4], YG[4], YH[4], XM[4], YM[4];
};

DENSUS_HD Prefactors prefactors(double ai, double aj) {
  const double l = aj / ai, m = ai / aj, s = ai + aj;
  const double ai2 = ai * ai, aj2 = aj * aj, ai3 = ai2 * ai, aj3 = aj2 * aj;
  Prefactors c{};
  c.XA[0] = ai * gXA(l); c.XA[1] = -ai * gXA(l); c.XA[2] = -ai * gXA(l); c.XA[3] = aj * gXA(m);
  c.YA[0] = ai * gYA(l); c.YA[1] = -ai * gYA(l); c.YA[2] = -ai * gYA(l); c.YA[3] = aj * gYA(m);
  c.YB[0] = 2.0 / 3 * ai2 * gYB(l); c.YB[1] = -2.0 / 3 * ai2 * gYB(l);
  c.YB[2] = 2.0 / 3 * aj2 * gYB(m); c.YB[3] = -2.0 / 3 * aj2 * gYB(m);
  c.YC[0] = 4.0 / 3 * ai3 * gYC11(l); c.YC[1] = s * s * s / 6 * gYC12(l);
  c.YC[2] = c.YC[1]; c.YC[3] = 4.0 / 3 * aj3 * gYC11(m);
  c.XG[0] = 2.0 / 3 * ai2 * gXG(l); c.XG[1] = -2.0 / 3 * ai2 * gXG(l);
  c.XG[2] = 2.0 / 3 * aj2 * gXG(m); c.XG[3] = -2.0 / 3 * aj2 * gXG(m);
  c.YG[0] = 2.0 / 3 * ai2 * gYG(l); c.YG[1] = -2.0 / 3 * ai2 * gYG(l);
  c.YG[2] = 2.0 / 3 * aj2 * gYG(m); c.YG[3] = -2.0 / 3 * aj2 * gYG(m);
  c.YH[0] = 4.0 / 3 * ai3 * gYH11(l); c.YH[1] = 4.0 / 3 * ai3 * gYH12(l);
  c.YH[2] = 4.0 / 3 * aj3 * gYH12(m); c.YH[3] = 4.0 / 3 * aj3 * gYH11(m);
  c.XM[0] = 10.0 / 9 * ai3 * gXM11(l); c.XM[1] = 10.0 / 9 * ai3 * gXM12(l);
  c.XM[2] = c.XM[1]; c.XM[3] = 10.0 / 9 * aj3 * gXM11(m);
  c.YM[0] = 10.0 / 9 * ai3 * gYM11(l); c.YM[1] = 10.0 / 9 * ai3 * gYM12(l);
  c.YM[2] = c.YM[1]; c.YM[3] = 10.0 / 9 * aj3 * gYM11(m);
  return c;
}

// Regularised gap functions of §4.2.
struct GapFactors {
  double X, Y;
};
DENSUS_HD GapFactors gapFactors(double h, double delta) {
  const double hd = h + delta;
  return {1.0 / hd, hd >= 1.0 ? 0.0 : log(1.0 / hd)};
}

// The A, B, C part of the 12x12 block of one pair (§4.4), everything a matrix-free operator needs.
struct PairResistance {
  Vec3 n;  // from i to j
  double XA[4], YA[4], YB[4], YC[4];
};

DENSUS_HD PairResistance pairResistance(const Prefactors& c, Vec3 n, GapFactors L) {
  PairResistance r{};
  r.n = n;
  for (int k = 0; k < 4; ++k) {
    r.XA[k] = c.XA[k] * L.X;
    r.YA[k] = c.YA[k] * L.Y;
    r.YB[k] = c.YB[k] * L.Y;
    r.YC[k] = c.YC[k] * L.Y;
  }
  return r;
}

// Row of particle p (p = i when first, else j) of R·V for one pair: the resistance force and
// torque on p (with the sign of R, i.e. the hydrodynamic force is minus this) from the pair's
// two velocities. Writing it per row lets each particle gather its own sum (deterministic).
DENSUS_HD Vec6 applyRow(const PairResistance& r, bool first, Vec6 vi, Vec6 vj) {
  const int pp = first ? 0 : 3, pq = first ? 1 : 2, qp = first ? 2 : 1;
  const Vec6& vp = first ? vi : vj;
  const Vec6& vq = first ? vj : vi;
  const Vec3 n = r.n;
  const double np = dot(n, vp.lin), nq = dot(n, vq.lin);
  const Vec3 Pvp = vp.lin - np * n, Pvq = vq.lin - nq * n;
  const double nwp = dot(n, vp.ang), nwq = dot(n, vq.ang);
  const Vec3 Pwp = vp.ang - nwp * n, Pwq = vq.ang - nwq * n;
  Vec6 out;
  out.lin = (r.XA[pp] * np + r.XA[pq] * nq) * n + r.YA[pp] * Pvp + r.YA[pq] * Pvq +
            r.YB[pp] * cross(n, vp.ang) + r.YB[qp] * cross(n, vq.ang);
  out.ang = r.YB[pp] * cross(vp.lin, n) + r.YB[pq] * cross(vq.lin, n) + r.YC[pp] * Pwp +
            r.YC[pq] * Pwq;
  return out;
}

// The 6x6 self block of p (for the Jacobi preconditioner), row-major, added to `block`.
DENSUS_HD void addSelfBlock(const PairResistance& r, bool first, double* block) {
  const int pp = first ? 0 : 3;
  const double n[3] = {r.n.x, r.n.y, r.n.z};
  const double a = r.XA[pp], b = r.YA[pp], yb = r.YB[pp], c = r.YC[pp];
  // [n]x matrix: ([n]x)_{kl} = -eps_{klm} n_m
  const double nx[3][3] = {{0, -n[2], n[1]}, {n[2], 0, -n[0]}, {-n[1], n[0], 0}};
  for (int k = 0; k < 3; ++k) {
    for (int l = 0; l < 3; ++l) {
      const double nn = n[k] * n[l], P = (k == l ? 1.0 : 0.0) - nn;
      block[k * 6 + l] += a * nn + b * P;             // F from v
      block[k * 6 + 3 + l] += yb * nx[k][l];          // F from w:  yb n x w
      block[(3 + k) * 6 + l] += -yb * nx[k][l];       // T from v:  yb v x n
      block[(3 + k) * 6 + 3 + l] += c * P;            // T from w
    }
  }
}

// Force and torque on i and j from the imposed strain, R_FE : E (§4.5).
struct StrainForce {
  Vec3 Fi, Ti, Fj, Tj;
};
DENSUS_HD Vec3 dotSym(const Sym3& E, Vec3 n) {
  return {E.xx * n.x + E.xy * n.y + E.xz * n.z, E.xy * n.x + E.yy * n.y + E.yz * n.z,
          E.xz * n.x + E.yz * n.y + E.zz * n.z};
}
DENSUS_HD StrainForce strainForce(const Prefactors& c, Vec3 n, GapFactors L, const Sym3& E) {
  const Vec3 e = dotSym(E, n);
  const double enn = dot(n, e);
  const Vec3 et = e - enn * n;
  const Vec3 nxe = cross(n, e);
  StrainForce f;
  f.Fi = (c.XG[0] + c.XG[2]) * L.X * enn * n + 2 * (c.YG[0] + c.YG[2]) * L.Y * et;
  f.Ti = 2 * (c.YH[0] + c.YH[2]) * L.Y * nxe;
  f.Fj = (c.XG[1] + c.XG[3]) * L.X * enn * n + 2 * (c.YG[1] + c.YG[3]) * L.Y * et;
  f.Tj = 2 * (c.YH[1] + c.YH[3]) * L.Y * nxe;
  return f;
}

// Hydrodynamic stresslets of the pair on i and j (§4.6), from the non-affine velocities and the
// strain E. rotationUsesYM reproduces the reference implementation (compat switch, §13 item 13).
struct PairStresslet {
  Sym3 Si, Sj;
};
DENSUS_HD Sym3 nnTensor(Vec3 n) { return sym(n, n); }
DENSUS_HD PairStresslet stresslet(const Prefactors& c, Vec3 n, GapFactors L, Vec6 vi, Vec6 vj,
                                  const Sym3& E, bool rotationUsesYM) {
  const Vec3 e = dotSym(E, n);
  const double enn = dot(n, e);
  const Sym3 nn = nnTensor(n);
  const Sym3 shearPart = sym(n, e) + (-enn) * nn;
  const double ni = dot(n, vi.lin), nj = dot(n, vj.lin);
  const Vec3 Pvi = vi.lin - ni * n, Pvj = vj.lin - nj * n;
  const Sym3 sPvi = sym(n, Pvi), sPvj = sym(n, Pvj);
  const Sym3 sWi = sym(n, cross(vi.ang, n)), sWj = sym(n, cross(vj.ang, n));
  const double* rot = rotationUsesYM ? c.YM : c.YH;
  PairStresslet s;
  // receiving particle index r = 0 (i) uses coefficients [0],[1]; r = 1 (j) uses [2],[3].
  for (int side = 0; side < 2; ++side) {
    const int a = side == 0 ? 0 : 2, b = a + 1;  // (ii, ij) or (ji, jj)
    Sym3 S = (-(c.XG[a] * ni + c.XG[b] * nj) * L.X) * nn;
    S += (-2 * c.YG[a] * L.Y) * sPvi;
    S += (-2 * c.YG[b] * L.Y) * sPvj;
    S += (-2 * rot[a] * L.Y) * sWi;
    S += (-2 * rot[b] * L.Y) * sWj;
    S += (1.5 * (c.XM[a] + c.XM[b]) * L.X * enn) * nn;
    S += (2 * (c.YM[a] + c.YM[b]) * L.Y) * shearPart;
    (side == 0 ? s.Si : s.Sj) = S;
  }
  return s;
}

}  // namespace densus::lubrication
