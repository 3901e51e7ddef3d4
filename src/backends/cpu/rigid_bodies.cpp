// Rigid dimers on the CPU backend (dimer.bond = "rigid"). Each dimer moves as one rigid body:
// the resistance problem is solved for the bodies' velocities (R_FU projected on rigid motions,
// still matrix-free), the internal bond force follows from each sphere's force balance and
// enters the stress once, and the bodies move by exact rotations, so the aspect ratio is exact.
//
// In non-affine variables a sphere of a body moves with v = V + W x arm - E.arm, w = W, where
// arm = r_p - r_c: the rigid body does not follow the strain part of the flow. With
// V_sphere = Pi X - gamma_dot e (e = E^.arm) the projected system is
//   Pi^T R Pi X = Pi^T (B + R e gamma_dot),
// the constraint forces dropping out of Pi^T (they sum to zero force and torque per body).
#include <Eigen/Dense>
#include <cmath>

#include "physics/dimer_bond.hpp"
#include "cpu_backend.hpp"

namespace densus::cpu {
namespace {

constexpr std::size_t kStride = 12;
const Vec3 kUnitVorticity{0, 0, -0.5};

Vec3 strainTimes(Vec3 arm) { return {0.5 * arm.y, 0.5 * arm.x, 0}; }  // E^ . arm

Vec6 load(const std::vector<double>& v, std::size_t p, int c) {
  const double* d = v.data() + p * kStride + c * 6;
  return {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}};
}

void save(std::vector<double>& v, std::size_t p, int c, const Vec6& x) {
  double* d = v.data() + p * kStride + c * 6;
  d[0] = x.lin.x; d[1] = x.lin.y; d[2] = x.lin.z; d[3] = x.ang.x; d[4] = x.ang.y; d[5] = x.ang.z;
}

// Rotation of v by the angle |theta| about theta (Rodrigues).
Vec3 rotate(Vec3 v, Vec3 theta) {
  const double angle = norm(theta);
  if (angle == 0) return v;
  const Vec3 k = (1.0 / angle) * theta;
  const double c = std::cos(angle), s = std::sin(angle);
  return c * v + s * cross(k, v) + ((1 - c) * dot(k, v)) * k;
}

}  // namespace

void CpuBackend::buildBodies() {
  bodyMembers_.clear();
  if (!rigid()) {
    unknowns_ = n_;
    return;
  }
  for (std::size_t p = 0; p < n_; ++p) {
    const int q = partner_[p];
    if (q < 0) bodyMembers_.push_back({static_cast<int>(p), -1});
    else if (q > static_cast<int>(p)) bodyMembers_.push_back({static_cast<int>(p), q});
  }
  unknowns_ = bodyMembers_.size();
  arm_.assign(n_, Vec3{});
}

void CpuBackend::bodyGeometry() {
  for (const auto& m : bodyMembers_) {
    if (m[1] < 0) continue;
    const Vec3 r = box_.minimumImage(position_[m[1]] - position_[m[0]]);
    arm_[m[0]] = -0.5 * r;
    arm_[m[1]] = 0.5 * r;
  }
}

void CpuBackend::expandBodies(const std::vector<double>& body, std::vector<double>& sphere,
                              bool strainOffset) const {
  sphere.resize(n_ * kStride);
  const auto count = static_cast<std::ptrdiff_t>(bodyMembers_.size());
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t b = 0; b < count; ++b)
    for (int c = 0; c < 2; ++c) {
      const Vec6 X = load(body, b, c);
      for (int p : bodyMembers_[b]) {
        if (p < 0) continue;
        Vec3 v = X.lin + cross(X.ang, arm_[p]);
        if (strainOffset && c == 0) v -= strainTimes(arm_[p]);
        save(sphere, p, c, {v, X.ang});
      }
    }
}

void CpuBackend::reduceBodies(const std::vector<double>& sphere, std::vector<double>& body) const {
  const auto count = static_cast<std::ptrdiff_t>(bodyMembers_.size());
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t b = 0; b < count; ++b)
    for (int c = 0; c < 2; ++c) {
      Vec6 total{};
      for (int p : bodyMembers_[b]) {
        if (p < 0) continue;
        const Vec6 f = load(sphere, p, c);
        total.lin += f.lin;
        total.ang += f.ang + cross(arm_[p], f.lin);
      }
      save(body, b, c, total);
    }
}

