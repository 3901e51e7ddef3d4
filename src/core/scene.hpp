#pragma once
// A scene: everything a run needs, validated and with defaults filled (PHYSICS.md §11.1).
// Values are stored as the user wrote them (units of §1); `units.hpp` converts to code units.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace densus {

// Bad input: names the field, the value and what is allowed. The CLI exits with code 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The smallest positive output interval (strain): records, frames, checkpoints and log lines are
// scheduled by strain, and no step is shorter than this in any run worth recording.
constexpr double kSmallestInterval = 1e-9;

// Text from an input file as an error message may quote it: at most `maxLength` bytes, bytes
// that are not printable ASCII as \xNN, "..." when cut. Random bytes never reach the terminal.
std::string quotedExcerpt(const std::string& text, std::size_t maxLength = 40);

// Input files larger than this are refused before they are read (a scene is a few kB; a file
// this big is the wrong file, or /dev/zero).
constexpr std::size_t kLargestSceneFile = 4u << 20;

struct Scene {
  struct Particles {
    int count = 1000;
    double phi = 0.5;
    std::uint64_t seed = 1;
    std::string shape = "sphere";
    std::string configuration;   // text configuration to start from (empty: generate)
    double large_radius = 1.4;   // radius of the large species, in units of a
    double aspect_ratio = 1.5;   // dimers: alpha = 1 + s/(a_i + a_j), in (1, 2] (§2.2)
  } particles;

  struct Lubrication {
    bool enabled = true;
    double roughness = 1e-2;     // delta
    double range = 0.2;          // h_lub (reduced gap)
  } lubrication;

  struct Contact {
    bool enabled = true;
    double friction = 0.5;       // mu_p
    double kn = 5000;            // normal stiffness in units of the stress scale (see units.hpp)
    double kt = 2500;            // tangential stiffness, same units
    double normal_relaxation_time = -1;  // < 0: dashpot = lubrication at h = 0 (§5.4)
  } contact;

  struct Repulsion {
    bool enabled = true;
    double length = 0.02;        // lambda_R
    double cutoff = -1;          // reduced gap; < 0 means 7 lambda_R
  } repulsion;

  // Contact laws beyond the paper (docs/physics), all off by default.
  struct CriticalLoad {
    bool enabled = false;
    double load = 1.0;           // F_CL in units of A_R, i.e. sigma_CL / sigma_r
  } critical_load;

  struct Rolling {
    bool enabled = false;
    double friction = 0.1;       // mu_r (0: no rolling springs)
    double kr = 2500;            // rolling stiffness, in the units of contact.kt
  } rolling;

  struct Cohesion {
    bool enabled = false;
    double amplitude = 0.5;      // A_A in units of A_R, i.e. sigma_A / sigma_r
    double range = 0.05;         // reduced gap out to which surfaces attract
  } cohesion;

  struct Dimer {
    std::string bond = "spring"; // "spring" (bond springs, §7) or "rigid" (rigid bodies)
    double stiffness = 1e4;      // k_D,t = k_D,a in units of the stress scale (§7.2)
    double relaxation_time = 0;  // t_D: dashpots gamma = k_D t_D (§7.3), in t0
  } dimer;

  struct Control {
    std::string mode = "stress"; // "stress" or "rate"
    double value = 1.0;          // tau/sigma_r (stress) or shear rate in 1/t0 (rate); the sign
                                 // is the direction of shear
  } control;

  // A named set of solver and integrator knobs (src/core/accuracy_presets.hpp, docs/scenes.md);
  // fields given explicitly override it. "none": the fields' own defaults.
  struct Accuracy {
    std::string preset = "none";
  } accuracy;

  struct Integrator {
    double epsilon = 5e-4;       // displacement per step, units of a (§10.2)
    double end_strain = 10;
    double max_dt = 0;           // 0: no cap
  } integrator;

  struct Solver {
    double tolerance = 1e-7;     // relative residual of each CG solve (bench/RESULTS.md)
    int max_iterations = 5000;
    std::string preconditioner = "block_jacobi";  // "block_jacobi" (6x6) or "jacobi" (diagonal)
    std::string resistance = "stored";            // "stored" pair blocks or "recompute"
    std::string precision = "double";             // "double", or "mixed": stored pair blocks in
                                                  // single precision, double sums (CUDA only)
    bool warm_start = true;
  } solver;

  struct Output {
    double interval = 0.05;      // strain between observable records
    double particles_interval = 1.0;  // strain between particle frames (0: first and last only)
    double log_interval = 0.5;   // strain between plain progress lines when not on a terminal
    double checkpoint_interval = 1.0;  // strain between checkpoints (0: none)
  } output;

  struct Backend {
    std::string name = "cpu";
    int threads = 0;             // 0: OpenMP default
    // CUDA: time each phase of a step (the host waits for the card at each phase's end);
    // the CPU backend always times them, at no cost.
    bool time_phases = false;
  } backend;

  struct Neighbours {
    double skin = 0.4;           // Verlet skin, units of a
  } neighbours;

  struct Relaxation {
    double max_overlap = 1e-3;   // stop when min h > -max_overlap
    int max_iterations = 200000;
  } relaxation;

  // Oscillatory shear (docs/physics/oscillatory_shear.md): the rate (rate control) or the stress
  // (stress control) follows the time; replaces control.value, integrator.end_strain and stages.
  struct Oscillation {
    bool enabled = false;
    double amplitude = 1.0;         // strain amplitude gamma_0 (rate) or tau_0/sigma_r (stress)
    double angular_frequency = 1.0; // omega, in 1/t0
    int cycles = 10;                // the run ends after this many full cycles
    int samples_per_cycle = 64;     // Lissajous samples per cycle; steps land on each
  } oscillation;

  struct Compat {
    bool stresslet_rotation_uses_YM = false;
    bool dashpot_torque_from_force = false;
    bool lees_edwards_predictor_rate = false;
    bool dimer_stress_double_count = false;
  } compat;

  // Stress control only: a run whose flow has stopped ends as jammed (jamming_monitor.hpp,
  // docs/physics/jamming_detection.md). At an imposed shear rate the flow cannot stop: the
  // table is refused in rate mode and absent from its resolved scene.
  struct Jamming {
    bool enabled = true;
    double rate_floor = 1e-6;    // floor on the window's mean gamma_dot eta_f/tau (= 1/eta_r)
    double window = 1000;        // viscous times eta_f/tau = t0/(tau/sigma_r)
  } jamming;

  // A protocol of stages, each with its control value up to its end strain (e.g. the paper's
  // stress switch). Empty: one stage, control.value up to integrator.end_strain. The sign of
  // the value is the direction of shear: a change of sign is a shear reversal
  // (docs/physics/shear_reversal.md); end strains are on the run's clock (simulation.hpp).
  struct Stage {
    double value = 0;
    double end_strain = 0;
  };
  std::vector<Stage> stages;
};

// Parses a TOML scene, applies `key=value` overrides (dotted keys, TOML values; a bare word is
// a string), validates every field and fills defaults. Throws InputError. A message about an
// override starts "<overrideOrigin> key=value: " (the command line says how it was given).
// Whether a backend can run the scene is the backend registry's check (checkSceneRunnable).
Scene loadScene(const std::string& path, const std::vector<std::string>& overrides = {},
                const std::string& overrideOrigin = "override");
Scene parseScene(const std::string& tomlText, const std::vector<std::string>& overrides = {},
                 const std::string& sourceName = "<string>",
                 const std::string& overrideOrigin = "override");

// The resolved scene as TOML text (every field, defaults included); parseScene of it is identity.
std::string sceneToToml(const Scene& scene);

}  // namespace densus
