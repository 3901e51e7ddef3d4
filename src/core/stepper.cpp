#include "stepper.hpp"

#include <cmath>
#include <sstream>

namespace densus {
namespace {

StressByEffect combine(const StressSplit& s, double gammaDot) {
  StressByEffect t;
  t.solvent = gammaDot * s.prop.solvent + s.indep.solvent;
  t.hydrodynamic = gammaDot * s.prop.hydrodynamic + s.indep.hydrodynamic;
  t.contact = gammaDot * s.prop.contact + s.indep.contact;
  t.repulsion = gammaDot * s.prop.repulsion + s.indep.repulsion;
  t.bond = gammaDot * s.prop.bond + s.indep.bond;
  return t;
}

}  // namespace

Evaluation Stepper::evaluate() {
  backend_.computeRhs();
  backend_.prepareOperator();
  const CgResult cg = conjugateGradient(backend_, settings_.cg);
  Evaluation e;
  e.cgIterations = cg.iterations;
  e.cgResidual = std::max(cg.residual[0], cg.residual[1]);
  if (!cg.converged) {
    std::ostringstream msg;
    msg << where_ << ": conjugate gradient did not converge in " << cg.iterations
        << " iterations (relative residuals " << cg.residual[0] << ", " << cg.residual[1]
        << ", tolerance " << settings_.cg.tolerance << ")";
    throw NumericalError(msg.str());
  }
  e.split = backend_.stresslets();
  if (settings_.stressControl) {
    const double prop = e.split.prop.total().xy, indep = e.split.indep.total().xy;
    if (!(prop > 0)) {
      std::ostringstream msg;
      msg << where_ << ": rate-proportional shear stress " << prop
          << " is not positive (dissipation must be)";
      throw NumericalError(msg.str());
    }
    e.gammaDot = (settings_.target - indep) / prop;  // §9.3, may be negative
  } else {
    e.gammaDot = settings_.target;
  }
  e.byEffect = combine(e.split, e.gammaDot);
  e.stress = e.byEffect.total();
  if (!std::isfinite(e.gammaDot) || !std::isfinite(e.stress.xx) || !std::isfinite(e.stress.xy)) {
    throw NumericalError(where_ + ": non-finite shear rate or stress");
  }
  return e;
}

StepResult Stepper::step(double maxStrain, const std::string& where) {
  where_ = where;
  backend_.beginStep();
  const Evaluation predictor = evaluate();
  const double g1 = predictor.gammaDot;

  // §10.2: dt = epsilon / v_max, capped by epsilon / |gamma_dot| and the optional max dt.
  const double vmax = backend_.maxVelocity(g1);
  double dt;
  if (vmax > 0) dt = settings_.epsilon / vmax;
  else if (g1 != 0) dt = settings_.epsilon / std::fabs(g1);
  else throw NumericalError(where + ": nothing moves (zero velocity and zero shear rate)");
  if (g1 != 0) dt = std::min(dt, settings_.epsilon / std::fabs(g1));
  if (settings_.maxDt > 0) dt = std::min(dt, settings_.maxDt);
  if (g1 != 0 && std::fabs(g1) * dt > maxStrain) dt = maxStrain / std::fabs(g1);

  const double L = backend_.box().L;
  backend_.predictorMove(g1, dt, g1 * L * dt);
  backend_.updatePairs(false);
  where_ = where + " (corrector)";
  const Evaluation corrector = evaluate();
  const double g2 = corrector.gammaDot;
  // §10.4: shift and strain advance with the same rate as the affine motion.
  const double strain = settings_.leesEdwardsPredictorRate ? g1 * dt : 0.5 * (g1 + g2) * dt;
  backend_.correctorMove(g2, dt, strain * L);
  backend_.updatePairs(true);

  StepResult r;
  r.dt = dt;
  r.strainIncrement = strain;
  r.corrector = corrector;
  r.cgIterations = predictor.cgIterations + corrector.cgIterations;
  r.cgResidual = std::max(predictor.cgResidual, corrector.cgResidual);
  return r;
}

}  // namespace densus
