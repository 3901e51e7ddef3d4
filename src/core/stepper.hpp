#pragma once
// One time step: predictor-corrector with the adaptive time step (PHYSICS.md §10) under stress
// control (§9.3) or rate control. Talks only to the Backend.
#include <stdexcept>
#include <string>

#include "backend.hpp"
#include "conjugate_gradient.hpp"

namespace densus {

// A numerical failure (CG not converged, non-positive dissipation, non-finite values).
// The CLI exits with code 3.
class NumericalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ControlSettings {
  bool stressControl = true;
  double target = 0;        // tau in code units (stress) or gamma_dot (rate)
  double epsilon = 5e-4;
  double maxDt = 0;         // 0: no cap
  bool leesEdwardsPredictorRate = false;  // compat (§10.4)
  CgOptions cg;
};

// The result of one solve at a fixed configuration.
struct Evaluation {
  double gammaDot = 0;
  StressSplit split;
  Sym3 stress;               // total, gamma_dot * prop + indep
  StressByEffect byEffect;   // the same per effect
  int cgIterations = 0;
  double cgResidual = 0;
};

struct StepResult {
  double dt = 0, strainIncrement = 0;
  Evaluation corrector;      // the reported state (§10.1 step 3)
  int cgIterations = 0;      // both solves
  double cgResidual = 0;     // worst of both solves
};

class Stepper {
 public:
  Stepper(Backend& backend, const ControlSettings& settings) : backend_(backend), settings_(settings) {}

  void setTarget(double target) { settings_.target = target; }
  const ControlSettings& settings() const { return settings_; }

  // Solves at the current configuration (pairs must be up to date).
  Evaluation evaluate();
  // One step, truncated so that |strain increment| does not exceed maxStrain (> 0) when the
  // predictor rate is used to estimate it. `where` names the step in error messages.
  StepResult step(double maxStrain, const std::string& where);

 private:
  Backend& backend_;
  ControlSettings settings_;
  std::string where_;
};

}  // namespace densus
