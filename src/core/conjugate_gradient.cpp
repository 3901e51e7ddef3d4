#include "conjugate_gradient.hpp"

#include <cmath>

namespace densus {

CgResult conjugateGradient(Backend& backend, const CgOptions& options) {
  using V = SolverVector;
  if (!options.warmStart) backend.zero(V::X);
  const Pair2 bb = backend.dot(V::B, V::B);
  // A zero right-hand side has the zero solution; no iteration can reach a relative residual.
  const Pair2 keep{bb[0] > 0 ? 1.0 : 0.0, bb[1] > 0 ? 1.0 : 0.0};
  if (keep[0] == 0 || keep[1] == 0) backend.scale(V::X, keep);

  backend.applyResistance(V::X, V::Q);
  Pair2 rz = backend.startResidual();
  Pair2 rr = backend.dot(V::R, V::R);
  const double tol2 = options.tolerance * options.tolerance;
  bool done[2];
  for (int c = 0; c < 2; ++c) done[c] = bb[c] == 0 || rr[c] <= tol2 * bb[c];

  CgResult result;
  while (!(done[0] && done[1]) && result.iterations < options.maxIterations) {
    backend.applyResistance(V::P, V::Q);
    const Pair2 pq = backend.dot(V::P, V::Q);
    Pair2 alpha{0, 0};
    for (int c = 0; c < 2; ++c) alpha[c] = done[c] || pq[c] <= 0 ? 0.0 : rz[c] / pq[c];
    const auto [rzNew, rrNew] = backend.updateIterate(alpha);
    ++result.iterations;
    Pair2 beta{0, 0};
    for (int c = 0; c < 2; ++c) {
      if (done[c]) continue;
      rr[c] = rrNew[c];
      done[c] = rr[c] <= tol2 * bb[c];
      beta[c] = done[c] ? 0.0 : rzNew[c] / rz[c];
      rz[c] = rzNew[c];
    }
    backend.updateDirection(beta);
  }
  for (int c = 0; c < 2; ++c) result.residual[c] = bb[c] > 0 ? std::sqrt(rr[c] / bb[c]) : 0.0;
  result.converged = done[0] && done[1];
  return result;
}

}  // namespace densus
