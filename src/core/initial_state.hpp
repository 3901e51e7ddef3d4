#pragma once
// Initial configurations (PHYSICS.md §2.1, §11.2): bidisperse species numbers, box size,
// random placement and overlap removal.
#include <csignal>
#include <cstdint>
#include <functional>
#include <stdexcept>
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

// §11.2: N_D dimer centres at random, each twin at r + s e (e uniform on the sphere), small
// dimers first, spheres 2d and 2d + 1 bonded with rest separation s = 2 a (alpha - 1).
SimulationState randomDimers(int dimers, double phi, double alpha, double largeRadius,
                             std::uint64_t seed);

// Bonds for the partners of a configuration read from text: rest s = 2 a (alpha - 1), the
// translational stretch initialised to the length mismatch r_ij - s n (§7.1).
void bondPartners(SimulationState& state, double alpha);

struct RelaxationReport {
  int iterations = 0;
  double minGap = 0;    // reduced gap after relaxation
  int placedAgain = 0;  // dimers placed again at random after the descent stalled
};

// Removes overlaps by steepest descent on the harmonic overlap energy (no hydrodynamics,
// no shear) until min h > -maxOverlap; dimer partners are held at their rest separation by a
// harmonic bond term. Where the descent stalls with overlaps left (crossed dimers), the dimers
// still overlapping are placed again at random (from `seed`) and the descent goes on. Throws
// RelaxationTrapped once the worst gap, still deep after 20 000 iterations, improves too slowly to
// end within maxIterations (phi beyond what the particles pack from a random start), InputError at
// maxIterations.
// `stop` (a signal's flag) is read every iteration: a long relaxation (10^5 particles near
// jamming: minutes) ends at once on SIGINT or SIGTERM, with RelaxationStopped. `progress` is told
// the iteration and the worst gap every 100 iterations.
using RelaxationProgress = std::function<void(int iteration, double minGap)>;
RelaxationReport relaxOverlaps(SimulationState& state, double maxOverlap, int maxIterations,
                               std::uint64_t seed = 0, const volatile std::sig_atomic_t* stop = nullptr,
                               const RelaxationProgress& progress = {});

// A relaxation ended by `stop`: nothing of the run exists yet to continue from.
class RelaxationStopped : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A relaxation that can no longer end: its best worst gap, below -0.05 after 20 000 iterations,
// improves too slowly to reach the end. initialState names particles.phi with it.
class RelaxationTrapped : public InputError {
 public:
  using InputError::InputError;
};

// The smallest box side the pair searches accept (every backend's cell list, the relaxation's and
// the dimer statistics'): twice the largest reach 2 a_max (1 + h/2) + skin, with h the interaction
// range of the enabled effects and a_max the largest radius.
double smallestBoxSide(const Scene& scene, double largestRadius);
// The box side and largest radius of the configuration a scene generates (particles.count,
// particles.phi, particles.shape), without generating it.
double generatedBoxSide(const Scene& scene);
double generatedLargestRadius(const Scene& scene);
// Refuses (InputError naming `origin` and particles.count) a generated configuration whose box is
// too small for its interaction range, with the smallest count that fits.
void checkGeneratedBox(const Scene& scene, const std::string& origin);
// The volume fraction of a state (dimers: the union volume of each bonded pair at the rest
// separation of `alpha`, as particles.phi counts it).
double volumeFraction(const SimulationState& state, double alpha);

// The initial state a scene asks for: the configuration file, or random spheres relaxed.
SimulationState initialState(const Scene& scene, RelaxationReport* report = nullptr,
                             const volatile std::sig_atomic_t* stop = nullptr,
                             const RelaxationProgress& progress = {});

}  // namespace densus
