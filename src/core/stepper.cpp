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
  t.cohesion = gammaDot * s.prop.cohesion + s.indep.cohesion;
  return t;
}

bool finite(const Sym3& s) {
  return std::isfinite(s.xx) && std::isfinite(s.yy) && std::isfinite(s.zz) && std::isfinite(s.xy) &&
         std::isfinite(s.xz) && std::isfinite(s.yz);
}

// The relative residuals of a solve at iterations 0, 1, 2, 4, 8, ... and the last four.
std::string historyText(const CgResult& cg) {
  std::ostringstream out;
  out.precision(3);
  out << "residual history of the failing solve (iteration: column 0, column 1):";
  const std::size_t n = cg.history.size();
  std::size_t next = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const bool power = k == next;
    if (power) next = next == 0 ? 1 : 2 * next;
    if (!power && k + 4 < n) continue;
    out << " " << k << ": " << cg.history[k][0] << ", " << cg.history[k][1] << ";";
  }
  return out.str();
}

}  // namespace

void Stepper::fail(const std::string& what) const {
  throw NumericalError(where_ + ": " + what, lastCg_.history.empty() ? "" : historyText(lastCg_));
}

Evaluation Stepper::evaluate() {
  backend_.computeRhs();
  backend_.prepareOperator();
  lastCg_ = conjugateGradient(backend_, settings_.cg);
  const CgResult& cg = lastCg_;
  Evaluation e;
  e.cgIterations = cg.iterations;
  e.cgResidual = std::max(cg.residual[0], cg.residual[1]);
  if (!cg.converged) {
    std::ostringstream msg;
    msg << "conjugate gradient ";
    if (cg.failure == CgFailure::Stalled)
      msg << "stalled: the residual did not drop by 10% within " << settings_.cg.stallIterations
          << " iterations (stopped after " << cg.iterations << ")";
    else if (cg.failure == CgFailure::NotPositiveDefinite)
      msg << "broke down at iteration " << cg.iterations
          << ": the resistance operator is not positive definite (p.R p <= 0)";
    else if (cg.failure == CgFailure::NonFinite)
      msg << "produced a non-finite value at iteration " << cg.iterations;
    else
      msg << "did not converge in " << cg.iterations << " iterations";
    msg << " (relative residuals " << cg.residual[0] << ", " << cg.residual[1] << ", tolerance "
        << settings_.cg.tolerance << ")";
    fail(msg.str());
  }
  e.split = backend_.stresslets();
  if (settings_.stressControl) {
    const double prop = e.split.prop.total().xy, indep = e.split.indep.total().xy;
    if (!(prop > 0)) {
      std::ostringstream msg;
      msg << "rate-proportional shear stress " << prop << " is not positive (dissipation must be)";
      fail(msg.str());
    }
    e.gammaDot = (settings_.target - indep) / prop;  // §9.3, may be negative
  } else {
    e.gammaDot = settings_.target;
  }
  e.byEffect = combine(e.split, e.gammaDot);
  e.stress = e.byEffect.total();
  if (!std::isfinite(e.gammaDot) || !finite(e.stress) || !finite(e.split.prop.total()) ||
      !finite(e.split.indep.total())) {
    std::ostringstream msg;
    msg << "non-finite shear rate or stress (shear rate " << e.gammaDot << ", stress xy " << e.stress.xy
        << ", xx " << e.stress.xx << ")";
    fail(msg.str());
  }
  return e;
}

double Stepper::timeStep(double g1, double maxStrain, const TimeDependentControl* control) {
  // §10.2: dt = epsilon / v_max, capped by epsilon / |gamma_dot| and the optional max dt.
  const double vmax = backend_.maxVelocity(g1);
  if (!std::isfinite(vmax)) {
    std::ostringstream msg;
    msg << "non-finite velocity bound v_max = " << vmax;
    fail(msg.str());
  }
  double dt;
  if (vmax > 0) dt = settings_.epsilon / vmax;
  else if (g1 != 0) dt = settings_.epsilon / std::fabs(g1);
  else if (control) dt = control->until - control->time;  // at rest now, the control moves on
  else fail("nothing moves (zero velocity and zero shear rate)");
  if (g1 != 0) dt = std::min(dt, settings_.epsilon / std::fabs(g1));
  if (settings_.maxDt > 0) dt = std::min(dt, settings_.maxDt);
  if (control && control->maxDt > 0) dt = std::min(dt, control->maxDt);
  bool truncated = g1 != 0 && std::fabs(g1) * dt > maxStrain;
  if (truncated) dt = maxStrain / std::fabs(g1);
  if (control && control->time + dt > control->until) {  // land on the control's next sample
    dt = control->until - control->time;
    truncated = true;
  }
  if (!(dt > 0) || !std::isfinite(dt)) {
    std::ostringstream msg;
    msg << "time step dt = " << dt << " is not positive and finite (v_max " << vmax << ")";
    fail(msg.str());
  }
  // Collapse guard. A step cut short to land on a stage end is neither small nor typical.
  TimeStepState& t = timeStep_;
  if (!truncated) {
    if (t.typical > 0 && dt < settings_.collapseFraction * t.typical) {
      if (++t.smallSteps >= settings_.collapseSteps) {
        std::ostringstream msg;
        msg << "time step collapsed: dt = " << dt << " has been below " << settings_.collapseFraction
            << " times the typical step " << t.typical << " for " << t.smallSteps
            << " consecutive steps (v_max " << vmax << ", shear rate " << g1
            << "); springs far stiffer than the defaults (contact.kn, dimer.stiffness) can outrun the step "
               "and collapse it so, and a smaller integrator.epsilon follows them";
        fail(msg.str());
      }
    } else {
      t.smallSteps = 0;
      t.typical = t.typical > 0 ? t.typical + 0.01 * (dt - t.typical) : dt;
    }
  }
  return dt;
}

StepResult Stepper::step(double maxStrain, const std::string& where, const TimeDependentControl* control) {
  where_ = where;
  backend_.beginStep();
  Evaluation predictor;
  double dt = 0;
  try {
    if (control) settings_.target = control->target(control->time);
    predictor = evaluate();
    dt = timeStep(predictor.gammaDot, maxStrain, control);
  } catch (const NumericalError& e) {
    throw NumericalError(e.what(), e.detail(), true);  // nothing has moved yet
  }
  const double g1 = predictor.gammaDot;

  const double L = backend_.box().L;
  backend_.predictorMove(g1, dt, g1 * L * dt);
  backend_.updatePairs(false);
  where_ = where + " (corrector)";
  if (control) settings_.target = control->target(control->time + dt);
  Evaluation corrector;
  try {
    corrector = evaluate();
  } catch (const NumericalError& e) {
    throw NumericalError(e.what(), e.detail(), backend_.revertStep());
  }
  const double g2 = corrector.gammaDot;
  // §10.4: shift and strain advance with the same rate as the affine motion.
  const double strain = settings_.leesEdwardsPredictorRate ? g1 * dt : 0.5 * (g1 + g2) * dt;
  backend_.correctorMove(g2, dt, strain * L);
  backend_.updatePairs(true);

  StepResult r;
  r.dt = dt;
  r.strainIncrement = strain;
  r.predictor = predictor;
  r.corrector = corrector;
  r.cgIterations = predictor.cgIterations + corrector.cgIterations;
  r.cgResidual = std::max(predictor.cgResidual, corrector.cgResidual);
  return r;
}

}  // namespace densus
