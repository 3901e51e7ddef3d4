// Dimer bond, geometry and order parameters against PHYSICS_REFERENCE_VALUES.json and analytic
// identities (PHYSICS.md §2.2, §7, §8, §12).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "physics/box.hpp"
#include "core/order_parameter.hpp"
#include "physics/dimer_bond.hpp"
#include "physics/rigid_body.hpp"
#include "test_support.hpp"

using namespace densus;
using densus::testing::reference;
using densus::testing::unit;

namespace {

constexpr double kPi = 3.14159265358979323846;

void expectVecNear(Vec3 a, Vec3 b, double tol, const std::string& what = "") {
  EXPECT_NEAR(a.x, b.x, tol) << what;
  EXPECT_NEAR(a.y, b.y, tol) << what;
  EXPECT_NEAR(a.z, b.z, tol) << what;
}

Vec3 randomVec(std::mt19937_64& rng, double scale = 1) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return {u(rng), u(rng), u(rng)};
}

using Mat12 = Eigen::Matrix<double, 12, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;

// Spec order of §7.3: (u_i, u_j, w_i, w_j) and (F_i, F_j, T_i, T_j).
void split(const Vec12& U, Vec6& Ui, Vec6& Uj) {
  Ui = {{U(0), U(1), U(2)}, {U(6), U(7), U(8)}};
  Uj = {{U(3), U(4), U(5)}, {U(9), U(10), U(11)}};
}
Vec12 join(Vec3 Fi, Vec3 Fj, Vec3 Ti, Vec3 Tj) {
  Vec12 out;
  out << Fi.x, Fi.y, Fi.z, Fj.x, Fj.y, Fj.z, Ti.x, Ti.y, Ti.z, Tj.x, Tj.y, Tj.z;
  return out;
}

Mat12 denseDashpot(const dimer::BondLaw& law, Vec3 rij) {
  Mat12 M;
  for (int col = 0; col < 12; ++col) {
    Vec6 Ui, Uj;
    split(Vec12::Unit(col), Ui, Uj);
    const Vec6 ri = dimer::applyDashpotRow(law, rij, true, Ui, Uj);
    const Vec6 rj = dimer::applyDashpotRow(law, rij, false, Ui, Uj);
    M.col(col) = join(ri.lin, rj.lin, ri.ang, rj.ang);
  }
  return M;
}

// The block of §7.3 written out from its 3x3 pieces.
Mat12 literalDashpot(double g, double ga, Vec3 rij) {
  const Eigen::Vector3d q(0.5 * rij.x, 0.5 * rij.y, 0.5 * rij.z);
  Eigen::Matrix3d Q;
  Q << 0, -q(2), q(1), q(2), 0, -q(0), -q(1), q(0), 0;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d Pi = q.squaredNorm() * I - q * q.transpose();
  Mat12 R;
  R << g * I, -g * I, -g * Q, -g * Q,
      -g * I, g * I, g * Q, g * Q,
      g * Q, -g * Q, g * Pi + ga * I, g * Pi - ga * I,
      g * Q, -g * Q, g * Pi - ga * I, g * Pi + ga * I;
  return R;
}

const Vec3 kBond9{1.5 * 0.6, 0.0, 1.5 * 0.8};  // JSON key 9

}  // namespace

// ---------------------------------------------------------------- §2.2 geometry

TEST(DimerGeometry, SeparationVolumesNumbersAndBoxesOfTheReference) {
  const auto& table = reference()["8_dimer_geometry"];
  const DimerNumbers numbers = bidisperseDimerNumbers(500, 1.4);
  for (const char* alphaText : {"1.0", "1.1", "1.2", "1.5", "2.0"}) {
    const double alpha = std::stod(alphaText);
    const auto& want = table.at(std::string("alpha=") + alphaText);
    const double sSmall = dimer::restSeparation(1.0, alpha), sLarge = dimer::restSeparation(1.4, alpha);
    EXPECT_NEAR(sSmall, want["s_small"].get<double>(), 1e-14) << alphaText;
    EXPECT_NEAR(sLarge, want["s_large"].get<double>(), 1e-14) << alphaText;
    EXPECT_NEAR(dimer::unionVolume(1.0, sSmall), want["union_volume_small"].get<double>(), 1e-12)
        << alphaText;
    EXPECT_NEAR(dimer::unionVolume(1.4, sLarge), want["union_volume_large"].get<double>(), 1e-12)
        << alphaText;
    EXPECT_EQ(numbers.small, want["N_small"].get<int>()) << alphaText;
    EXPECT_EQ(numbers.large, want["N_large"].get<int>()) << alphaText;
    EXPECT_NEAR(dimerBoxSide(numbers.small, numbers.large, alpha, 1.4, 0.5),
                want["box_L_phi0.5_ND500_union"].get<double>(), 1e-10)
        << alphaText;
  }
}

