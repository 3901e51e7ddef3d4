#include "accuracy_presets.hpp"

#include <stdexcept>

#include "scene.hpp"

namespace densus {

// From the accuracy maps (bench/ACCURACY.md). Spheres, from the full map (1000 frictional spheres,
// phi 0.45-0.56, tau/sigma_r 0.3-30, on a GPU): standard is CG tolerance 1e-3, noise at all nine
// points at 0.37-0.46x the cost of 1e-7 (scenes/default.toml's preset); draft adds epsilon 5e-3,
// noise alone at every point (its last starts at the dense thickened point still run), cheaper
// except there (1.06x alone), and together with 1e-3 nothing moved on the default scene.
// Dimers, from the reduced map until the full one judges them: draft tolerance 1e-4, standard
// the code's defaults (1e-7, the dimer scenes' values). precise: the maps' reference.
const std::vector<AccuracyPreset>& accuracyPresets() {
  static const std::vector<AccuracyPreset> presets = {
      {"draft", {1e-3, 5e-3}, {1e-4, 1e-3},
       "spheres: CG tolerance 1e-3, epsilon 5e-3; dimers: 1e-4, 1e-3: cheaper than standard"},
      {"standard", {1e-3, 1e-3}, {1e-7, 1e-3},
       "spheres: CG tolerance 1e-3, epsilon 1e-3; dimers: 1e-7, 1e-3: the shipped scenes' values"},
      {"precise", {1e-10, 2.5e-4}, {1e-10, 2.5e-4}, "CG tolerance 1e-10, epsilon 2.5e-4: the accuracy maps' reference"},
  };
  return presets;
}

std::vector<std::string> accuracyPresetChoices() {
  std::vector<std::string> names{"none"};
  for (const auto& p : accuracyPresets()) names.emplace_back(p.name);
  return names;
}

void applyAccuracyPreset(const std::string& name, Scene& scene) {
  if (name == "none") return;
  for (const auto& p : accuracyPresets())
    if (name == p.name) {
      const AccuracyKnobs& k = scene.particles.shape == "dimer" ? p.dimer : p.sphere;
      scene.solver.tolerance = k.tolerance;
      scene.integrator.epsilon = k.epsilon;
      return;
    }
  throw std::logic_error("applyAccuracyPreset: unknown preset " + name);
}

}  // namespace densus
