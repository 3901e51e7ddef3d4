// Parameter sweeps (src/app/sweep.hpp, `densus sweep`): expansion order, directory names,
// validation that writes nothing, point status, the Slurm scripts and their task mapping, the
// placement of cuda points on GPUs (with made-up device counts), and tiny local sweeps end to
// end (run, then resume = skip; on GPUs where there are some).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "app/gpu_placement.hpp"
#include "app/sweep.hpp"
#include "backends/registry.hpp"
#include "core/io/checkpoint.hpp"
#include "core/io/run_lock.hpp"
#include "core/simulation.hpp"

namespace fs = std::filesystem;

namespace {

struct Result {
  int code;
  std::string output;
};

Result runCommand(const std::string& cmd) {
  const std::string log = (fs::temp_directory_path() / ("densus_sweep_" + std::to_string(::getpid()) + ".log")).string();
  const int status = std::system((cmd + " > " + log + " 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  fs::remove(log);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text.str()};
}
Result runDensus(const std::string& args) { return runCommand(std::string(DENSUS_BINARY) + " " + args); }

std::string readText(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// A tiny scene: 60 spheres, a handful of steps (well under a second per run).
constexpr const char* kTinyScene =
    "[particles]\ncount = 60\nphi = 0.4\n"
    "[integrator]\nend_strain = 0.005\n"
    "[output]\ninterval = 0.005\n";

class SweepTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("densus_sweep_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    write("base.toml", kTinyScene);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path write(const std::string& name, const std::string& body) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << body;
    return p;
  }
  // A sweep file on base.toml with the given [sweep.vary] body (and optional extra tables).
  fs::path sweep(const std::string& vary, const std::string& extra = "", const std::string& name = "s") {
    return write(name + ".toml", "[sweep]\nbase = \"base.toml\"\nname = \"" + name + "\"\n[sweep.vary]\n" + vary + extra);
  }
  densus::SweepSpec spec(const std::string& vary, const std::string& extra = "") {
    return densus::loadSweep(sweep(vary, extra).string());
  }
  fs::path dir_;
};

}  // namespace

TEST_F(SweepTest, ExpandsTheCartesianProductInFileOrderLastKeyFastest) {
  const auto s = spec("\"particles.phi\" = [0.45, 0.5]\n\"control.value\" = [0.2, 1.0, 10.0]\n\"particles.seed\" = [1, 2]\n",
                      "[sweep.set]\n\"integrator.end_strain\" = 2.0\n");
  // File order, not toml++'s sorted order (control < particles).
  ASSERT_EQ(s.keys, (std::vector<std::string>{"particles.phi", "control.value", "particles.seed"}));
  const auto points = densus::expandSweep(s);
  ASSERT_EQ(points.size(), 12u);
  for (std::size_t i = 0; i < points.size(); ++i) {
    EXPECT_EQ(points[i].index, i);
    EXPECT_DOUBLE_EQ(points[i].scene.particles.phi, i < 6 ? 0.45 : 0.5);
    EXPECT_DOUBLE_EQ(points[i].scene.control.value, (std::vector<double>{0.2, 1.0, 10.0})[(i / 2) % 3]);
    EXPECT_EQ(points[i].scene.particles.seed, 1u + i % 2);
    EXPECT_DOUBLE_EQ(points[i].scene.integrator.end_strain, 2.0);  // [sweep.set]
    EXPECT_EQ(points[i].scene.particles.count, 60);                  // from the base scene
  }
  EXPECT_EQ(points[0].directory, "000_phi=0.45_value=0.2_seed=1");
  EXPECT_EQ(points[3].directory, "003_phi=0.45_value=1_seed=2");
  EXPECT_EQ(points[11].directory, "011_phi=0.5_value=10_seed=2");
}

TEST_F(SweepTest, NestedKeysAreTheSameAsQuotedDottedKeys) {
  const auto s = spec("particles.phi = [0.45, 0.5]\n\"control.value\" = [3]\n");
  EXPECT_EQ(s.keys, (std::vector<std::string>{"particles.phi", "control.value"}));
  EXPECT_EQ(densus::expandSweep(s).size(), 2u);
}

TEST_F(SweepTest, DirectoryNamesArePaddedSafeAndDisambiguated) {
  using V = densus::SweepValue;
  EXPECT_EQ(densus::pointDirectoryName(7, 1500, {"particles.phi"}, {V{"0.5", "0.5"}}), "0007_phi=0.5");
  EXPECT_EQ(densus::pointDirectoryName(2, 3, {"particles.configuration"}, {V{"\"a b/c.conf\"", "a b/c.conf"}}),
            "002_configuration=a_b_c.conf");
  // Two keys ending alike keep their whole names.
  EXPECT_EQ(densus::pointDirectoryName(0, 1, {"contact.enabled", "lubrication.enabled"},
                                       {V{"true", "true"}, V{"false", "false"}}),
            "000_contact.enabled=true_lubrication.enabled=false");
  const std::string longName = densus::pointDirectoryName(0, 1, {"particles.configuration"},
                                                          {V{"\"x\"", std::string(400, 'x')}});
  EXPECT_LE(longName.size(), 200u);
}

TEST_F(SweepTest, BadSweepsAreOneLineInputErrorsAndCreateNothing) {
  struct Case { const char* name; std::string body; const char* mustMention; };
  const std::string head = "[sweep]\nbase = \"base.toml\"\n";
  const Case cases[] = {
      {"unknown_table_key", head + "bogus = 1\n[sweep.vary]\n\"particles.phi\" = [0.4]\n", "sweep.bogus"},
      {"unknown_top_key", "x = 1\n" + head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n", "'x'"},
      {"not_a_scene_field", head + "[sweep.vary]\n\"particles.phy\" = [0.4]\n", "particles.phy"},
      {"bad_value", head + "[sweep.vary]\n\"particles.phi\" = [0.4, 0.9]\n", "particles.phi = 0.9"},
      {"bad_set", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.set]\n\"particles.count\" = 1.5\n", "particles.count"},
      {"empty_array", head + "[sweep.vary]\n\"particles.phi\" = []\n", "empty"},
      {"duplicate", head + "[sweep.vary]\n\"particles.seed\" = [1, 2, 1]\n", "same scene"},
      {"not_an_array", head + "[sweep.vary]\n\"particles.phi\" = 0.4\n", "array"},
      {"no_vary", head, "[sweep.vary]"},
      {"missing_base", "[sweep]\nbase = \"nowhere.toml\"\n[sweep.vary]\n\"particles.phi\" = [0.4]\n", "nowhere.toml"},
      {"vary_and_set", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.set]\n\"particles.phi\" = 0.3\n", "both"},
      {"name_too_long", head + "name = \"" + std::string(300, 'n') + "\"\n[sweep.vary]\n\"particles.phi\" = [0.4]\n",
       "(300 characters): at most 200"},
      {"sbatch_own_option", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"--array=0-99\"]\n",
       "sweep.slurm.sbatch: \"--array=0-99\": densus sweep writes --array itself"},
      {"sbatch_own_short", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch_gpu = [\"-c 8\"]\n",
       "writes --cpus-per-task itself"},
      {"sbatch_own_short_joined", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"-a0-3\"]\n",
       "\"-a0-3\": densus sweep writes --array itself"},
      {"sbatch_own_abbreviated", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"--arr=0-3\"]\n",
       "\"--arr=0-3\": sbatch reads --arr as the start of --array, which densus sweep writes itself"},
      {"sbatch_own_abbreviated_blank", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch_cpu = [\"--cpus 4\"]\n",
       "sbatch reads --cpus as the start of --cpus-per-task"},
      {"sbatch_bare_dashes", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"--\"]\n",
       "\"--\": expected an sbatch option on one line"},
      {"sbatch_gres", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"--gres=gpu:2\"]\n",
       "densus sweep --gres"},
      {"sbatch_not_option", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch_cpu = [\"time=1\"]\n",
       "sweep.slurm.sbatch_cpu: \"time=1\": expected an sbatch option on one line"},
      {"sbatch_two_lines", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [\"--time=1\\nrm -rf x\"]\n",
       "expected an sbatch option on one line"},
      {"sbatch_string", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = \"--time=1\"\n",
       "sbatch = [\"--time=1\"]"},
      {"sbatch_number", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\nsbatch = [60]\n",
       "expected strings (sbatch options)"},
      {"slurm_unknown", head + "[sweep.vary]\n\"particles.phi\" = [0.4]\n[sweep.slurm]\ntime = \"1:00:00\"\n",
       "unknown key 'sweep.slurm.time' (allowed in [sweep.slurm]: sbatch, sbatch_cpu, sbatch_gpu)"},
  };
  for (const Case& c : cases) {
    const fs::path file = write(std::string(c.name) + ".toml", c.body);
    const fs::path out = dir_ / (std::string("out_") + c.name);
    // The library throws InputError naming the problem...
    try {
      densus::expandSweep(densus::loadSweep(file.string()));
      ADD_FAILURE() << c.name << ": no error";
    } catch (const densus::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(c.mustMention), std::string::npos) << c.name << ": " << e.what();
    }
    // ...and the CLI exits 2 with one line, writing nothing, in every mode.
    for (const char* mode : {"", " --slurm", " --dry-run"}) {
      const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + mode);
      EXPECT_EQ(r.code, 2) << c.name << mode << ": " << r.output;
      EXPECT_NE(r.output.find(c.mustMention), std::string::npos) << c.name << ": " << r.output;
      EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.name << ": " << r.output;
      EXPECT_FALSE(fs::exists(out)) << c.name << mode;
    }
  }
}

// Points on backend cuda where there is no CUDA device (or no CUDA build): one line naming
// backend.name, exit 2, nothing written, before any point starts; --slurm still writes the
// array (its nodes may have GPUs), --dry-run still lists the points.
TEST_F(SweepTest, CudaPointsWithoutADeviceAreOneInputErrorNotSixteenFailures) {
  try {
    densus::checkBackendAvailable("cuda");
    GTEST_SKIP() << "a CUDA device is present: the points would run";
  } catch (const densus::InputError&) {
  }
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n", "[sweep.set]\n\"backend.name\" = \"cuda\"\n");
  const fs::path out = dir_ / "out_cuda";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("backend.name = \"cuda\""), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  EXPECT_FALSE(fs::exists(out)) << r.output;
  const Result slurm = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  EXPECT_EQ(slurm.code, 0) << slurm.output;
  EXPECT_TRUE(fs::exists(out / "s" / "sweep_gpu.slurm")) << slurm.output;
  const Result dry = runDensus("sweep " + file.string() + " --out " + (dir_ / "dry").string() + " --dry-run");
  EXPECT_EQ(dry.code, 0) << dry.output;
}

TEST_F(SweepTest, StatusOfHandMadeDirectories) {
  const fs::path fresh = dir_ / "fresh", killed = dir_ / "killed", finished = dir_ / "finished",
                 broken = dir_ / "broken", failed = dir_ / "failed";
  for (const auto& d : {fresh, killed, finished, broken, failed}) fs::create_directories(d);
  std::ofstream(fresh / "scene.toml") << kTinyScene;
  std::ofstream(fresh / "run.log") << "started\n";
  std::ofstream(killed / "trajectory.h5") << "partial";
  std::ofstream(finished / "trajectory.h5") << "whole";
  std::ofstream(finished / "summary.json") << R"({"info": {"status": "completed"}, "values": {}})";
  std::ofstream(broken / "summary.json") << R"({"info": {"stat)";
  std::ofstream(failed / "summary.json") << R"({"info": {"status": "failed"}})";
  EXPECT_EQ(densus::pointStatus(dir_ / "absent"), densus::PointStatus::Fresh);
  EXPECT_EQ(densus::pointStatus(fresh), densus::PointStatus::Fresh);
  EXPECT_EQ(densus::pointStatus(killed), densus::PointStatus::Killed);
  EXPECT_EQ(densus::pointStatus(finished), densus::PointStatus::Finished);
  EXPECT_EQ(densus::pointStatus(broken), densus::PointStatus::Killed);
  EXPECT_EQ(densus::pointStatus(failed), densus::PointStatus::Killed);
  // A live run looks killed by its files; its lock says otherwise, and only while it is held.
  {
    const densus::RunDirectoryLock live(killed.string(), false);
    EXPECT_EQ(densus::pointStatus(killed), densus::PointStatus::Running);
  }
  EXPECT_EQ(densus::pointStatus(killed), densus::PointStatus::Killed);
}

// The table of docs/sweeps.md ("Resuming"), directory by directory: what the same command does.
TEST_F(SweepTest, PlanOfHandMadeDirectoriesFollowsTheResumingTable) {
  using densus::PointAction;
  const densus::Scene scene = densus::parseScene(kTinyScene);  // end_strain 0.005
  const densus::Scene staged =
      densus::parseScene(std::string(kTinyScene) + "[[stages]]\nvalue = 1\nend_strain = 0.002\n"
                                                   "[[stages]]\nvalue = 2\nend_strain = 0.004\n");
  auto make = [&](const std::string& name, std::initializer_list<std::pair<const char*, std::string>> files) {
    const fs::path d = dir_ / name;
    fs::create_directories(d);
    for (const auto& [file, text] : files) std::ofstream(d / file) << text;
    return d;
  };
  auto completedAt = [](const std::string& strain) {
    return R"({"info": {"status": "completed"}, "values": {"strain": )" + strain + "}}";
  };
  const fs::path fresh = make("fresh", {{"scene.toml", kTinyScene}}),
                 killed = make("killed", {{"trajectory.h5", "partial"}}),
                 stopped = make("stopped", {{"trajectory.h5", "partial"}, {"checkpoint.bin", "state"}}),
                 done = make("done", {{"summary.json", completedAt("0.005")}, {"checkpoint.bin", "state"}}),
                 backwards = make("backwards", {{"summary.json", completedAt("-0.005")}}),
                 shorter = make("shorter", {{"summary.json", completedAt("0.0025")}, {"checkpoint.bin", "state"}}),
                 untold = make("untold", {{"summary.json", R"({"info": {"status": "completed"}})"}}),
                 jammed = make("jammed", {{"summary.json", R"({"info": {"status": "jammed"}})"}});
  auto plan = [&](const fs::path& d, const densus::Scene& s = densus::parseScene(kTinyScene), bool force = false) {
    return densus::planPoint(d, s, force);
  };
  EXPECT_EQ(plan(fresh).action, PointAction::Run);
  EXPECT_EQ(plan(dir_ / "absent").action, PointAction::Run);
  EXPECT_EQ(plan(killed).action, PointAction::Restart);
  EXPECT_EQ(plan(stopped).action, PointAction::Resume);
  EXPECT_EQ(plan(stopped).endStrain, 0.005);        // to the scene's end strain
  EXPECT_EQ(plan(stopped, staged).endStrain, 0.0);  // stages end where their checkpoint says
  EXPECT_EQ(plan(done).action, PointAction::Skip);
  EXPECT_EQ(plan(backwards).action, PointAction::Skip);  // a negative rate ends at -end_strain
  EXPECT_EQ(plan(shorter).action, PointAction::ShearOn);
  EXPECT_EQ(plan(shorter).endStrain, 0.005);
  EXPECT_EQ(plan(shorter, staged).action, PointAction::Skip);  // no end strain to move
  EXPECT_EQ(plan(untold).action, PointAction::Skip);           // no strain to compare: as completed
  EXPECT_EQ(plan(jammed).action, PointAction::SkipJammed);
  for (const auto& d : {fresh, killed, stopped, done, shorter, jammed})
    EXPECT_EQ(plan(d, scene, true).action, PointAction::Restart) << d;
  // Another process's run is left to it, with --force too.
  const densus::RunDirectoryLock live(stopped.string(), false);
  EXPECT_EQ(plan(stopped).action, PointAction::LeaveRunning);
  EXPECT_EQ(plan(stopped, scene, true).action, PointAction::LeaveRunning);
}

// What a child process is started with for each plan: the point's scene.toml for a first run or
// a restart; the point's backend options (not its checkpoint's) and the end strain bit for bit
// for a resume.
TEST_F(SweepTest, PointCommandLineCarriesOutThePlan) {
  using densus::PointAction;
  densus::Scene scene = densus::parseScene(std::string(kTinyScene) + "[backend]\nthreads = 3\n");
  const fs::path d = dir_ / "p";
  const std::string dir = d.string(), toml = (d / "scene.toml").string();
  using Args = std::vector<std::string>;
  EXPECT_EQ(densus::pointCommandLine("densus", d, scene, {PointAction::Run}), (Args{"densus", "run", toml, "--out", dir}));
  EXPECT_EQ(densus::pointCommandLine("densus", d, scene, {PointAction::Restart}),
            (Args{"densus", "run", toml, "--out", dir, "--force"}));
  const Args resume = {"densus", "run", "--resume", dir, "--backend", "cpu", "--threads", "3", "--time-phases=false"};
  EXPECT_EQ(densus::pointCommandLine("densus", d, scene, {PointAction::Resume, 0.0}), resume);
  Args shearOn = resume;
  shearOn.insert(shearOn.end(), {"--end-strain", "0.10000000000000001"});  // 0.1 as the scene holds it
  EXPECT_EQ(densus::pointCommandLine("densus", d, scene, {PointAction::ShearOn, 0.1}), shearOn);
  EXPECT_EQ(std::stod(shearOn.back()), 0.1);
}

// A value added to [sweep.vary] renumbers the points after it (000_..._seed=2 would run again as
// 001_..._seed=2): the sweep moves their runs to the new names, runs only the new points, and
// says so; --dry-run shows where each run lies and moves nothing; a run that another process
// holds is not moved (exit 2, nothing moved); values removed move the runs back.
TEST_F(SweepTest, NewValuesRenumberThePointsAndTheirRunsMoveInsteadOfRunningAgain) {
  const fs::path out = dir_ / "out", s = out / "s";
  auto seeds = [&](const std::string& list) { return sweep("\"particles.phi\" = [0.4, 0.45]\n\"particles.seed\" = " + list + "\n"); };
  const std::string at = " --out " + out.string();
  ASSERT_EQ(runDensus("sweep " + seeds("[1, 2]").string() + at).code, 0);
  const std::string summary = readText(s / "003_phi=0.45_seed=2" / "summary.json");

  const std::string three = seeds("[1, 2, 3]").string();
  const Result dry = runDensus("sweep " + three + at + " --dry-run");
  ASSERT_EQ(dry.code, 0) << dry.output;
  EXPECT_NE(dry.output.find("    4  finished  004_phi=0.45_seed=2  0.005   particles.phi=0.45, particles.seed=2  "
                            "(its run is in 003_phi=0.45_seed=2, moved when the sweep runs)"), std::string::npos)
      << dry.output;
  EXPECT_TRUE(fs::exists(s / "003_phi=0.45_seed=2"));
  EXPECT_FALSE(fs::exists(s / "004_phi=0.45_seed=2"));

  const Result r = runDensus("sweep " + three + at);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("densus sweep: 003_phi=0.45_seed=2 is now 004_phi=0.45_seed=2 (the same state point, "
                          "renumbered: the sweep has new values)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("6 points: 2 done, 4 skipped"), std::string::npos) << r.output;
  EXPECT_EQ(readText(s / "004_phi=0.45_seed=2" / "summary.json"), summary);
  std::ifstream in(s / "sweep.json");
  const auto json = nlohmann::json::parse(in);
  std::vector<std::string> listed, onDisk;
  for (const auto& p : json["points"]) listed.push_back(p["directory"]);
  for (const auto& e : fs::directory_iterator(s))
    if (e.is_directory()) onDisk.push_back(e.path().filename().string());
  std::sort(onDisk.begin(), onDisk.end());
  EXPECT_EQ(listed, onDisk);  // no stray directory left behind

  // Back to two seeds, while another process holds one of the runs to move: refused, nothing moved.
  const std::string two = seeds("[1, 2]").string();
  {
    const densus::RunDirectoryLock live((s / "004_phi=0.45_seed=2").string(), false);
    const Result held = runDensus("sweep " + two + at);
    EXPECT_EQ(held.code, 2) << held.output;
    EXPECT_NE(held.output.find("004_phi=0.45_seed=2: holds state point 3 of this sweep, now 003_phi=0.45_seed=2"),
              std::string::npos) << held.output;
    EXPECT_NE(held.output.find("is running in another process"), std::string::npos) << held.output;
    EXPECT_TRUE(fs::exists(s / "003_phi=0.45_seed=1"));
    EXPECT_TRUE(fs::exists(s / "004_phi=0.45_seed=2"));
    EXPECT_FALSE(fs::exists(s / "002_phi=0.45_seed=1"));
  }
  // A lower end strain as well: refused as for points that kept their numbers (point 0 is the
  // first checked), and nothing moved.
  const Result lower = runDensus("sweep " + sweep("\"particles.phi\" = [0.4, 0.45]\n\"particles.seed\" = [1, 2]\n",
                                                  "[sweep.set]\n\"integrator.end_strain\" = 0.002\n").string() + at);
  EXPECT_EQ(lower.code, 2) << lower.output;
  EXPECT_NE(lower.output.find("integrator.end_strain = 0.002 of state point 0: below the 0.005 of "), std::string::npos)
      << lower.output;
  EXPECT_TRUE(fs::exists(s / "003_phi=0.45_seed=1"));
  EXPECT_FALSE(fs::exists(s / "002_phi=0.45_seed=1"));
  const Result back = runDensus("sweep " + seeds("[1, 2]").string() + at);
  ASSERT_EQ(back.code, 0) << back.output;
  EXPECT_NE(back.output.find("4 points: 0 done, 4 skipped"), std::string::npos) << back.output;
  EXPECT_EQ(readText(s / "003_phi=0.45_seed=2" / "summary.json"), summary);
  EXPECT_TRUE(fs::exists(s / "002_phi=0.4_seed=3"));  // a point the sweep no longer has: left alone
}

// A point whose directory another process holds (its run lock) is neither restarted nor counted
// as failed: restarting would truncate the live run's log before the lock refused the child.
TEST_F(SweepTest, PointRunByAnotherProcessIsLeftAloneAndTakenUpAfterwards) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm").code, 0);
  const fs::path live = out / "s" / "000_seed=1", other = out / "s" / "001_seed=2";
  std::ofstream(live / "trajectory.h5") << "being written";
  std::ofstream(live / "run.log") << "the live run's log\n";
  {
    const densus::RunDirectoryLock lock(live.string(), false);
    const Result dry = runDensus("sweep " + file.string() + " --out " + out.string() + " --dry-run");
    EXPECT_NE(dry.output.find("running   000_seed=1"), std::string::npos) << dry.output;
    for (const char* extra : {"", " --force"}) {
      const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + extra);
      EXPECT_EQ(r.code, 4) << extra << r.output;  // not finished, nothing failed: the same command goes on
      EXPECT_NE(r.output.find("000_seed=1: running in another process (densus pid"), std::string::npos) << r.output;
      EXPECT_NE(r.output.find("1 done, 0 skipped (already completed), 0 failed"), std::string::npos) << r.output;
      EXPECT_NE(r.output.find("1 running in another process"), std::string::npos) << r.output;
      EXPECT_EQ(readText(live / "run.log"), "the live run's log\n") << extra;
      EXPECT_EQ(readText(live / "trajectory.h5"), "being written") << extra;
    }
    EXPECT_EQ(densus::pointStatus(other), densus::PointStatus::Finished);
    // The Slurm task of that point leaves it too (flock(1) tests the lock without taking it).
    if (runCommand("command -v flock").code == 0) {
      const Result task = runCommand("SLURM_ARRAY_TASK_ID=0 bash " + (out / "s" / "sweep.slurm").string());
      EXPECT_EQ(task.code, 0) << task.output;
      EXPECT_NE(task.output.find("is running in another process (densus pid"), std::string::npos) << task.output;
      EXPECT_EQ(readText(live / "run.log"), "the live run's log\n");
    }
  }
  // Once that process has ended its point is an ordinary killed one: restarted from scratch.
  const Result after = runDensus("sweep " + file.string() + " --out " + out.string());
  EXPECT_EQ(after.code, 0) << after.output;
  EXPECT_NE(after.output.find("1 done, 1 skipped"), std::string::npos) << after.output;
  EXPECT_EQ(densus::pointStatus(live), densus::PointStatus::Finished);
}

