#pragma once
// The resistance operator of a CPU backend assembled densely (one application per unit vector),
// checked for symmetry and positive definiteness, and the CG solution checked against a direct
// Eigen solve of the same right-hand sides. Shared by the sphere and dimer tests.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "backends/cpu/cpu_backend.hpp"
#include "core/conjugate_gradient.hpp"

namespace densus::testing {

// computeRhs and prepareOperator must have been called; `unknowns` = rows of X / 12.
inline void expectCgEqualsDenseSolve(cpu::CpuBackend& backend, std::size_t unknowns) {
  const int dim = static_cast<int>(6 * unknowns);
  Eigen::MatrixXd R(dim, dim), B(dim, 2);
  auto& X = backend.vector(SolverVector::X);
  auto& Q = backend.vector(SolverVector::Q);
  const std::vector<double> rhs = backend.vector(SolverVector::B);
  auto index = [](int row, int column) { return (row / 6) * 12 + column * 6 + row % 6; };
  for (int col = 0; col < dim; ++col) {
    std::fill(X.begin(), X.end(), 0.0);
    X[index(col, 0)] = 1;
    backend.applyResistance(SolverVector::X, SolverVector::Q);
    for (int row = 0; row < dim; ++row) R(row, col) = Q[index(row, 0)];
  }
  for (int row = 0; row < dim; ++row)
    for (int c = 0; c < 2; ++c) B(row, c) = rhs[index(row, c)];
  EXPECT_LT((R - R.transpose()).cwiseAbs().maxCoeff(), 1e-12 * R.cwiseAbs().maxCoeff());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(R);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
  const Eigen::MatrixXd direct = R.ldlt().solve(B);
  std::fill(X.begin(), X.end(), 0.0);
  CgOptions options;
  options.tolerance = 1e-12;
  ASSERT_TRUE(conjugateGradient(backend, options).converged);
  for (int c = 0; c < 2; ++c) {
    Eigen::VectorXd cg(dim);
    for (int row = 0; row < dim; ++row) cg[row] = X[index(row, c)];
    EXPECT_LT((cg - direct.col(c)).norm(), 1e-8 * direct.col(c).norm()) << "column " << c;
  }
}

}  // namespace densus::testing
