// Pair formulas against PHYSICS_REFERENCE_VALUES.json and analytic identities (PHYSICS.md §4-6).
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "physics/box.hpp"
#include "core/initial_state.hpp"
#include "physics/contact.hpp"
#include "physics/lubrication.hpp"
#include "physics/repulsion.hpp"
#include "core/units.hpp"
#include "test_support.hpp"

using namespace densus;
using densus::testing::reference;
using densus::testing::unit;
using densus::testing::vec3;

namespace {

// Dense 12x12 block (F_i, T_i, F_j, T_j) x (v_i, w_i, v_j, w_j) assembled from applyRow.
Eigen::Matrix<double, 12, 12> denseBlock(const lubrication::PairResistance& r) {
  Eigen::Matrix<double, 12, 12> M;
  for (int col = 0; col < 12; ++col) {
    double x[12] = {0};
    x[col] = 1;
    const Vec6 vi{{x[0], x[1], x[2]}, {x[3], x[4], x[5]}}, vj{{x[6], x[7], x[8]}, {x[9], x[10], x[11]}};
    const Vec6 fi = lubrication::applyRow(r, true, vi, vj), fj = lubrication::applyRow(r, false, vi, vj);
    const double out[12] = {fi.lin.x, fi.lin.y, fi.lin.z, fi.ang.x, fi.ang.y, fi.ang.z,
                            fj.lin.x, fj.lin.y, fj.lin.z, fj.ang.x, fj.ang.y, fj.ang.z};
    for (int row = 0; row < 12; ++row) M(row, col) = out[row];
  }
  return M;
}

lubrication::PairResistance blockAt(double ai, double aj, double h, Vec3 n, double delta = 0.01) {
  return lubrication::pairResistance(lubrication::prefactors(ai, aj), n, lubrication::gapFactors(h, delta));
}

}  // namespace

TEST(ResistanceScalars, MatchReferenceTable) {
  const auto& table = reference()["1_resistance_scalars"];
  for (double lambda : {1.0, 1.4})
    for (double h : {0.01, 0.1}) {
      char key[64];
      std::snprintf(key, sizeof key, "lambda=%.1f,h=%g", lambda, h);
      const auto& want = table.at(key);
      const auto c = lubrication::prefactors(1.0, lambda);
      const auto L = lubrication::gapFactors(h, 0.01);
      const std::pair<const char*, std::pair<const double*, double>> rows[] = {
          {"XA", {c.XA, L.X}}, {"YA", {c.YA, L.Y}}, {"YB", {c.YB, L.Y}}, {"YC", {c.YC, L.Y}},
          {"XG", {c.XG, L.X}}, {"YG", {c.YG, L.Y}}, {"YH", {c.YH, L.Y}}, {"XM", {c.XM, L.X}},
          {"YM", {c.YM, L.Y}}};
      for (const auto& [name, values] : rows)
        for (int k = 0; k < 4; ++k)
          EXPECT_NEAR(values.first[k] * values.second, want[name][k].get<double>(), 1e-12)
              << key << " " << name << "[" << k << "]";
    }
}

TEST(ResistanceScalars, PrefactorIdentities) {
  // Momentum conservation of the singular terms and squeeze acting at the contact point (§4.3).
  for (double lambda : {1.0, 1.4, 1 / 1.4}) {
    const double ai = 1, aj = lambda;
    const auto c = lubrication::prefactors(ai, aj);
    EXPECT_NEAR(c.XA[3], c.XA[0], 1e-14);
    EXPECT_NEAR(c.YA[3], c.YA[0], 1e-14);
    EXPECT_NEAR(c.XG[0] + c.XG[2], c.XA[0] * (ai + aj), 1e-14);
    EXPECT_NEAR(1.5 * (c.XM[0] + c.XM[1]), ai * (c.XG[0] + c.XG[2]), 1e-14);
    EXPECT_NEAR(1.5 * (c.XM[2] + c.XM[3]), -aj * (c.XG[1] + c.XG[3]), 1e-14);
  }
}

TEST(ResistanceScalars, MiscNumbers) {
  const auto& misc = reference()["11_misc"];
  EXPECT_NEAR(units::eta_f, misc["solvent_viscosity_code_units"].get<double>(), 1e-15);
  const auto L0 = lubrication::gapFactors(0.0, 0.01), L2 = lubrication::gapFactors(0.2, 0.01);
  EXPECT_NEAR(L0.X, misc["1/delta"].get<double>(), 1e-12);
  EXPECT_NEAR(L0.Y, misc["log(1/delta)"].get<double>(), 1e-12);
  EXPECT_NEAR(L2.X, misc["lub_factor_h0.2"][0].get<double>(), 1e-12);
  EXPECT_NEAR(L2.Y, misc["lub_factor_h0.2"][1].get<double>(), 1e-12);
  EXPECT_EQ(lubrication::gapFactors(1.5, 0.01).Y, 0.0);  // L_Y = 0 once h + delta >= 1
}

