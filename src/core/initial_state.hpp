#pragma once
// Initial configurations (PHYSICS.md §2.1, §11.2): bidisperse species numbers, box size,
// random placement and overlap removal.
#include <cstdint>
#include <string>

#include "scene.hpp"
#include "state.hpp"

namespace densus {

struct SpeciesNumbers {
  int small = 0, large = 0;
};

// §2.1: N_small = round(N / (1 + 1/ratio^3)), round half down; equal volume per species.
SpeciesNumbers bidisperseNumbers(int count, double largeRadius);
// Box side for the given radii at volume fraction phi (sphere volumes).
double boxSide(const std::vector<double>& radius, double phi);

// Random centres (uniform, seeded), species as above, small spheres first.
SimulationState randomSpheres(int count, double phi, double largeRadius, std::uint64_t seed);

struct RelaxationReport {
  int iterations = 0;
  double minGap = 0;   // reduced gap after relaxation
};

// Removes overlaps by steepest descent on the harmonic overlap energy (no hydrodynamics,
// no shear) until min h > -maxOverlap. Throws InputError if it cannot (phi too high).
RelaxationReport relaxOverlaps(SimulationState& state, double maxOverlap, int maxIterations);

// The initial state a scene asks for: the configuration file, or random spheres relaxed.
SimulationState initialState(const Scene& scene, RelaxationReport* report = nullptr);

}  // namespace densus
