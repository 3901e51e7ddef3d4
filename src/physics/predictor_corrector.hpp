#pragma once
// The predictor-corrector of PHYSICS.md §10.1 per particle and per integrated stretch: one
// source for every backend's moves. V are non-affine velocities; the affine part gamma_dot y
// is added here. Both sub-steps start from the state saved at the step's start.
#include "vec3.hpp"

namespace densus {

// Predictor: U^- dt, the affine part at the saved y.
DENSUS_HD Vec3 predictorDisplacement(Vec6 V, Vec3 saved, double gammaDot, double dt) {
  return dt * (V.lin + Vec3{gammaDot * saved.y, 0, 0});
}
// Corrector: the mean of the predictor's displacement and U^+ dt, whose affine part uses the
// unwrapped predictor position (a particle that crossed the y boundary mid-step moves
// consistently).
DENSUS_HD Vec3 correctorDisplacement(Vec6 V, Vec3 saved, Vec3 predictor, double gammaDot,
                                     double dt) {
  const Vec3 affine{gammaDot * (saved.y + predictor.y), 0, 0};
  const Vec3 second = dt * (V.lin + affine);
  return 0.5 * (predictor + second);
}
// The non-affine displacement of the step, for the Verlet rule.
DENSUS_HD Vec3 nonAffineDisplacement(Vec6 predictor, Vec6 corrector, double dt) {
  return (0.5 * dt) * (predictor.lin + corrector.lin);
}

// An integrated stretch: Euler for the predictor, Heun (the mean of both rates) for the corrector.
DENSUS_HD Vec3 predictorStretch(Vec3 saved, Vec3 rate, double dt) { return saved + dt * rate; }
DENSUS_HD Vec3 correctorStretch(Vec3 saved, Vec3 ratePredictor, Vec3 rateCorrector, double dt) {
  return saved + (0.5 * dt) * (ratePredictor + rateCorrector);
}
// A contact that existed at the step's start: its second rate is the corrector's when it was
// still in contact at the predictor geometry, else the predictor's own (§10.3).
DENSUS_HD Vec3 correctorContactStretch(Vec3 saved, Vec3 ratePredictor, Vec3 rateCorrector,
                                       bool inContactAtPredictor, double dt) {
  return correctorStretch(saved, ratePredictor, inContactAtPredictor ? rateCorrector : ratePredictor, dt);
}

}  // namespace densus
