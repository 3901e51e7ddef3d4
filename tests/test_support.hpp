#pragma once
// Shared helpers of the tests: the reference values and small hand-made systems.
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <string>

#include "core/backend.hpp"
#include "core/state.hpp"
#include "physics/vec3.hpp"

namespace densus::testing {

// configure, upload and an up-to-date pair list: the start of every backend test.
inline void startBackend(Backend& b, const PhysicsParameters& p, const SimulationState& s) {
  b.configure(p);
  b.upload(s);
  b.updatePairs(true);
}

inline const nlohmann::json& reference() {
  static const nlohmann::json values = [] {
    std::ifstream in(DENSUS_REFERENCE_JSON);
    if (!in) throw std::runtime_error("cannot read the reference values " DENSUS_REFERENCE_JSON);
    return nlohmann::json::parse(in);
  }();
  return values;
}

inline Vec3 vec3(const nlohmann::json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

inline Vec3 unit(Vec3 v) { return (1.0 / norm(v)) * v; }

// Two spheres of radii ai, aj at reduced gap h along n, in a cubic box of side L.
inline SimulationState twoSpheres(double ai, double aj, double h, Vec3 n, double L = 40) {
  SimulationState s;
  s.box.L = L;
  const Vec3 centre{0.5 * L, 0.5 * L, 0.5 * L};
  const double r = (ai + aj) * (1 + 0.5 * h);
  s.position = {centre, s.box.wrap(centre + r * n)};
  s.radius = {ai, aj};
  s.partner = {-1, -1};
  s.velocity.assign(2, Vec6{});
  return s;
}

// Random bidisperse spheres (overlaps allowed) in a box of side L.
inline SimulationState randomDense(int count, double L, unsigned seed, double shift = 0) {
  SimulationState s;
  s.box.L = L;
  s.box.shift = shift;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, L);
  for (int p = 0; p < count; ++p) {
    s.position.push_back({u(rng), u(rng), u(rng)});
    s.radius.push_back(p % 2 ? 1.4 : 1.0);
  }
  s.partner.assign(count, -1);
  s.velocity.assign(count, Vec6{});
  return s;
}

}  // namespace densus::testing
