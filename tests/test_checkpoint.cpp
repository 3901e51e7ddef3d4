// Checkpoints and resume (docs/output.md): the file round trip and its corruption checks, a run
// killed with SIGKILL at a random point and resumed equals the uninterrupted run bit for bit
// (final configuration and every trajectory dataset), SIGTERM stops cleanly with exit code 4
// and a checkpoint, and --resume refuses what it cannot continue.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/io/checkpoint.hpp"
#include "core/io/configuration_io.hpp"
#include "core/scene.hpp"
#include "recorded_scene.hpp"

namespace fs = std::filesystem;
using namespace densus;

namespace {

std::string readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Result {
  int code;
  std::string output;
};

Result runCli(const std::string& args, const fs::path& log) {
  const std::string cmd = std::string(DENSUS_BINARY) + " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, readBytes(log)};
}

// Starts densus in the background (stdout and stderr to `log`).
pid_t spawn(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> argv{const_cast<char*>(DENSUS_BINARY)};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(DENSUS_BINARY, argv.data());
    ::_exit(127);
  }
  return pid;
}

// Every dataset of an HDF5 file: path -> (shape, raw bytes in the file's own type).
using Datasets = std::map<std::string, std::pair<std::vector<hsize_t>, std::string>>;

void collect(hid_t file, const std::string& group, Datasets& out) {
  const hid_t g = H5Gopen2(file, group.c_str(), H5P_DEFAULT);
  H5G_info_t info;
  H5Gget_info(g, &info);
  for (hsize_t k = 0; k < info.nlinks; ++k) {
    char name[256];
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, name, sizeof name, H5P_DEFAULT);
    const std::string path = group == "/" ? "/" + std::string(name) : group + "/" + name;
    const hid_t object = H5Oopen(file, path.c_str(), H5P_DEFAULT);
    const H5I_type_t kind = H5Iget_type(object);
    if (kind == H5I_GROUP) {
      H5Oclose(object);
      collect(file, path, out);
      continue;
    }
    if (kind == H5I_DATASET) {
      const hid_t space = H5Dget_space(object), type = H5Dget_type(object);
      std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(0, H5Sget_simple_extent_ndims(space))));
      H5Sget_simple_extent_dims(space, dims.data(), nullptr);
      std::string bytes(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space)) * H5Tget_size(type), '\0');
      if (!bytes.empty() && H5Tget_class(type) != H5T_REFERENCE)
        H5Dread(object, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data());
      out[path] = {dims, bytes};
      H5Tclose(type);
      H5Sclose(space);
    }
    H5Oclose(object);
  }
  H5Gclose(g);
}

Datasets datasets(const fs::path& path) {
  Datasets out;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // a file being written may not open yet
  const hid_t access = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_file_locking(access, false, true);
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, access);
  H5Pclose(access);
  if (file < 0) return out;
  collect(file, "/", out);
  H5Fclose(file);
  return out;
}

