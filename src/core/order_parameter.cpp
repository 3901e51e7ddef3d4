#include "order_parameter.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "physics/dimer_bond.hpp"

namespace densus {

NematicOrder nematicOrder(const std::vector<Vec3>& bondVectors) {
  NematicOrder out;
  if (bondVectors.empty()) return out;
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (const Vec3& b : bondVectors) {
    const double len = norm(b);
    if (!(len > 0)) throw std::invalid_argument("nematicOrder: zero-length bond vector");
    const Eigen::Vector3d n(b.x / len, b.y / len, b.z / len);
    M += n * n.transpose();
  }
  // §12: Q = (3/(2N)) sum n n - I/2.
  M *= 1.5 / static_cast<double>(bondVectors.size());
  M -= 0.5 * Eigen::Matrix3d::Identity();
  out.Q = {M(0, 0), M(1, 1), M(2, 2), M(0, 1), M(0, 2), M(1, 2)};

  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);  // ascending eigenvalues
  out.lambda1 = eig.eigenvalues()(2);
  Vec3 u{eig.eigenvectors()(0, 2), eig.eigenvectors()(1, 2), eig.eigenvectors()(2, 2)};
  u = (1.0 / norm(u)) * u;
  // Flip so that u.y >= 0 (§12); on exact ties (u.y = 0) make x, then z, non-negative.
  const bool flip = u.y < 0 || (u.y == 0 && (u.x < 0 || (u.x == 0 && u.z < 0)));
  if (flip) u = -u;
  u = u + Vec3{0.0, 0.0, 0.0};  // -0 -> +0, so that atan2 stays in [0, pi]
  out.director = u;
  out.phi = std::acos(std::min(1.0, std::fabs(u.z)));
  out.theta = std::atan2(u.y, u.x);
  out.thetaDefined = out.phi > 0.1;
  return out;
}

std::vector<double> histogram(const std::vector<double>& values, double lo, double hi, int bins) {
  if (bins <= 0 || !(hi > lo)) throw std::invalid_argument("histogram: need bins > 0 and hi > lo");
  std::vector<double> counts(static_cast<std::size_t>(bins), 0.0);
  const double scale = bins / (hi - lo);
  for (double v : values) {
    if (!(v >= lo && v <= hi)) continue;
    const int k = std::min(bins - 1, static_cast<int>((v - lo) * scale));
    counts[static_cast<std::size_t>(k)] += 1;
  }
  return counts;
}

namespace {

// cos(beta) at dimer end i towards a sphere at r_ik (§12).
void addInterlocking(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                     const std::vector<int>& partner, int i, Vec3 rik, std::vector<double>& out) {
  const std::size_t si = static_cast<std::size_t>(i);
  const Vec3 rij = box.minimumImage(position[static_cast<std::size_t>(partner[si])] - position[si]);
  out.push_back(dot(rij, rik) / (norm(rij) * norm(rik)));
}

void interlockingPair(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                      const std::vector<double>& radius, const std::vector<int>& partner, int i,
                      int k, double maxGap, std::vector<double>& out) {
  const std::size_t si = static_cast<std::size_t>(i), sk = static_cast<std::size_t>(k);
  if (i == k || partner[si] < 0 || partner[sk] < 0 || partner[si] == k) return;
  const Vec3 rik = box.minimumImage(position[sk] - position[si]);
  const double asum = radius[si] + radius[sk];
  const double h = 2 * (norm(rik) - asum) / asum;
  if (!(h < maxGap)) return;
  addInterlocking(box, position, partner, i, rik, out);
  addInterlocking(box, position, partner, k, -rik, out);
}

}  // namespace

std::vector<double> interlockingCosines(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                                        const std::vector<double>& radius,
                                        const std::vector<int>& partner,
                                        const std::vector<std::uint32_t>& pairI,
                                        const std::vector<std::uint32_t>& pairJ, double maxGap) {
  if (pairI.size() != pairJ.size())
    throw std::invalid_argument("interlockingCosines: pairI and pairJ differ in length");
  std::vector<double> out;
  for (std::size_t n = 0; n < pairI.size(); ++n)
    interlockingPair(box, position, radius, partner, static_cast<int>(pairI[n]),
                     static_cast<int>(pairJ[n]), maxGap, out);
  return out;
}

std::vector<double> interlockingCosines(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                                        const std::vector<double>& radius,
                                        const std::vector<int>& partner, double maxGap) {
  std::vector<double> out;
  const int count = static_cast<int>(position.size());
  for (int i = 0; i < count; ++i)
    for (int k = i + 1; k < count; ++k)
      interlockingPair(box, position, radius, partner, i, k, maxGap, out);
  return out;
}

DimerNumbers bidisperseDimerNumbers(int dimers, double largeRadius) {
  const double x = dimers / (1.0 + 1.0 / (largeRadius * largeRadius * largeRadius));
  const double f = std::floor(x);
  const int small = static_cast<int>(x - f <= 0.5 ? f : f + 1);
  return {small, dimers - small};
}

double dimerBoxSide(int smallDimers, int largeDimers, double alpha, double largeRadius, double phi) {
  const double vSmall = dimer::unionVolume(1.0, dimer::restSeparation(1.0, alpha));
  const double vLarge = dimer::unionVolume(largeRadius, dimer::restSeparation(largeRadius, alpha));
  return std::cbrt((smallDimers * vSmall + largeDimers * vLarge) / phi);
}

}  // namespace densus
