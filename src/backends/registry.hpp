#pragma once
// The backends densus has, which of them this build holds, and what each can run. The one place
// where a scene that a backend cannot run is refused; the core only sees the Backend interface
// and gets its backend from the factory the application passes in (RunOptions::makeBackend).
#include <memory>
#include <string>
#include <vector>

#include "core/backend.hpp"
#include "core/scene.hpp"

namespace densus {

// What a backend's code can run (not whether a device is present: checkBackendAvailable).
struct BackendCapabilities {
  bool spheres = false;
  bool springDimers = false;
  bool rigidDimers = false;    // dimer.bond = "rigid"
  bool mixedPrecision = false; // solver.precision = "mixed"
};

struct BackendInfo {
  std::string name;            // the value of backend.name
  bool built = false;          // compiled into this build
  BackendCapabilities can;
};

// Every backend densus has (backend.name's values), built or not: a scene is checked against a
// backend's capabilities also where it will run elsewhere (a Slurm array for GPU nodes).
const std::vector<BackendInfo>& knownBackends();

// Refuses (InputError naming the field, the value and what is allowed) a scene whose
// backend.name cannot run it. `origin` (the scene's file, or empty) starts the message.
void checkSceneRunnable(const Scene& scene, const std::string& origin = "");

// Throws InputError naming backend.name when the backend is not in this build or, for "cuda",
// when no device is present.
void checkBackendAvailable(const std::string& name);
std::unique_ptr<Backend> makeBackend(const std::string& name);

// The factory a run is given: checks the scene (checkSceneRunnable), then makes its backend.
std::unique_ptr<Backend> makeBackendFor(const Scene& scene);

}  // namespace densus
