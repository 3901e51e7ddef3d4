#include "accuracy_presets.hpp"

#include <stdexcept>

#include "scene.hpp"

namespace densus {

// From the accuracy maps (bench/ACCURACY.md). Spheres, from the full map (1000 frictional spheres,
// phi 0.45-0.56, tau/sigma_r 0.3-30, on a GPU): standard is CG tolerance 1e-3, noise at all nine
// points at 0.37-0.46x the cost of 1e-7 (scenes/default.toml's preset); draft adds epsilon 5e-3:
// the pair is noise at all nine points by Holm's test, its largest error eta_r -3.3 % (dense,
// tau/sigma_r 3), cheaper except at the dense points (0.98x and 1.15x standard there).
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