std::vector<double> doubles(const Datasets& d, const std::string& path) {
  const std::string& bytes = d.at(path).second;
  std::vector<double> v(bytes.size() / sizeof(double));
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}
std::vector<long long> steps(const Datasets& d, const std::string& path) {
  const std::string& bytes = d.at(path).second;
  std::vector<long long> v(bytes.size() / sizeof(long long));
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("densus_ck_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  // 80 spheres with friction, a few hundred steps, many records, frames and checkpoints.
  std::string scene(const std::string& extra = "") {
    const fs::path p = dir_ / "scene.toml";
    std::ofstream(p) << "[particles]\ncount = 80\nphi = 0.5\nseed = 3\n"
                        "[control]\nmode = \"stress\"\nvalue = 1.0\n"
                        "[integrator]\nepsilon = 2e-3\nend_strain = 0.3\n"
                        "[output]\ninterval = 0.005\nparticles_interval = 0.02\ncheckpoint_interval = 0.03\n"
                     << extra;
    return p.string();
  }
  Result cli(const std::string& args) { return runCli(args, dir_ / "cli.log"); }
  // `densus run scene --out out` (log: dir_/<out's name>.log), sent SIGTERM once `records`
  // records are out; its exit code (4: stopped with a checkpoint), -1 if it finished first or
  // did not exit normally.
  int stoppedAfterRecords(const std::string& scene, const fs::path& out, std::size_t records) {
    const pid_t pid = spawn({"run", scene, "--out", out.string()}, dir_ / (out.filename().string() + ".log"));
    while (true) {
      const Datasets d = datasets(out / "trajectory.h5");
      if (d.count("/observables/strain/step") && steps(d, "/observables/strain/step").size() >= records) break;
      int status;
      if (::waitpid(pid, &status, WNOHANG) == pid) return -1;  // finished before the signal
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ::kill(pid, SIGTERM);
    int status = 0;
    ::waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  fs::path dir_;
};

SimulationState sampleState() {
  SimulationState s;
  s.box.L = 10;
  s.box.shift = 3.25;
  s.position = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9.5}};
  s.radius = {1, 1, 1.4};
  s.partner = {1, 0, -1};
  s.velocity = {Vec6{{0.1, 0.2, 0.3}, {1, 2, 3}}, Vec6{}, Vec6{{-1, 0, 0}, {0, 0, 1e-300}}};
  s.contacts = {{0, 2, {1e-3, -2e-3, 3e-3}, true}, {1, 2, {0, 0, 0}, false}};
  s.bonds = {{0, 1, 0.5, {0.01, 0.02, 0.03}, {-0.1, 0, 0.1}}};
  s.strain = 12.5;
  s.time = 1e5 / 3;
  s.step = 123456789012LL;
  return s;
}

}  // namespace

TEST_F(CheckpointTest, FileRoundTripIsExact) {
  Checkpoint c;
  c.reason = "interval";
  c.sceneToml = "[particles]\ncount = 3\n";
  c.scenePath = "a/b.toml";
  c.state = sampleState();
  c.solution.assign(36, 0.0);
  for (std::size_t k = 0; k < c.solution.size(); ++k) c.solution[k] = 1.0 / (k + 1);
  c.stage = 2;
  c.nextRecord = 12.55;
  c.nextFrame = 13;
  c.nextCheckpoint = 13.5;
  c.totals.cgIterations = 777;
  c.totals.recordResidual = 3e-8;
  c.totals.lastGammaDot = -0.25;
  c.timeStep = {0.125, 17};
  c.counters.phases["cg"] = {10, 1.5};
  c.counters.effects["contact"] = {4, 0.25};
  c.counters.storage_bytes["contact"] = 4096;
  c.jamming = {{12.0, 12.25, 12.5}, {1.5, 1.625, 1.75}};
  c.strainTraversed = 14.25;
  c.strainDirected = -1.0 / 3.0;
  c.reversalStrain = 2.5e-17;
  c.oscillation = {17, 0.5, -1e-300, 3, 4, 5, 6, 7, 1.0 / 7.0};
  c.totals.wallSeconds = 10.75;
  c.totals.wallSecondsByBackend = {{"cpu", 3.5}, {"cuda", 7.25}};
  const std::string path = (dir_ / "c.bin").string();
  writeCheckpoint(path, c);
  const Checkpoint r = readCheckpoint(path);
  EXPECT_EQ(r.strainTraversed, c.strainTraversed);
  EXPECT_EQ(r.strainDirected, c.strainDirected);
  EXPECT_EQ(r.reversalStrain, c.reversalStrain);
  EXPECT_EQ(r.oscillation, c.oscillation);
  EXPECT_EQ(r.reason, c.reason);
  EXPECT_EQ(r.sceneToml, c.sceneToml);
  EXPECT_EQ(r.scenePath, c.scenePath);
  EXPECT_EQ(r.state.step, c.state.step);
  EXPECT_EQ(r.state.strain, c.state.strain);
  EXPECT_EQ(r.state.time, c.state.time);
  EXPECT_EQ(r.state.box.shift, c.state.box.shift);
  for (std::size_t p = 0; p < 3; ++p) {
    EXPECT_EQ(r.state.position[p].x, c.state.position[p].x);
    EXPECT_EQ(r.state.position[p].z, c.state.position[p].z);
    EXPECT_EQ(r.state.radius[p], c.state.radius[p]);
    EXPECT_EQ(r.state.partner[p], c.state.partner[p]);
    EXPECT_EQ(r.state.velocity[p].ang.z, c.state.velocity[p].ang.z);
  }
  ASSERT_EQ(r.state.contacts.size(), 2u);
  EXPECT_EQ(r.state.contacts[0].xi.y, -2e-3);
  EXPECT_FALSE(r.state.contacts[1].sticking);
  ASSERT_EQ(r.state.bonds.size(), 1u);
  EXPECT_EQ(r.state.bonds[0].xiA.x, -0.1);
  EXPECT_EQ(r.solution, c.solution);
  EXPECT_EQ(r.stage, 2u);
  EXPECT_EQ(r.nextCheckpoint, 13.5);
  EXPECT_EQ(r.totals.cgIterations, 777);
  EXPECT_EQ(r.totals.lastGammaDot, -0.25);
  EXPECT_EQ(r.totals.wallSeconds, 10.75);
  EXPECT_EQ(r.totals.wallSecondsByBackend, c.totals.wallSecondsByBackend);
  EXPECT_EQ(r.timeStep.smallSteps, 17);
  EXPECT_EQ(r.counters.phases.at("cg").calls, 10);
  EXPECT_EQ(r.counters.storage_bytes.at("contact"), 4096);
  EXPECT_EQ(r.jamming.time, c.jamming.time);
  EXPECT_EQ(r.jamming.strain, c.jamming.strain);
  // No temporary file is left next to it.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) files += e.path().filename() == "c.bin" ? 0 : 1;
  EXPECT_EQ(files, 0);
}

