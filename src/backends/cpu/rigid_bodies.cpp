// Rigid dimers on the CPU backend (dimer.bond = "rigid"). Each dimer moves as one rigid body:
// the resistance problem is solved for the bodies' velocities (R_FU projected on rigid motions,
// still matrix-free), the internal bond force follows from each sphere's force balance and
// enters the stress once, and the bodies move by exact rotations, so the aspect ratio is exact.
// The kinematics per body are physics/rigid_body.hpp's; this file schedules and stores them.
#include <cmath>

#include "cpu_backend.hpp"
#include "physics/rigid_body.hpp"

namespace densus::cpu {
namespace {

constexpr std::size_t kStride = 12;

Vec6 load(const std::vector<double>& v, std::size_t p, int c) {
  const double* d = v.data() + p * kStride + c * 6;
  return {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}};
}

void save(std::vector<double>& v, std::size_t p, int c, const Vec6& x) {
  double* d = v.data() + p * kStride + c * 6;
  d[0] = x.lin.x; d[1] = x.lin.y; d[2] = x.lin.z; d[3] = x.ang.x; d[4] = x.ang.y; d[5] = x.ang.z;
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
  team().parallelFor(count, [&](std::ptrdiff_t b) {
    for (int c = 0; c < 2; ++c) {
      const Vec6 X = load(body, b, c);
      for (int p : bodyMembers_[b])
        if (p >= 0) save(sphere, p, c, memberVelocity(X, arm_[p], strainOffset && c == 0));
    }
  });
}

void CpuBackend::reduceBodies(const std::vector<double>& sphere, std::vector<double>& body) const {
  const auto count = static_cast<std::ptrdiff_t>(bodyMembers_.size());
  team().parallelFor(count, [&](std::ptrdiff_t b) {
    for (int c = 0; c < 2; ++c) {
      Vec6 total{};
      for (int p : bodyMembers_[b])
        if (p >= 0) addMemberWrench(total, load(sphere, p, c), arm_[p]);
      save(body, b, c, total);
    }
  });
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
  const int per = params_.blockJacobi ? 36 : 6;
  const auto count = static_cast<std::ptrdiff_t>(bodyMembers_.size());
  team().parallelFor(count, [&](std::ptrdiff_t b) {
    double block[36] = {0};
    for (int p : bodyMembers_[b])
      if (p >= 0) addProjectedBlock(sphereBlocks_.data() + p * 36, arm_[p], block);
    invertPreconditionerBlock(block, preconditioner_.data() + b * per);
  });
}

void CpuBackend::bodyBondStress(StressSplit& split) {
  // sphereX_ holds the spheres' velocities (stresslets() expanded them): f_bond = R V - B.
  applySpheres(sphereX_, sphereQ_);
  const bool twice = params_.dimerStressDoubleCount;
  Sym3 part[2];
  for (const auto& m : bodyMembers_) {
    if (m[1] < 0) continue;
    for (int c = 0; c < 2; ++c)
      part[c] += rigidBondVirial(arm_[m[0]], arm_[m[1]], load(sphereQ_, m[0], c).lin,
                                 load(sphereRhs_, m[0], c).lin, twice);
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
    BodyMotion stored{bodyVelocityPredictor_[b], bodySpinPredictor_[b]};
    const MemberPositions moved =
        stepBody(savedBox_, box_, savedPosition_[m[0]], savedPosition_[m[1]],
                 velocityOf(gammaDot, load(X, b, 0), load(X, b, 1)), gammaDot, dt, predictor, stored);
    bodyVelocityPredictor_[b] = stored.velocity;
    bodySpinPredictor_[b] = stored.spin;
    position_[m[0]] = moved.first;
    position_[m[1]] = moved.second;
  }
}

}  // namespace densus::cpu