TEST(PairBlock, SymmetricPositiveSemidefiniteWithSevenZeroModes) {
  const auto& eig = reference()["2_pair_lubrication_eigenvalues"];
  const Vec3 n = unit({1, 1, 1});
  for (double lambda : {1.0, 1.4, 1 / 1.4})
    for (double h : {0.0, 0.01, 0.2}) {
      char key[64];
      std::snprintf(key, sizeof key, "lambda=%.4f,h=%s", lambda, h == 0 ? "0.0" : h == 0.01 ? "0.01" : "0.2");
      const auto M = denseBlock(blockAt(1.0, lambda, h, n));
      EXPECT_LT((M - M.transpose()).cwiseAbs().maxCoeff(), 1e-12) << key;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 12, 12>> solver(M);
      const auto ev = solver.eigenvalues();
      EXPECT_NEAR(ev.maxCoeff(), eig.at(key)["max"].get<double>(), 1e-9) << key;
      EXPECT_GT(ev.minCoeff(), -1e-12) << key;
      int zeros = 0;
      for (int k = 0; k < 12; ++k) zeros += std::fabs(ev[k]) < 1e-9 * ev.maxCoeff();
      EXPECT_EQ(zeros, eig[key]["n_zero"].get<int>()) << key;
    }
}

TEST(PairBlock, RigidTranslationGivesNoForceAndRotationTheReferenceResidual) {
  const auto& want = reference()["2b_rigid_body_residuals"];
  const Vec3 n{0.6, 0, 0.8};
  for (double lambda : {1.4, 1.0}) {
    const double h = 0.01, r = (1 + lambda) * (1 + h / 2);
    const auto block = blockAt(1.0, lambda, h, n);
    const Vec6 t{{1, 0.3, -0.2}, {}};
    const Vec6 fi = lubrication::applyRow(block, true, t, t), fj = lubrication::applyRow(block, false, t, t);
    EXPECT_LT(std::max({norm(fi.lin), norm(fi.ang), norm(fj.lin), norm(fj.ang)}), 1e-13);
    // Rigid rotation about the midpoint.
    const Vec3 W{0.2, -0.5, 0.7}, c = (0.5 * r) * n;
    const Vec6 ui{cross(W, -1.0 * c), W}, uj{cross(W, r * n - c), W};
    const Vec6 gi = lubrication::applyRow(block, true, ui, uj), gj = lubrication::applyRow(block, false, ui, uj);
    double worst = 0;
    for (Vec3 v : {gi.lin, gi.ang, gj.lin, gj.ang})
      worst = std::max({worst, std::fabs(v.x), std::fabs(v.y), std::fabs(v.z)});
    EXPECT_NEAR(worst, want[lambda == 1.0 ? "rotation_lambda1" : "rotation"].get<double>(), 1e-12);
  }
}

TEST(PairBlock, SelfBlockMatchesDenseDiagonal) {
  const auto block = blockAt(1.0, 1.4, 0.03, unit({0.3, -0.7, 0.2}));
  const auto M = denseBlock(block);
  for (bool first : {true, false}) {
    double self[36] = {0};
    lubrication::addSelfBlock(block, first, self);
    const int o = first ? 0 : 6;
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) EXPECT_NEAR(self[a * 6 + b], M(o + a, o + b), 1e-13);
  }
}

TEST(PairForces, EqualAndOppositeForUnequalRadii) {
  // Strain force, dashpot and spring forces: F_i + F_j = 0 (momentum), for a 1-1.4 pair.
  const Vec3 n = unit({0.6, -0.48, 0.64});
  const auto c = lubrication::prefactors(1.0, 1.4);
  const Sym3 E{0, 0, 0, 0.5, 0, 0};
  const auto fe = lubrication::strainForce(c, n, lubrication::gapFactors(0.02, 0.01), E);
  EXPECT_LT(norm(fe.Fi + fe.Fj), 1e-13 * norm(fe.Fi));
  const auto block = blockAt(1.0, 1.4, 0.02, n);
  const Vec6 vi{{0.1, -0.3, 0.2}, {0.5, 0.1, -0.2}}, vj{{-0.4, 0.2, 0.7}, {0.3, -0.6, 0.1}};
  const Vec6 fi = lubrication::applyRow(block, true, vi, vj), fj = lubrication::applyRow(block, false, vi, vj);
  EXPECT_LT(norm(fi.lin + fj.lin), 1e-13 * norm(fi.lin));
  // Angular momentum about the origin with r_i = 0, r_j = r n: T_i + T_j + r n x F_j = 0 holds
  // for the translation-only A/B part; the spring law satisfies it exactly.
  contact::ContactLaw law{5000, 2500, 0.5, 0.01, -1};
  const double h = -0.01, r = 2.4 * (1 + h / 2);
  const auto s = contact::springForce(law, 1.0, 1.4, h, n, {1e-4, 2e-4, 0});
  const Vec3 torque = s.Ti + s.Tj + cross(r * n, -1.0 * s.Fi);
  // The spring acts at the contact point, where a_i n and r n - a_j n coincide at h = 0 only.
  EXPECT_LT(norm(torque), 2e-2 * norm(s.Ti));
}