// A checkpoint of the previous format (tests/data/checkpoint_version3.bin, written by densus
// 0.1.0 before the wall time was split by backend, from sampleState()) still reads: the runs
// parked in bench/data are such files.
TEST_F(CheckpointTest, AVersion3CheckpointStillReadsWithItsWallTimeOnNoBackend) {
  const Checkpoint r = readCheckpoint(DENSUS_SOURCE_DIR "/tests/data/checkpoint_version3.bin");
  const SimulationState s = sampleState();
  EXPECT_EQ(r.reason, "interval");
  EXPECT_EQ(r.state.step, s.step);
  EXPECT_EQ(r.state.time, s.time);
  EXPECT_EQ(r.state.box.shift, s.box.shift);
  ASSERT_EQ(r.state.position.size(), 3u);
  EXPECT_EQ(r.state.position[2].z, 9.5);
  EXPECT_EQ(r.state.velocity[2].ang.z, 1e-300);
  ASSERT_EQ(r.state.bonds.size(), 1u);
  EXPECT_EQ(r.state.bonds[0].xiT.z, 0.03);
  EXPECT_EQ(r.totals.wallSeconds, 42.5);
  EXPECT_EQ(r.totals.outputSeconds, 1.25);
  EXPECT_EQ(r.totals.lastGammaDot, -0.25);
  EXPECT_TRUE(r.totals.wallSecondsByBackend.empty());
}

