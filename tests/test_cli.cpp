// The densus command line end to end: exit codes, bad input that writes nothing, refusal to
// overwrite, and effects that are off costing nothing (summary.json counters).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "scratch_directory.hpp"

namespace fs = std::filesystem;

namespace {

struct Result {
  int code;
  std::string output;
};

Result run(const std::string& args) {
  const std::string log = (fs::temp_directory_path() / ("densus_cli_" + std::to_string(::getpid()) + ".log")).string();
  const std::string cmd = std::string(DENSUS_BINARY) + " " + args + " > " + log + " 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  fs::remove(log);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text.str()};
}

class CliTest : public densus::testing::ScratchDirectoryTest {
 protected:
  CliTest() : ScratchDirectoryTest("densus_cli_") {}
  // A small, quick scene: 100 spheres, a few dozen steps.
  std::string smallScene(const std::string& extra = "") {
    return scene("small.toml",
                 "[particles]\ncount = 100\nphi = 0.45\nseed = 3\n"
                 "[control]\nmode = \"stress\"\nvalue = 1.0\n"
                 "[integrator]\nepsilon = 2e-3\nend_strain = 0.02\n"
                 "[output]\ninterval = 0.01\n" + extra);
  }
  nlohmann::json summary(const fs::path& out) {
    std::ifstream in(out / "summary.json");
    return nlohmann::json::parse(in);
  }
};

std::int64_t calls(const nlohmann::json& s, const char* effect) {
  return s["effects"].contains(effect) ? s["effects"][effect]["calls"].get<std::int64_t>() : 0;
}
std::int64_t storage(const nlohmann::json& s, const char* effect) {
  return s["storage_bytes"].contains(effect) ? s["storage_bytes"][effect].get<std::int64_t>() : 0;
}

}  // namespace

TEST_F(CliTest, RunsASceneAndWritesTrajectorySummaryAndFinalConfiguration) {
  const fs::path out = dir_ / "out";
  const Result r = run("run " + smallScene() + " --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "trajectory.h5"));
  EXPECT_TRUE(fs::exists(out / "final.conf"));
  const auto s = summary(out);
  EXPECT_GT(s["values"]["steps"].get<double>(), 0);
  EXPECT_NEAR(s["values"]["strain"].get<double>(), 0.02, 1e-9);
  // Every effect of the default physics ran (so the zero-call checks below can fail).
  for (const char* effect : {"lubrication", "contact", "repulsion"}) EXPECT_GT(calls(s, effect), 0) << effect;
  // The run names the source its binary was built from, as `densus version` does.
  const std::string revision = s["info"]["source_revision"].get<std::string>();
  EXPECT_FALSE(revision.empty());
  const Result version = run("version");
  EXPECT_EQ(version.code, 0);
  EXPECT_EQ(version.output, "densus " + s["info"]["version"].get<std::string>() + " (source " + revision + ")\n");
  // ...and so does the trajectory, in its H5MD creator's version (a string attribute, stored as is).
  std::ifstream h5(out / "trajectory.h5", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(h5)), std::istreambuf_iterator<char>());
  EXPECT_NE(bytes.find(s["info"]["version"].get<std::string>() + " (source " + revision + ")"), std::string::npos);
}

