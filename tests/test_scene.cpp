// Scene loader: defaults, every table, round trip, overrides, and one test per class of bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "backends/registry.hpp"
#include "core/host_threads.hpp"
#include "core/scene.hpp"

namespace densus {
namespace {

namespace fs = std::filesystem;

// Field-for-field comparison, written out independently of the loader's own field list.
void expectSameScene(const Scene& a, const Scene& b) {
  EXPECT_EQ(a.particles.count, b.particles.count);
  EXPECT_EQ(a.particles.phi, b.particles.phi);
  EXPECT_EQ(a.particles.seed, b.particles.seed);
  EXPECT_EQ(a.particles.shape, b.particles.shape);
  EXPECT_EQ(a.particles.configuration, b.particles.configuration);
  EXPECT_EQ(a.particles.large_radius, b.particles.large_radius);
  EXPECT_EQ(a.lubrication.enabled, b.lubrication.enabled);
  EXPECT_EQ(a.lubrication.roughness, b.lubrication.roughness);
  EXPECT_EQ(a.lubrication.range, b.lubrication.range);
  EXPECT_EQ(a.contact.enabled, b.contact.enabled);
  EXPECT_EQ(a.contact.friction, b.contact.friction);
  EXPECT_EQ(a.contact.kn, b.contact.kn);
  EXPECT_EQ(a.contact.kt, b.contact.kt);
  EXPECT_EQ(a.contact.normal_relaxation_time, b.contact.normal_relaxation_time);
  EXPECT_EQ(a.repulsion.enabled, b.repulsion.enabled);
  EXPECT_EQ(a.repulsion.length, b.repulsion.length);
  EXPECT_EQ(a.repulsion.cutoff, b.repulsion.cutoff);
  EXPECT_EQ(a.critical_load.enabled, b.critical_load.enabled);
  EXPECT_EQ(a.critical_load.load, b.critical_load.load);
  EXPECT_EQ(a.rolling.enabled, b.rolling.enabled);
  EXPECT_EQ(a.rolling.friction, b.rolling.friction);
  EXPECT_EQ(a.rolling.kr, b.rolling.kr);
  EXPECT_EQ(a.cohesion.enabled, b.cohesion.enabled);
  EXPECT_EQ(a.cohesion.amplitude, b.cohesion.amplitude);
  EXPECT_EQ(a.cohesion.range, b.cohesion.range);
  EXPECT_EQ(a.control.mode, b.control.mode);
  EXPECT_EQ(a.control.value, b.control.value);
  EXPECT_EQ(a.accuracy.preset, b.accuracy.preset);
  EXPECT_EQ(a.integrator.epsilon, b.integrator.epsilon);
  EXPECT_EQ(a.integrator.end_strain, b.integrator.end_strain);
  EXPECT_EQ(a.integrator.max_dt, b.integrator.max_dt);
  EXPECT_EQ(a.solver.tolerance, b.solver.tolerance);
  EXPECT_EQ(a.solver.max_iterations, b.solver.max_iterations);
  EXPECT_EQ(a.solver.preconditioner, b.solver.preconditioner);
  EXPECT_EQ(a.solver.resistance, b.solver.resistance);
  EXPECT_EQ(a.solver.warm_start, b.solver.warm_start);
  EXPECT_EQ(a.output.interval, b.output.interval);
  EXPECT_EQ(a.output.particles_interval, b.output.particles_interval);
  EXPECT_EQ(a.output.log_interval, b.output.log_interval);
  EXPECT_EQ(a.backend.name, b.backend.name);
  EXPECT_EQ(a.backend.threads, b.backend.threads);
  EXPECT_EQ(a.backend.time_phases, b.backend.time_phases);
  EXPECT_EQ(a.neighbours.skin, b.neighbours.skin);
  EXPECT_EQ(a.relaxation.max_overlap, b.relaxation.max_overlap);
  EXPECT_EQ(a.relaxation.max_iterations, b.relaxation.max_iterations);
  EXPECT_EQ(a.compat.stresslet_rotation_uses_YM, b.compat.stresslet_rotation_uses_YM);
  EXPECT_EQ(a.compat.dashpot_torque_from_force, b.compat.dashpot_torque_from_force);
  EXPECT_EQ(a.compat.lees_edwards_predictor_rate, b.compat.lees_edwards_predictor_rate);
  EXPECT_EQ(a.oscillation.enabled, b.oscillation.enabled);
  EXPECT_EQ(a.oscillation.amplitude, b.oscillation.amplitude);
  EXPECT_EQ(a.oscillation.angular_frequency, b.oscillation.angular_frequency);
  EXPECT_EQ(a.oscillation.cycles, b.oscillation.cycles);
  EXPECT_EQ(a.oscillation.samples_per_cycle, b.oscillation.samples_per_cycle);
}

// A scene with a non-default value in every field.
const char* kFullScene = R"(
[particles]
count = 500
phi = 0.55
seed = 42
shape = "sphere"
configuration = "start.txt"
large_radius = 1.2

[lubrication]
enabled = false
roughness = 1e-3
range = 0.5

[contact]
enabled = false
friction = 1
kn = 10000
kt = 0
normal_relaxation_time = 1e-3

[repulsion]
enabled = false
length = 0.05
cutoff = 0.2

[control]
mode = "rate"
value = -0.5

[integrator]
epsilon = 2e-3
end_strain = 50
max_dt = 0.01

[solver]
tolerance = 1e-8
max_iterations = 100
preconditioner = "jacobi"
resistance = "recompute"
warm_start = false

[output]
interval = 0.1
particles_interval = 0
log_interval = 2

[backend]
name = "cuda"
threads = 4
time_phases = true

[neighbours]
skin = 0.6

[relaxation]
max_overlap = 0.01
max_iterations = 1000

[oscillation]
enabled = true
amplitude = 0.25
angular_frequency = 3
cycles = 7
samples_per_cycle = 128

[compat]
stresslet_rotation_uses_YM = true
dashpot_torque_from_force = true
lees_edwards_predictor_rate = true
)";

Scene parse(const std::string& text, const std::vector<std::string>& overrides = {}) {
  return parseScene(text, overrides, "scene.toml", "--set");  // overrides labelled as the CLI does
}

// The message of the InputError that parsing throws (fails the test if there is none).
std::string errorOf(const std::string& text, const std::vector<std::string>& overrides = {}) {
  try {
    parse(text, overrides);
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected InputError, got another exception: " << e.what();
    return {};
  }
  ADD_FAILURE() << "expected InputError for:\n" << text;
  return {};
}

// A bad value: the error must name the field and the offending value.
struct BadValue {
  std::string toml;   // scene text
  std::string field;  // expected in the message
  std::string value;  // expected in the message
};

void expectRejected(const std::vector<BadValue>& cases) {
  for (const auto& c : cases) {
    SCOPED_TRACE(c.toml);
    const std::string msg = errorOf(c.toml);
    EXPECT_NE(msg.find(c.field), std::string::npos) << msg;
    EXPECT_NE(msg.find(c.value), std::string::npos) << msg;
    EXPECT_NE(msg.find("scene.toml"), std::string::npos) << msg;
  }
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ---------------------------------------------------------------------------------------------

TEST(Scene, EmptyTextGivesDefaults) {
  expectSameScene(parse(""), Scene{});
  expectSameScene(parse("# only a comment\n"), Scene{});
  expectSameScene(parse("[particles]\n[compat]\n"), Scene{});
}

TEST(Scene, ParsesEveryTable) {
  const Scene s = parse(kFullScene);
  EXPECT_EQ(s.particles.count, 500);
  EXPECT_EQ(s.particles.phi, 0.55);
  EXPECT_EQ(s.particles.seed, 42u);
  EXPECT_EQ(s.particles.shape, "sphere");
  EXPECT_EQ(s.particles.configuration, "start.txt");  // parseScene leaves paths as written
  EXPECT_EQ(s.particles.large_radius, 1.2);
  EXPECT_FALSE(s.lubrication.enabled);
  EXPECT_EQ(s.lubrication.roughness, 1e-3);
  EXPECT_EQ(s.lubrication.range, 0.5);
  EXPECT_FALSE(s.contact.enabled);
  EXPECT_EQ(s.contact.friction, 1.0);
  EXPECT_EQ(s.contact.kn, 10000.0);
  EXPECT_EQ(s.contact.kt, 0.0);
  EXPECT_EQ(s.contact.normal_relaxation_time, 1e-3);
  EXPECT_FALSE(s.repulsion.enabled);
  EXPECT_EQ(s.repulsion.length, 0.05);
  EXPECT_EQ(s.repulsion.cutoff, 0.2);
  EXPECT_EQ(s.control.mode, "rate");
  EXPECT_EQ(s.control.value, -0.5);
  EXPECT_EQ(s.integrator.epsilon, 2e-3);
  EXPECT_EQ(s.integrator.end_strain, 50.0);
  EXPECT_EQ(s.integrator.max_dt, 0.01);
  EXPECT_EQ(s.solver.tolerance, 1e-8);
  EXPECT_EQ(s.solver.max_iterations, 100);
  EXPECT_EQ(s.solver.preconditioner, "jacobi");
  EXPECT_EQ(s.solver.resistance, "recompute");
  EXPECT_FALSE(s.solver.warm_start);
  EXPECT_EQ(s.output.interval, 0.1);
  EXPECT_EQ(s.output.particles_interval, 0.0);
  EXPECT_EQ(s.output.log_interval, 2.0);
  EXPECT_EQ(s.backend.name, "cuda");
  EXPECT_EQ(s.backend.threads, 4);
  EXPECT_TRUE(s.backend.time_phases);
  EXPECT_EQ(s.neighbours.skin, 0.6);
  EXPECT_EQ(s.relaxation.max_overlap, 0.01);
  EXPECT_EQ(s.relaxation.max_iterations, 1000);
  EXPECT_TRUE(s.compat.stresslet_rotation_uses_YM);
  EXPECT_TRUE(s.compat.dashpot_torque_from_force);
  EXPECT_TRUE(s.compat.lees_edwards_predictor_rate);
  EXPECT_TRUE(s.oscillation.enabled);
  EXPECT_EQ(s.oscillation.amplitude, 0.25);
  EXPECT_EQ(s.oscillation.angular_frequency, 3.0);
  EXPECT_EQ(s.oscillation.cycles, 7);
  EXPECT_EQ(s.oscillation.samples_per_cycle, 128);
}

TEST(Scene, AcceptsSentinelsAndBoundaryValues) {
  EXPECT_EQ(parse("[repulsion]\ncutoff = -1\n").repulsion.cutoff, -1.0);  // kept as written
  EXPECT_EQ(parse("[repulsion]\ncutoff = 0\n").repulsion.cutoff, 0.0);
  EXPECT_EQ(parse("[repulsion]\ncutoff = 2\n").repulsion.cutoff, 2.0);
  EXPECT_EQ(parse("[contact]\nnormal_relaxation_time = -3\n").contact.normal_relaxation_time, -3.0);
  EXPECT_EQ(parse("[control]\nmode = \"rate\"\nvalue = -2\n").control.value, -2.0);  // shears backwards
  EXPECT_THROW(parse("[control]\nmode = \"rate\"\nvalue = 0\n"), InputError);       // would never end
  EXPECT_EQ(parse("[particles]\ncount = 100000000\n").particles.count, 100000000);
  EXPECT_EQ(parse("[particles]\nlarge_radius = 1\n").particles.large_radius, 1.0);
}

TEST(Scene, IntegersAcceptedForFloats) {
  const Scene s = parse("[contact]\nkn = 20000\n[integrator]\nend_strain = 15\n");
  EXPECT_EQ(s.contact.kn, 20000.0);
  EXPECT_EQ(s.integrator.end_strain, 15.0);
}

TEST(Scene, RoundTripsDefaults) {
  const std::string text = sceneToToml(Scene{});
  expectSameScene(parse(text), Scene{});
  for (const char* table : {"particles", "lubrication", "contact", "repulsion", "control",
                            "accuracy", "integrator", "solver", "output", "backend", "neighbours",
                            "relaxation", "compat"})
    EXPECT_TRUE(contains(text, "[" + std::string(table) + "]")) << table;
  EXPECT_TRUE(contains(text, "kn = 5000.0")) << text;  // a float stays a float
}

TEST(Scene, RoundTripsEveryFieldExactly) {
  Scene s = parse(kFullScene);
  s.particles.phi = 0.1 + 0.2;                      // needs 17 digits
  s.particles.seed = 9223372036854775807u;          // largest TOML integer
  s.particles.configuration = "dir with \"quotes\"\\and\tescapes/ü.txt";
  s.contact.kn = 1.0 / 3.0;
  s.integrator.max_dt = 1e-300;
  s.integrator.end_strain = 1e20;
  s.repulsion.cutoff = -0.0;                        // in [0, 2]; the sign must survive
  s.control.value = -1e-300;                        // rate mode allows any sign but 0
  const std::string text = sceneToToml(s);
  const Scene back = parse(text);
  expectSameScene(back, s);
  EXPECT_TRUE(std::signbit(back.repulsion.cutoff));
  EXPECT_EQ(sceneToToml(back), text);
}

TEST(Scene, OverridesNumbersBooleansAndStrings) {
  const Scene s = parse("[particles]\ncount = 100\n",
                        {"particles.count=500", "lubrication.enabled=false",
                         "solver.tolerance=1e-8", "control.mode=\"rate\"", "backend.name=cuda",
                         "contact.kn=7000"});
  EXPECT_EQ(s.particles.count, 500);  // the override beats the file
  EXPECT_FALSE(s.lubrication.enabled);
  EXPECT_EQ(s.solver.tolerance, 1e-8);
  EXPECT_EQ(s.control.mode, "rate");  // quoted string
  EXPECT_EQ(s.backend.name, "cuda");  // bare string
  EXPECT_EQ(s.contact.kn, 7000.0);    // integer for a float
}

TEST(Scene, OverridesTrimSpacesAndLastOneWins) {
  const Scene s = parse("", {" particles.phi = 0.4 ", "particles.phi=0.45"});
  EXPECT_EQ(s.particles.phi, 0.45);
}

TEST(Scene, StringOverrideKeepsTextThatLooksLikeAnotherType) {
  EXPECT_EQ(parse("", {"particles.configuration=2024-01-01"}).particles.configuration,
            "2024-01-01");
  EXPECT_EQ(parse("", {"particles.configuration=123"}).particles.configuration, "123");
  EXPECT_EQ(parse("", {"particles.configuration=runs/a b.txt"}).particles.configuration,
            "runs/a b.txt");
}

TEST(Scene, OverridesAreValidatedAndNamed) {
  const std::string msg = errorOf("", {"particles.count=abc"});
  EXPECT_TRUE(contains(msg, "--set particles.count=abc")) << msg;
  EXPECT_TRUE(contains(msg, "particles.count = \"abc\"")) << msg;
  EXPECT_TRUE(contains(msg, "expected an integer")) << msg;

  const std::string range = errorOf("", {"particles.phi=0.9"});
  EXPECT_TRUE(contains(range, "--set particles.phi=0.9")) << range;
  EXPECT_TRUE(contains(range, "must be in (0, 0.74)")) << range;
}

// Accuracy presets (docs/scenes.md, `[accuracy]`): each sets the knobs its row of the table
// says for the scene's particle shape, and a field given explicitly at the preset's level (file
// or override) or above wins.
TEST(SceneAccuracyPresets, EachSetsTheKnobsItsDocumentedRowSaysForTheShape) {
  struct Row { const char* name; const char* shape; double tolerance, epsilon; };
  for (const Row& row : {Row{"draft", "sphere", 1e-3, 5e-3}, Row{"standard", "sphere", 1e-3, 1e-3},
                         Row{"precise", "sphere", 1e-10, 2.5e-4}, Row{"draft", "dimer", 1e-4, 1e-3},
                         Row{"standard", "dimer", 1e-7, 1e-3}, Row{"precise", "dimer", 1e-10, 2.5e-4}}) {
    const std::string shape = row.shape;
    const std::string particles = shape == "dimer" ? "[particles]\nshape = \"dimer\"\n" : "";
    const Scene s = parse(particles + "[accuracy]\npreset = \"" + std::string(row.name) + "\"\n");
    EXPECT_EQ(s.accuracy.preset, row.name);
    EXPECT_EQ(s.solver.tolerance, row.tolerance) << row.name << " " << shape;
    EXPECT_EQ(s.integrator.epsilon, row.epsilon) << row.name << " " << shape;
    // Everything else stays at the field defaults.
    Scene expected;
    expected.particles.shape = shape;
    expected.accuracy.preset = row.name;
    expected.solver.tolerance = row.tolerance;
    expected.integrator.epsilon = row.epsilon;
    expectSameScene(s, expected);
    // The shape given as an override, with the preset in the file, picks the same values.
    if (shape == "dimer") {
      const Scene o = parse("[accuracy]\npreset = \"" + std::string(row.name) + "\"\n", {"particles.shape=dimer"});
      EXPECT_EQ(o.solver.tolerance, row.tolerance) << row.name;
    }
  }
  expectSameScene(parse("[accuracy]\npreset = \"none\"\n"), Scene{});
}

TEST(SceneAccuracyPresets, AnExplicitFieldWins) {
  // In the same file, whatever the order of the tables.
  const Scene file = parse("[solver]\ntolerance = 1e-6\n[accuracy]\npreset = \"precise\"\n");
  EXPECT_EQ(file.solver.tolerance, 1e-6);
  EXPECT_EQ(file.integrator.epsilon, 2.5e-4);  // the preset still sets what is not given
  // The preset as an override replaces the file's values of its knobs (the shipped scenes set
  // both) and yields to the other overrides, in either order.
  const Scene mixed = parse("[integrator]\nepsilon = 2e-3\n[solver]\ntolerance = 1e-6\n",
                            {"accuracy.preset=draft"});
  EXPECT_EQ(mixed.integrator.epsilon, 5e-3);
  EXPECT_EQ(mixed.solver.tolerance, 1e-3);
  for (const auto& overrides :
       {std::vector<std::string>{"accuracy.preset=precise", "integrator.epsilon=5e-4"},
        std::vector<std::string>{"integrator.epsilon=5e-4", "accuracy.preset=precise"}}) {
    const Scene both = parse("[integrator]\nepsilon = 2e-3\n", overrides);
    EXPECT_EQ(both.integrator.epsilon, 5e-4);
    EXPECT_EQ(both.solver.tolerance, 1e-10);
  }
  // A field as an override wins over the file's preset.
  const Scene over = parse("[accuracy]\npreset = \"draft\"\n", {"solver.tolerance=1e-8"});
  EXPECT_EQ(over.solver.tolerance, 1e-8);
  EXPECT_EQ(over.integrator.epsilon, 5e-3);
}

// The shipped default scene takes its CG tolerance from the standard preset: the map's 1e-3 for
// its spheres, and the dimers' own value when the scene is switched to dimers (an explicit
// solver.tolerance in the file would have given dimers the spheres' 1e-3, never judged for them).
TEST(SceneAccuracyPresets, TheDefaultSceneSwitchedToDimersGetsTheDimersTolerance) {
  const std::string path = DENSUS_SOURCE_DIR "/scenes/default.toml";
  const Scene spheres = loadScene(path);
  EXPECT_EQ(spheres.accuracy.preset, "standard");
  EXPECT_EQ(spheres.solver.tolerance, 1e-3);
  const Scene dimers = loadScene(path, {"particles.shape=dimer"});
  EXPECT_EQ(dimers.solver.tolerance, 1e-7);
  EXPECT_EQ(dimers.integrator.epsilon, 1e-3);
  EXPECT_EQ(loadScene(path, {"solver.tolerance=1e-7"}).solver.tolerance, 1e-7);
}

TEST(SceneAccuracyPresets, RoundTripsAndRejectsUnknownNames) {
  const Scene s = parse("[accuracy]\npreset = \"draft\"\n[solver]\ntolerance = 1e-6\n");
  const std::string text = sceneToToml(s);
  expectSameScene(parse(text), s);
  EXPECT_EQ(sceneToToml(parse(text)), text);
  const std::string msg = errorOf("[accuracy]\npreset = \"fast\"\n");
  EXPECT_TRUE(contains(msg, "accuracy.preset = \"fast\"")) << msg;
  for (const char* name : {"none", "draft", "standard", "precise"})
    EXPECT_TRUE(contains(msg, "\"" + std::string(name) + "\"")) << msg;
}

// ---------------------------------------------------------------------------------------------
// Bad input, one test per class.

TEST(SceneErrors, UnknownTable) {
  const std::string msg = errorOf("[partciles]\ncount = 5\n");
  EXPECT_TRUE(contains(msg, "scene.toml")) << msg;
  EXPECT_TRUE(contains(msg, "partciles")) << msg;
  EXPECT_TRUE(contains(msg, "particles, lubrication")) << msg;  // lists the allowed tables

  const std::string override = errorOf("", {"partciles.count=5"});
  EXPECT_TRUE(contains(override, "--set partciles.count=5")) << override;
  EXPECT_TRUE(contains(override, "unknown table [partciles]")) << override;
}

TEST(SceneErrors, UnknownKey) {
  EXPECT_EQ(errorOf("[contact]\nfrictoin = 0.3\n"),
            "scene.toml: unknown key 'contact.frictoin' (allowed in [contact]: enabled, friction, "
            "kn, kt, normal_relaxation_time)");
  EXPECT_EQ(errorOf("", {"contact.frictoin=0.3"}),
            "--set contact.frictoin=0.3: unknown key 'contact.frictoin' (allowed in [contact]: "
            "enabled, friction, kn, kt, normal_relaxation_time)");
  EXPECT_TRUE(contains(errorOf("count = 5\n"), "unknown key 'count'"));
  EXPECT_TRUE(contains(errorOf("", {"count=5"}), "unknown key 'count'"));
  EXPECT_TRUE(contains(errorOf("[particles.extra]\n"), "unknown key 'particles.extra'"));
}

TEST(SceneErrors, WrongType) {
  EXPECT_EQ(errorOf("[particles]\ncount = \"abc\"\n"),
            "scene.toml: particles.count = \"abc\": expected an integer");
  expectRejected({
      {"[particles]\ncount = 1000.5\n", "particles.count", "1000.5"},
      {"[particles]\nseed = 1.5\n", "particles.seed", "1.5"},
      {"[particles]\nphi = \"half\"\n", "particles.phi", "\"half\""},
      {"[particles]\nshape = 3\n", "particles.shape", "3"},
      {"[lubrication]\nenabled = 1\n", "lubrication.enabled", "1"},
      {"[backend]\ntime_phases = \"yes\"\n", "backend.time_phases", "\"yes\""},
      {"[solver]\ntolerance = [1e-6]\n", "solver.tolerance", "[1e-6]"},
      {"[particles]\nphi = 1979-05-27\n", "particles.phi", "1979-05-27"},
      {"particles = 5\n", "particles", "5"},
  });
}

TEST(SceneErrors, ParticlesOutOfRange) {
  EXPECT_EQ(errorOf("[particles]\nphi = 0.9\n"),
            "scene.toml: particles.phi = 0.9: must be in (0, 0.74)");
  expectRejected({
      {"[particles]\ncount = 1\n", "particles.count", "= 1:"},
      {"[particles]\ncount = 100000001\n", "particles.count", "100000001"},
      {"[particles]\nphi = 0\n", "particles.phi", "= 0:"},
      {"[particles]\nseed = -1\n", "particles.seed", "-1"},
      {"[particles]\nshape = \"rod\"\n", "particles.shape", "\"rod\""},
      {"[particles]\naspect_ratio = 1.0\n", "particles.aspect_ratio", "= 1:"},
      {"[particles]\naspect_ratio = 2.5\n", "particles.aspect_ratio", "2.5"},
      {"[dimer]\nbond = \"glue\"\n", "dimer.bond", "\"glue\""},
      {"[dimer]\nstiffness = 0\n", "dimer.stiffness", "= 0:"},
      {"[dimer]\nrelaxation_time = -1\n", "dimer.relaxation_time", "-1"},
      {"[particles]\nlarge_radius = 0.5\n", "particles.large_radius", "0.5"},
  });
  EXPECT_TRUE(contains(errorOf("[particles]\nshape = \"cube\"\n"), "must be one of \"sphere\", \"dimer\""));
}

TEST(SceneStages, ParsedValidatedAndRoundTripped) {
  const Scene s = parseScene("[[stages]]\nvalue = 0.2\nend_strain = 20\n[[stages]]\nvalue = 100\nend_strain = 40\n");
  ASSERT_EQ(s.stages.size(), 2u);
  EXPECT_EQ(s.stages[1].value, 100.0);
  EXPECT_EQ(s.stages[1].end_strain, 40.0);
  const Scene back = parseScene(sceneToToml(s));
  ASSERT_EQ(back.stages.size(), 2u);
  EXPECT_EQ(back.stages[0].value, 0.2);
  EXPECT_TRUE(contains(errorOf("[[stages]]\nvalue = 1\nend_strain = 5\n[[stages]]\nvalue = 2\nend_strain = 4\n"),
                       "stages[1].end_strain = 4"));
  EXPECT_TRUE(contains(errorOf("[[stages]]\nvalue = 1\n"), "stages[0]: needs both value and end_strain"));
  EXPECT_TRUE(contains(errorOf("[[stages]]\nvalue = 1\nend_strain = 5\nspeed = 2\n"), "stages[0].speed"));
  // The sign is the direction of shear: a negative stress is a reversed stage, zero is refused.
  EXPECT_EQ(parseScene("[[stages]]\nvalue = -1\nend_strain = 5\n").stages[0].value, -1.0);
  EXPECT_TRUE(contains(errorOf("[[stages]]\nvalue = 0\nend_strain = 5\n"), "stages[0].value = 0"));
}

TEST(SceneErrors, LubricationOutOfRange) {
  expectRejected({
      {"[lubrication]\nroughness = 0\n", "lubrication.roughness", "= 0:"},
      {"[lubrication]\nroughness = 1\n", "lubrication.roughness", "= 1:"},
      {"[lubrication]\nrange = 0\n", "lubrication.range", "= 0:"},
      {"[lubrication]\nrange = 2.5\n", "lubrication.range", "2.5"},
  });
}

TEST(SceneErrors, ContactOutOfRange) {
  expectRejected({
      {"[contact]\nfriction = -0.1\n", "contact.friction", "-0.1"},
      {"[contact]\nfriction = 11\n", "contact.friction", "11"},
      {"[contact]\nkn = 0\n", "contact.kn", "= 0:"},
      {"[contact]\nkt = -1\n", "contact.kt", "-1"},
      {"[contact]\nnormal_relaxation_time = 0\n", "contact.normal_relaxation_time", "= 0:"},
  });
  EXPECT_TRUE(contains(errorOf("[contact]\nnormal_relaxation_time = 0\n"), "or < 0 for off"));
}

TEST(SceneErrors, RepulsionOutOfRange) {
  expectRejected({
      {"[repulsion]\nlength = 0\n", "repulsion.length", "= 0:"},
      {"[repulsion]\nlength = 1.5\n", "repulsion.length", "1.5"},
      {"[repulsion]\ncutoff = 2.5\n", "repulsion.cutoff", "2.5"},
  });
  EXPECT_TRUE(contains(errorOf("[repulsion]\ncutoff = 2.5\n"), "7 * repulsion.length"));
}

TEST(SceneErrors, ControlOutOfRange) {
  expectRejected({
      {"[control]\nmode = \"strain\"\n", "control.mode", "\"strain\""},
      {"[control]\nvalue = 0\n", "control.value", "= 0:"},
      {"[control]\nmode = \"stress\"\nvalue = 0.0\n", "control.value", "nonzero in stress mode"},
  });
  EXPECT_EQ(parse("[control]\nmode = \"rate\"\nvalue = -2\n").control.value, -2.0);
  // A negative stress shears backwards (docs/physics/shear_reversal.md).
  EXPECT_EQ(parse("[control]\nmode = \"stress\"\nvalue = -1\n").control.value, -1.0);
  // The stress check names the override that set the value.
  EXPECT_TRUE(contains(errorOf("", {"control.value=0"}), "--set control.value=0"));
}

TEST(SceneErrors, IntegratorOutOfRange) {
  expectRejected({
      {"[integrator]\nepsilon = 0\n", "integrator.epsilon", "= 0:"},
      {"[integrator]\nepsilon = 0.2\n", "integrator.epsilon", "0.2"},
      {"[integrator]\nend_strain = 0\n", "integrator.end_strain", "= 0:"},
      {"[integrator]\nmax_dt = -1\n", "integrator.max_dt", "-1"},
  });
}

TEST(SceneErrors, SolverOutOfRange) {
  expectRejected({
      {"[solver]\ntolerance = 0\n", "solver.tolerance", "= 0:"},
      {"[solver]\ntolerance = 1\n", "solver.tolerance", "= 1:"},
      {"[solver]\nmax_iterations = 0\n", "solver.max_iterations", "= 0:"},
      {"[solver]\nmax_iterations = 3000000000\n", "solver.max_iterations", "3000000000"},
      {"[solver]\npreconditioner = \"ilu\"\n", "solver.preconditioner", "\"ilu\""},
      {"[solver]\nresistance = \"cached\"\n", "solver.resistance", "\"cached\""},
      {"[solver]\nprecision = \"single\"\n", "solver.precision", "\"single\""},
      // Mixed precision is the precision of the stored operator.
      {"[backend]\nname = \"cuda\"\n[solver]\nprecision = \"mixed\"\nresistance = \"recompute\"\n",
       "solver.precision", "\"stored\""},
  });
  EXPECT_EQ(parseScene("[backend]\nname = \"cuda\"\n[solver]\nprecision = \"mixed\"\n", {}, "t").solver.precision,
            "mixed");
}

// A valid scene that its backend cannot run is refused by the backend registry, naming the field,
// the value, what that backend allows and which backend can run it.
TEST(SceneErrors, WhatTheBackendCannotRunIsRefusedByTheRegistry) {
  const auto refusal = [](const std::string& text) -> std::string {
    const Scene scene = parse(text);
    try {
      checkSceneRunnable(scene, "scene.toml");
    } catch (const InputError& e) {
      return e.what();
    }
    ADD_FAILURE() << "accepted:\n" << text;
    return {};
  };
  EXPECT_EQ(refusal("[solver]\nprecision = \"mixed\"\n"),
            "scene.toml: solver.precision = \"mixed\": not available with backend.name = \"cpu\" "
            "(allowed there: \"double\"; or use backend.name = \"cuda\")");
  EXPECT_NO_THROW(
      checkSceneRunnable(parse("[backend]\nname = \"cuda\"\n[particles]\nshape = \"dimer\"\n[dimer]\nbond = \"rigid\"\n")));
  EXPECT_NO_THROW(checkSceneRunnable(parse("[backend]\nname = \"cuda\"\n[solver]\nprecision = \"mixed\"\n")));
  EXPECT_NO_THROW(checkSceneRunnable(parse("[particles]\nshape = \"dimer\"\n[dimer]\nbond = \"rigid\"\n")));
  // Spheres on cuda stay spheres: the bond is not looked at.
  EXPECT_NO_THROW(checkSceneRunnable(parse("[backend]\nname = \"cuda\"\n[dimer]\nbond = \"rigid\"\n")));
}

TEST(SceneErrors, OutputBackendNeighboursRelaxationOutOfRange) {
  expectRejected({
      {"[output]\ninterval = 0\n", "output.interval", "= 0:"},
      {"[output]\nparticles_interval = -1\n", "output.particles_interval", "-1"},
      {"[output]\nlog_interval = 0\n", "output.log_interval", "= 0:"},
      {"[backend]\nname = \"opencl\"\n", "backend.name", "\"opencl\""},
      {"[backend]\nthreads = -1\n", "backend.threads", "-1"},
      {"[neighbours]\nskin = 0\n", "neighbours.skin", "= 0:"},
      {"[neighbours]\nskin = 3\n", "neighbours.skin", "3"},
      {"[relaxation]\nmax_overlap = 0\n", "relaxation.max_overlap", "= 0:"},
      {"[relaxation]\nmax_overlap = 0.6\n", "relaxation.max_overlap", "0.6"},
      {"[relaxation]\nmax_iterations = 0\n", "relaxation.max_iterations", "= 0:"},
  });
}

TEST(SceneErrors, NonFiniteNumbers) {
  expectRejected({
      {"[particles]\nphi = nan\n", "particles.phi", "nan"},
      {"[integrator]\nend_strain = inf\n", "integrator.end_strain", "inf"},
      {"[control]\nmode = \"rate\"\nvalue = -inf\n", "control.value", "-inf"},
      {"[repulsion]\ncutoff = -inf\n", "repulsion.cutoff", "-inf"},  // not a "< 0" sentinel
  });
  const std::string msg = errorOf("", {"solver.tolerance=nan"});
  EXPECT_TRUE(contains(msg, "solver.tolerance = nan")) << msg;
  EXPECT_TRUE(contains(msg, "finite")) << msg;
}

TEST(SceneErrors, TomlSyntaxError) {
  const std::string msg = errorOf("[particles]\ncount = = 3\n");
  EXPECT_TRUE(contains(msg, "scene.toml")) << msg;
  EXPECT_TRUE(contains(msg, "line 2")) << msg;
  EXPECT_TRUE(contains(msg, "column")) << msg;
  EXPECT_TRUE(contains(errorOf("[particles]\ncount = 1\ncount = 2\n"), "line 3"));  // duplicate
}

TEST(SceneErrors, MalformedOverride) {
  const std::string msg = errorOf("", {"particles.count"});
  EXPECT_TRUE(contains(msg, "--set particles.count")) << msg;
  EXPECT_TRUE(contains(msg, "key=value")) << msg;
  EXPECT_TRUE(contains(errorOf("", {"=5"}), "--set =5"));
}

// ---------------------------------------------------------------------------------------------
// loadScene: files and paths.

class SceneFile : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* test = ::testing::UnitTest::GetInstance()->current_test_info();
    // The pid keeps concurrent test runs apart.
    const std::string name = "densus_scene_" + std::to_string(getpid()) + "_" + test->name();
    dir_ = fs::path(::testing::TempDir()) / name;
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& text) {
    const fs::path path = dir_ / "scene.toml";
    std::ofstream(path) << text;
    return path.string();
  }
  fs::path dir_;
};