TEST_F(SweepTest, DryRunPrintsThePointsAndWritesNothing) {
  const fs::path file = sweep("\"particles.phi\" = [0.4, 0.45]\n\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --dry-run");
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* d : {"000_phi=0.4_seed=1", "001_phi=0.4_seed=2", "002_phi=0.45_seed=1", "003_phi=0.45_seed=2"})
    EXPECT_NE(r.output.find(d), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(SweepTest, SlurmScriptMapsArrayTasksToPointDirectories) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n", "[sweep.set]\n\"backend.threads\" = 2\n");
  const fs::path out = dir_ / "out";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path sweepDir = out / "s";
  const std::string script = readText(sweepDir / "sweep.slurm");
  EXPECT_NE(script.find("#SBATCH --array=0-2\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --cpus-per-task=2\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --job-name="), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --output=" + fs::absolute(sweepDir).string() + "/slurm-%A_%a.out"),
            std::string::npos) << script;
  EXPECT_NE(script.find("SLURM_ARRAY_TASK_ID + 1"), std::string::npos) << script;

  // tasks.txt line k is the directory of point k, the same as sweep.json lists.
  std::ifstream tasks(sweepDir / "tasks.txt");
  std::vector<std::string> lines;
  for (std::string line; std::getline(tasks, line);) lines.push_back(line);
  std::ifstream in(sweepDir / "sweep.json");
  const auto json = nlohmann::json::parse(in);
  ASSERT_EQ(lines.size(), 3u);
  ASSERT_EQ(json["points"].size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(json["points"][k]["index"], k);
    EXPECT_EQ(json["points"][k]["values"]["particles.seed"], k + 1);
    EXPECT_EQ(lines[k], (fs::absolute(sweepDir) / json["points"][k]["directory"].get<std::string>()).string());
    EXPECT_TRUE(fs::exists(fs::path(lines[k]) / "scene.toml")) << lines[k];
  }
  EXPECT_EQ(fs::path(lines[1]).filename(), "001_seed=2");
  // scene.toml is the resolved scene and loads on its own.
  const densus::Scene scene = densus::loadScene(lines[2] + "/scene.toml");
  EXPECT_EQ(scene.particles.seed, 3u);
  EXPECT_EQ(scene.backend.threads, 2);

  // Task 1 run by hand as Slurm would: it runs exactly point 1; task 0 is then skipped once done.
  std::ofstream(fs::path(lines[0]) / "summary.json") << R"({"info": {"status": "completed"}})";
  const std::string script_path = (sweepDir / "sweep.slurm").string();
  Result task = runCommand("SLURM_ARRAY_TASK_ID=0 bash " + script_path);
  EXPECT_EQ(task.code, 0) << task.output;
  EXPECT_NE(task.output.find("skipping"), std::string::npos) << task.output;
  task = runCommand("SLURM_ARRAY_TASK_ID=1 bash " + script_path);
  EXPECT_EQ(task.code, 0) << task.output << readText(fs::path(lines[1]) / "run.log");
  EXPECT_EQ(densus::pointStatus(lines[1]), densus::PointStatus::Finished);
  EXPECT_EQ(densus::pointStatus(lines[2]), densus::PointStatus::Fresh);
}

