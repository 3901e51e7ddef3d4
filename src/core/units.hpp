#pragma once
// Unit conversions, done once (PHYSICS.md §1). Code units: a = 1, eta_f = 1/(6 pi), F0 = A_R.
#include <cmath>

#include "scene.hpp"

namespace densus::units {

constexpr double pi = 3.14159265358979323846;
constexpr double eta_f = 1.0 / (6.0 * pi);

// tau/sigma_r (sigma_r = A_R / (6 pi a^2), §1.2) to code units.
inline double stressToCode(double tauHat) { return tauHat / (6.0 * pi); }
inline double stressFromCode(double tauCode) { return tauCode * 6.0 * pi; }

// The stress that stiffnesses are scaled with (§1.2, §11): the applied stress in stress control,
// the solvent stress eta_f |gamma_dot| in rate control. Zero rate (relaxation) gives 1 (absolute).
inline double stiffnessStressScale(const std::string& mode, double value) {
  if (mode == "stress") return stressToCode(std::fabs(value));
  const double s = eta_f * std::fabs(value);
  return s > 0 ? s : 1.0;
}

}  // namespace densus::units
