#pragma once
// Checkpoints (docs/output.md, "checkpoint.bin"): everything a run needs to continue, in one
// binary file written atomically (temporary file in the same directory, fsync, rename).
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "../jamming_monitor.hpp"
#include "../state.hpp"
#include "summary.hpp"

namespace densus {

// The run's own bookkeeping besides the particle state (simulation.cpp).
struct RunTotals {
  std::int64_t cgIterations = 0, cgSolves = 0, recordIterations = 0;
  double recordResidual = 0, worstResidual = 0, maxStepIterations = 0;
  double relaxationIterations = 0;
  double wallSeconds = 0, outputSeconds = 0;  // spent before this checkpoint (all segments)
  // The same wall time per backend ("cpu", "cuda"): a run resumed on another backend says what
  // each spent. From version 4; a version-3 checkpoint's time is on no backend's account.
  std::map<std::string, double> wallSecondsByBackend;
  double lastGammaDot = 0;                     // shear rate of the last step (final frame)
};

// The time-step guard of the stepper (stepper.hpp): part of the state so that a resumed run
// judges a collapse exactly like the uninterrupted one.
struct TimeStepState {
  double typical = 0;          // running average of the step (0: no step yet)
  std::int64_t smallSteps = 0; // consecutive steps below the collapse fraction of it
};

struct Checkpoint {
  std::string reason;          // "interval", "signal", "failure" or "jammed"
  std::string sceneToml;       // the resolved scene (sceneToToml)
  std::string scenePath;       // for the summary only
  SimulationState state;       // step, strain, time, box, particles, contacts, bonds, velocities
  std::vector<double> solution;  // CG warm start in state order (Backend::solution), may be empty
  std::uint64_t stage = 0;
  double nextRecord = 0, nextFrame = 0, nextCheckpoint = 0;
  RunTotals totals;
  TimeStepState timeStep;
  RunSummary counters;         // the backend's call counters so far
  double strainTraversed = 0;  // rate control's clock: the sum of |strain increments| (version 2)
  JammingMarks jamming;        // the jamming monitor's window (version 3; empty: none)
  // From version 3 (docs/physics/shear_reversal.md, oscillatory_shear.md):
  double strainDirected = 0;   // stress control's clock: the sum of the steps' direction * strain
  double reversalStrain = 0;   // the strain at the last shear reversal
  std::vector<double> oscillation;  // OscillatoryShear::state(); empty without an oscillation
};

constexpr const char* kCheckpointFile = "checkpoint.bin";
// A failed run's last periodic checkpoint, kept beside the failure's own checkpoint.bin.
constexpr const char* kPreviousCheckpointFile = "checkpoint.previous.bin";

// Atomic: a reader (or a resumed run) sees the previous checkpoint or this one, never a mix.
// Write failures (disk full, permissions) throw std::runtime_error naming the path; the
// previous checkpoint is left in place.
void writeCheckpoint(const std::string& path, const Checkpoint& checkpoint);

// Throws InputError naming the file and what is wrong (missing, not a checkpoint, other version,
// truncated, checksum mismatch, inconsistent sizes).
Checkpoint readCheckpoint(const std::string& path);

}  // namespace densus