TEST_F(SceneFile, ResolvesConfigurationRelativeToTheFile) {
  const std::string path = write("[particles]\nconfiguration = \"conf/start.txt\"\ncount = 20\n");
  const Scene s = loadScene(path, {"particles.count=30"});
  EXPECT_EQ(fs::path(s.particles.configuration), dir_ / "conf/start.txt");
  EXPECT_EQ(s.particles.count, 30);
}

TEST_F(SceneFile, KeepsAbsoluteAndOverriddenConfigurations) {
  const std::string path = write("[particles]\nconfiguration = \"/abs/start.txt\"\n");
  EXPECT_EQ(loadScene(path).particles.configuration, "/abs/start.txt");
  // A path given on the command line is relative to the working directory, not to the file.
  EXPECT_EQ(loadScene(path, {"particles.configuration=here.txt"}).particles.configuration,
            "here.txt");
  EXPECT_EQ(loadScene(write("")).particles.configuration, "");  // empty: generate
}

TEST_F(SceneFile, ErrorsNameTheFile) {
  const std::string path = write("[particles]\nphi = 0.8\n");
  try {
    loadScene(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path + ": particles.phi = 0.8")) << e.what();
  }
  EXPECT_THROW(loadScene((dir_ / "missing.toml").string()), InputError);
  EXPECT_THROW(loadScene(dir_.string()), InputError);
}

}  // namespace
}  // namespace densus

