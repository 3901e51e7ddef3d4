#pragma once
// Rigid dimers (dimer.bond = "rigid"): the kinematics of a body of two spheres, one source for
// every backend's per-body loop. In non-affine variables a sphere of a body moves with
// v = V + W x arm - E^.arm gamma_dot, w = W, where arm = r_p - r_c: the body does not follow
// the strain part of the flow. With V_sphere = Pi X - gamma_dot e (e = E^.arm) the projected
// system is Pi^T R Pi X = Pi^T (B + R e gamma_dot); the constraint forces drop out of Pi^T
// (they sum to zero force and torque per body).
#include "box.hpp"
#include "dimer_bond.hpp"
#include "pair_terms.hpp"
#include "vec3.hpp"

namespace densus {

DENSUS_HD Vec3 strainTimes(Vec3 arm) { return {0.5 * arm.y, 0.5 * arm.x, 0}; }  // E^ . arm

// A member sphere's velocity from its body's (U, Omega), Pi X, with the strain offset -E^.arm in
// the rate-proportional column when `strainOffset`.
DENSUS_HD Vec6 memberVelocity(Vec6 body, Vec3 arm, bool strainOffset) {
  Vec3 v = body.lin + cross(body.ang, arm);
  if (strainOffset) v -= strainTimes(arm);
  return {v, body.ang};
}

// Adds a member sphere's force and torque to its body's (Pi^T f).
DENSUS_HD void addMemberWrench(Vec6& body, Vec6 f, Vec3 arm) {
  body.lin += f.lin;
  body.ang += f.ang + cross(arm, f.lin);
}

// Adds T^T M T to the body's 6x6 block (row-major), M a member's 6x6 block and T the map from
// body to sphere velocities: v = U - [arm]x Omega, w = Omega.
DENSUS_HD void addProjectedBlock(const double* member, Vec3 arm, double* body) {
  double T[6][6] = {};
  for (int c = 0; c < 6; ++c) T[c][c] = 1.0;
  T[0][4] = arm.z, T[0][5] = -arm.y;
  T[1][3] = -arm.z, T[1][5] = arm.x;
  T[2][3] = arm.y, T[2][4] = -arm.x;
  double MT[6][6];
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) {
      double s = 0;
      for (int k = 0; k < 6; ++k) s += member[r * 6 + k] * T[k][c];
      MT[r][c] = s;
    }
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) {
      double s = 0;
      for (int k = 0; k < 6; ++k) s += T[k][r] * MT[k][c];
      body[r * 6 + c] += s;
    }
}

// Rotation of v by the angle |theta| about theta (Rodrigues).
DENSUS_HD Vec3 rotate(Vec3 v, Vec3 theta) {
  const double angle = norm(theta);
  if (angle == 0) return v;
  const Vec3 k = (1.0 / angle) * theta;
  const double c = cos(angle), s = sin(angle);
  return c * v + s * cross(k, v) + ((1 - c) * dot(k, v)) * k;
}

// The centre's velocity and the body's spin of one sub-step of the predictor-corrector (§10.1).
struct BodyMotion {
  Vec3 velocity, spin;
};
// Predictor: the velocity at the saved centre, the affine part included.
DENSUS_HD BodyMotion bodyPredictorMotion(Vec3 centre, Vec6 V, double gammaDot) {
  return {V.lin + Vec3{gammaDot * centre.y, 0, 0}, V.ang + gammaDot * unitVorticity()};
}
// Corrector (Heun): the average of the predictor's motion and the corrector's, the latter's
// affine part at the predicted centre.
DENSUS_HD BodyMotion bodyCorrectorMotion(Vec3 centre, Vec6 V, BodyMotion predictor, double gammaDot,
                                         double dt) {
  const double yPredicted = centre.y + dt * predictor.velocity.y;
  const Vec3 spin = V.ang + gammaDot * unitVorticity();
  return {0.5 * (predictor.velocity + V.lin + Vec3{gammaDot * yPredicted, 0, 0}),
          0.5 * (predictor.spin + spin)};
}

// A body from its members' saved positions (the saved box): the centre, unwrapped next to the
// first member, and the half bond vector from it to the second.
struct BodyFrame {
  Vec3 centre, half;
};
DENSUS_HD BodyFrame bodyFrame(const LeesEdwardsBox& savedBox, Vec3 first, Vec3 second) {
  const Vec3 half = 0.5 * savedBox.minimumImage(second - first);
  return {first + half, half};
}
// The members' positions after moving the body by `motion` for dt: an exact rotation, so the
// bond length is kept.
struct MemberPositions {
  Vec3 first, second;
};
DENSUS_HD MemberPositions moveBody(const LeesEdwardsBox& box, BodyFrame frame, BodyMotion motion,
                                   double dt) {
  const Vec3 c = frame.centre + dt * motion.velocity, q = rotate(frame.half, dt * motion.spin);
  return {box.wrap(c - q), box.wrap(c + q)};
}

// One sub-step of a body (predictor: `stored` receives its motion; corrector: Heun with the
// stored predictor motion) from its members' saved positions and its velocity V = gamma_dot X0 + X1.
DENSUS_HD MemberPositions stepBody(const LeesEdwardsBox& savedBox, const LeesEdwardsBox& box,
                                   Vec3 savedFirst, Vec3 savedSecond, Vec6 V, double gammaDot,
                                   double dt, bool predictor, BodyMotion& stored) {
  const BodyFrame frame = bodyFrame(savedBox, savedFirst, savedSecond);
  BodyMotion motion;
  if (predictor) {
    motion = bodyPredictorMotion(frame.centre, V, gammaDot);
    stored = motion;
  } else {
    motion = bodyCorrectorMotion(frame.centre, V, stored, gammaDot, dt);
  }
  return moveBody(box, frame, motion, dt);
}

// The internal bond force of a body from the first member's force balance, f = (R V - B) on it,
// and its virial (§8), per column.
DENSUS_HD Sym3 rigidBondVirial(Vec3 armFirst, Vec3 armSecond, Vec3 resistanceForce,
                               Vec3 rhsForce, bool twice) {
  return dimer::bondVirial(armSecond - armFirst, resistanceForce - rhsForce, twice);
}

}  // namespace densus
