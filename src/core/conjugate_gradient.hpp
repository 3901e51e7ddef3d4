#pragma once
// Jacobi-preconditioned conjugate gradient on R_FU, both right-hand sides of the stress split
// at once (one operator application serves both), warm-started from the previous solution.
#include <string>
#include <vector>

#include "backend.hpp"
#include "cg_control.hpp"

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
  CgFailure failure = CgFailure::None;  // why it stopped without converging
  std::vector<PerColumn> history;  // relative residual per column before each iteration, and at the end
};

inline CgLimits limitsOf(const CgOptions& o) {
  return {o.tolerance * o.tolerance, o.maxIterations, o.stallIterations};
}

// Solves R_FU X = B for both columns, X on entry is the initial guess (warm start).
CgResult conjugateGradient(Backend& backend, const CgOptions& options);

// The set-up of a solve through the Backend's vector operations (warm or cold start, a zero
// column's solution set to zero, Q = R X, R = B - Q, Z = M^-1 R, P = Z), and its control state;
// used by the host loop and by a backend's device loop.
CgControl startConjugateGradient(Backend& backend, const CgOptions& options);
// The result of a stopped solve from its control state and residual history.
CgResult cgResult(const CgControl& control, std::vector<PerColumn> history);

// "" for None, else a few words: "iteration limit", "stalled", ...
const char* describe(CgFailure failure);

}  // namespace densus