TEST(DimerGeometry, PlainSumBoxDiffersFromUnionBox) {
  const auto& want = reference()["8_dimer_geometry"]["alpha=1.1"];
  const DimerNumbers n = bidisperseDimerNumbers(500, 1.4);
  // Kissing spheres (alpha = 2) have no lens: the union volume is the plain sum of §2.2.
  const double plain = dimerBoxSide(n.small, n.large, 2.0, 1.4, 0.5);
  EXPECT_NEAR(plain, want["box_L_phi0.5_ND500_plain_sum"].get<double>(), 1e-10);
  EXPECT_NEAR(dimer::unionVolume(1.0, 2.0), want["plain_sum_volume_small"].get<double>(), 1e-12);
  const double unionBox = dimerBoxSide(n.small, n.large, 1.1, 1.4, 0.5);
  EXPECT_NEAR(unionBox, want["box_L_phi0.5_ND500_union"].get<double>(), 1e-10);
  EXPECT_GT(1 - unionBox / plain, 0.15);  // "up to 20 % at alpha = 1.1"
}

TEST(DimerGeometry, LensLimitsAndSpeciesRule) {
  // s = 0: the lens is a whole sphere; s >= 2a: no lens.
  EXPECT_NEAR(dimer::lensVolume(1.3, 0.0), 4.0 / 3.0 * kPi * 1.3 * 1.3 * 1.3, 1e-12);
  EXPECT_EQ(dimer::lensVolume(1.0, 2.0), 0.0);
  EXPECT_EQ(dimer::lensVolume(1.0, 2.5), 0.0);
  // Same rounding rule as spheres (§2.1, JSON 8b): N = 200 gives 147/53; §2.2: 500 gives 366/134.
  const auto& sphere = reference()["8b_sphere_box"];
  const DimerNumbers n200 = bidisperseDimerNumbers(sphere["N"].get<int>(), 1.4);
  EXPECT_EQ(n200.small, sphere["N_small"].get<int>());
  EXPECT_EQ(n200.large, sphere["N_large"].get<int>());
  // Round half down: 3 / (1 + 1/1) = 1.5 -> 1; 5 / 2 = 2.5 -> 2; 7/2 = 3.5 -> 3.
  EXPECT_EQ(bidisperseDimerNumbers(3, 1.0).small, 1);
  EXPECT_EQ(bidisperseDimerNumbers(5, 1.0).small, 2);
  EXPECT_EQ(bidisperseDimerNumbers(7, 1.0).large, 4);
}

TEST(DimerGeometry, MeasuredAspectRatioInvertsRestSeparation) {
  const Vec3 n = unit({0.3, -0.4, 0.5});
  for (double a : {1.0, 1.4})
    for (double alpha : {1.1, 1.5, 2.0})
      EXPECT_NEAR(dimer::measuredAspectRatio(dimer::restSeparation(a, alpha) * n, a, a), alpha, 1e-14);
  EXPECT_DOUBLE_EQ(dimer::measuredAspectRatio({0, 1, 0}, 1.0, 1.0), 1.5);
}

// ---------------------------------------------------------------- §7.3 dashpot block

