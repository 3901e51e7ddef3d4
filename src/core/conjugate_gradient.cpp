#include "conjugate_gradient.hpp"

#include <cmath>

namespace densus {

CgResult conjugateGradient(Backend& backend, const CgOptions& options) {
  if (CgResult onDevice; backend.runConjugateGradient(options, onDevice)) return onDevice;
  using V = SolverVector;
  if (!options.warmStart) backend.zero(V::X);
  const PerColumn bb = backend.dot(V::B, V::B);
  // A zero right-hand side has the zero solution; no iteration can reach a relative residual.
  const PerColumn keep{bb[0] > 0 ? 1.0 : 0.0, bb[1] > 0 ? 1.0 : 0.0};
  if (keep[0] == 0 || keep[1] == 0) backend.scale(V::X, keep);

  backend.applyResistance(V::X, V::Q);
  PerColumn rz = backend.startResidual();
  PerColumn rr = backend.dot(V::R, V::R);
  const double tol2 = options.tolerance * options.tolerance;
  bool done[2];
  for (int c = 0; c < 2; ++c) done[c] = bb[c] == 0 || rr[c] <= tol2 * bb[c];

  CgResult result;
  auto relative = [&] {
    PerColumn r{0, 0};
    for (int c = 0; c < 2; ++c) r[c] = bb[c] > 0 ? std::sqrt(rr[c] / bb[c]) : 0.0;
    return r;
  };
  // Stall detection: per column, the best rr and the iteration where the current window began.
  PerColumn windowBest = rr;
  int windowStart[2] = {0, 0};
  result.history.push_back(relative());
  if (!std::isfinite(bb[0] + bb[1] + rr[0] + rr[1])) result.failure = "non-finite";
  while (result.failure.empty() && !(done[0] && done[1]) && result.iterations < options.maxIterations) {
    backend.applyResistance(V::P, V::Q);
    const PerColumn pq = backend.dot(V::P, V::Q);
    PerColumn alpha{0, 0};
    for (int c = 0; c < 2; ++c) {
      if (done[c]) continue;
      if (!std::isfinite(pq[c])) result.failure = "non-finite";
      else if (pq[c] <= 0) result.failure = "not positive definite";
      else alpha[c] = rz[c] / pq[c];
    }
    if (!result.failure.empty()) break;
    const auto [rzNew, rrNew] = backend.updateIterate(alpha);
    ++result.iterations;
    PerColumn beta{0, 0};
    for (int c = 0; c < 2; ++c) {
      if (done[c]) continue;
      rr[c] = rrNew[c];
      if (!std::isfinite(rr[c]) || !std::isfinite(rzNew[c])) result.failure = "non-finite";
      done[c] = rr[c] <= tol2 * bb[c];
      beta[c] = done[c] ? 0.0 : rzNew[c] / rz[c];
      rz[c] = rzNew[c];
      if (rr[c] < 0.81 * windowBest[c]) {  // the residual dropped by 10%: a new window
        windowBest[c] = rr[c];
        windowStart[c] = result.iterations;
      } else if (!done[c] && options.stallIterations > 0 &&
                 result.iterations - windowStart[c] >= options.stallIterations) {
        result.failure = "stalled";
      }
    }
    result.history.push_back(relative());
    backend.updateDirection(beta);
  }
  result.residual = relative();
  result.converged = result.failure.empty() && done[0] && done[1];
  if (!result.converged && result.failure.empty()) result.failure = "iteration limit";
  return result;
}

}  // namespace densus