using densus::defaultThreadCount;
using densus::otherRunnableFromLoadavg;
using densus::ThreadChoice;

TEST(HostThreads, OtherRunnableProcessesFromLoadavg) {
  // The 4th field is running/total; the reader itself is one of the running.
  EXPECT_EQ(otherRunnableFromLoadavg("0.52 0.58 0.59 3/467 12345\n"), 2);
  EXPECT_EQ(otherRunnableFromLoadavg("0.00 0.01 0.05 1/80 9"), 0);
  EXPECT_EQ(otherRunnableFromLoadavg("0.00 0.01 0.05 0/80 9"), 0);
  EXPECT_EQ(otherRunnableFromLoadavg("garbage"), -1);
  EXPECT_EQ(otherRunnableFromLoadavg("1 2 3 x/5 1"), -1);
  EXPECT_EQ(otherRunnableFromLoadavg("1 2 3 /5 1"), -1);
}

TEST(HostThreads, DefaultHonoursOmpNumThreadsElseLeavesBusyCores) {
  const char* saved = std::getenv("OMP_NUM_THREADS");
  const std::string keep = saved ? saved : "";
  setenv("OMP_NUM_THREADS", "3", 1);
  const ThreadChoice set = defaultThreadCount();
  EXPECT_EQ(set.threads, 3);
  EXPECT_NE(set.reason.find("OMP_NUM_THREADS"), std::string::npos);
  unsetenv("OMP_NUM_THREADS");
  const ThreadChoice chosen = defaultThreadCount();
  EXPECT_GE(chosen.threads, 1);
  EXPECT_LE(chosen.threads, chosen.cores);
  EXPECT_EQ(chosen.threads, std::max(1, chosen.cores - chosen.otherRunnable));
  if (saved) setenv("OMP_NUM_THREADS", keep.c_str(), 1);
}