// --time-phases sets backend.time_phases (what a CUDA run needs to time its phases; the CPU
// backend always times them) and changes nothing else: the same trajectory to the last bit.
TEST_F(CliTest, TimePhasesFlagSetsTheSceneFieldAndChangesNoResult) {
  const auto bytes = [](const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const fs::path plain = dir_ / "plain", timed = dir_ / "timed";
  ASSERT_EQ(run("run " + smallScene() + " --threads 1 --out " + plain.string()).code, 0);
  const Result r = run("run " + smallScene() + " --threads 1 --time-phases --out " + timed.string());
  ASSERT_EQ(r.code, 0) << r.output;
  // The resolved scene is stored as text in the trajectory file's parameters.
  EXPECT_NE(bytes(plain / "trajectory.h5").find("time_phases = false"), std::string::npos);
  EXPECT_NE(bytes(timed / "trajectory.h5").find("time_phases = true"), std::string::npos);
  EXPECT_EQ(bytes(plain / "final.conf"), bytes(timed / "final.conf"));
  EXPECT_EQ(summary(plain)["values"]["steps"], summary(timed)["values"]["steps"]);
}

TEST_F(CliTest, RefusesToOverwriteWithoutForce) {
  const fs::path out = dir_ / "out";
  ASSERT_EQ(run("run " + smallScene() + " --out " + out.string()).code, 0);
  const auto size = fs::file_size(out / "trajectory.h5");
  const auto time = fs::last_write_time(out / "trajectory.h5");
  const Result again = run("run " + smallScene() + " --out " + out.string());
  EXPECT_EQ(again.code, 2) << again.output;
  EXPECT_NE(again.output.find("--force"), std::string::npos) << again.output;
  // The core names the directory; the command line names the options that gave it or fix it.
  EXPECT_NE(again.output.find("densus: error: --out " + out.string() + ": already holds a run (trajectory.h5); "
                              "choose another directory, pass --force to overwrite it, or --resume " +
                              out.string() + " to continue it"),
            std::string::npos)
      << again.output;
  EXPECT_EQ(fs::file_size(out / "trajectory.h5"), size);
  EXPECT_EQ(fs::last_write_time(out / "trajectory.h5"), time);
  EXPECT_EQ(run("run " + smallScene() + " --out " + out.string() + " --force").code, 0);
}

namespace {

// docs/robustness.md prints the catalogue of bad input this test runs: the same cases in the same
// order, each with the message it gives (the scratch directory left out; the gap a relaxation
// ends at masked, since its last digits may differ between machines). It had kept a refusal
// that no longer exists and lacked five cases.
void expectCatalogueInDocs(const std::vector<std::pair<std::string, std::string>>& messages,
                           const std::string& scratch) {
  std::ifstream in(fs::path(DENSUS_SOURCE_DIR) / "docs" / "robustness.md");
  ASSERT_TRUE(in) << "docs/robustness.md";
  const std::regex number("min gap -?[0-9.e-]+");
  auto comparable = [&](std::string s) {
    for (std::size_t at; (at = s.find(scratch)) != std::string::npos;) s.erase(at, scratch.size());
    for (std::size_t at; (at = s.find("\\|")) != std::string::npos;) s.replace(at, 2, "|");
    return std::regex_replace(s, number, "min gap #");
  };
  std::vector<std::pair<std::string, std::string>> documented;
  bool inTable = false;
  for (std::string line; std::getline(in, line);) {
    if (line == "| case | message (exit code 2) |") { inTable = true; continue; }
    if (!inTable || line.rfind("|---", 0) == 0) continue;
    if (line.rfind("| ", 0) != 0) break;
    const std::size_t nameEnd = line.find(" | `");
    const std::size_t messageEnd = line.find('`', nameEnd + 4);  // no message has a backtick
    ASSERT_NE(messageEnd, std::string::npos) << line;
    documented.emplace_back(line.substr(2, nameEnd - 2), line.substr(nameEnd + 4, messageEnd - nameEnd - 4));
  }
  ASSERT_EQ(documented.size(), messages.size()) << "cases in docs/robustness.md's catalogue";
  for (std::size_t k = 0; k < messages.size(); ++k) {
    EXPECT_EQ(documented[k].first, messages[k].first) << "catalogue row " << k;
    EXPECT_EQ(comparable(documented[k].second), comparable(messages[k].second)) << messages[k].first;
  }
}

}  // namespace

TEST_F(CliTest, BadInputExitsWithTwoNamesTheFieldAndWritesNothing) {
  const std::string base = "[particles]\ncount = 100\nphi = 0.45\n";
  const std::string dimers = "[particles]\nshape = \"dimer\"\naspect_ratio = 1.5\n";
  struct Case { const char* name; std::string body; std::string extraArgs; const char* mustMention; };
  const Case cases[] = {
      {"unknown_key", base + "[contact]\nfrictoin = 0.3\n", "", "contact.frictoin"},
      {"wrong_type", "[particles]\ncount = \"many\"\n", "", "particles.count"},
      {"phi_range", "[particles]\nphi = 0.9\n", "", "particles.phi"},
      {"negative_tolerance", base + "[solver]\ntolerance = -1e-6\n", "", "solver.tolerance"},
      {"bad_mode", base + "[control]\nmode = \"strain\"\n", "", "control.mode"},
      {"syntax", "[particles\ncount = 3\n", "", "line"},
      {"unknown_override", base, " --set contact.frictoin=0.3", "contact.frictoin"},
      {"bad_backend", base, " --backend gpu", "backend.name"},
      {"missing_configuration", base + "configuration = \"nowhere.conf\"\n", "", "nowhere.conf"},
      {"count_zero", base, " --set particles.count=0", "particles.count"},
      {"alpha_range", base + "shape = \"dimer\"\naspect_ratio = 2.5\n", "", "particles.aspect_ratio"},
      {"phi_unreachable", "[particles]\ncount = 100\nphi = 0.70\n[relaxation]\nmax_iterations = 20000\n", "",
       "particles.phi"},
      {"dimer_wrong_rest_length", dimers + "configuration = \"stretched.conf\"\n", "", "stretched.conf:3"},
      {"dimer_unequal_spheres", dimers + "configuration = \"unequal.conf\"\n", "", "unequal.conf:3"},
      {"mixed_on_cpu", base + "[solver]\nprecision = \"mixed\"\n", "", "solver.precision"},
      {"stages_zero", base + "[[stages]]\nvalue = 0.0\nend_strain = 1.0\n", "", "stages[0].value"},
      {"oscillation_amplitude", base + "[oscillation]\nenabled = true\namplitude = 0\n", "", "oscillation.amplitude"},
      {"oscillation_samples", base + "[oscillation]\nenabled = true\nsamples_per_cycle = 2\n", "",
       "oscillation.samples_per_cycle"},
      {"oscillation_with_stages", base + "[oscillation]\nenabled = true\n[[stages]]\nvalue = 1.0\nend_strain = 1.0\n",
       "", "oscillation.enabled"},
      {"out_under_a_file", base, " --out-under-file", "not a directory"},
      {"too_many_threads", base, " --threads 99999", "backend.threads = 99999: must be in [0, 1024]"},
  };
  // Two dimers at alpha = 1.6 and one of unequal spheres, for a scene that says alpha = 1.5.
  std::ofstream(dir_ / "stretched.conf") << "# two dimers\n4 12 12 12 0\n1 1 1 1 1\n2.2 1 1 1 0\n5 5 5 1 3\n7 5 5 1 2\n";
  std::ofstream(dir_ / "unequal.conf") << "# two dimers\n4 12 12 12 0\n1 1 1 1 1\n2.5 1 1 1.4 0\n5 5 5 1 3\n7 5 5 1 2\n";
  std::ofstream(dir_ / "a_file") << "not a directory\n";
  std::printf("| case | message (exit code 2) |\n|---|---|\n");
  std::vector<std::pair<std::string, std::string>> messages;  // for the catalogue in the docs
  for (const Case& c : cases) {
    std::string extra = c.extraArgs;
    fs::path out = dir_ / (std::string("out_") + c.name);
    if (extra == " --out-under-file") extra = "", out = dir_ / "a_file" / "out";
    const Result r = run("run " + scene(std::string(c.name) + ".toml", c.body) + extra + " --out " + out.string());
    messages.emplace_back(c.name, r.output.substr(0, r.output.find('\n')));
    std::printf("| %s | `%s` |\n", c.name, messages.back().second.c_str());
    EXPECT_EQ(r.code, 2) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find(c.mustMention), std::string::npos) << c.name << ": " << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.name << ": one line: " << r.output;
    EXPECT_FALSE(fs::exists(out)) << c.name;
  }
  expectCatalogueInDocs(messages, dir_.string() + "/");
  EXPECT_EQ(run("run " + (dir_ / "absent.toml").string()).code, 2);
  // The same for OMP_NUM_THREADS, which a scene at backend.threads = 0 follows: 5000 crashed the
  // OpenMP runtime at 10^5; on "abc" or "0" libgomp warned and the run went on on one thread.
  const char* saved = std::getenv("OMP_NUM_THREADS");
  const std::string previous = saved ? saved : "";
  const std::pair<const char*, const char*> values[] = {
      {"5000", "OMP_NUM_THREADS=5000: at most 1024 threads"},
      {"abc", "OMP_NUM_THREADS=abc: must be a whole number >= 1"},
      {"0", "OMP_NUM_THREADS=0: must be a whole number >= 1"},
      {"-2", "OMP_NUM_THREADS=-2: must be a whole number >= 1"},
  };
  for (const auto& [value, message] : values) {
    ::setenv("OMP_NUM_THREADS", value, 1);
    const fs::path ompOut = dir_ / "out_omp";
    const Result omp = run("run " + scene("omp.toml", base) + " --out " + ompOut.string());
    EXPECT_EQ(omp.code, 2) << value << ": " << omp.output;
    EXPECT_NE(omp.output.find(std::string("densus: error: ") + message), std::string::npos) << omp.output;
    EXPECT_EQ(omp.output.rfind("densus: error: "), omp.output.find("densus: error: ")) << "one error: " << omp.output;
    EXPECT_FALSE(fs::exists(ompOut)) << value;
  }
  if (saved) ::setenv("OMP_NUM_THREADS", previous.c_str(), 1); else ::unsetenv("OMP_NUM_THREADS");
}