void CpuBackend::bodyRhs() {
  std::vector<double> strain(n_ * kStride, 0.0);
  for (std::size_t p = 0; p < n_; ++p) save(strain, p, 0, {strainTimes(arm_[p]), {}});
  applySpheres(strain, sphereQ_);
  std::vector<double> total = sphereRhs_;
  for (std::size_t k = 0; k < total.size(); ++k) total[k] += sphereQ_[k];
  reduceBodies(total, vectors_[static_cast<int>(SolverVector::B)]);
}

void CpuBackend::bodyPreconditioner() {
  using Matrix6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
  const int per = params_.blockJacobi ? 36 : 6;
  const auto count = static_cast<std::ptrdiff_t>(bodyMembers_.size());
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t b = 0; b < count; ++b) {
    Matrix6 M = Matrix6::Zero();
    for (int p : bodyMembers_[b]) {
      if (p < 0) continue;
      // Sphere velocities from body ones: v = U - [arm]x Omega, w = Omega.
      Matrix6 T = Matrix6::Identity();
      const Vec3 a = arm_[p];
      T.block<3, 3>(0, 3) << 0, a.z, -a.y, -a.z, 0, a.x, a.y, -a.x, 0;
      M += T.transpose() * Eigen::Map<const Matrix6>(sphereBlocks_.data() + p * 36) * T;
    }
    invertPreconditionerBlock(M.data(), preconditioner_.data() + b * per);
  }
}

void CpuBackend::bodyBondStress(StressSplit& split) {
  // sphereX_ holds the spheres' velocities (stresslets() expanded them): f_bond = R V - B.
  applySpheres(sphereX_, sphereQ_);
  const bool twice = params_.dimerStressDoubleCount;
  Sym3 part[2];
  for (const auto& m : bodyMembers_) {
    if (m[1] < 0) continue;
    const Vec3 r = arm_[m[1]] - arm_[m[0]];
    for (int c = 0; c < 2; ++c) {
      const Vec3 f = load(sphereQ_, m[0], c).lin - load(sphereRhs_, m[0], c).lin;
      part[c] += dimer::bondVirial(r, f, twice);
    }
  }
  const double inverseVolume = 1.0 / (box_.L * box_.L * box_.L);
  split.prop.bond = inverseVolume * part[0];
  split.indep.bond = inverseVolume * part[1];
}

void CpuBackend::moveBodies(double gammaDot, double dt, bool predictor) {
  const auto& X = vectors_[static_cast<int>(SolverVector::X)];
  if (predictor) {
    bodyVelocityPredictor_.assign(bodyMembers_.size(), Vec3{});
    bodySpinPredictor_.assign(bodyMembers_.size(), Vec3{});
  }
  for (std::size_t b = 0; b < bodyMembers_.size(); ++b) {
    const auto& m = bodyMembers_[b];
    if (m[1] < 0) continue;
    // The saved positions go with the saved shift.
    const Vec3 half = 0.5 * savedBox_.minimumImage(savedPosition_[m[1]] - savedPosition_[m[0]]);
    const Vec3 centre = savedPosition_[m[0]] + half;  // unwrapped next to sphere m[0]
    const Vec6 V = gammaDot * load(X, b, 0) + load(X, b, 1);
    const Vec3 spin = V.ang + gammaDot * kUnitVorticity;
    Vec3 velocity, rotation;
    if (predictor) {
      velocity = V.lin + Vec3{gammaDot * centre.y, 0, 0};
      rotation = spin;
      bodyVelocityPredictor_[b] = velocity;
      bodySpinPredictor_[b] = spin;
    } else {  // Heun: average of the predictor and the corrector (at the predicted centre)
      const double yPredicted = centre.y + dt * bodyVelocityPredictor_[b].y;
      velocity = 0.5 * (bodyVelocityPredictor_[b] + V.lin + Vec3{gammaDot * yPredicted, 0, 0});
      rotation = 0.5 * (bodySpinPredictor_[b] + spin);
    }
    const Vec3 c = centre + dt * velocity, q = rotate(half, dt * rotation);
    position_[m[0]] = box_.wrap(c - q);
    position_[m[1]] = box_.wrap(c + q);
  }
}

}  // namespace densus::cpu