// A run resumed on another backend says in summary.json what each backend spent: the stretch
// before the checkpoint on its own backend's account ("cuda" here, written into the checkpoint
// as a run on the card would have: CI has no card), what an older checkpoint carried on none,
// the resumed stretch on the CPU's; together the run's wall time.
TEST_F(CheckpointTest, TheWallTimeIsSplitByBackendAcrossAResume) {
  const std::string sc = scene();
  const fs::path b = dir_ / "b";
  ASSERT_EQ(stoppedAfterRecords(sc, b, 5), 4) << readBytes(dir_ / "b.log");
  const std::string path = (b / kCheckpointFile).string();
  Checkpoint c = readCheckpoint(path);
  ASSERT_GT(c.totals.wallSeconds, 0);
  ASSERT_EQ(c.totals.wallSecondsByBackend.size(), 1u);
  EXPECT_EQ(c.totals.wallSecondsByBackend.at("cpu"), c.totals.wallSeconds);
  const double before = c.totals.wallSeconds;
  c.totals.wallSeconds = before + 100.0;              // 100 s of an older checkpoint's stretch
  c.totals.wallSecondsByBackend = {{"cuda", before}};  // and the run's own stretch on the card
  writeCheckpoint(path, c);
  const Result resumed = cli("run --resume " + b.string() + " --threads 1 --backend cpu");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  const auto s = nlohmann::json::parse(readBytes(b / "summary.json"))["values"];
  EXPECT_NEAR(s["wall_seconds_cuda"].get<double>(), before, 1e-9 * before);
  EXPECT_NEAR(s["wall_seconds_unattributed"].get<double>(), 100.0, 1e-9);
  const double cpu = s["wall_seconds_cpu"].get<double>();
  EXPECT_GT(cpu, 0);
  EXPECT_NEAR(before + 100.0 + cpu, s["wall_seconds"].get<double>(), 1e-9);
}

TEST_F(CheckpointTest, TruncatedCorruptedAndForeignFilesAreInputErrors) {
  Checkpoint c;
  c.reason = "interval";
  c.state = sampleState();
  const fs::path good = dir_ / "good.bin";
  writeCheckpoint(good.string(), c);
  const std::string bytes = readBytes(good);
  auto expectError = [&](const std::string& content, const std::string& mention) {
    const fs::path p = dir_ / "bad.bin";
    std::ofstream(p, std::ios::binary) << content;
    try {
      readCheckpoint(p.string());
      ADD_FAILURE() << "accepted: " << mention;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(mention), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.bin"), std::string::npos) << e.what();
    }
  };
  expectError(bytes.substr(0, bytes.size() / 2), "truncated");
  expectError(bytes.substr(0, 5), "not a densus checkpoint");
  expectError("", "not a densus checkpoint");
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  expectError(flipped, "checksum");
  expectError("[particles]\ncount = 3\n", "not a densus checkpoint");
  EXPECT_THROW(readCheckpoint((dir_ / "absent.bin").string()), InputError);
}