TEST(DimerDashpot, BlockReproducesExplicitForcesOfTheReference) {
  const auto& want = reference()["9_dimer_dashpot_block"];
  const dimer::BondLaw law{0, 0, 1.0, 1.0};
  const Mat12 R = denseDashpot(law, kBond9);
  EXPECT_LT((R - literalDashpot(1.0, 1.0, kBond9)).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((R - R.transpose()).cwiseAbs().maxCoeff(), 1e-15);

  std::mt19937_64 rng(91);
  for (int trial = 0; trial < 20; ++trial) {
    Vec12 U;
    for (int k = 0; k < 12; ++k) U(k) = randomVec(rng).x;
    Vec6 Ui, Uj;
    split(U, Ui, Uj);
    const dimer::BondForce f = dimer::dashpotForce(law, kBond9, Ui, Uj);
    const Vec12 explicitForces = join(f.Fi, -f.Fi, f.Ti, f.Tj);
    EXPECT_LT((-R * U - explicitForces).cwiseAbs().maxCoeff(), 1e-13);
  }
  // The JSON's own test vector.
  Vec12 U;
  U << 0.1, -0.2, 0.3, -0.4, 0.5, 0.05, 0.7, -0.1, 0.2, -0.3, 0.25, 0.6;
  Vec6 Ui, Uj;
  split(U, Ui, Uj);
  const dimer::BondForce f = dimer::dashpotForce(law, kBond9, Ui, Uj);
  EXPECT_LT((-R * U - join(f.Fi, -f.Fi, f.Ti, f.Tj)).cwiseAbs().maxCoeff(),
            want["max_abs(-R.U - explicit)"].get<double>() + 1e-14);
}

TEST(DimerDashpot, EigenvaluesOfTheReference) {
  const auto& want = reference()["9_dimer_dashpot_block"]["eigenvalues_correct"];
  const Mat12 R = denseDashpot({0, 0, 1.0, 1.0}, kBond9);
  const Eigen::SelfAdjointEigenSolver<Mat12> eig(R);
  std::vector<double> expected;
  for (const auto& v : want) expected.push_back(v.get<double>());
  std::sort(expected.begin(), expected.end());
  ASSERT_EQ(expected.size(), 12u);
  int zeros = 0;
  for (int k = 0; k < 12; ++k) {
    EXPECT_NEAR(eig.eigenvalues()(k), expected[static_cast<std::size_t>(k)], 1e-12) << k;
    if (std::fabs(eig.eigenvalues()(k)) < 1e-12) ++zeros;
  }
  EXPECT_EQ(zeros, 6);  // the six rigid motions (§7.3)
  // Analytic: stretch and the three twists, 2 gamma (x4); transverse shear plus mean rotation,
  // 2 gamma (1 + |q|^2) = 3.125 (x2) for |q| = 0.75.
  EXPECT_NEAR(eig.eigenvalues()(6), 2.0, 1e-12);
  EXPECT_NEAR(eig.eigenvalues()(11), 3.125, 1e-12);
}

TEST(DimerDashpot, RigidRotationOfTheReferenceIsNotDamped) {
  const auto& want = reference()["9_dimer_dashpot_block"];
  const dimer::BondLaw law{0, 0, 1.0, 1.0};
  const Vec3 W{0.2, -0.5, 0.7}, c = 0.5 * kBond9;  // rotation about the bond midpoint
  const Vec6 Ui{cross(W, -c), W}, Uj{cross(W, kBond9 - c), W};
  const Vec6 ri = dimer::applyDashpotRow(law, kBond9, true, Ui, Uj);
  const Vec6 rj = dimer::applyDashpotRow(law, kBond9, false, Ui, Uj);
  const double tol = want["rigid_rotation_residual_correct"].get<double>() + 1e-15;
  for (const Vec3 v : {ri.lin, ri.ang, rj.lin, rj.ang}) expectVecNear(v, {}, tol);
}

TEST(DimerDashpot, SelfBlocksEqualDenseDiagonalBlocks) {
  std::mt19937_64 rng(7);
  const dimer::BondLaw law{0, 0, 1.7, 0.4};
  const Vec3 rij = randomVec(rng, 1.5);
  const Mat12 R = denseDashpot(law, rij);
  // Indices of (v, w) of i and of j in the spec order.
  const int idx[2][6] = {{0, 1, 2, 6, 7, 8}, {3, 4, 5, 9, 10, 11}};
  for (int p = 0; p < 2; ++p) {
    double block[36] = {0};
    block[5] = 1;  // the block is added to
    dimer::addDashpotSelfBlock(law, rij, p == 0, block);
    for (int k = 0; k < 6; ++k)
      for (int l = 0; l < 6; ++l)
        EXPECT_NEAR(block[k * 6 + l] - (k * 6 + l == 5 ? 1.0 : 0.0), R(idx[p][k], idx[p][l]), 1e-15)
            << "p=" << p << " " << k << "," << l;
  }
}

// ---------------------------------------------------------------- §7.1-7.2 bond kinematics

TEST(DimerBond, RigidMotionLoadsNeitherSpring) {
  std::mt19937_64 rng(2024);
  const dimer::BondLaw law{1e4, 1e4, 3.0, 2.0};
  for (int trial = 0; trial < 50; ++trial) {
    const Vec3 ri = randomVec(rng, 10), rij = randomVec(rng, 1.5), rj = ri + rij;
    const Vec3 U = randomVec(rng, 2), W = randomVec(rng, 2), c = randomVec(rng, 10);
    const Vec3 ui = U + cross(W, ri - c), uj = U + cross(W, rj - c);
    EXPECT_LT(norm(dimer::bondRelativeVelocity(rij, ui, uj, W, W)), 1e-12);
    const dimer::BondForce f = dimer::dashpotForce(law, rij, {ui, W}, {uj, W});
    EXPECT_LT(norm(f.Fi), 1e-11);
    EXPECT_LT(norm(f.Ti), 1e-11);
    EXPECT_LT(norm(f.Tj), 1e-11);
  }
}

TEST(DimerBond, RelativeVelocityAndDashpotSeeNonRigidMotion) {
  // Spheres rolling around each other (same spin, no mean rotation of the pair) load the bond.
  const Vec3 rij{1, 0, 0}, w{0, 0, 1};
  const Vec3 uD = dimer::bondRelativeVelocity(rij, {}, {}, w, w);
  expectVecNear(uD, {0, -1, 0}, 1e-15);  // -(w x r_ij)
  const dimer::BondLaw law{0, 0, 2.0, 5.0};
  const dimer::BondForce f = dimer::dashpotForce(law, rij, {{}, {0, 0, 1}}, {{}, {0, 0, 3}});
  expectVecNear(f.Fi, {0, -2 * 2.0, 0}, 1e-15);  // gammaT u_D with mean spin (0,0,2)
  // t_a = gammaA (w_j - w_i) = (0,0,10); r_ij/2 x Fi = (0,0,-2).
  expectVecNear(f.Ti, {0, 0, -2 + 10}, 1e-14);
  expectVecNear(f.Tj, {0, 0, -2 - 10}, 1e-14);
}

TEST(DimerBond, SpringForcesTorquesAndAngularMomentumBalance) {
  std::mt19937_64 rng(11);
  const dimer::BondLaw law{1e4, 2e4, 0, 0};
  for (int trial = 0; trial < 20; ++trial) {
    const Vec3 rij = randomVec(rng, 1.5), xiT = randomVec(rng, 1e-3), xiA = randomVec(rng, 1e-3);
    const dimer::BondForce f = dimer::springForce(law, rij, xiT, xiA);
    expectVecNear(f.Fi, 1e4 * xiT, 1e-12);
    const Vec3 ta = 2e4 * xiA, lever = cross(0.5 * rij, 1e4 * xiT);
    expectVecNear(f.Ti, lever + ta, 1e-12);
    expectVecNear(f.Tj, lever - ta, 1e-12);
    // Fj = -Fi; total torque about any origin vanishes (t_a cancels between i and j).
    const Vec3 Fj = -f.Fi;
    for (int o = 0; o < 3; ++o) {
      const Vec3 ri = randomVec(rng, 20), rj = ri + rij;
      const Vec3 total = f.Ti + f.Tj + cross(ri, f.Fi) + cross(rj, Fj);
      expectVecNear(total, {}, 1e-10);
    }
    expectVecNear(f.Ti + f.Tj - 2 * lever, {}, 1e-12);  // the t_a parts cancel
  }
}

TEST(DimerBond, VirialCountedOnceOrTwice) {
  const Vec3 rij{1, 2, 3}, F{4, 5, 6};
  const Sym3 once = dimer::bondVirial(rij, F);
  EXPECT_DOUBLE_EQ(once.xx, 4);
  EXPECT_DOUBLE_EQ(once.yy, 10);
  EXPECT_DOUBLE_EQ(once.zz, 18);
  EXPECT_DOUBLE_EQ(once.xy, 6.5);
  EXPECT_DOUBLE_EQ(once.xz, 9);
  EXPECT_DOUBLE_EQ(once.yz, 13.5);
  const Sym3 twice = dimer::bondVirial(rij, F, true);
  EXPECT_DOUBLE_EQ(twice.xx, 8);
  EXPECT_DOUBLE_EQ(twice.xy, 13);
  EXPECT_DOUBLE_EQ(twice.yz, 27);
  EXPECT_DOUBLE_EQ(trace(twice), 2 * trace(once));
  // A stretched bond (spring pulls i towards j) gives a positive (tensile) normal stress.
  const Sym3 pull = dimer::bondVirial({0, 1.5, 0}, {0, 0.2, 0});
  EXPECT_GT(pull.yy, 0);
}

// ---------------------------------------------------------------- §12 nematic order

TEST(NematicOrder, LambdaOfTheReference) {
  const auto& want = reference()["10_Q_tensor"];
  const NematicOrder iso = nematicOrder({{1, 0, 0}, {0, 1, 0}, {0, 0, 1}});
  EXPECT_NEAR(iso.lambda1, want["isotropic_xyz_lambda1"].get<double>(), 1e-15);
  EXPECT_NEAR(trace(iso.Q), 0, 1e-15);
  const NematicOrder aligned = nematicOrder({{0, 0, 1}, {0, 0, 1}, {0, 0, 1}});
  EXPECT_NEAR(aligned.lambda1, want["all_aligned_lambda1"].get<double>(), 1e-14);
  // Q = diag(-1/2, -1/2, 1) for perfect alignment along z; not the paper's literal 7/6.
  EXPECT_NEAR(aligned.Q.xx, -0.5, 1e-15);
  EXPECT_NEAR(aligned.Q.zz, 1.0, 1e-15);
  EXPECT_NEAR(aligned.Q.xy, 0.0, 1e-15);
  EXPECT_GT(std::fabs(aligned.lambda1 - want["paper_literal_aligned_lambda1"].get<double>()), 0.1);
  // Bond vectors need not be unit, and n ~ -n.
  const NematicOrder scaled = nematicOrder({{0, 0, 2.5}, {0, 0, -0.3}});
  EXPECT_NEAR(scaled.lambda1, 1.0, 1e-14);
  EXPECT_EQ(nematicOrder({}).lambda1, 0.0);
  EXPECT_THROW(nematicOrder({{0, 0, 0}}), std::invalid_argument);
}

TEST(NematicOrder, RandomOrientationsAreIsotropic) {
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> gauss(0, 1);
  std::vector<Vec3> bonds(20000);
  for (Vec3& b : bonds) b = unit({gauss(rng), gauss(rng), gauss(rng)});
  const NematicOrder q = nematicOrder(bonds);
  EXPECT_LT(std::fabs(q.lambda1), 0.05);
  EXPECT_NEAR(trace(q.Q), 0, 1e-12);
  EXPECT_NEAR(norm(q.director), 1, 1e-12);
}

TEST(NematicOrder, DirectorAnglesAndSignFlip) {
  const std::vector<Vec3> z(4, Vec3{0, 0, 1});
  const NematicOrder alongZ = nematicOrder(z);
  EXPECT_NEAR(alongZ.phi, 0, 1e-7);
  EXPECT_FALSE(alongZ.thetaDefined);

  const NematicOrder alongX = nematicOrder(std::vector<Vec3>(4, Vec3{-1, 0, 0}));
  EXPECT_NEAR(alongX.phi, kPi / 2, 1e-12);
  EXPECT_NEAR(alongX.theta, 0, 1e-12);
  EXPECT_TRUE(alongX.thetaDefined);

  const double r = 1 / std::sqrt(2.0);
  const NematicOrder extension = nematicOrder({{r, r, 0}, {-r, -r, 0}});
  EXPECT_NEAR(extension.theta, kPi / 4, 1e-12);
  EXPECT_NEAR(extension.phi, kPi / 2, 1e-12);
  expectVecNear(extension.director, {r, r, 0}, 1e-12);

  // (1,-1,0) is flipped to (-1,1,0) so that u.y >= 0: theta = 3 pi / 4, not -pi/4.
  for (const Vec3 n : {Vec3{r, -r, 0}, Vec3{-r, r, 0}}) {
    const NematicOrder compression = nematicOrder({n, n, n});
    EXPECT_NEAR(compression.theta, 3 * kPi / 4, 1e-12);
    EXPECT_GE(compression.director.y, 0);
    expectVecNear(compression.director, {-r, r, 0}, 1e-12);
  }

  // In the gradient-vorticity plane at pi/3 from vorticity: phi = pi/3, theta = pi/2.
  const Vec3 tilted{0, -std::sin(kPi / 3), -std::cos(kPi / 3)};
  const NematicOrder t = nematicOrder({tilted, tilted});
  EXPECT_NEAR(t.phi, kPi / 3, 1e-12);
  EXPECT_NEAR(t.theta, kPi / 2, 1e-12);
  expectVecNear(t.director, -tilted, 1e-12);
}

TEST(NematicOrder, HistogramCountsAndEdges) {
  const std::vector<double> v{-1.0, -0.99, -0.5, 0.0, 0.49, 0.5, 1.0, 1.2, -1.01};
  const std::vector<double> h = histogram(v, -1, 1, 4);
  ASSERT_EQ(h.size(), 4u);
  EXPECT_EQ(h[0], 2);  // -1 (lower edge included), -0.99
  EXPECT_EQ(h[1], 1);  // -0.5
  EXPECT_EQ(h[2], 2);  // 0, 0.49
  EXPECT_EQ(h[3], 2);  // 0.5, 1 (upper edge included); 1.2 and -1.01 ignored
  EXPECT_THROW(histogram(v, 1, 1, 4), std::invalid_argument);
  EXPECT_THROW(histogram(v, 0, 1, 0), std::invalid_argument);
}

// ---------------------------------------------------------------- §12 interlocking

namespace {

struct Config {
  LeesEdwardsBox box;
  std::vector<Vec3> position;
  std::vector<double> radius;
  std::vector<int> partner;
  int add(Vec3 r, double a, int partnerOf = -1) {
    position.push_back(box.wrap(r));
    radius.push_back(a);
    partner.push_back(partnerOf);
    const int id = static_cast<int>(position.size()) - 1;
    if (partnerOf >= 0) partner[static_cast<std::size_t>(partnerOf)] = id;
    return id;
  }
  int addDimer(Vec3 r, Vec3 bond, double a) {
    const int first = add(r, a);
    add(r + bond, a, first);
    return first;
  }
};

}  // namespace

TEST(Interlocking, TShapeEndToEndAndIgnoredPairs) {
  Config c;
  c.box.L = 40;
  // A along x; B's lower sphere 2.05 above A's first end (h = 0.05): T-shape.
  const int A = c.addDimer({10, 10, 10}, {1, 0, 0}, 1.0);
  const int B = c.addDimer({10, 12.05, 10}, {0, 1, 0}, 1.0);
  // C end to end with A's second sphere, on the far side (h = 0.05).
  const int C = c.addDimer({11 + 2.05, 10, 10}, {1, 0, 0}, 1.0);
  // A free sphere touching A's first end from below: not a dimer, ignored.
  c.add({10, 10 - 2.0, 10}, 1.0);
  // D: a large-sphere dimer at r = 2.55 > 1.05 (a_i + a_k) from A's first end: h = 0.125, ignored.
  c.addDimer({10, 10, 10 + 2.55}, {0, 0, 1.4}, 1.4);
  // E: at r = 2.5 (h = 0.0833) below A's first end along -z: counted, cos beta = 0 and -1.
  const int E = c.addDimer({10, 10, 10 - 2.5}, {0, 0, -1.4}, 1.4);

  const std::vector<std::uint32_t> I{static_cast<std::uint32_t>(A), static_cast<std::uint32_t>(A + 1),
                                     static_cast<std::uint32_t>(A), static_cast<std::uint32_t>(A),
                                     static_cast<std::uint32_t>(E), static_cast<std::uint32_t>(A)};
  const std::vector<std::uint32_t> J{static_cast<std::uint32_t>(B), static_cast<std::uint32_t>(C),
                                     static_cast<std::uint32_t>(A + 1), 6u, static_cast<std::uint32_t>(A),
                                     static_cast<std::uint32_t>(E - 2)};
  // Pairs: (A,B) T-shape; (A+1,C) end to end; (A,A+1) same dimer; (A,free); (E,A) listed as (k,i);
  // (A, D) too far.
  const std::vector<double> cosines = interlockingCosines(c.box, c.position, c.radius, c.partner, I, J);
  const std::vector<double> expected{0.0, -1.0,   // A end: r_ik perpendicular; B end: bond points away
                                     -1.0, -1.0,  // end to end: both bonds point away from the other
                                     -1.0, 0.0};  // E end first (its pair order), then A end
  ASSERT_EQ(cosines.size(), expected.size());
  for (std::size_t k = 0; k < expected.size(); ++k) EXPECT_NEAR(cosines[k], expected[k], 1e-14) << k;

  // All pairs: the same set (order may differ), plus nothing else within h < 0.1.
  std::vector<double> all = interlockingCosines(c.box, c.position, c.radius, c.partner);
  std::vector<double> sortedExpected = expected;
  std::sort(all.begin(), all.end());
  std::sort(sortedExpected.begin(), sortedExpected.end());
  ASSERT_EQ(all.size(), sortedExpected.size());
  for (std::size_t k = 0; k < all.size(); ++k) EXPECT_NEAR(all[k], sortedExpected[k], 1e-14);

  // A wider threshold picks up D (h = 0.125) too.
  EXPECT_EQ(interlockingCosines(c.box, c.position, c.radius, c.partner, 0.13).size(), 8u);
}

TEST(Interlocking, AcrossTheLeesEdwardsBoundary) {
  Config c;
  c.box.L = 20;
  c.box.shift = 3.7;
  const int A = c.addDimer({5, 19.5, 10}, {1, 0, 0}, 1.0);
  // B sits 2.05 above A's first end, in the image above: wrapped to y = 1.55, x = 5 - shift.
  const int B = c.addDimer({5, 19.5 + 2.05, 10}, {0, 1, 0}, 1.0);
  ASSERT_NEAR(c.position[static_cast<std::size_t>(B)].y, 1.55, 1e-12);
  ASSERT_NEAR(c.position[static_cast<std::size_t>(B)].x, 1.3, 1e-12);
  // A 45-degree neighbour through the boundary: sphere 2.05 from A's second end along (1,1,0)/sqrt2.
  const double d = 2.05 / std::sqrt(2.0);
  c.addDimer({6 + d, 19.5 + d, 10}, {1, 0, 0}, 1.0);
  std::vector<double> all = interlockingCosines(c.box, c.position, c.radius, c.partner);
  std::sort(all.begin(), all.end());
  // (A, B): 0 at A, -1 at B. (A+1, C): A+1's bond is -x, r_ik = d(1,1,0): -1/sqrt2; C's bond is +x,
  // r_ki = -d(1,1,0): -1/sqrt2.
  const double s = 1 / std::sqrt(2.0);
  const std::vector<double> expected{-1.0, -s, -s, 0.0};
  ASSERT_EQ(all.size(), expected.size());
  for (std::size_t k = 0; k < all.size(); ++k) EXPECT_NEAR(all[k], expected[k], 1e-12) << k;

  // Without the shift B's image is 3.7 off in x: the pair (A, B) is no longer close.
  LeesEdwardsBox unshifted = c.box;
  unshifted.shift = 0;
  const std::vector<std::uint32_t> I{static_cast<std::uint32_t>(A)}, J{static_cast<std::uint32_t>(B)};
  EXPECT_EQ(interlockingCosines(c.box, c.position, c.radius, c.partner, I, J).size(), 2u);
  EXPECT_TRUE(interlockingCosines(unshifted, c.position, c.radius, c.partner, I, J).empty());
}

// The rigid-body kinematics of physics/rigid_body.hpp (every backend's per-body terms).
namespace {

Vec3 randomVec3(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0, 1);
  return {g(rng), g(rng), g(rng)};
}
Vec6 randomVec6(std::mt19937_64& rng) { return {randomVec3(rng), randomVec3(rng)}; }
double inner(Vec6 a, Vec6 b) { return dot(a.lin, b.lin) + dot(a.ang, b.ang); }

}  // namespace