// [sweep.slurm]: sbatch options for both arrays, then those for one (a longer name that starts
// with one of densus's own, --gres-flags, is another option), as #SBATCH lines after
// densus's own (where sbatch reads them: before the first command), in the order given; writing
// the sweep again with other options refreshes the scripts, since densus wrote those lines too.
TEST_F(SweepTest, SweepFileSbatchOptionsGoOnTheScriptsOwnLines) {
  const std::string slurm = "[sweep.slurm]\nsbatch = [\"--time=2:00:00\", \"-A proj\"]\n"
                            "sbatch_cpu = [\"--partition=cpu\"]\nsbatch_gpu = [\"--partition=gpu\", \"--gres-flags=enforce-binding\"]\n";
  const fs::path out = dir_ / "out", sweepDir = out / "s";
  const fs::path mixed = sweep("\"backend.name\" = [\"cpu\", \"cuda\"]\n", slurm);
  ASSERT_EQ(runDensus("sweep " + mixed.string() + " --out " + out.string() + " --slurm").code, 0);
  const std::string cpu = readText(sweepDir / "sweep.slurm"), gpu = readText(sweepDir / "sweep_gpu.slurm");
  EXPECT_NE(cpu.find("/slurm-%A_%a.out\n# from the sweep file's [sweep.slurm]\n#SBATCH --time=2:00:00\n"
                     "#SBATCH -A proj\n#SBATCH --partition=cpu\nset -euo pipefail\n"), std::string::npos) << cpu;
  EXPECT_NE(gpu.find("/slurm-gpu-%A_%a.out\n# from the sweep file's [sweep.slurm]\n#SBATCH --time=2:00:00\n"
                     "#SBATCH -A proj\n#SBATCH --partition=gpu\n#SBATCH --gres-flags=enforce-binding\nset -euo pipefail\n"), std::string::npos) << gpu;
  // sweep.json records them, each array's list resolved.
  std::ifstream in(sweepDir / "sweep.json");
  const auto json = nlohmann::json::parse(in);
  EXPECT_EQ(json["slurm"]["sbatch_cpu"], nlohmann::json({"--time=2:00:00", "-A proj", "--partition=cpu"}));
  EXPECT_EQ(json["slurm"]["sbatch_gpu"], nlohmann::json({"--time=2:00:00", "-A proj", "--partition=gpu", "--gres-flags=enforce-binding"}));
  EXPECT_EQ(cpu.find("--partition=gpu"), std::string::npos);
  EXPECT_EQ(gpu.find("--partition=cpu"), std::string::npos);
  // sbatch reads #SBATCH lines only before the first command: none may follow it.
  for (const std::string& script : {cpu, gpu})
    EXPECT_EQ(script.find("#SBATCH", script.find("set -euo pipefail")), std::string::npos) << script;
  // Other options: the unedited scripts are written again with them.
  const fs::path longer = sweep("\"backend.name\" = [\"cpu\", \"cuda\"]\n", "[sweep.slurm]\nsbatch = [\"--time=8:00:00\"]\n");
  const Result again = runDensus("sweep " + longer.string() + " --out " + out.string() + " --slurm");
  ASSERT_EQ(again.code, 0) << again.output;
  for (const char* file : {"sweep.slurm", "sweep_gpu.slurm"}) {
    const std::string text = readText(sweepDir / file);
    EXPECT_NE(text.find("#SBATCH --time=8:00:00\n"), std::string::npos) << text;
    EXPECT_EQ(text.find("--time=2:00:00"), std::string::npos) << text;
    EXPECT_EQ(text.find("--partition"), std::string::npos) << text;
  }
}