// A completed run goes on to a larger end strain from its last checkpoint: its records and
// frames up to the old end stay as they were, byte for byte, the new ones follow in order, and
// the summary, final.conf and the trajectory's scene say the new end. Refused, naming the way
// (--end-strain) or the bound, and touching nothing: a plain resume, an end strain that is not
// beyond the old end, a run of stages; a new run given --end-strain.
TEST_F(CheckpointTest, CompletedRunResumedToALargerEndStrainShearsOn) {
  const std::string sc = scene();
  const fs::path a = dir_ / "a";
  ASSERT_EQ(cli("run " + sc + " --set integrator.end_strain=0.1 --out " + a.string()).code, 0);
  const Datasets before = datasets(a / "trajectory.h5");
  const std::string summaryBefore = readBytes(a / "summary.json"), confBefore = readBytes(a / "final.conf"),
                    trajectoryBefore = readBytes(a / "trajectory.h5");
  auto untouched = [&](const char* what) {
    EXPECT_EQ(readBytes(a / "summary.json"), summaryBefore) << what;
    EXPECT_EQ(readBytes(a / "final.conf"), confBefore) << what;
    EXPECT_TRUE(readBytes(a / "trajectory.h5") == trajectoryBefore) << what;
  };
  Result r = cli("run --resume " + a.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("densus: error: --resume " + a.string() + ": the run has completed at strain 0.1 "
                          "(summary.json); to shear it further, continue it to a larger integrator.end_strain "
                          "(--resume " + a.string() + " --end-strain S)"),
            std::string::npos)
      << r.output;
  untouched("plain resume");
  r = cli("run --resume " + a.string() + " --end-strain 0.1");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("integrator.end_strain = 0.1: must be beyond the strain the run has completed at, 0.1"),
            std::string::npos)
      << r.output;
  untouched("end strain not beyond");
  r = cli("run " + sc + " --end-strain 0.2 --out " + (dir_ / "new").string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--end-strain: only with --resume DIR"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "new"));

  r = cli("run --resume " + a.string() + " --end-strain 0.2");
  ASSERT_EQ(r.code, 0) << r.output;
  const Datasets after = datasets(a / "trajectory.h5");
  const nlohmann::json summary = nlohmann::json::parse(readBytes(a / "summary.json"));
  EXPECT_EQ(summary["info"]["status"], "completed");
  // The last step lands on the end strain to within the stress-controlled step's rate update.
  EXPECT_NEAR(summary["values"]["strain"].get<double>(), 0.2, 1e-5);
  EXPECT_GT(summary["values"]["steps"].get<double>(),
            nlohmann::json::parse(summaryBefore)["values"]["steps"].get<double>());
  EXPECT_NE(readBytes(a / "final.conf"), confBefore);
  for (const char* element : {"/observables/strain", "/observables/eta_r", "/particles/all/position"}) {
    const std::string step = std::string(element) + "/step", value = std::string(element) + "/value";
    const std::vector<long long> old = steps(before, step), now = steps(after, step);
    ASSERT_GT(now.size(), old.size()) << element;
    EXPECT_TRUE(std::equal(old.begin(), old.end(), now.begin())) << element;
    EXPECT_TRUE(std::is_sorted(now.begin(), now.end()) && std::adjacent_find(now.begin(), now.end()) == now.end())
        << element;
    const std::string& oldBytes = before.at(value).second;
    EXPECT_EQ(after.at(value).second.compare(0, oldBytes.size(), oldBytes), 0) << element << ": earlier values kept";
  }
  const std::vector<double> strain = doubles(after, "/observables/strain/value");
  EXPECT_EQ(strain.back(), summary["values"]["strain"].get<double>());
  const densus::Scene recorded = densus::parseScene(densus::testing::recordedSceneToml(a / "trajectory.h5"));
  EXPECT_DOUBLE_EQ(recorded.integrator.end_strain, 0.2);

  // A stopped run sent on to the end it already has is a plain resume (a sweep resumes each point
  // to its scene's end strain); here it stopped at that end (summary gone), so it ends there again.
  fs::remove(a / "summary.json");
  r = cli("run --resume " + a.string() + " --end-strain 0.2");
  ASSERT_EQ(r.code, 0) << r.output;
  const nlohmann::json again = nlohmann::json::parse(readBytes(a / "summary.json"));
  EXPECT_EQ(again["info"]["status"], "completed");
  EXPECT_EQ(again["values"]["strain"], summary["values"]["strain"]);
  EXPECT_EQ(again["values"]["steps"], summary["values"]["steps"]);
  EXPECT_EQ(doubles(datasets(a / "trajectory.h5"), "/observables/strain/value"), strain);

  // Stages each have their own end: refused.
  const fs::path staged = dir_ / "staged";
  ASSERT_EQ(cli("run " + scene("[[stages]]\nvalue = 1.0\nend_strain = 0.05\n") + " --out " + staged.string()).code, 0);
  const std::string stagedSummary = readBytes(staged / "summary.json");
  r = cli("run --resume " + staged.string() + " --end-strain 0.2");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("a resume moves the end of a run of one stage; this run has [[stages]]"), std::string::npos)
      << r.output;
  EXPECT_EQ(readBytes(staged / "summary.json"), stagedSummary);
}

