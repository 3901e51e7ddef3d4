#pragma once
// Jacobi-preconditioned conjugate gradient on R_FU, both right-hand sides of the stress split
// at once (one operator application serves both), warm-started from the previous solution.
#include <string>
#include <vector>

#include "backend.hpp"

namespace densus {

struct CgOptions {
  double tolerance = 1e-6;   // on ||r|| / ||b|| of each column
  int maxIterations = 5000;
  bool warmStart = true;
  // A stall: the best relative residual of a column did not drop by 10% within this many
  // iterations (0: never declared; the iteration limit still applies).
  int stallIterations = 1000;
};

struct CgResult {
  int iterations = 0;
  PerColumn residual{0, 0};      // final relative residual per column
  bool converged = false;
  // Why it stopped without converging: "" (converged), "iteration limit", "stalled",
  // "not positive definite" (p.Rp <= 0: the operator lost definiteness) or "non-finite".
  std::string failure;
  std::vector<PerColumn> history;  // relative residual per column before each iteration, and at the end
};

// Solves R_FU X = B for both columns, X on entry is the initial guess (warm start).
CgResult conjugateGradient(Backend& backend, const CgOptions& options);

}  // namespace densus