// Users add #SBATCH lines (time, partition) by hand: writing the sweep again
// (more points, a new --gres) refreshes a script densus wrote but keeps one that was edited,
// writing nothing, with or without --force; a script moved away is written again.
TEST_F(SweepTest, SlurmScriptEditedByHandIsKeptWhenTheSweepIsWrittenAgain) {
  const fs::path out = dir_ / "out", sweepDir = out / "s", script = sweepDir / "sweep.slurm";
  const std::string two = sweep("\"particles.seed\" = [1, 2]\n").string();
  ASSERT_EQ(runDensus("sweep " + two + " --out " + out.string() + " --slurm").code, 0);
  const std::string written = readText(script);
  EXPECT_NE(written.find("\n# densus sweep wrote this script; its hash"), std::string::npos) << written;
  // Unedited: written again, the same text; with a third point, the new array.
  ASSERT_EQ(runDensus("sweep " + two + " --out " + out.string() + " --slurm").code, 0);
  EXPECT_EQ(readText(script), written);
  const std::string three = sweep("\"particles.seed\" = [1, 2, 3]\n").string();
  ASSERT_EQ(runDensus("sweep " + three + " --out " + out.string() + " --slurm").code, 0);
  EXPECT_NE(readText(script).find("#SBATCH --array=0-2\n"), std::string::npos);
  EXPECT_TRUE(fs::exists(sweepDir / "002_seed=3" / "scene.toml"));

  // Edited: kept, and nothing else is written (the fourth point's folder neither).
  std::string edited = readText(script);
  edited.insert(edited.find("#SBATCH --ntasks=1\n"), "#SBATCH --time=2:00:00\n");
  std::ofstream(script) << edited;
  const std::string tasks = readText(sweepDir / "tasks.txt");
  const std::string four = sweep("\"particles.seed\" = [1, 2, 3, 4]\n").string();
  for (const char* force : {"", " --force"}) {
    const Result r = runDensus("sweep " + four + " --out " + out.string() + " --slurm" + force);
    EXPECT_EQ(r.code, 2) << force << r.output;
    EXPECT_NE(r.output.find("densus: error: " + script.string() + ": edited since densus sweep wrote it"),
              std::string::npos)
        << r.output;
    EXPECT_EQ(readText(script), edited) << force;
    EXPECT_EQ(readText(sweepDir / "tasks.txt"), tasks) << force;
    EXPECT_FALSE(fs::exists(sweepDir / "003_seed=4")) << force;
  }
  // A sweep of cuda points only would remove sweep.slurm: refused the same way.
  const std::string gpuOnly = sweep("\"particles.seed\" = [1, 2, 3]\n",
                                    "[sweep.set]\n\"backend.name\" = \"cuda\"\n").string();
  const Result g = runDensus("sweep " + gpuOnly + " --out " + out.string() + " --slurm --force");
  EXPECT_EQ(g.code, 2) << g.output;
  EXPECT_NE(g.output.find("edited since densus sweep wrote it"), std::string::npos) << g.output;
  EXPECT_EQ(readText(script), edited);
  EXPECT_FALSE(fs::exists(sweepDir / "sweep_gpu.slurm"));
  // A script without the mark (by hand, or by an older densus) is kept the same way, saying so.
  std::ofstream(script) << edited.substr(0, edited.find("# densus sweep wrote this script"));
  const Result unmarked = runDensus("sweep " + four + " --out " + out.string() + " --slurm");
  EXPECT_EQ(unmarked.code, 2) << unmarked.output;
  EXPECT_NE(unmarked.output.find(script.string() + ": not marked as densus sweep's (no hash line"), std::string::npos)
      << unmarked.output;
  EXPECT_FALSE(fs::exists(sweepDir / "003_seed=4"));
  // Moved away: written again.
  fs::rename(script, sweepDir / "sweep.slurm.mine");
  ASSERT_EQ(runDensus("sweep " + sweep("\"particles.seed\" = [1, 2, 3, 4]\n").string() + " --out " + out.string() +
                      " --slurm").code,
            0);
  EXPECT_NE(readText(script).find("#SBATCH --array=0-3\n"), std::string::npos);
}

TEST_F(SweepTest, ChangedSceneInAnExistingPointIsRefusedWithoutForce) {
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus("sweep " + sweep("\"particles.seed\" = [1]\n").string() + " --out " + out.string() + " --slurm").code, 0);
  const fs::path changed = sweep("\"particles.seed\" = [1]\n", "[sweep.set]\n\"particles.phi\" = 0.35\n");
  const Result r = runDensus("sweep " + changed.string() + " --out " + out.string() + " --slurm");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("differs"), std::string::npos) << r.output;
  EXPECT_EQ(densus::loadScene((out / "s" / "000_seed=1" / "scene.toml").string()).particles.phi, 0.4);
  EXPECT_EQ(runDensus("sweep " + changed.string() + " --out " + out.string() + " --slurm --force").code, 0);
  EXPECT_EQ(densus::loadScene((out / "s" / "000_seed=1" / "scene.toml").string()).particles.phi, 0.35);
}

// A base scene of two stages whose first stage changed under its sweep: the refusal names the
// stage that changed, numbered as the scene's errors number them, not the last stage's fields
// (the same in both), which every stage's values had been read as.
TEST_F(SweepTest, ChangedStageOfTheBaseSceneIsNamedInTheRefusal) {
  const std::string stages = "[[stages]]\nvalue = 1.0\nend_strain = 0.003\n[[stages]]\nvalue = 2.0\nend_strain = 0.005\n";
  write("base.toml", std::string(kTinyScene) + stages);
  const fs::path out = dir_ / "out", file = sweep("\"particles.seed\" = [1]\n");
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm").code, 0);
  const fs::path scene = out / "s" / "000_seed=1" / "scene.toml";
  const std::string written = readText(scene);
  std::string edited = stages;
  edited.replace(edited.find("value = 1.0"), 11, "value = 3.0");  // the first stage's stress
  write("base.toml", std::string(kTinyScene) + edited);
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("differs from state point 0 of this sweep in stages[0].value (1.0 there, 3.0 now): "),
            std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("stages[1]"), std::string::npos) << r.output;
  EXPECT_EQ(readText(scene), written);
  // A stage added at the end is named as the new table's fields.
  write("base.toml", std::string(kTinyScene) + stages + "[[stages]]\nvalue = 4.0\nend_strain = 0.007\n");
  const Result added = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  EXPECT_EQ(added.code, 2) << added.output;
  EXPECT_NE(added.output.find("stages[2].end_strain (absent there, 0.007 now), stages[2].value (absent there, 4.0 now)"),
            std::string::npos) << added.output;
}

TEST_F(SweepTest, LocalRunWithTwoJobsThenResumeSkipsFinishedAndRestartsKilled) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  const Result first = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2");
  ASSERT_EQ(first.code, 0) << first.output;
  EXPECT_NE(first.output.find("2 done, 0 skipped"), std::string::npos) << first.output;
  const fs::path a = out / "s" / "000_seed=1", b = out / "s" / "001_seed=2";
  for (const auto& d : {a, b}) {
    EXPECT_EQ(densus::pointStatus(d), densus::PointStatus::Finished) << d;
    EXPECT_TRUE(fs::exists(d / "trajectory.h5")) << d;
    EXPECT_TRUE(fs::exists(d / "run.log")) << d;
    // backend.threads = 0 runs each job on one OpenMP thread (OMP_NUM_THREADS=1 in its env).
    std::ifstream in(d / "summary.json");
    EXPECT_EQ(nlohmann::json::parse(in)["values"]["threads"].get<double>(), 1.0) << d;
  }

  const auto time = fs::last_write_time(a / "summary.json");
  const Result second = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2");
  ASSERT_EQ(second.code, 0) << second.output;
  EXPECT_NE(second.output.find("0 done, 2 skipped"), std::string::npos) << second.output;
  EXPECT_EQ(fs::last_write_time(a / "summary.json"), time);

  // A killed run (trajectory but no summary) is restarted from scratch.
  fs::remove(b / "summary.json");
  const Result third = runDensus("sweep " + file.string() + " --out " + out.string());
  ASSERT_EQ(third.code, 0) << third.output;
  EXPECT_NE(third.output.find("1 done, 1 skipped"), std::string::npos) << third.output;
  EXPECT_EQ(densus::pointStatus(b), densus::PointStatus::Finished);
}