TEST_F(CheckpointTest, KilledRunResumedEqualsTheUninterruptedRunBitwise) {
  const std::string sc = scene();
  const fs::path a = dir_ / "a", b = dir_ / "b";
  const auto t0 = std::chrono::steady_clock::now();
  const Result full = cli("run " + sc + " --out " + a.string());
  ASSERT_EQ(full.code, 0) << full.output;
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(fs::exists(a / kCheckpointFile)) << "a completed run keeps its last checkpoint (--end-strain)";

  std::random_device device;
  const unsigned seed = device();
  std::mt19937 rng(seed);
  bool killed = false;
  double range = 0.6 * seconds;
  for (int attempt = 0; attempt < 4 && !killed; ++attempt, range *= 0.5) {
    fs::remove_all(b);
    const pid_t pid = spawn({"run", sc, "--out", b.string()}, dir_ / "b.log");
    // Wait for the first checkpoint, then kill at a random moment after it.
    int status = 0;
    bool exited = false;
    while (!fs::exists(b / kCheckpointFile)) {
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        exited = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    if (exited) continue;
    const double delay = std::uniform_real_distribution<double>(0, range)(rng);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
    // A kill that came after the run had written its summary is too late: try again earlier.
    killed = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL && !fs::exists(b / "summary.json");
    if (killed) {
      ASSERT_TRUE(fs::exists(b / kCheckpointFile));
      std::printf("killed %.3f s after the first checkpoint (random seed %u); checkpoint at step %lld\n",
                  delay, seed, static_cast<long long>(readCheckpoint((b / kCheckpointFile).string()).state.step));
    }
  }
  ASSERT_TRUE(killed) << "could not kill the run between its first checkpoint and its end";
  const Result resumed = cli("run --resume " + b.string());
  ASSERT_EQ(resumed.code, 0) << resumed.output;

  EXPECT_EQ(readBytes(a / "final.conf"), readBytes(b / "final.conf"));
  const Datasets da = datasets(a / "trajectory.h5"), db = datasets(b / "trajectory.h5");
  ASSERT_GT(da.size(), 50u);
  ASSERT_EQ(da.size(), db.size());
  for (const auto& [path, content] : da) {
    ASSERT_TRUE(db.count(path)) << path;
    EXPECT_EQ(content.first, db.at(path).first) << path << ": shape";
    EXPECT_TRUE(content.second == db.at(path).second) << path << ": contents differ";
  }
  // And the run really is long: several checkpoints, many records.
  EXPECT_GT(steps(da, "/observables/strain/step").size(), 40u);
}

TEST_F(CheckpointTest, SigtermStopsWithACheckpointAndExitCodeFour) {
  const std::string sc = scene();
  const fs::path a = dir_ / "a", b = dir_ / "b";
  ASSERT_EQ(cli("run " + sc + " --out " + a.string()).code, 0);
  ASSERT_EQ(stoppedAfterRecords(sc, b, 5), 4) << readBytes(dir_ / "b.log");
  EXPECT_NE(readBytes(dir_ / "b.log").find("--resume"), std::string::npos);
  const Checkpoint c = readCheckpoint((b / kCheckpointFile).string());
  EXPECT_EQ(c.reason, "signal");
  EXPECT_NE(readBytes(b / "summary.json").find("\"interrupted\""), std::string::npos);
  // A new run in the same directory is refused, resuming is not.
  EXPECT_EQ(cli("run " + sc + " --out " + b.string()).code, 2);
  // --backend may move a resumed run (and --time-phases time its phases, changing no result);
  // an unknown backend is an input error naming the field.
  const Result wrong = cli("run --resume " + b.string() + " --backend tpu");
  EXPECT_EQ(wrong.code, 2) << wrong.output;
  EXPECT_NE(wrong.output.find("backend.name"), std::string::npos) << wrong.output;
  const Result resumed = cli("run --resume " + b.string() + " --threads 1 --backend cpu --time-phases");
  ASSERT_EQ(resumed.code, 0) << resumed.output;

  // Records up to the checkpoint are the uninterrupted run's, bit for bit; after it the run
  // continues from a re-ordered neighbour list, so only round-off may differ.
  const Datasets da = datasets(a / "trajectory.h5"), db = datasets(b / "trajectory.h5");
  const auto stepA = steps(da, "/observables/strain/step"), stepB = steps(db, "/observables/strain/step");
  const auto etaA = doubles(da, "/observables/eta_r/value"), etaB = doubles(db, "/observables/eta_r/value");
  std::size_t before = 0;
  while (before < stepA.size() && stepA[before] <= c.state.step) ++before;
  ASSERT_GE(before, 5u);
  ASSERT_GE(stepB.size(), before);
  for (std::size_t k = 0; k < before; ++k) {
    EXPECT_EQ(stepA[k], stepB[k]);
    EXPECT_EQ(etaA[k], etaB[k]) << "record " << k;
  }
  const auto strainA = doubles(da, "/observables/strain/value"), strainB = doubles(db, "/observables/strain/value");
  EXPECT_NEAR(strainA.back(), strainB.back(), 1e-12);
  const auto posA = doubles(da, "/particles/all/position/value"), posB = doubles(db, "/particles/all/position/value");
  ASSERT_EQ(posA.size(), posB.size());
  double worst = 0;
  for (std::size_t k = 0; k < posA.size(); ++k) worst = std::max(worst, std::fabs(posA[k] - posB[k]));
  EXPECT_LT(worst, 1e-6) << "positions of the continued run drifted from the uninterrupted one";
}

// `densus export DIR --out FILE`: a stopped run's checkpoint as a text configuration, the
// checkpointed state exactly (box, shift, positions, radii, partners), from which a new run
// starts; never over an existing file without --force, and a clear error where there is no
// checkpoint (naming final.conf when the run has completed).
TEST_F(CheckpointTest, ExportWritesTheCheckpointedStateAsAConfigurationANewRunStartsFrom) {
  const std::string sc = scene();
  const fs::path b = dir_ / "b", conf = dir_ / "state.conf";
  ASSERT_EQ(stoppedAfterRecords(sc, b, 8), 4) << readBytes(dir_ / "b.log");
  const Checkpoint c = readCheckpoint((b / kCheckpointFile).string());

  Result r = cli("export " + b.string() + " --out " + conf.string());
  ASSERT_EQ(r.code, 0) << r.output;
  const TextConfiguration t = readConfiguration(conf.string());
  EXPECT_EQ(t.Lx, c.state.box.L);
  EXPECT_EQ(t.shift, c.state.box.shift);
  ASSERT_EQ(t.position.size(), c.state.position.size());
  for (std::size_t i = 0; i < t.position.size(); ++i) {
    EXPECT_EQ(t.position[i].x, c.state.position[i].x) << i;
    EXPECT_EQ(t.position[i].y, c.state.position[i].y) << i;
    EXPECT_EQ(t.position[i].z, c.state.position[i].z) << i;
  }
  EXPECT_EQ(t.radius, c.state.radius);
  EXPECT_EQ(t.partner, c.state.partner);

  // An existing file stays as it is without --force.
  const std::string before = readBytes(conf);
  r = cli("export " + b.string() + " --out " + conf.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--force"), std::string::npos) << r.output;
  EXPECT_EQ(readBytes(conf), before);
  EXPECT_EQ(cli("export " + b.string() + " --out " + conf.string() + " --force").code, 0);
  // A folder that does not exist, or a folder given as the file: input errors naming --out.
  for (const fs::path& bad : {dir_ / "missing" / "x.conf", dir_}) {
    r = cli("export " + b.string() + " --out " + bad.string() + " --force");
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find("--out"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(fs::exists(dir_ / "missing"));

  // A new run starts from it.
  r = cli("run " + sc + " --out " + (dir_ / "from_state").string() + " --set particles.configuration=\"" +
          conf.string() + "\" --set integrator.end_strain=0.01");
  EXPECT_EQ(r.code, 0) << r.output;

  // A completed run keeps its last checkpoint: its export is its final state, as final.conf
  // (the lines after the comments alike).
  r = cli("run --resume " + b.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = cli("export " + b.string() + " --out " + (dir_ / "final_state.conf").string());
  ASSERT_EQ(r.code, 0) << r.output;
  auto body = [](const std::string& text) {
    std::istringstream in(text);
    std::string out;
    for (std::string line; std::getline(in, line);)
      if (line.rfind('#', 0) != 0) out += line + "\n";
    return out;
  };
  EXPECT_EQ(body(readBytes(dir_ / "final_state.conf")), body(readBytes(b / "final.conf")));
  // No checkpoint (a run completed by an earlier densus): it names final.conf; a missing
  // directory says so.
  fs::remove(b / kCheckpointFile);
  r = cli("export " + b.string() + " --out " + (dir_ / "other.conf").string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("final.conf"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "other.conf"));
  r = cli("export " + (dir_ / "nowhere").string() + " --out " + (dir_ / "other.conf").string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("nowhere: no such folder"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "other.conf"));
}

// A numerical failure writes the start of its failing step as checkpoint.bin; the last periodic
// checkpoint, which after a time-step collapse is the last physical state, stays beside it as
// checkpoint.previous.bin, and `densus export` reads it by name. Contacts 1e12 (2·10^8 times the
// default) in rate control collapse the step within a few hundred steps (docs/robustness.md).
TEST_F(CheckpointTest, AFailureKeepsTheLastPeriodicCheckpointBesideItsOwn) {
  const std::string sc = scene("[contact]\nkn = 1e12\nkt = 1e12\n");
  const fs::path a = dir_ / "a";
  Result r = cli("run " + sc + " --out " + a.string() + " --set control.mode=\"rate\" --set control.value=1" +
                 " --set output.checkpoint_interval=0.0005");
  ASSERT_EQ(r.code, 3) << r.output;
  EXPECT_NE(r.output.find("time step collapsed"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find((a / kPreviousCheckpointFile).string()), std::string::npos) << r.output;
  const Checkpoint failed = readCheckpoint((a / kCheckpointFile).string());
  const Checkpoint previous = readCheckpoint((a / kPreviousCheckpointFile).string());
  EXPECT_EQ(failed.reason, "failure");
  EXPECT_EQ(previous.reason, "interval");
  EXPECT_LT(previous.state.step, failed.state.step);

  const fs::path conf = dir_ / "previous.conf";
  r = cli("export " + (a / kPreviousCheckpointFile).string() + " --out " + conf.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kPreviousCheckpointFile), std::string::npos) << r.output;
  const TextConfiguration t = readConfiguration(conf.string());
  ASSERT_EQ(t.position.size(), previous.state.position.size());
  for (std::size_t i = 0; i < t.position.size(); ++i) EXPECT_EQ(t.position[i].x, previous.state.position[i].x) << i;

  // A new run over it (--force) leaves nothing of the failed one.
  r = cli("run " + scene() + " --out " + a.string() + " --force --set integrator.end_strain=0.001");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(fs::exists(a / kPreviousCheckpointFile));
  EXPECT_EQ(readCheckpoint((a / kCheckpointFile).string()).reason, "completed");
}

TEST_F(CheckpointTest, ResumeRefusesWhatItCannotContinue) {
  const std::string sc = scene("");
  const fs::path a = dir_ / "a";
  ASSERT_EQ(cli("run " + sc + " --out " + a.string() + " --set integrator.end_strain=0.01").code, 0);
  Result r = cli("run --resume " + a.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("completed"), std::string::npos) << r.output;
  // Completed by an earlier densus, which kept no checkpoint: its final.conf is the way on.
  const std::string checkpoint = readBytes(a / kCheckpointFile);
  fs::remove(a / kCheckpointFile);
  r = cli("run --resume " + a.string() + " --end-strain 1");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("kept no checkpoint (summary.json); to shear it further, start a run from its last state: "
                          "particles.configuration = \"" + (a / "final.conf").string() + "\""),
            std::string::npos)
      << r.output;
  std::ofstream(a / kCheckpointFile, std::ios::binary) << checkpoint;
  r = cli("run --resume " + (dir_ / "nowhere").string());
  EXPECT_EQ(r.code, 2) << r.output;
  fs::create_directories(dir_ / "empty");
  r = cli("run --resume " + (dir_ / "empty").string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("checkpoint"), std::string::npos) << r.output;
  r = cli("run " + sc + " --resume " + a.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--resume"), std::string::npos) << r.output;
  // A corrupted checkpoint in a stopped run.
  fs::remove(a / "summary.json");
  std::ofstream(a / kCheckpointFile, std::ios::binary) << "DENSUSCK garbage";
  r = cli("run --resume " + a.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("checkpoint"), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
}
