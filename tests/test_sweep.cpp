// Parameter sweeps (src/app/sweep.hpp, `densus sweep`): expansion order, directory names,
// validation that writes nothing, point status, the Slurm script and its task mapping, and a
// tiny local sweep end to end (run, then resume = skip).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "app/sweep.hpp"
#include "backends/registry.hpp"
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
  EXPECT_TRUE(fs::exists(out / "s" / "sweep.slurm")) << slurm.output;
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
  const Result r = runDensus("sweep " + file.string() + " --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("resuming " + point.string()), std::string::npos) << r.output;
  EXPECT_EQ(densus::pointStatus(point), densus::PointStatus::Finished);
  std::ifstream in(point / "summary.json");
  EXPECT_NEAR(nlohmann::json::parse(in)["values"]["strain"].get<double>(), 3.0, 1e-9);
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

// SIGTERM to an in-process sweep: its running points stop after their step with a checkpoint
// (run.log and the sweep say so, not as a failure), no new point starts, the sweep exits 4 as
// densus run does, and the next sweep resumes them to completion.
TEST_F(SweepTest, StoppedInProcessSweepLeavesCheckpointsAndResumes) {
  const fs::path file = sweep("\"particles.seed\" = [1, 2, 3]\n",
                              "[sweep.set]\n\"integrator.end_strain\" = 1.5\n\"output.checkpoint_interval\" = 0.05\n");
  const fs::path out = dir_ / "out";
  const Result stopped = runCommand("{ " + std::string(DENSUS_BINARY) + " sweep " + file.string() + " --out " +
                                    out.string() + " --jobs 2 --in-process & pid=$!; sleep 1; kill -TERM $pid; wait $pid; }");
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
}