// A point whose run was stopped with a checkpoint (SIGTERM from `timeout`, as a scheduler
// would) is continued with `densus run --resume`, not restarted: the trajectory keeps the
// records written before the stop and the run completes.
TEST_F(SweepTest, KilledPointWithACheckpointIsResumed) {
  const fs::path file = sweep("\"particles.seed\" = [1]\n",
                              "[sweep.set]\n\"integrator.end_strain\" = 3.0\n\"output.checkpoint_interval\" = 0.05\n");
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm").code, 0);
  const fs::path point = out / "s" / "000_seed=1";
  const Result stopped = runDensus("run " + (point / "scene.toml").string() + " --out " + point.string() +
                                   " & pid=$!; sleep 1; kill -TERM $pid; wait $pid");
  ASSERT_EQ(stopped.code, 4) << "the run finished within 1 s or did not stop cleanly: " << stopped.output;
  ASSERT_TRUE(fs::exists(point / "checkpoint.bin"));
  ASSERT_EQ(densus::pointStatus(point), densus::PointStatus::Killed);
  // --dry-run says how far it got: the strain of its checkpoint.
  char reached[32];
  std::snprintf(reached, sizeof reached, "%.4g",
                densus::readCheckpoint((point / "checkpoint.bin").string()).state.strain);
  EXPECT_EQ(densus::pointStrain(point, densus::PointStatus::Killed), reached);
  EXPECT_GT(std::stod(reached), 0.0);
  const Result dry = runDensus("sweep " + file.string() + " --out " + out.string() + " --dry-run");
  EXPECT_NE(dry.output.find(std::string("killed    000_seed=1  ") + reached), std::string::npos) << dry.output;
  std::ofstream(point / "run.log") << "the first part of the run\n";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  // The resumed child appends to run.log: the first part stays, the rest follows it.
  const std::string log = readText(point / "run.log");
  EXPECT_EQ(log.rfind("the first part of the run\n", 0), 0u) << log;
  EXPECT_NE(log.find("steps to strain"), std::string::npos) << log;
  EXPECT_NE(r.output.find("resuming " + point.string()), std::string::npos) << r.output;
  EXPECT_EQ(densus::pointStatus(point), densus::PointStatus::Finished);
  std::ifstream in(point / "summary.json");
  EXPECT_NEAR(nlohmann::json::parse(in)["values"]["strain"].get<double>(), 3.0, 1e-9);
  EXPECT_EQ(densus::pointStrain(point, densus::PointStatus::Finished), "3");
  // A fresh point has reached nothing, and an unreadable checkpoint is a "?", not an error.
  EXPECT_EQ(densus::pointStrain(out / "s" / "nowhere", densus::PointStatus::Fresh), "-");
  std::ofstream(point / "checkpoint.bin") << "not a checkpoint";
  EXPECT_EQ(densus::pointStrain(point, densus::PointStatus::Killed), "?");
  // The Slurm task script resumes the same way.
  std::ifstream script(out / "s" / "sweep.slurm");
  const std::string text((std::istreambuf_iterator<char>(script)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("run --resume \"$dir\""), std::string::npos) << text;
}

TEST_F(SweepTest, FailingPointIsReportedAndTheOthersStillRun) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  // Point 0 fails at run time: a directory stands where its trajectory.h5 must go.
  const fs::path bad = out / "s" / "000_seed=1";
  fs::create_directories(bad / "trajectory.h5");
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("FAILED " + bad.string() + " (exit code"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 done, 0 skipped (already completed), 1 failed"), std::string::npos) << r.output;
  EXPECT_EQ(densus::pointStatus(out / "s" / "001_seed=2"), densus::PointStatus::Finished);
}

// --in-process (the mode points on backend cuda always use, so that their runs share the GPU)
// runs the points as threads of the sweep: the same final configurations as child processes,
// bit for bit (one OpenMP thread per point either way), logs in each point's run.log.
TEST_F(SweepTest, InProcessPointsEqualChildProcessPointsBitwise) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n");
  const fs::path threads = dir_ / "threads", processes = dir_ / "processes";
  const Result a = runDensus("sweep " + file.string() + " --out " + threads.string() + " --jobs 2 --in-process");
  ASSERT_EQ(a.code, 0) << a.output;
  EXPECT_NE(a.output.find("3 done, 0 skipped"), std::string::npos) << a.output;
  EXPECT_NE(a.output.find("(in this process)"), std::string::npos) << a.output;
  const Result b = runDensus("sweep " + file.string() + " --out " + processes.string() + " --jobs 2");
  ASSERT_EQ(b.code, 0) << b.output;
  EXPECT_EQ(b.output.find("(in this process)"), std::string::npos) << b.output;
  for (const char* point : {"000_seed=1", "001_seed=2", "002_seed=3"}) {
    const fs::path t = threads / "s" / point, p = processes / "s" / point;
    EXPECT_EQ(densus::pointStatus(t), densus::PointStatus::Finished) << t;
    const std::string conf = readText(t / "final.conf");
    EXPECT_FALSE(conf.empty()) << t;
    EXPECT_EQ(conf, readText(p / "final.conf")) << point;
    EXPECT_NE(readText(t / "run.log").find("steps to strain"), std::string::npos) << t;
  }
}

TEST_F(SweepTest, FailingInProcessPointIsReportedAndTheOthersStillRun) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  const fs::path bad = out / "s" / "000_seed=1";
  fs::create_directories(bad / "trajectory.h5");
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2 --in-process");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("FAILED " + bad.string() + " (exit code"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 done, 0 skipped (already completed), 1 failed"), std::string::npos) << r.output;
  EXPECT_NE(readText(bad / "run.log").find("densus: error:"), std::string::npos) << readText(bad / "run.log");
  EXPECT_EQ(densus::pointStatus(out / "s" / "001_seed=2"), densus::PointStatus::Finished);
}

// A point continued by hand with other backend options (`densus run --resume DIR --threads 2`,
// or on the CPU for a GPU sweep) keeps them in its checkpoint; the sweep resumes it with the
// options of the point's scene.toml, in a child process and in a thread alike, not the
// checkpoint's (a GPU sweep once ran such a point on the CPU of the GPU host, 10x slower).
TEST_F(SweepTest, AResumedPointRunsWithItsScenesBackendOptionsNotItsCheckpoints) {
  for (const std::string mode : {"", " --in-process"}) {
    const std::string name = mode.empty() ? "child" : "thread";
    const fs::path file = sweep("\"particles.seed\" = [1]\n",
                                "[sweep.set]\n\"integrator.end_strain\" = 3.0\n\"output.checkpoint_interval\" = 0.05\n",
                                name);
    const fs::path out = dir_ / "out";
    ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm").code, 0);
    const fs::path point = out / name / "000_seed=1";
    const Result stopped = runDensus("run " + (point / "scene.toml").string() + " --out " + point.string() +
                                     " --threads 2 & pid=$!; sleep 1; kill -TERM $pid; wait $pid");
    ASSERT_EQ(stopped.code, 4) << "the run finished within 1 s or did not stop cleanly: " << stopped.output;
    ASSERT_NE(readText(point / "summary.json").find("backend.threads = 2"), std::string::npos);
    const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + mode);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_NE(r.output.find("resuming " + point.string()), std::string::npos) << r.output;
    std::ifstream in(point / "summary.json");
    const nlohmann::json summary = nlohmann::json::parse(in);
    EXPECT_EQ(summary["info"]["status"], "completed") << name;
    EXPECT_EQ(summary["info"]["backend"], "cpu") << name;
    // The scene's backend.threads = 0: the sweep's choice, not the hand-run's 2.
    EXPECT_EQ(summary["info"]["threads_chosen"].get<std::string>().find("backend.threads"), std::string::npos)
        << name << ": " << summary["info"]["threads_chosen"];
  }
}

namespace {

// `densus sweep FILE --out OUT ARGS` sent SIGTERM (to its own pid only) a second after it starts.
Result sweepSignalledAfterASecond(const fs::path& file, const fs::path& out, const std::string& args) {
  return runCommand("{ " + std::string(DENSUS_BINARY) + " sweep " + file.string() + " --out " + out.string() + " " +
                    args + " & pid=$!; sleep 1; kill -TERM $pid; wait $pid; }");
}

}  // namespace

// SIGTERM to an in-process sweep: its running points stop after their step with a checkpoint
// (run.log and the sweep say so, not as a failure), no new point starts, the sweep exits 4 as
// densus run does, and the next sweep resumes them to completion.
TEST_F(SweepTest, StoppedInProcessSweepLeavesCheckpointsAndResumes) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n",
                              "[sweep.set]\n\"integrator.end_strain\" = 1.5\n\"output.checkpoint_interval\" = 0.05\n");
  const fs::path out = dir_ / "out";
  const Result stopped = sweepSignalledAfterASecond(file, out, "--jobs 2 --in-process");
  ASSERT_EQ(stopped.code, 4) << "stopped, nothing failed: " << stopped.output;
  EXPECT_NE(stopped.output.find("stop requested: 1 point(s) not started"), std::string::npos) << stopped.output;
  EXPECT_NE(stopped.output.find("0 failed, 2 stopped with a checkpoint, 1 not started"), std::string::npos)
      << stopped.output;
  EXPECT_EQ(stopped.output.find("FAILED"), std::string::npos) << stopped.output;
  for (const char* point : {"000_seed=1", "001_seed=2"}) {
    const fs::path d = out / "s" / point;
    EXPECT_NE(stopped.output.find("stopped " + d.string() + " with a checkpoint"), std::string::npos)
        << stopped.output;
    EXPECT_EQ(densus::pointStatus(d), densus::PointStatus::Killed) << d;
    EXPECT_TRUE(fs::exists(d / "checkpoint.bin")) << d;
    EXPECT_NE(readText(d / "run.log").find("stopped, checkpoint written"), std::string::npos) << readText(d / "run.log");
  }
  const Result resumed = runDensus("sweep " + file.string() + " --out " + out.string() + " --jobs 2 --in-process");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("resuming " + (out / "s" / "000_seed=1").string()), std::string::npos) << resumed.output;
  EXPECT_NE(resumed.output.find("3 done, 0 skipped"), std::string::npos) << resumed.output;
  // A resumed point's run.log keeps its first part and adds the rest.
  const std::string log = readText(out / "s" / "000_seed=1" / "run.log");
  const auto stop = log.find("stopped, checkpoint written");
  EXPECT_NE(stop, std::string::npos) << log;
  EXPECT_NE(log.find("steps to strain", stop + 1), std::string::npos) << log;
}

// SIGTERM to the sweep alone (`kill PID`, not to its process group) while its points run as child
// processes: the sweep passes it on, the points stop after their step with a checkpoint, exit 4
// (they had run to their end, for as long as that took).
TEST_F(SweepTest, StopSignalToTheSweepAloneReachesItsChildPoints) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n",
                              "[sweep.set]\n\"integrator.end_strain\" = 1.5\n\"output.checkpoint_interval\" = 0.05\n");
  const fs::path out = dir_ / "out";
  const Result stopped = sweepSignalledAfterASecond(file, out, "--jobs 2");
  ASSERT_EQ(stopped.code, 4) << stopped.output;
  EXPECT_NE(stopped.output.find("stop passed on to 2 running point(s)"), std::string::npos) << stopped.output;
  EXPECT_EQ(stopped.output.find("FAILED"), std::string::npos) << stopped.output;
  for (const char* point : {"000_seed=1", "001_seed=2"}) {
    const fs::path d = out / "s" / point;
    EXPECT_NE(stopped.output.find("stopped " + d.string() + " with a checkpoint"), std::string::npos)
        << stopped.output;
    EXPECT_TRUE(fs::exists(d / "checkpoint.bin")) << d;
  }
}

// SIGTERM while a point still relaxes its initial state (2·10^4 spheres beyond jamming: a minute):
// the point stops at once, before its first step, and says so (no checkpoint claimed); the sweep
// exits 4, and its point is fresh, for the same command to start again.
TEST_F(SweepTest, StopDuringAPointsRelaxationStopsItBeforeItsFirstStep) {
  const fs::path file = sweep("\"particles.seed\" = [1]\n",
                              "[sweep.set]\n\"particles.count\" = 20000\n\"particles.phi\" = 0.66\n");
  const fs::path out = dir_ / "out";
  const Result stopped = sweepSignalledAfterASecond(file, out, "--in-process");
  ASSERT_EQ(stopped.code, 4) << stopped.output;
  const fs::path d = out / "s" / "000_seed=1";
  EXPECT_NE(stopped.output.find("stopped " + d.string() + " before its first step"), std::string::npos)
      << stopped.output;
  EXPECT_NE(stopped.output.find("0 stopped with a checkpoint, 1 stopped before their first step, 0 not started"),
            std::string::npos) << stopped.output;
  EXPECT_EQ(stopped.output.find("FAILED"), std::string::npos) << stopped.output;
  EXPECT_NE(readText(d / "run.log").find("densus: stopped by a signal during the initial relaxation"),
            std::string::npos) << readText(d / "run.log");
  EXPECT_EQ(densus::pointStatus(d), densus::PointStatus::Fresh) << d;
}

