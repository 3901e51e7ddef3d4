#include "conjugate_gradient.hpp"

#include <cmath>

namespace densus {

const char* describe(CgFailure failure) {
  switch (failure) {
    case CgFailure::None: return "";
    case CgFailure::NonFinite: return "non-finite";
    case CgFailure::NotPositiveDefinite: return "not positive definite";
    case CgFailure::Stalled: return "stalled";
    case CgFailure::IterationLimit: return "iteration limit";
  }
  return "unknown";
}

CgControl startConjugateGradient(Backend& backend, const CgOptions& options) {
  using V = SolverVector;
  if (!options.warmStart) backend.zero(V::X);
  const PerColumn bb = backend.dot(V::B, V::B);
  // A zero right-hand side has the zero solution; no iteration can reach a relative residual.
  const PerColumn keep{bb[0] > 0 ? 1.0 : 0.0, bb[1] > 0 ? 1.0 : 0.0};
  if (keep[0] == 0 || keep[1] == 0) backend.scale(V::X, keep);
  backend.applyResistance(V::X, V::Q);
  const PerColumn rz = backend.startResidual();
  const PerColumn rr = backend.dot(V::R, V::R);
  return cgStart(limitsOf(options), bb.data(), rz.data(), rr.data());
}

CgResult cgResult(const CgControl& control, std::vector<PerColumn> history) {
  CgResult result;
  result.iterations = control.iterations;
  result.residual = {relativeResidual(control, 0), relativeResidual(control, 1)};
  result.converged = cgConverged(control);
  result.failure = cgOutcome(control);
  result.history = std::move(history);
  return result;
}

CgResult conjugateGradient(Backend& backend, const CgOptions& options) {
  if (CgResult onDevice; backend.runConjugateGradient(options, onDevice)) return onDevice;
  using V = SolverVector;
  CgControl ctl = startConjugateGradient(backend, options);
  auto residuals = [&] { return PerColumn{relativeResidual(ctl, 0), relativeResidual(ctl, 1)}; };
  std::vector<PerColumn> history{residuals()};
  while (ctl.active) {
    backend.applyResistance(V::P, V::Q);
    const PerColumn pq = backend.dot(V::P, V::Q);
    ctl.pq[0] = pq[0], ctl.pq[1] = pq[1];
    cgAlpha(ctl);
    if (!ctl.active) break;
    const auto [rz, rr] = backend.updateIterate({ctl.alpha[0], ctl.alpha[1]});
    ctl.sums[0] = rz[0], ctl.sums[1] = rz[1], ctl.sums[2] = rr[0], ctl.sums[3] = rr[1];
    cgAdvance(ctl);
    history.push_back(residuals());
    backend.updateDirection({ctl.beta[0], ctl.beta[1]});
  }
  return cgResult(ctl, std::move(history));
}

}  // namespace densus