TEST(ContactSpring, TangentialProjectionAndCoulombReference) {
  const auto& ref = reference()["12_tangential_spring_example"];
  for (const char* key : {"fn=5", "fn=20"}) {
    const double fn = key[3] == '5' ? 5.0 : 20.0;
    // Pair 1 - 1.4 (abar = 1.2) with kn chosen so that kn abar^2 |h| equals fn at h = -0.01.
    contact::ContactLaw law{fn / (1.2 * 1.2 * 0.01), 2500, 0.5, 0.01, -1};
    Vec3 xi{0.001, 0.002, 0.0005};
    const bool sticks = contact::projectAndCoulomb(law, 1.0, 1.4, -0.01, {0, 0, 1}, xi);
    const Vec3 want = vec3(ref[key]["xi_after"]);
    EXPECT_NEAR(norm(xi - want), 0, 1e-15) << key;
    EXPECT_EQ(sticks, ref[key]["state"] == "sticking") << key;
    const auto s = contact::springForce(law, 1.0, 1.4, 0.0, {0, 0, 1}, xi);
    EXPECT_NEAR(norm(s.Fi - vec3(ref[key]["f_t"])), 0, 1e-12) << key;
  }
}

TEST(ContactSpring, NormalForcePushesApartWithAbarSquared) {
  const auto& ref = reference()["6_contact_pair_in_shear"];
  const double s2 = 1 / std::sqrt(2.0);
  contact::ContactLaw law{5000, 0, 0, 0.01, -1};
  for (double lambda : {1.0, 1.4}) {
    const auto s = contact::springForce(law, 1.0, lambda, -0.005, {s2, -s2, 0}, {});
    const char* key = lambda == 1.0 ? "lambda=1,h=-0.005,n=compressional,kn=5000"
                                    : "lambda=1.4,h=-0.005,n=compressional,kn=5000";
    EXPECT_NEAR(norm(s.Fi - vec3(ref[key]["normal_spring_force_on_i"])), 0, 1e-12);
  }
}

TEST(Repulsion, MagnitudesOfTheReference) {
  const auto& ref = reference()["7_repulsion_magnitude"];
  repulsion::RepulsionLaw law{1.0, 0.02, 0.14};
  for (auto [ai, aj] : {std::pair{1.0, 1.0}, {1.0, 1.4}, {1.4, 1.4}})
    for (const char* hs : {"-0.01", "0.0", "0.02", "0.1", "0.14", "0.1401"}) {
      const double h = std::stod(hs);
      char key[64];
      std::snprintf(key, sizeof key, "ai=%g,aj=%g,h=%s", ai, aj, hs);
      const double r = (ai + aj) * (1 + h / 2);
      EXPECT_NEAR(repulsion::magnitude(law, ai, aj, r), ref.at(key).get<double>(), 1e-12) << key;
    }
  // Force on i points away from j (along -n).
  const Vec3 f = repulsion::forceOnI(law, 1, 1, 2.02, {1, 0, 0});
  EXPECT_LT(f.x, 0);
}

TEST(Geometry, SphereBoxAndSpeciesNumbers) {
  const auto& ref = reference()["8b_sphere_box"];
  const SpeciesNumbers numbers = bidisperseNumbers(ref["N"].get<int>(), 1.4);
  EXPECT_EQ(numbers.small, ref["N_small"].get<int>());
  EXPECT_EQ(numbers.large, ref["N_large"].get<int>());
  const SimulationState s = randomSpheres(ref["N"].get<int>(), ref["phi"].get<double>(), 1.4, 7);
  EXPECT_NEAR(s.box.L, ref["L"].get<double>(), 1e-5);
}

TEST(LeesEdwards, MinimumImageAndWrap) {
  LeesEdwardsBox box{10, 3};
  // j just above the top boundary's image: d_y = -9.5 -> +0.5 with x shifted by +3.
  const Vec3 d = box.minimumImage(Vec3{1, 0.2, 0} - Vec3{4.1, 9.7, 0});
  EXPECT_NEAR(d.y, 0.5, 1e-14);
  EXPECT_NEAR(d.x, 1 + 3 - 4.1, 1e-14);
  const Vec3 w = box.wrap({2, 10.5, -0.5});
  EXPECT_NEAR(w.y, 0.5, 1e-14);
  EXPECT_NEAR(w.x, 2 - 3 + 10, 1e-14);
  EXPECT_NEAR(w.z, 9.5, 1e-14);
  // The wrapped position is the same physical point: same minimum image to any third point.
  const Vec3 other{1, 1, 1};
  const Vec3 a = box.minimumImage(Vec3{2, 10.5, -0.5} - other), b = box.minimumImage(w - other);
  EXPECT_NEAR(norm(a - b), 0, 1e-12);
}