// ---------------------------------------------------------------------------------------------
// Placement of cuda points on the GPUs (src/app/gpu_placement.hpp).

namespace {

// The device each of `points` points starts on when every run takes as long as every other:
// a point that finds every slot taken waits until the oldest running point ends.
std::vector<int> placeEqualRuns(std::size_t points, int devices, int runsPerGpu) {
  densus::GpuSlots slots(devices, runsPerGpu);
  std::vector<int> device, runningSince;  // runningSince: points in start order, still running
  std::size_t oldest = 0;
  for (std::size_t k = 0; k < points; ++k) {
    std::optional<int> d = slots.acquire();
    if (!d) {
      slots.release(device[runningSince[oldest++]]);
      d = slots.acquire();
    }
    EXPECT_TRUE(d.has_value()) << "point " << k << " found no slot after one ended";
    device.push_back(d.value_or(-1));
    runningSince.push_back(static_cast<int>(k));
  }
  return device;
}

}  // namespace

TEST(GpuPlacement, PointsSpreadOverTheGpusBeforeAnyGetsASecond) {
  // Three GPUs, two runs each: the first six points go 0, 1, 2, 0, 1, 2, the seventh waits.
  densus::GpuSlots slots(3, 2);
  for (int expected : {0, 1, 2, 0, 1, 2}) EXPECT_EQ(slots.acquire(), std::optional<int>(expected));
  EXPECT_EQ(slots.acquire(), std::nullopt);
  for (int d = 0; d < 3; ++d) EXPECT_EQ(slots.running(d), 2);
  // A point ending on GPU 1 frees a slot there, and only there.
  slots.release(1);
  EXPECT_EQ(slots.acquire(), std::optional<int>(1));
  EXPECT_EQ(slots.acquire(), std::nullopt);
  // Two ending on GPU 2, one on GPU 0: the next go to the least busy, the lower index first.
  slots.release(2);
  slots.release(2);
  slots.release(0);
  EXPECT_EQ(slots.acquire(), std::optional<int>(2));
  EXPECT_EQ(slots.acquire(), std::optional<int>(0));
  EXPECT_EQ(slots.acquire(), std::optional<int>(2));
  EXPECT_EQ(slots.acquire(), std::nullopt);
  EXPECT_THROW(densus::GpuSlots(3, 2).release(0), std::invalid_argument);  // nothing runs there
  EXPECT_THROW(slots.release(3), std::invalid_argument);                  // no such device
}

TEST(GpuPlacement, EqualRunsGoRoundRobinOverOneThreeAndEightGpus) {
  // One GPU takes every point; 17 points at 16 per GPU: the 17th starts when the first ends.
  for (int d : placeEqualRuns(17, 1, 16)) EXPECT_EQ(d, 0);
  // Point k on GPU k mod devices, in the first wave and after it.
  const std::vector<int> three = placeEqualRuns(20, 3, 2);
  for (std::size_t k = 0; k < three.size(); ++k) EXPECT_EQ(three[k], static_cast<int>(k % 3)) << "point " << k;
  // The paper on a node of eight: 240 points, 16 per GPU; 30 points on each GPU in all.
  const std::vector<int> eight = placeEqualRuns(240, 8, 16);
  std::vector<int> perGpu(8, 0);
  for (std::size_t k = 0; k < eight.size(); ++k) {
    EXPECT_EQ(eight[k], static_cast<int>(k % 8)) << "point " << k;
    ++perGpu[static_cast<std::size_t>(eight[k])];
  }
  for (int d = 0; d < 8; ++d) EXPECT_EQ(perGpu[static_cast<std::size_t>(d)], 30) << "GPU " << d;
  // Eight GPUs, 16 runs each: the first 128 points all start at once, 16 per GPU.
  densus::GpuSlots slots(8, 16);
  for (int k = 0; k < 128; ++k) ASSERT_EQ(slots.acquire(), std::optional<int>(k % 8)) << "point " << k;
  EXPECT_EQ(slots.acquire(), std::nullopt);
}

TEST(GpuPlacement, NoGpuTakesNoPoint) {
  densus::GpuSlots none(0, 16);
  EXPECT_EQ(none.acquire(), std::nullopt);
  EXPECT_THROW(densus::GpuSlots(-1, 16), std::invalid_argument);
  EXPECT_THROW(densus::GpuSlots(2, 0), std::invalid_argument);
}

TEST(GpuPlacement, CudaVisibleDevicesNamesThePhysicalGpuOfEachIndex) {
  // A node of eight with CUDA_VISIBLE_DEVICES=2,5: CUDA shows two devices, 0 and 1, and the
  // points go to them as to any two GPUs; the log names the entries they stand for.
  densus::GpuSlots slots(2, 1);
  EXPECT_EQ(slots.acquire(), std::optional<int>(0));
  EXPECT_EQ(slots.acquire(), std::optional<int>(1));
  EXPECT_EQ(slots.acquire(), std::nullopt);
  EXPECT_EQ(densus::gpuLabel(0, "2,5"), "GPU 0 (CUDA_VISIBLE_DEVICES entry 2)");
  EXPECT_EQ(densus::gpuLabel(1, "2, 5"), "GPU 1 (CUDA_VISIBLE_DEVICES entry 5)");
  EXPECT_EQ(densus::gpuLabel(0, "GPU-8d3c1f2a-aaaa"), "GPU 0 (CUDA_VISIBLE_DEVICES entry GPU-8d3c1f2a-aaaa)");
  EXPECT_EQ(densus::gpuLabel(1, nullptr), "GPU 1");
  EXPECT_EQ(densus::gpuLabel(2, "2,5"), "GPU 2");  // not in the list: the index alone
  EXPECT_EQ(densus::gpuLabel(0, ""), "GPU 0");
}

TEST(GpuPlacement, RunsPerGpuDefaultsToTheMeasuredSixteenOrTheCoresPerGpu) {
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 1, 16), 16);   // the measured H100 host
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 1, 64), 16);   // more cores: still 16 (24 gave less)
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 8, 128), 16);  // a node of eight
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 8, 64), 8);    // 64 cores / 8 GPUs
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 3, 2), 1);     // fewer cores than GPUs: at least 1
  EXPECT_EQ(densus::runsPerGpu(std::nullopt, 1, 2), 2);
  EXPECT_EQ(densus::runsPerGpu(24, 1, 16), 24);             // --runs-per-gpu wins
  EXPECT_EQ(densus::runsPerGpu(1, 8, 128), 1);
  for (int bad : {0, -3}) {
    try {
      densus::runsPerGpu(bad, 1, 16);
      ADD_FAILURE() << bad << ": no error";
    } catch (const densus::InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("--runs-per-gpu " + std::to_string(bad) + ":"), std::string::npos) << what;
      EXPECT_NE(what.find(">= 1"), std::string::npos) << what;
    }
  }
  EXPECT_EQ(densus::parseCountOption("--runs-per-gpu", "12", "x"), 12);
  for (const char* bad : {"0", "-1", "abc", "4x", "", "1.5"})
    EXPECT_THROW(densus::parseCountOption("--runs-per-gpu", bad, "x"), densus::InputError) << bad;
}

// Cuda points with no visible GPU (a made-up count of 0, as with CUDA_VISIBLE_DEVICES="") are
// one InputError before any point starts, not a sweep that waits for a slot forever.
TEST_F(SweepTest, CudaPointsWithNoVisibleGpuAreRefusedBeforeAnyStarts) {
  const auto points = densus::expandSweep(spec("\"particles.seed\" = [1, 2]\n", "[sweep.set]\n\"backend.name\" = \"cuda\"\n"));
  std::ostringstream log;
  const fs::path out = dir_ / "out";
  try {
    densus::runSweepLocally(out, points, DENSUS_BINARY, 1, false, log, false, nullptr, densus::GpuPool{0, 16});
    ADD_FAILURE() << "no error";
  } catch (const densus::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no CUDA device is visible"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(SweepTest, BadSweepOptionsAreOneLineNamingTheOptionAndWriteNothing) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2]\n");
  struct Case { std::string args; const char* mustMention; };
  const Case cases[] = {
      {"--jobs 0", "--jobs 0: must be a whole number >= 1"},
      {"--jobs two", "--jobs two: must be a whole number >= 1"},
      {"--runs-per-gpu 0", "--runs-per-gpu 0: must be a whole number >= 1"},
      {"--runs-per-gpu -2", "--runs-per-gpu -2: must be a whole number >= 1"},
      {"--runs-per-gpu many", "--runs-per-gpu many: must be a whole number >= 1"},
      {"--slurm --points-per-task 0", "--points-per-task 0: must be a whole number >= 1"},
      {"--points-per-task 4", "--points-per-task 4: only with --slurm"},
      {"--slurm --gres 'gpu 1'", "--gres 'gpu 1': must be a Slurm GRES request"},
      {"--gres gpu:2", "--gres gpu:2: only with --slurm"},
      {"--slurm --run-dirs " + dir_.string(), "--run-dirs"},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / "out";
    const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " " + c.args);
    EXPECT_EQ(r.code, 2) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.mustMention), std::string::npos) << c.args << ": " << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.args << ": " << r.output;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

// ---------------------------------------------------------------------------------------------
// The Slurm array of cuda points: one task per GPU (--gres), several points per task.

namespace {

std::vector<std::string> lines(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

}  // namespace

TEST_F(SweepTest, SlurmGpuScriptAsksForOneGpuPerTaskWithSixteenPointsByDefault) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]\n",
                              "[sweep.set]\n\"backend.name\" = \"cuda\"\n");
  const fs::path out = dir_ / "out";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path sweepDir = out / "s";
  EXPECT_NE(r.output.find("sbatch " + (sweepDir / "sweep_gpu.slurm").string()), std::string::npos) << r.output;
  // Only cuda points: no CPU array.
  EXPECT_FALSE(fs::exists(sweepDir / "sweep.slurm"));
  EXPECT_FALSE(fs::exists(sweepDir / "tasks.txt"));
  const std::string script = readText(sweepDir / "sweep_gpu.slurm");
  EXPECT_NE(script.find("#SBATCH --array=0-1\n"), std::string::npos) << script;  // 20 points, 16 a task
  EXPECT_NE(script.find("#SBATCH --gres=gpu:1\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --ntasks=1\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --cpus-per-task=16\n"), std::string::npos) << script;  // a core per run
  EXPECT_NE(script.find("#SBATCH --output=" + fs::absolute(sweepDir).string() + "/slurm-gpu-%A_%a.out"),
            std::string::npos) << script;
  EXPECT_NE(script.find("points_per_task=16\n"), std::string::npos) << script;
  EXPECT_NE(script.find("sweep --run-dirs \"${dirs[@]}\" --runs-per-gpu 16\n"), std::string::npos) << script;
  EXPECT_EQ(script.find("--force"), std::string::npos) << script;
  // gpu_tasks.txt line k: the directory of cuda point k.
  const std::vector<std::string> tasks = lines(sweepDir / "gpu_tasks.txt");
  ASSERT_EQ(tasks.size(), 20u);
  EXPECT_EQ(fs::path(tasks[0]).filename(), "000_seed=1");
  EXPECT_EQ(fs::path(tasks[19]).filename(), "019_seed=20");
  // --force: every task reruns its points.
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm --force").code, 0);
  EXPECT_NE(readText(sweepDir / "sweep_gpu.slurm").find("--runs-per-gpu 16 --force"), std::string::npos);
}

