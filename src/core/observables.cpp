#include "observables.hpp"

#include "units.hpp"

namespace densus {

Rheology rheologyFromStress(const Sym3& s, double gammaDot) {
  Rheology r;
  r.N1 = s.xx - s.yy;
  r.N2 = s.yy - s.zz;
  r.pressure = -trace(s) / 3.0;
  const double viscous = units::eta_f * gammaDot;
  if (gammaDot != 0) {
    r.eta_r = s.xy / viscous;
    r.N1_eta = r.N1 / viscous;
    r.N2_eta = r.N2 / viscous;
  }
  if (s.xy != 0) {
    r.N1_tau = r.N1 / s.xy;
    r.N2_tau = r.N2 / s.xy;
  }
  if (r.pressure != 0) {
    r.mu_M = s.xy / r.pressure;
    r.J = viscous / r.pressure;
  }
  return r;
}

}  // namespace densus
