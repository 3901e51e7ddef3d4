#pragma once
// The scalar logic of the Jacobi-preconditioned CG on both columns of the stress split: when to
// start, alpha and beta, convergence, stall windows and failures. Host and device: the host loop
// (conjugate_gradient.cpp), the CUDA kernel loop and the one-launch cluster solve all step this
// one state, so their decisions are the same by construction.
#include <cmath>

#include "physics/hostdevice.hpp"

namespace densus {

DENSUS_HD bool finite(double x) {
#if defined(__CUDA_ARCH__)
  return isfinite(x);
#else
  return std::isfinite(x);
#endif
}

// Why a solve stopped without converging.
enum class CgFailure : int {
  None = 0,
  NonFinite,            // a non-finite scalar (b, r.r, r.z or p.Rp)
  NotPositiveDefinite,  // p.Rp <= 0: the operator lost definiteness
  Stalled,              // the best residual of a column did not drop by 10% within the window
  IterationLimit,
};

// When a solve stops: the tolerance on ||r|| / ||b|| squared, the iteration limit, the stall
// window (0: no stall is declared).
struct CgLimits {
  double tol2;
  int maxIterations, stallIterations;
};

struct CgControl {
  double bb[2], rz[2], rr[2], alpha[2], beta[2];
  double pq[2];    // (P.Q) per column, written by the iteration before cgAlpha
  double sums[4];  // (R.Z)_0, (R.Z)_1, (R.R)_0, (R.R)_1, written by the iteration before cgAdvance
  double windowBest[2];
  double tol2;     // tolerance squared
  int windowStart[2];
  int done[2];
  int iterations, maxIterations, stallIterations;
  CgFailure failure;
  int active;  // 0 once the loop stops: later iterations are no-ops
};

DENSUS_HD double relativeResidual(const CgControl& ctl, int c) {
  return ctl.bb[c] > 0 ? sqrt(ctl.rr[c] / ctl.bb[c]) : 0.0;
}

// The state before the first iteration from b.b, r.z and r.r per column.
DENSUS_HD CgControl cgStart(const CgLimits& limits, const double bb[2], const double rz[2],
                            const double rr[2]) {
  CgControl ctl{};
  ctl.tol2 = limits.tol2;
  ctl.maxIterations = limits.maxIterations;
  ctl.stallIterations = limits.stallIterations;
  ctl.failure = CgFailure::None;
  for (int c = 0; c < 2; ++c) {
    ctl.bb[c] = bb[c];
    ctl.rz[c] = rz[c];
    ctl.rr[c] = rr[c];
    ctl.windowBest[c] = rr[c];
    ctl.windowStart[c] = 0;
    ctl.done[c] = bb[c] == 0 || rr[c] <= ctl.tol2 * bb[c];
  }
  if (!finite(bb[0] + bb[1] + rr[0] + rr[1])) ctl.failure = CgFailure::NonFinite;
  ctl.active = ctl.failure == CgFailure::None && !(ctl.done[0] && ctl.done[1]) && ctl.maxIterations > 0;
  return ctl;
}

// alpha = r.z / p.Rp per column not done; a non-finite or non-positive p.Rp stops the loop
// before the iterate moves.
DENSUS_HD void cgAlpha(CgControl& ctl) {
  for (int c = 0; c < 2; ++c) {
    ctl.alpha[c] = 0.0;
    if (ctl.done[c]) continue;
    if (!finite(ctl.pq[c])) ctl.failure = CgFailure::NonFinite;
    else if (ctl.pq[c] <= 0) ctl.failure = CgFailure::NotPositiveDefinite;
    else ctl.alpha[c] = ctl.rz[c] / ctl.pq[c];
  }
  if (ctl.failure != CgFailure::None) ctl.active = 0;
}

// After the iterate moved (ctl.sums): convergence, beta, the stall windows, and whether to go on.
DENSUS_HD void cgAdvance(CgControl& ctl) {
  ++ctl.iterations;
  for (int c = 0; c < 2; ++c) {
    ctl.beta[c] = 0.0;
    if (ctl.done[c]) continue;
    const double rzNew = ctl.sums[c];
    ctl.rr[c] = ctl.sums[2 + c];
    if (!finite(ctl.rr[c]) || !finite(rzNew)) ctl.failure = CgFailure::NonFinite;
    ctl.done[c] = ctl.rr[c] <= ctl.tol2 * ctl.bb[c];
    ctl.beta[c] = ctl.done[c] ? 0.0 : rzNew / ctl.rz[c];
    ctl.rz[c] = rzNew;
    if (ctl.rr[c] < 0.81 * ctl.windowBest[c]) {  // the residual dropped by 10%: a new window
      ctl.windowBest[c] = ctl.rr[c];
      ctl.windowStart[c] = ctl.iterations;
    } else if (!ctl.done[c] && ctl.stallIterations > 0 &&
               ctl.iterations - ctl.windowStart[c] >= ctl.stallIterations) {
      ctl.failure = CgFailure::Stalled;
    }
  }
  if (ctl.failure != CgFailure::None || (ctl.done[0] && ctl.done[1]) ||
      ctl.iterations >= ctl.maxIterations)
    ctl.active = 0;
}

// The relative residuals after the control's last iteration, at history[2 * iterations].
DENSUS_HD void recordResidual(const CgControl& ctl, double* history) {
  for (int c = 0; c < 2; ++c) history[2 * ctl.iterations + c] = relativeResidual(ctl, c);
}

DENSUS_HD bool cgConverged(const CgControl& ctl) {
  return ctl.failure == CgFailure::None && ctl.done[0] && ctl.done[1];
}
// The failure of a stopped solve: IterationLimit when it neither converged nor failed otherwise.
DENSUS_HD CgFailure cgOutcome(const CgControl& ctl) {
  if (ctl.failure != CgFailure::None || cgConverged(ctl)) return ctl.failure;
  return CgFailure::IterationLimit;
}

}  // namespace densus