// Task k of the GPU array hands lines k*P+1 to (k+1)*P of gpu_tasks.txt to one densus sweep
// --run-dirs: run by hand as Slurm would, with a stand-in densus that prints its arguments.
TEST_F(SweepTest, SlurmGpuTaskRunsItsPointsInOneSweep) {
  const fs::path fake = write("fake_densus.sh", "#!/bin/sh\necho \"ARGS $*\"\n");
  fs::permissions(fake, fs::perms::owner_all);
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3, 4, 5]\n", "[sweep.set]\n\"backend.name\" = \"cuda\"\n\"backend.threads\" = 2\n");
  const auto points = densus::expandSweep(densus::loadSweep(file.string()));
  const fs::path sweepDir = dir_ / "out" / "s";
  densus::SlurmGpuOptions gpu;
  gpu.gres = "gpu:h100:1";
  gpu.pointsPerTask = 2;
  const auto scripts = densus::writeSlurmFiles(sweepDir, "s", points, fake.string(), false, gpu);
  ASSERT_EQ(scripts, std::vector<fs::path>{sweepDir / "sweep_gpu.slurm"});
  const std::string script = readText(sweepDir / "sweep_gpu.slurm");
  EXPECT_NE(script.find("#SBATCH --array=0-2\n"), std::string::npos) << script;  // 5 points, 2 a task
  EXPECT_NE(script.find("#SBATCH --gres=gpu:h100:1\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --cpus-per-task=4\n"), std::string::npos) << script;  // 2 runs x 2 threads
  const fs::path abs = fs::absolute(sweepDir);
  auto dirOf = [&](std::size_t k) { return (abs / points[k].directory).string(); };
  const std::string run = "bash " + (sweepDir / "sweep_gpu.slurm").string();
  Result task = runCommand("SLURM_ARRAY_TASK_ID=1 " + run);
  EXPECT_EQ(task.code, 0) << task.output;
  EXPECT_NE(task.output.find("ARGS sweep --run-dirs " + dirOf(2) + " " + dirOf(3) + " --runs-per-gpu 2\n"),
            std::string::npos) << task.output;
  task = runCommand("SLURM_ARRAY_TASK_ID=2 " + run);  // the last task takes what is left
  EXPECT_NE(task.output.find("ARGS sweep --run-dirs " + dirOf(4) + " --runs-per-gpu 2\n"), std::string::npos)
      << task.output;
  task = runCommand("SLURM_ARRAY_TASK_ID=3 " + run);  // past the end
  EXPECT_EQ(task.code, 2) << task.output;
  EXPECT_NE(task.output.find("no lines 7-8"), std::string::npos) << task.output;
  // --runs-per-gpu given with --slurm: the tasks run their points that many at a time.
  gpu.runsPerGpu = 1;
  densus::writeSlurmFiles(sweepDir, "s", points, fake.string(), false, gpu);
  task = runCommand("SLURM_ARRAY_TASK_ID=0 " + run);
  EXPECT_NE(task.output.find("ARGS sweep --run-dirs " + dirOf(0) + " " + dirOf(1) + " --runs-per-gpu 1\n"),
            std::string::npos) << task.output;
  EXPECT_NE(readText(sweepDir / "sweep_gpu.slurm").find("#SBATCH --cpus-per-task=2\n"), std::string::npos);
}

// A sweep that varies backend.name: the CPU points in sweep.slurm (one per task), the cuda
// points in sweep_gpu.slurm; both printed for sbatch.
TEST_F(SweepTest, MixedSweepWritesACpuArrayAndAGpuArray) {
  const fs::path file = sweep("\"backend.name\" = [\"cpu\", \"cuda\"]\n\"particles.seed\" = [1, 2]\n");
  const fs::path out = dir_ / "out";
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm");
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path sweepDir = out / "s";
  EXPECT_NE(r.output.find("sbatch " + (sweepDir / "sweep.slurm").string() + " and sbatch " +
                          (sweepDir / "sweep_gpu.slurm").string()), std::string::npos) << r.output;
  const auto cpu = lines(sweepDir / "tasks.txt"), gpu = lines(sweepDir / "gpu_tasks.txt");
  ASSERT_EQ(cpu.size(), 2u);
  ASSERT_EQ(gpu.size(), 2u);
  EXPECT_EQ(fs::path(cpu[0]).filename(), "000_name=cpu_seed=1");
  EXPECT_EQ(fs::path(cpu[1]).filename(), "001_name=cpu_seed=2");
  EXPECT_EQ(fs::path(gpu[0]).filename(), "002_name=cuda_seed=1");
  EXPECT_EQ(fs::path(gpu[1]).filename(), "003_name=cuda_seed=2");
  EXPECT_NE(readText(sweepDir / "sweep.slurm").find("#SBATCH --array=0-1\n"), std::string::npos);
  EXPECT_NE(readText(sweepDir / "sweep_gpu.slurm").find("#SBATCH --array=0-0\n"), std::string::npos);
}

// --run-dirs (what a GPU task runs) on CPU points, which run here: the points of the given
// directories, skipped when completed, resumed from a checkpoint, named after their sweep.
TEST_F(SweepTest, RunDirsRunsSkipsAndResumesWrittenPoints) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n",
                              "[sweep.set]\n\"integrator.end_strain\" = 1.0\n\"output.checkpoint_interval\" = 0.05\n");
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm").code, 0);
  const fs::path a = out / "s" / "000_seed=1", b = out / "s" / "001_seed=2", c = out / "s" / "002_seed=3";
  // Point b stopped with a checkpoint, as by a time limit.
  const Result stopped = runDensus("run " + (b / "scene.toml").string() + " --out " + b.string() +
                                   " & pid=$!; sleep 1; kill -TERM $pid; wait $pid");
  ASSERT_EQ(stopped.code, 4) << stopped.output;
  ASSERT_TRUE(fs::exists(b / "checkpoint.bin"));
  const Result r = runDensus("sweep --run-dirs " + a.string() + " " + b.string() + "/ --jobs 2 --in-process");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("running " + a.string() + " (in this process)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("resuming " + b.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("densus sweep s: 2 points: 2 done, 0 skipped"), std::string::npos) << r.output;
  EXPECT_EQ(densus::pointStatus(a), densus::PointStatus::Finished);
  EXPECT_EQ(densus::pointStatus(b), densus::PointStatus::Finished);
  EXPECT_EQ(densus::pointStatus(c), densus::PointStatus::Fresh);  // not given
  const Result again = runDensus("sweep --run-dirs " + a.string() + " " + b.string());
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_NE(again.output.find("0 done, 2 skipped"), std::string::npos) << again.output;
  // Directories that are not points, or a point given twice: exit 2, nothing run.
  for (const std::string& bad : {(dir_ / "nowhere").string(), a.string() + " " + a.string()}) {
    const Result e = runDensus("sweep --run-dirs " + bad);
    EXPECT_EQ(e.code, 2) << bad << ": " << e.output;
    EXPECT_NE(e.output.find("--run-dirs"), std::string::npos) << e.output;
  }
  const Result both = runDensus("sweep " + file.string() + " --run-dirs " + a.string());
  EXPECT_EQ(both.code, 2) << both.output;
  EXPECT_NE(both.output.find("takes no sweep file"), std::string::npos) << both.output;
  // Points of two sweeps in one pool: the summary names both, not the first one's alone.
  const fs::path other = sweep("\"particles.seed\" = [4]\n", "[sweep.set]\n\"integrator.end_strain\" = 1.0\n", "t");
  ASSERT_EQ(runDensus("sweep " + other.string() + " --out " + out.string() + " --slurm").code, 0);
  const Result pooled = runDensus("sweep --run-dirs " + a.string() + " " + (out / "t" / "000_seed=4").string());
  ASSERT_EQ(pooled.code, 0) << pooled.output;
  EXPECT_NE(pooled.output.find("densus sweep s + t: 2 points: 1 done, 1 skipped"), std::string::npos) << pooled.output;
}

