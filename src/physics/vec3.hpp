#pragma once
#include <cmath>

#include "hostdevice.hpp"

namespace densus {

struct Vec3 {
  double x = 0, y = 0, z = 0;
};

DENSUS_HD Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
DENSUS_HD Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
DENSUS_HD Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
DENSUS_HD Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
DENSUS_HD Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
DENSUS_HD Vec3& operator+=(Vec3& a, Vec3 b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }
DENSUS_HD Vec3& operator-=(Vec3& a, Vec3 b) { a.x -= b.x; a.y -= b.y; a.z -= b.z; return a; }
DENSUS_HD double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
DENSUS_HD Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
DENSUS_HD double norm(Vec3 a) { return sqrt(dot(a, a)); }

// Symmetric 3x3 tensor (stresslets): xx, yy, zz, xy, xz, yz.
struct Sym3 {
  double xx = 0, yy = 0, zz = 0, xy = 0, xz = 0, yz = 0;
};

DENSUS_HD Sym3 operator+(Sym3 a, Sym3 b) {
  return {a.xx + b.xx, a.yy + b.yy, a.zz + b.zz, a.xy + b.xy, a.xz + b.xz, a.yz + b.yz};
}
DENSUS_HD Sym3 operator*(double s, Sym3 a) {
  return {s * a.xx, s * a.yy, s * a.zz, s * a.xy, s * a.xz, s * a.yz};
}
DENSUS_HD Sym3& operator+=(Sym3& a, Sym3 b) { a = a + b; return a; }

// sym(a, b) = (ab + ba)/2  (PHYSICS.md notation; note the factor 1/2).
DENSUS_HD Sym3 sym(Vec3 a, Vec3 b) {
  return {a.x * b.x, a.y * b.y, a.z * b.z, 0.5 * (a.x * b.y + a.y * b.x),
          0.5 * (a.x * b.z + a.z * b.x), 0.5 * (a.y * b.z + a.z * b.y)};
}
DENSUS_HD double trace(Sym3 s) { return s.xx + s.yy + s.zz; }

// Six components of one particle's generalised velocity or force: (v, w) or (F, T).
struct Vec6 {
  Vec3 lin, ang;
};
DENSUS_HD Vec6 operator+(Vec6 a, Vec6 b) { return {a.lin + b.lin, a.ang + b.ang}; }
DENSUS_HD Vec6& operator+=(Vec6& a, Vec6 b) { a.lin += b.lin; a.ang += b.ang; return a; }
DENSUS_HD Vec6 operator*(double s, Vec6 a) { return {s * a.lin, s * a.ang}; }

}  // namespace densus