TEST(RigidBodyTerms, MemberVelocityAndWrenchAreAdjoint) {
  // Pi^T is the adjoint of Pi: sum over members of f_p . (Pi X)_p = X . (Pi^T f), for any X, f.
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Vec6 X = randomVec6(rng);
    const Vec3 arms[2] = {randomVec3(rng), randomVec3(rng)};
    Vec6 wrench{};
    double work = 0;
    for (const Vec3& arm : arms) {
      const Vec6 f = randomVec6(rng);
      work += inner(f, memberVelocity(X, arm, false));
      addMemberWrench(wrench, f, arm);
    }
    EXPECT_NEAR(work, inner(X, wrench), 1e-12 * (1 + std::fabs(work)));
  }
  // The strain offset -E^.arm acts on the translation only.
  const Vec6 still = memberVelocity(Vec6{}, {2, 4, 6}, true);
  EXPECT_EQ(still.lin.x, -2.0);
  EXPECT_EQ(still.lin.y, -1.0);
  EXPECT_EQ(still.lin.z, 0.0);
}

TEST(RigidBodyTerms, ProjectedBlockIsTTransposeMTToRoundOff) {
  // The shared loop against Eigen's T^T M T (the CPU backend's former product): the rigid
  // trajectories moved by this round-off only (same CG iterations, gamma_dot to 2e-13 over 200
  // steps of scenes/dimers_alpha15_phi050.toml with dimer.bond = "rigid").
  using Matrix6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    Matrix6 A = Matrix6::Random();
    const Matrix6 M = A * A.transpose() + 6 * Matrix6::Identity();
    const Vec3 a = randomVec3(rng);
    Matrix6 T = Matrix6::Identity();
    T.block<3, 3>(0, 3) << 0, a.z, -a.y, -a.z, 0, a.x, a.y, -a.x, 0;
    const Matrix6 want = T.transpose() * M * T;
    double got[36] = {0};
    addProjectedBlock(M.data(), a, got);
    for (int k = 0; k < 36; ++k) EXPECT_NEAR(got[k], want.data()[k], 1e-13 * want.norm()) << k;
    // T maps body velocities to member velocities as memberVelocity does.
    const Vec6 X = randomVec6(rng);
    Eigen::Matrix<double, 6, 1> x;
    x << X.lin.x, X.lin.y, X.lin.z, X.ang.x, X.ang.y, X.ang.z;
    const Eigen::Matrix<double, 6, 1> v = T * x;
    const Vec6 m = memberVelocity(X, a, false);
    EXPECT_NEAR(v[0], m.lin.x, 1e-13);
    EXPECT_NEAR(v[1], m.lin.y, 1e-13);
    EXPECT_NEAR(v[2], m.lin.z, 1e-13);
  }
}

TEST(RigidBodyTerms, MovesKeepTheBondLength) {
  std::mt19937_64 rng(3);
  LeesEdwardsBox box;
  box.L = 20;
  box.shift = 3.1;
  for (int trial = 0; trial < 20; ++trial) {
    const Vec3 first{10, 19.6, 10}, bond = 1.0 * unit(randomVec3(rng));
    const BodyFrame frame = bodyFrame(box, first, box.wrap(first + bond));
    const BodyMotion motion{randomVec3(rng), 3.0 * randomVec3(rng)};
    const MemberPositions moved = moveBody(box, frame, motion, 0.1);
    EXPECT_NEAR(norm(box.minimumImage(moved.second - moved.first)), 1.0, 1e-13);
    const Vec3 turned = rotate(bond, 3.0 * randomVec3(rng));
    EXPECT_NEAR(norm(turned), 1.0, 1e-14);
  }
}