// A sweep's integrator.end_strain raised (the runs were too short to converge): the same
// command shears the completed points on from their last checkpoints to the new end, locally,
// in a Slurm CPU task and in a --run-dirs task (what the GPU array runs), and skips them once
// there; a lower end strain, or the raise together with another change, is refused, writing nothing.
TEST_F(SweepTest, RaisedEndStrainShearsCompletedPointsOnAndALowerOneIsRefused) {
  auto withEnd = [&](const std::string& end, const std::string& more = "") {
    return sweep("\"particles.seed\" = [1, 2]\n", "[sweep.set]\n\"integrator.end_strain\" = " + end + "\n" + more);
  };
  auto reached = [](const fs::path& d) {
    std::ifstream in(d / "summary.json");
    return nlohmann::json::parse(in)["values"]["strain"].get<double>();
  };
  // Stress control: the last step ends on the end strain or just past it (a step is ~2e-4 here).
  constexpr double kLastStep = 1e-6;
  const fs::path out = dir_ / "out", a = out / "s" / "000_seed=1", b = out / "s" / "001_seed=2";
  const std::string at = " --out " + out.string();
  ASSERT_EQ(runDensus("sweep " + withEnd("0.005").string() + at).code, 0);
  ASSERT_NEAR(reached(a), 0.005, kLastStep);
  const auto records = [](const fs::path& d) { return densus::readCheckpoint((d / "checkpoint.bin").string()).state.strain; };
  EXPECT_NEAR(records(a), 0.005, kLastStep);  // a completed run keeps its last checkpoint
  std::ofstream(a / "run.log", std::ios::app) << "the first part of the run\n";

  // Raised: --dry-run says which points go on, the sweep shears them on, and a second one skips them.
  const std::string raised = withEnd("0.01").string();
  const Result dry = runDensus("sweep " + raised + at + " --dry-run");
  EXPECT_NE(dry.output.find("shear-on  000_seed=1  0.005"), std::string::npos) << dry.output;
  const Result on = runDensus("sweep " + raised + at);
  ASSERT_EQ(on.code, 0) << on.output;
  EXPECT_NE(on.output.find("000_seed=1: completed at strain 0.005, shears on to 0.01 (integrator.end_strain)"),
            std::string::npos) << on.output;
  EXPECT_NE(on.output.find("2 done, 0 skipped"), std::string::npos) << on.output;
  for (const auto& d : {a, b}) {
    EXPECT_NEAR(reached(d), 0.01, kLastStep) << d;
    EXPECT_EQ(densus::loadScene((d / "scene.toml").string()).integrator.end_strain, 0.01) << d;
  }
  const std::string log = readText(a / "run.log");
  EXPECT_NE(log.find("the first part of the run\n"), std::string::npos) << log;  // appended to, not rewritten
  EXPECT_NE(log.find("to strain 0.01"), std::string::npos) << log;
  EXPECT_NE(runDensus("sweep " + raised + at).output.find("0 done, 2 skipped"), std::string::npos);

  // Lowered, or raised with another field changed: exit 2, the scenes and summaries as they were.
  const std::string scene = readText(a / "scene.toml"), summary = readText(a / "summary.json");
  for (const auto& [more, says] :
       {std::pair<std::string, std::string>{"", "integrator.end_strain = 0.005 of state point 0: below the 0.01 of "},
        {"\"particles.phi\" = 0.35\n",
         "differs from state point 0 of this sweep in integrator.end_strain (0.01 there, 0.02 now), particles.phi ("}}) {
    const Result r = runDensus("sweep " + withEnd(more.empty() ? "0.005" : "0.02", more).string() + at);
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find(says), std::string::npos) << r.output;
    if (!more.empty()) EXPECT_NE(r.output.find(" there, 0.35 now): "), std::string::npos) << r.output;  // the field's values named
    EXPECT_EQ(readText(a / "scene.toml"), scene);
    EXPECT_EQ(readText(a / "summary.json"), summary);
  }

  // The Slurm CPU script does the same; a --run-dirs task (the GPU array's) too.
  ASSERT_EQ(runDensus("sweep " + withEnd("0.02").string() + at + " --slurm").code, 0);
  const std::string task = "SLURM_ARRAY_TASK_ID=0 bash " + (out / "s" / "sweep.slurm").string();
  const Result slurm = runCommand(task);
  ASSERT_EQ(slurm.code, 0) << slurm.output << readText(a / "run.log");
  EXPECT_NE(slurm.output.find("completed at strain 0.01"), std::string::npos) << slurm.output;
  EXPECT_NEAR(reached(a), 0.02, kLastStep);
  EXPECT_NE(runCommand(task).output.find("already completed; skipping"), std::string::npos);
  EXPECT_NEAR(reached(b), 0.01, kLastStep);  // task 1 not run yet
  const Result task1 = runDensus("sweep --run-dirs " + b.string());
  ASSERT_EQ(task1.code, 0) << task1.output;
  EXPECT_NE(task1.output.find("shears on to 0.02"), std::string::npos) << task1.output;
  EXPECT_NEAR(reached(b), 0.02, kLastStep);
}

// ---------------------------------------------------------------------------------------------
// On the GPUs of this machine (skipped without them).

namespace {

int visibleGpus() {
  try {
    densus::checkBackendAvailable("cuda");
  } catch (const densus::InputError&) {
    return 0;
  }
  return densus::cudaDeviceCount();
}

std::string summaryInfo(const fs::path& dir, const char* key) {
  std::ifstream in(dir / "summary.json");
  const auto json = nlohmann::json::parse(in);
  return json["info"].contains(key) ? json["info"][key].get<std::string>() : std::string("(absent)");
}

}  // namespace

// Two points per visible GPU, two at a time on each: all start at once, point k on GPU
// k mod GPUs; each summary.json and start line names its GPU; a second sweep skips them all.
TEST_F(SweepTest, CudaPointsSpreadOverTheVisibleGpusAndRecordTheirGpu) {
  const int gpus = visibleGpus();
  if (gpus == 0) GTEST_SKIP() << "no CUDA build or no CUDA device: cuda points cannot run here";
  const int used = std::min(gpus, 8);
  std::string seeds;
  for (int k = 0; k < 2 * used; ++k) seeds += (k ? ", " : "") + std::to_string(k + 1);
  const fs::path file = sweep("\"particles.seed\" = [" + seeds + "]\n", "[sweep.set]\n\"backend.name\" = \"cuda\"\n");
  const fs::path out = dir_ / "out";
  // The first `used` devices through CUDA_VISIBLE_DEVICES, unless it is set already (a scheduler's
  // choice, which the sweep must keep: then gpus <= its entries and used = gpus when <= 8).
  const bool restrict = std::getenv("CUDA_VISIBLE_DEVICES") == nullptr;
  std::string visible;
  for (int k = 0; k < used; ++k) visible += (k ? "," : "") + std::to_string(k);
  if (!restrict && used < gpus) GTEST_SKIP() << "CUDA_VISIBLE_DEVICES is set and shows more than 8 GPUs";
  const Result r = runCommand((restrict ? "CUDA_VISIBLE_DEVICES=" + visible + " " : std::string()) + DENSUS_BINARY +
                              " sweep " + file.string() + " --out " + out.string() + " --runs-per-gpu 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(std::to_string(2 * used) + " cuda point(s) on " + std::to_string(used) +
                          " GPU(s), at most 2 at once on each"), std::string::npos) << r.output;
  const auto points = densus::expandSweep(densus::loadSweep(file.string()));
  for (std::size_t k = 0; k < points.size(); ++k) {
    const fs::path d = out / "s" / points[k].directory;
    const int gpu = static_cast<int>(k) % used;
    ASSERT_EQ(densus::pointStatus(d), densus::PointStatus::Finished) << d << "\n" << readText(d / "run.log");
    EXPECT_EQ(summaryInfo(d, "gpu"), std::to_string(gpu)) << d;
    EXPECT_NE(summaryInfo(d, "gpu_name"), "(absent)") << d;
    EXPECT_NE(summaryInfo(d, "gpu_pci_bus_id"), "(absent)") << d;
    const std::string where = "running " + d.string() + " (in this process, GPU " + std::to_string(gpu);
    EXPECT_NE(r.output.find(restrict ? where + " (CUDA_VISIBLE_DEVICES entry " + std::to_string(gpu) + "))\n"
                                     : where),
              std::string::npos) << r.output;
  }
  const Result again = runDensus("sweep " + file.string() + " --out " + out.string());
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_NE(again.output.find("0 done, " + std::to_string(2 * used) + " skipped"), std::string::npos) << again.output;
}

// The GPU array's task run by hand as Slurm would (Slurm would set CUDA_VISIBLE_DEVICES to the
// task's GPU): it runs its points on GPU 0, then skips them when run again.
TEST_F(SweepTest, SlurmGpuTaskRunsItsPointsOnAGpu) {
  if (visibleGpus() == 0) GTEST_SKIP() << "no CUDA build or no CUDA device: the GPU task cannot run here";
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n", "[sweep.set]\n\"backend.name\" = \"cuda\"\n");
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus("sweep " + file.string() + " --out " + out.string() + " --slurm --points-per-task 2").code, 0);
  // One GPU, as --gres=gpu:1 gives: the first of those this process may use.
  const std::string visible = std::getenv("CUDA_VISIBLE_DEVICES") ? std::getenv("CUDA_VISIBLE_DEVICES") : "0";
  const std::string run = "CUDA_VISIBLE_DEVICES=" + visible.substr(0, visible.find(',')) + " bash " +
                          (out / "s" / "sweep_gpu.slurm").string();
  const Result task = runCommand("SLURM_ARRAY_TASK_ID=0 " + run);
  ASSERT_EQ(task.code, 0) << task.output;
  EXPECT_NE(task.output.find("2 points: 2 done"), std::string::npos) << task.output;
  for (const char* point : {"000_seed=1", "001_seed=2"}) {
    EXPECT_EQ(densus::pointStatus(out / "s" / point), densus::PointStatus::Finished) << point;
    EXPECT_EQ(summaryInfo(out / "s" / point, "gpu"), "0") << point;
  }
  EXPECT_EQ(densus::pointStatus(out / "s" / "002_seed=3"), densus::PointStatus::Fresh);
  const Result again = runCommand("SLURM_ARRAY_TASK_ID=0 " + run);
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_NE(again.output.find("0 done, 2 skipped"), std::string::npos) << again.output;
}

// The CPU points that run at once share the machine's memory: the --jobs largest must fit
// together (at the least need per particle, core/memory_budget.hpp), or the sweep is refused
// before any point starts; CUDA points keep their pair data on the card and are not counted.
TEST_F(SweepTest, CpuPointsRunTogetherMustFitInMemoryTogether) {
  const auto points = densus::expandSweep(spec("\"particles.count\" = [1000, 3000, 2000]\n"));
  const densus::MemoryLimit limit{9e6, "the test's limit"};  // 4500 particles at 2 kB each
  auto message = [&](int jobs, const densus::MemoryLimit& l) -> std::string {
    try {
      densus::checkConcurrentPointsFitInMemory(points, jobs, l);
    } catch (const densus::InputError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(message(1, limit), "");  // the largest alone: 3000
  EXPECT_EQ(message(2, limit).rfind("--jobs 2 (the 2 largest CPU points at once; fewer jobs need less): 5000 "
                                    "particles need at least 0.01 GB on the CPU backend", 0), 0u) << message(2, limit);
  EXPECT_NE(message(8, limit).find("6000 particles"), std::string::npos) << message(8, limit);  // all three
  EXPECT_EQ(message(1, densus::MemoryLimit{5e6, "less"}).rfind("the sweep's largest CPU point: 3000 particles", 0), 0u);
  const auto onCards = densus::expandSweep(spec("\"particles.count\" = [1000, 3000, 2000]\n",
                                                "[sweep.set]\n\"backend.name\" = \"cuda\"\n"));
  EXPECT_NO_THROW(densus::checkConcurrentPointsFitInMemory(onCards, 8, densus::MemoryLimit{1e3, "tiny"}));
}
