#pragma once
// Named accuracy presets: the solver and integrator knobs set together (bench/ACCURACY.md says
// what each costs and the largest error measured with it). Each has its values per particle
// shape, since the accuracy maps judge spheres and dimers apart (their knobs cost differently:
// the bonds, not epsilon, set a spring dimer's step). A preset only fills the knobs; a field the
// scene or an override gives explicitly is read after it and wins.
#include <string>
#include <vector>

namespace densus {

struct Scene;

struct AccuracyKnobs {
  double tolerance;  // solver.tolerance
  double epsilon;    // integrator.epsilon
};

struct AccuracyPreset {
  const char* name;
  AccuracyKnobs sphere;  // particles.shape = "sphere"
  AccuracyKnobs dimer;   // particles.shape = "dimer" (spring and rigid bonds)
  const char* what;      // one line for docs and messages
};

// The presets a scene may name in accuracy.preset, cheapest first; "none" sets nothing.
const std::vector<AccuracyPreset>& accuracyPresets();
std::vector<std::string> accuracyPresetChoices();

// Sets the knobs of the named preset for the scene's particles.shape on `scene` ("none":
// nothing). The name must be one of accuracyPresetChoices() (the scene parser checks it first),
// and particles.shape must have been read.
void applyAccuracyPreset(const std::string& name, Scene& scene);

}  // namespace densus