// An empty value (`--out "$DIR"` with DIR unset) is refused, naming the option, instead of
// standing for the default (it ran the scene into runs/<scene>, or a fresh run for --resume '').
TEST_F(CliTest, EmptyOptionValuesAreRefusedNamingTheOption) {
  const std::string s = smallScene();
  const std::pair<std::string, std::string> cases[] = {
      {"run " + s + " --out ''", "--out"},          {"run " + s + " --backend ''", "--backend"},
      {"run --resume ''", "--resume"},              {"run ''", "scene"},
      {"check ''", "scene"},                        {"sweep ''", "sweep"},
      {"sweep x.toml --out ''", "--out"},           {"sweep x.toml --gres ''", "--gres"},
      {"export '' --out x.conf", "run"},            {"export run_dir --out ''", "--out"},
  };
  const fs::path cwd = fs::current_path();
  fs::current_path(dir_);  // where a default output would have gone
  for (const auto& [args, option] : cases) {
    const Result r = run(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(r.output.rfind("densus: error: " + option, 0), 0u) << args << ": " << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << args << ": " << r.output;
  }
  // A word that is no command says so, with the commands there are.
  const Result typo = run("rn " + s);
  EXPECT_EQ(typo.code, 2);
  EXPECT_EQ(typo.output, "densus: error: \"rn\": not a command (allowed: run, check, sweep, export, version)\n");
  // CLI11's own parse errors are one line of the same form.
  const Result unknown = run("run " + s + " --bogus");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_EQ(unknown.output.rfind("densus: error: ", 0), 0u) << unknown.output;
  EXPECT_NE(unknown.output.find("--bogus"), std::string::npos) << unknown.output;
  EXPECT_EQ(std::count(unknown.output.begin(), unknown.output.end(), '\n'), 1) << unknown.output;
  EXPECT_FALSE(fs::exists(dir_ / "runs"));
  fs::current_path(cwd);
}

TEST_F(CliTest, ConfigurationOutsideTheBoxIsRejected) {
  const fs::path conf = dir_ / "bad.conf";
  std::ofstream(conf) << "# two spheres\n2 10 10 10 0\n1 1 1 1 -1\n11 2 2 1 -1\n";
  const fs::path out = dir_ / "out";
  const Result r = run("run " + smallScene("") + " --set particles.configuration=\"" + conf.string() + "\" --out " + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.conf:4"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "trajectory.h5"));
}

TEST_F(CliTest, EffectsThatAreOffCostNothing) {
  struct Case { const char* name; const char* overrides; std::vector<const char*> off, on; };
  const Case cases[] = {
      {"no_repulsion", "--set repulsion.enabled=false", {"repulsion"}, {"lubrication", "contact", "friction"}},
      {"no_friction", "--set contact.friction=0", {"friction"}, {"lubrication", "contact", "repulsion"}},
      {"no_contacts", "--set contact.enabled=false", {"contact", "friction"}, {"lubrication", "repulsion"}},
      {"no_lubrication", "--set lubrication.enabled=false", {"lubrication"}, {"contact", "repulsion"}},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / c.name;
    const Result r = run("run " + smallScene() + " " + c.overrides + " --out " + out.string());
    ASSERT_EQ(r.code, 0) << c.name << ": " << r.output;
    const auto s = summary(out);
    for (const char* effect : c.off) {
      EXPECT_EQ(calls(s, effect), 0) << c.name << " " << effect;
      EXPECT_EQ(storage(s, effect), 0) << c.name << " " << effect;
    }
    for (const char* effect : c.on) EXPECT_GT(calls(s, effect), 0) << c.name << " " << effect;
  }
}
