#pragma once
// Jacobi-preconditioned conjugate gradient on R_FU, both right-hand sides of the stress split
// at once (one operator application serves both), warm-started from the previous solution.
#include "backend.hpp"

namespace densus {

struct CgOptions {
  double tolerance = 1e-6;   // on ||r|| / ||b|| of each column
  int maxIterations = 5000;
  bool warmStart = true;
};

struct CgResult {
  int iterations = 0;
  Pair2 residual{0, 0};      // final relative residual per column
  bool converged = false;
};

// Solves R_FU X = B for both columns, X on entry is the initial guess (warm start).
CgResult conjugateGradient(Backend& backend, const CgOptions& options);

}  // namespace densus
