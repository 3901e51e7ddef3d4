#pragma once
// The resistance operator of a backend assembled densely (one application per unit vector),
// checked for symmetry and positive definiteness, and the CG solution checked against a direct
// Eigen solve of the same right-hand sides. Shared by the sphere, dimer and robustness tests;
// goes through the Backend interface only, so it checks every backend.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "core/backend.hpp"
#include "core/conjugate_gradient.hpp"

namespace densus::testing {

// computeRhs and prepareOperator must have been called; `unknowns` = rows of X / 12.
inline void expectCgEqualsDenseSolve(Backend& backend, std::size_t unknowns) {
  const int dim = static_cast<int>(6 * unknowns);
  Eigen::MatrixXd R(dim, dim), B(dim, 2);
  const std::vector<double> rhs = backend.readVector(SolverVector::B);
  ASSERT_EQ(rhs.size(), 12 * unknowns);
  auto index = [](int row, int column) { return (row / 6) * 12 + column * 6 + row % 6; };
  std::vector<double> x(rhs.size(), 0.0);
  for (int col = 0; col < dim; ++col) {
    x[index(col, 0)] = 1;
    backend.writeVector(SolverVector::X, x);
    x[index(col, 0)] = 0;
    backend.applyResistance(SolverVector::X, SolverVector::Q);
    const std::vector<double> Q = backend.readVector(SolverVector::Q);
    for (int row = 0; row < dim; ++row) R(row, col) = Q[index(row, 0)];
  }
  for (int row = 0; row < dim; ++row)
    for (int c = 0; c < 2; ++c) B(row, c) = rhs[index(row, c)];
  EXPECT_LT((R - R.transpose()).cwiseAbs().maxCoeff(), 1e-12 * R.cwiseAbs().maxCoeff());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(R);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
  const Eigen::MatrixXd direct = R.ldlt().solve(B);
  backend.writeVector(SolverVector::X, x);  // a cold start
  CgOptions options;
  options.tolerance = 1e-12;
  ASSERT_TRUE(conjugateGradient(backend, options).converged);
  const std::vector<double> X = backend.readVector(SolverVector::X);
  for (int c = 0; c < 2; ++c) {
    Eigen::VectorXd cg(dim);
    for (int row = 0; row < dim; ++row) cg[row] = X[index(row, c)];
    EXPECT_LT((cg - direct.col(c)).norm(), 1e-8 * direct.col(c).norm()) << "column " << c;
  }
}

}  // namespace densus::testing
