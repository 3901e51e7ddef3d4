// Faults injected into whole runs of the densus binary: writes that fail (file-size limits, files
// replaced by directories), signals at random moments and to the process group, concurrent
// commands on one run directory, and malformed scenes generated at random from valid ones. Every
// case checks the exit code, the message and that the files left behind are readable.
// The catalogue is docs/robustness.md ("Fault injection").
#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/io/checkpoint.hpp"
#include "core/io/run_lock.hpp"
#include "core/scene.hpp"
#include "recorded_scene.hpp"
#include "scratch_directory.hpp"

namespace fs = std::filesystem;

namespace {

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

struct Result {
  int code = -1;        // exit code; -1 when killed by a signal
  int signal = 0;       // the signal that killed it, if one did
  std::string output;   // stdout and stderr
};

// A densus process started with fork/exec: optionally the leader of its own process group (as
// under a job scheduler or `timeout`), its output in a file.
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& log, bool ownGroup = true,
        rlim_t fileSizeLimit = RLIM_INFINITY)
      : log_(log) {
    pid_ = ::fork();
    if (pid_ == 0) {
      if (ownGroup) ::setpgid(0, 0);
      // One OpenMP thread: the test runner's threads are busy too, and spinning OpenMP threads
      // oversubscribed make small runs many times slower.
      ::setenv("OMP_NUM_THREADS", "1", 1);
      if (fileSizeLimit != RLIM_INFINITY) {
        const rlimit limit{fileSizeLimit, fileSizeLimit};
        ::setrlimit(RLIMIT_FSIZE, &limit);
        ::signal(SIGXFSZ, SIG_IGN);  // a write past the limit fails with EFBIG instead
      }
      std::FILE* out = std::freopen(log.c_str(), "w", stdout);
      if (out) ::dup2(::fileno(stdout), 2);
      std::vector<char*> argv;
      std::string binary = DENSUS_BINARY;
      argv.push_back(binary.data());
      std::vector<std::string> copy = args;
      for (std::string& a : copy) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(binary.c_str(), argv.data());
      ::_exit(127);
    }
    if (ownGroup) ::setpgid(pid_, pid_);  // also here: no race with a signal sent right away
  }
  ~Child() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  pid_t pid() const { return pid_; }
  void signal(int sig) const { ::kill(pid_, sig); }
  void signalGroup(int sig) const { ::kill(-pid_, sig); }
  // Waits for the end (at most `seconds`, then SIGKILL and a failed expectation).
  Result wait(double seconds = 120) {
    Result r;
    int status = 0;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (true) {
      const pid_t done = ::waitpid(pid_, &status, WNOHANG);
      if (done == pid_) break;
      if (std::chrono::steady_clock::now() > deadline) {
        ADD_FAILURE() << "densus did not end within " << seconds << " s; killed";
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    reaped_ = true;
    if (WIFEXITED(status)) r.code = WEXITSTATUS(status);
    if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
    r.output = readText(log_);
    return r;
  }
  bool running() {
    int status = 0;
    if (reaped_) return false;
    const pid_t done = ::waitpid(pid_, &status, WNOHANG);
    if (done != pid_) return true;
    reaped_ = true;
    reapedStatus_ = status;
    return false;
  }

 private:
  fs::path log_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  int reapedStatus_ = 0;
};

Result runDensus(const std::vector<std::string>& args, const fs::path& log,
                 rlim_t fileSizeLimit = RLIM_INFINITY, double seconds = 120) {
  Child child(args, log, false, fileSizeLimit);
  return child.wait(seconds);
}

// Waits until `p` exists (true) or `seconds` pass (false).
bool waitFor(const fs::path& p, double seconds = 60) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!fs::exists(p)) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

// The number of observable records in a trajectory, or -1 when the file cannot be read.
long long trajectoryRecords(const fs::path& path) {
  const hid_t access = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_file_locking(access, false, true);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, access);
  H5Pclose(access);
  if (file < 0) return -1;
  long long records = -1;
  const hid_t step = H5Dopen2(file, "/observables/eta_r/step", H5P_DEFAULT);
  if (step >= 0) {
    const hid_t space = H5Dget_space(step);
    hsize_t n = 0;
    if (H5Sget_simple_extent_dims(space, &n, nullptr) == 1) {
      std::vector<long long> steps(n);
      if (n == 0 || H5Dread(step, H5T_NATIVE_LLONG, H5S_ALL, H5S_ALL, H5P_DEFAULT, steps.data()) >= 0) {
        records = static_cast<long long>(n);
        for (std::size_t k = 1; k < steps.size(); ++k)
          if (steps[k] <= steps[k - 1]) records = -1;  // garbage: steps must increase
      }
    }
    H5Sclose(space);
    H5Dclose(step);
  }
  H5Fclose(file);
  return records;
}

class FaultInjection : public densus::testing::ScratchDirectoryTest {
 protected:
  FaultInjection() : ScratchDirectoryTest("densus_faults_") {}
  // 100 spheres, a few dozen quick steps; `extra` is appended (more tables).
  std::string smallScene(const std::string& extra = "", double endStrain = 0.02) {
    return scene("small.toml", "[particles]\ncount = 100\nphi = 0.45\nseed = 3\n"
                               "[integrator]\nepsilon = 2e-3\nend_strain = " + std::to_string(endStrain) +
                               "\n[output]\ninterval = 0.01\n" + extra);
  }
  fs::path log(const std::string& name = "densus.log") const { return dir_ / name; }
};
// Minutes: label `long` (tests/CMakeLists.txt).
class FaultInjectionLong : public FaultInjection {};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Writes that fail.

// A file-size limit of 4 KiB: the very first write of trajectory.h5 fails. The run must say so
// and exit with 1; before the HDF5 exit handler was switched off, it crashed at exit (139).
TEST_F(FaultInjection, DiskFullAtTheFirstWriteExitsWithOneNotACrash) {
  const fs::path out = dir_ / "out";
  const Result r = runDensus({"run", smallScene(), "--out", out.string()}, log(), 4096);
  EXPECT_EQ(r.signal, 0) << r.output;
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("trajectory.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("File too large"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / "trajectory.h5")) << "a half-made trajectory is removed";
}

// Limits at which the trajectory fails after some records and frames: exit 1, no crash, and the
// file holds every record flushed before the failure, readable (the writer never flushes or
// closes a file after a failed write); without the limit the run resumes and completes.
TEST_F(FaultInjection, TrajectoryWriteFailingMidRunLeavesAReadableResumableFile) {
  for (const rlim_t limit : {425u * 1024, 650u * 1024}) {
    const fs::path out = dir_ / ("out" + std::to_string(limit));
    const Result r = runDensus({"run", smallScene(), "--out", out.string(), "--set", "particles.count=300", "--set",
                                "output.checkpoint_interval=0.005", "--set", "output.interval=0.002", "--set",
                                "output.particles_interval=0.01", "--set", "integrator.end_strain=0.2"},
                               log(), limit);
    EXPECT_EQ(r.signal, 0) << r.output;
    EXPECT_EQ(r.code, 1) << r.output;
    EXPECT_NE(r.output.find("trajectory.h5: cannot append"), std::string::npos) << r.output;
    const long long records = trajectoryRecords(out / "trajectory.h5");
    EXPECT_GT(records, 0) << "limit " << limit << ": the records before the failure must be readable";
    EXPECT_NO_THROW(densus::readCheckpoint((out / "checkpoint.bin").string()));
    const Result resumed = runDensus({"run", "--resume", out.string()}, log("resume.log"));
    EXPECT_EQ(resumed.code, 0) << resumed.output;
    EXPECT_EQ(trajectoryRecords(out / "trajectory.h5"), 100) << "0.2 strain at 0.002 per record";
  }
}

// ---------------------------------------------------------------------------------------------
// Concurrent commands on one run directory.

// While a run is going, --resume of its directory and a --force run over it are refused (exit
// 2, naming the directory and the holder's pid), and write nothing; the live run is unharmed.
TEST_F(FaultInjection, ResumeAndForceOverALiveRunAreRefused) {
  const fs::path out = dir_ / "out";
  const std::string sceneFile = smallScene("checkpoint_interval = 0.005\n", 5.0);
  Child live({"run", sceneFile, "--out", out.string()}, log("live.log"));
  ASSERT_TRUE(waitFor(out / "checkpoint.bin")) << readText(log("live.log"));
  const std::string holder = "densus pid " + std::to_string(live.pid());
  const Result resume = runDensus({"run", "--resume", out.string()}, log("resume.log"));
  EXPECT_EQ(resume.code, 2) << resume.output;
  EXPECT_NE(resume.output.find("--resume " + out.string() + ": is in use by " + holder), std::string::npos)
      << resume.output;
  const Result force = runDensus({"run", sceneFile, "--out", out.string(), "--force"}, log("force.log"));
  EXPECT_EQ(force.code, 2) << force.output;
  EXPECT_NE(force.output.find("--out " + out.string() + ": is in use by " + holder), std::string::npos)
      << force.output;
  EXPECT_TRUE(live.running()) << "the live run must go on";
  live.signal(SIGTERM);
  const Result stopped = live.wait();
  EXPECT_EQ(stopped.code, 4) << stopped.output;
  EXPECT_GE(trajectoryRecords(out / "trajectory.h5"), 0) << "readable, steps increasing";
  EXPECT_FALSE(fs::exists(out / densus::kLockFile)) << "released and removed at the end";
}

// A lock left by a holder that is gone (killed with SIGKILL) is taken over; the run completes.
TEST_F(FaultInjection, StaleLockOfAKilledRunIsTakenOver) {
  const fs::path out = dir_ / "out";
  Child killed({"run", smallScene("checkpoint_interval = 0.005\n", 0.05), "--out", out.string()}, log("killed.log"));
  ASSERT_TRUE(waitFor(out / "checkpoint.bin")) << readText(log("killed.log"));
  killed.signal(SIGKILL);
  killed.wait();
  ASSERT_TRUE(fs::exists(out / densus::kLockFile)) << "a killed holder leaves its lock file";
  EXPECT_NE(readText(out / densus::kLockFile).find("densus pid " + std::to_string(killed.pid())), std::string::npos);
  const Result resumed = runDensus({"run", "--resume", out.string()}, log("resume.log"));
  EXPECT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_FALSE(fs::exists(out / densus::kLockFile));
}

// ---------------------------------------------------------------------------------------------
// Runs that never ended.

double summaryValue(const fs::path& out, const std::string& key) {
  const std::string text = readText(out / "summary.json");
  const auto at = text.find("\"" + key + "\":");
  if (at == std::string::npos) return std::nan("");
  return std::stod(text.substr(at + key.size() + 3));
}

// A negative rate shears towards negative strain, records and checkpoints on the strain
// traversed, and ends at -end_strain; stopped and resumed, it still ends there.
TEST_F(FaultInjection, NegativeRateRunsToMinusEndStrainWithRecordsAndCheckpoints) {
  const fs::path out = dir_ / "out";
  const std::string sceneFile =
      smallScene("checkpoint_interval = 0.005\n[control]\nmode = \"rate\"\nvalue = -1.0\n", 0.05);
  Child child({"run", sceneFile, "--out", out.string()}, log("first.log"));
  ASSERT_TRUE(waitFor(out / "checkpoint.bin", 30)) << "a negative rate must write checkpoints";
  child.signal(SIGTERM);
  const Result stopped = child.wait(30);
  EXPECT_EQ(stopped.code, 4) << stopped.output;
  const Result resumed = runDensus({"run", "--resume", out.string()}, log("resume.log"), RLIM_INFINITY, 60);
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NEAR(summaryValue(out, "strain"), -0.05, 1e-9);
  EXPECT_NEAR(summaryValue(out, "strain_traversed"), 0.05, 1e-9);
  EXPECT_GE(trajectoryRecords(out / "trajectory.h5"), 5);
}

// Shear reversal: +1 for 0.01 strain, then -1 for 0.01 more: back at strain 0.
TEST_F(FaultInjection, ReversedStageShearsBackToZeroStrain) {
  const fs::path out = dir_ / "out";
  const std::string sceneFile = smallScene(
      "[control]\nmode = \"rate\"\n[[stages]]\nvalue = 1.0\nend_strain = 0.01\n"
      "[[stages]]\nvalue = -1.0\nend_strain = 0.02\n");
  const Result r = runDensus({"run", sceneFile, "--out", out.string()}, log(), RLIM_INFINITY, 60);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NEAR(summaryValue(out, "strain"), 0.0, 1e-9);
  EXPECT_NEAR(summaryValue(out, "strain_traversed"), 0.02, 1e-9);
}

// Intervals so small that scheduling the next output looped for ever, and a rate of 0 that
// never ends: input errors naming the field, exit 2, within seconds, nothing written.
TEST_F(FaultInjection, OutputIntervalsAndRatesThatCouldNeverEndAreRefused) {
  struct Case { std::vector<std::string> sets; const char* field; };
  const Case cases[] = {
      {{"output.interval=1e-300"}, "output.interval = 1e-300: must be >= 1e-9"},
      {{"output.checkpoint_interval=1e-300"}, "output.checkpoint_interval = 1e-300: must be 0 (no checkpoints) or >= 1e-9"},
      {{"output.log_interval=1e-300"}, "output.log_interval = 1e-300: must be >= 1e-9"},
      {{"output.particles_interval=1e-300"}, "output.particles_interval = 1e-300"},
      {{"output.particles_interval=0.001"}, "output.particles_interval = 0.001: must be 0 or >= output.interval = 0.01"},
      {{"control.mode=rate", "control.value=0"}, "control.value = 0: must be nonzero in rate mode"},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / "out";
    std::vector<std::string> args = {"run", smallScene(), "--out", out.string()};
    for (const std::string& s : c.sets) args.insert(args.end(), {"--set", s});
    const Result r = runDensus(args, log(), RLIM_INFINITY, 20);
    EXPECT_EQ(r.code, 2) << c.field << ": " << r.output;
    EXPECT_NE(r.output.find(c.field), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(out)) << c.field;
  }
  const Result stage = runDensus({"run", smallScene("[control]\nmode = \"rate\"\n[[stages]]\nvalue = 0.0\nend_strain = 1.0\n"),
                                  "--out", (dir_ / "out").string()}, log(), RLIM_INFINITY, 20);
  EXPECT_EQ(stage.code, 2) << stage.output;
  EXPECT_NE(stage.output.find("stages[0].value = 0: must be nonzero in rate mode"), std::string::npos) << stage.output;
}

// ---------------------------------------------------------------------------------------------
// The checkpoint's hash is FNV-1a 64 (offset basis 14695981039346656037) from version 2 on;
// version-1 files, hashed with the basis missing its last digit, still load.

namespace {
std::uint64_t fnv1aWithBasis(const std::string& bytes, std::uint64_t basis) {
  std::uint64_t h = basis;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}
densus::Checkpoint sampleCheckpoint() {
  densus::Checkpoint c;
  c.reason = "interval";
  c.sceneToml = "[particles]\ncount = 2\n";
  c.state.box.L = 10;
  c.state.strain = 0.25;
  c.state.position = {{1, 1, 1}, {5, 5, 5}};
  c.state.radius = {1, 1.4};
  c.state.partner = {-1, -1};
  c.strainTraversed = 0.75;
  c.totals.wallSeconds = 2.5;
  c.totals.wallSecondsByBackend = {{"cpu", 2.5}};
  c.totals.lastGammaDot = 0.5;
  return c;
}
}  // namespace

TEST_F(FaultInjection, CheckpointHashIsFnv1aAndVersionOneFilesStillLoad) {
  const fs::path path = dir_ / "c.bin";
  const densus::Checkpoint sample = sampleCheckpoint();
  densus::writeCheckpoint(path.string(), sample);
  const std::string bytes = readText(path);
  constexpr std::size_t header = 8 + 4 + 4 + 8;
  std::uint32_t version;
  std::uint64_t length, stored;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&length, bytes.data() + 16, 8);
  std::memcpy(&stored, bytes.data() + header + length, 8);
  EXPECT_EQ(version, 4u);
  EXPECT_EQ(stored, fnv1aWithBasis(bytes.substr(header, length), 14695981039346656037ull)) << "FNV-1a 64";
  const densus::Checkpoint four = densus::readCheckpoint(path.string());
  EXPECT_EQ(four.strainTraversed, 0.75);
  ASSERT_EQ(four.totals.wallSecondsByBackend.size(), 1u);
  EXPECT_EQ(four.totals.wallSecondsByBackend.at("cpu"), 2.5);

  // The same checkpoint as an older version wrote it: that version, its payload, its hash.
  auto written = [&](const std::string& name, std::uint32_t v, const std::string& payload, std::uint64_t basis) {
    std::string file = bytes.substr(0, header) + payload;
    const std::uint64_t n = payload.size(), hash = fnv1aWithBasis(payload, basis);
    std::memcpy(file.data() + 8, &v, 4);
    std::memcpy(file.data() + 16, &n, 8);
    file.append(reinterpret_cast<const char*>(&hash), 8);
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << file;
    return p;
  };
  // Version 4 put the wall time per backend after the output seconds: its count, then per
  // backend the name (a string) and the seconds; version 3 lacks that block. It starts after
  // the three strings, the step, 4 floats, the stage, 3 floats, 3 integers and 6 floats.
  const std::size_t block = 3 * 8 + sample.reason.size() + sample.sceneToml.size() + sample.scenePath.size() +
                            8 + 4 * 8 + 8 + 3 * 8 + 3 * 8 + 6 * 8;
  const std::size_t blockBytes = 8 + (8 + 3) + 8;  // one backend, "cpu"
  std::uint64_t backends;
  std::memcpy(&backends, bytes.data() + header + block, 8);
  ASSERT_EQ(backends, 1u) << "the per-backend block is not where the format puts it";
  const std::string payload4 = bytes.substr(header, length);
  const std::string payload3 = payload4.substr(0, block) + payload4.substr(block + blockBytes);
  {
    const densus::Checkpoint loaded = densus::readCheckpoint(written("three.bin", 3, payload3, 14695981039346656037ull).string());
    EXPECT_TRUE(loaded.totals.wallSecondsByBackend.empty()) << "version 3: no backend's account";
    EXPECT_EQ(loaded.totals.wallSeconds, 2.5);
    EXPECT_EQ(loaded.totals.lastGammaDot, 0.5);
    EXPECT_EQ(loaded.strainTraversed, 0.75);
  }
  // Version 3 ends with the jamming marks (their count, 0 here), the directed strain, the
  // reversal strain and the oscillation's state (none: its count 0), 32 bytes that versions 1
  // and 2 lack.
  constexpr std::size_t version3Tail = 8 + 8 + 8 + 8;

  // As version 2 wrote it: no jamming marks, and its stress control had no reversals.
  {
    const std::string payload = payload3.substr(0, payload3.size() - version3Tail);
    const densus::Checkpoint loaded = densus::readCheckpoint(written("two.bin", 2, payload, 14695981039346656037ull).string());
    EXPECT_EQ(loaded.strainTraversed, 0.75);
    EXPECT_TRUE(loaded.jamming.time.empty());
    EXPECT_EQ(loaded.strainDirected, loaded.state.strain) << "version 2: the directed strain is the strain";
    EXPECT_EQ(loaded.reversalStrain, 0.0);
    EXPECT_TRUE(loaded.oscillation.empty());
  }

  // As version 1 wrote it: no strain traversed, the old basis.
  const std::string payload = payload3.substr(0, payload3.size() - version3Tail - 8);
  const fs::path oldPath = written("old.bin", 1, payload, 1469598103934665603ull);
  const densus::Checkpoint loaded = densus::readCheckpoint(oldPath.string());
  EXPECT_EQ(loaded.state.strain, 0.25);
  EXPECT_EQ(loaded.strainTraversed, 0.25) << "version 1: the strain traversed is |strain|";
  // A version-1 file hashed with the proper basis is corrupted (hashes are not mixed up).
  std::string mixed = readText(oldPath);
  const std::uint64_t wrong = fnv1aWithBasis(payload, 14695981039346656037ull);
  std::memcpy(mixed.data() + mixed.size() - 8, &wrong, 8);
  std::ofstream(oldPath, std::ios::binary | std::ios::trunc) << mixed;
  EXPECT_THROW(densus::readCheckpoint(oldPath.string()), densus::InputError);
}

// ---------------------------------------------------------------------------------------------
// Errors that were not reported as input errors.

// Too few particles for the interaction range: `densus check` and `densus run` refuse it naming
// particles.count and the smallest count that fits (before: exit 1 deep in the pair search).
TEST_F(FaultInjection, BoxTooSmallForTheInteractionRangeIsAnInputError) {
  for (const char* count : {"2", "20"}) {
    const fs::path out = dir_ / "out";
    const Result check = runDensus({"check", smallScene(), "--set", std::string("particles.count=") + count}, log());
    EXPECT_EQ(check.code, 2) << check.output;
    EXPECT_NE(check.output.find(std::string("particles.count = ") + count + ": too few particles"), std::string::npos)
        << check.output;
    EXPECT_NE(check.output.find("particles.count >= 25"), std::string::npos) << check.output;
    const Result run = runDensus({"run", smallScene(), "--set", std::string("particles.count=") + count, "--out", out.string()}, log());
    EXPECT_EQ(run.code, 2) << run.output;
    EXPECT_FALSE(fs::exists(out));
  }
  EXPECT_EQ(runDensus({"check", smallScene(), "--set", "particles.count=25"}, log()).code, 0);
  // A configuration whose particles are too large for its box: the file is named, nothing written.
  std::ofstream(dir_ / "huge.conf") << "2 50 50 50 0\n1 1 1 1000 -1\n20 20 20 1 -1\n";
  const fs::path out = dir_ / "out";
  const Result r = runDensus({"run", smallScene(), "--set", "particles.configuration=" + (dir_ / "huge.conf").string(),
                              "--out", out.string()}, log());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("huge.conf: box side 50 a is too small for particles of radius up to 1000"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out));
}

// A sweep point too small for its range fails at validation: nothing of the sweep is written.
TEST_F(FaultInjection, SweepPointWithTooSmallABoxFailsValidation) {
  const std::string base = smallScene();
  const fs::path sweep = dir_ / "sweep.toml";
  std::ofstream(sweep) << "[sweep]\nname = \"tiny\"\nbase = \"" << base << "\"\n[sweep.vary]\n\"particles.count\" = [100, 10]\n";
  const Result r = runDensus({"sweep", sweep.string(), "--out", (dir_ / "runs").string()}, log());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("particles.count = 10: too few particles"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "runs" / "tiny"));
}

// Files that are not scenes: a device (/dev/zero read for ever), a file too large, random bytes
// (their message quotes no raw byte), a symbolic-link loop as --out, --threads -1.
TEST_F(FaultInjection, NonRegularHugeAndRandomInputsGetClearMessages) {
  const fs::path out = dir_ / "out";
  auto expectRefused = [&](const std::vector<std::string>& args, const std::string& mention) {
    const Result r = runDensus(args, log(), RLIM_INFINITY, 30);
    EXPECT_EQ(r.code, 2) << mention << ": " << r.output;
    EXPECT_NE(r.output.find(mention), std::string::npos) << r.output;
    for (char c : r.output) {
      const auto byte = static_cast<unsigned char>(c);
      EXPECT_TRUE(byte == '\n' || (byte >= 0x20 && byte < 0x7f)) << "raw byte " << int(byte) << " in: " << mention;
      if (!(byte == '\n' || (byte >= 0x20 && byte < 0x7f))) break;
    }
    EXPECT_LT(r.output.size(), 600u) << r.output;
    EXPECT_FALSE(fs::exists(out));
  };
  expectRefused({"run", "/dev/zero", "--out", out.string()}, "/dev/zero: not a regular file");
  expectRefused({"check", "/dev/zero"}, "/dev/zero: not a regular file");
  const fs::path big = dir_ / "big.toml";
  {
    std::ofstream f(big);
    f << "# a large file\n" << std::string(5u << 20, '#') << "\n";
  }
  expectRefused({"run", big.string(), "--out", out.string()}, "big.toml: 5242896 bytes; a scene file has at most");
  std::mt19937 rng(7);
  std::string bytes(3000, '\0');
  for (char& c : bytes) c = static_cast<char>(rng() & 0xff);
  std::ofstream(dir_ / "random.toml", std::ios::binary) << bytes;
  expectRefused({"run", (dir_ / "random.toml").string(), "--out", out.string()}, "random.toml");
  // A header whose fields are random bytes without spaces: the excerpt is short and escaped.
  std::string token;
  for (int k = 0; k < 500; ++k) token += static_cast<char>(0x80 + (rng() % 0x7f));
  std::ofstream(dir_ / "random.conf", std::ios::binary) << token << " 10 10 10 0\n";
  expectRefused({"run", smallScene(), "--set", "particles.configuration=" + (dir_ / "random.conf").string(), "--out",
                 out.string()},
                "random.conf:1: header: N = '\\x");
  expectRefused({"run", "--resume", "/dev/zero"}, "--resume /dev/zero: not a directory");
  fs::create_symlink(dir_ / "loopB", dir_ / "loopA");
  fs::create_symlink(dir_ / "loopA", dir_ / "loopB");
  const Result loop = runDensus({"run", smallScene(), "--out", (dir_ / "loopA" / "out").string()}, log());
  EXPECT_EQ(loop.code, 2) << loop.output;
  EXPECT_NE(loop.output.find("cannot use this path (Too many levels of symbolic links)"), std::string::npos) << loop.output;
  expectRefused({"run", smallScene(), "--threads", "-1", "--out", out.string()}, "--threads: -1: must be an integer >= 0");
}

// Memory that runs out. The run under an address-space limit (`ulimit -v`), from a fork so that
// the limit is the child's: its exit code and what it printed.
static std::pair<int, std::string> runUnderAddressSpaceLimit(rlim_t bytes, const std::string& scene,
                                                             const std::vector<std::string>& sets,
                                                             const fs::path& out, const fs::path& logFile) {
  std::vector<std::string> args{DENSUS_BINARY, "run", scene};
  for (const std::string& set : sets) args.insert(args.end(), {"--set", set});
  args.insert(args.end(), {"--out", out.string()});
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const rlimit limit{bytes, bytes};
    ::setrlimit(RLIMIT_AS, &limit);
    ::setenv("OMP_NUM_THREADS", "1", 1);
    std::FILE* f = std::freopen(logFile.c_str(), "w", stdout);
    if (f) ::dup2(::fileno(stdout), 2);
    ::execv(DENSUS_BINARY, argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, readText(logFile)};
}

// A count that cannot fit is refused before anything is built or written (it spent minutes
// placing particles, then met the kernel's out-of-memory killer or a bad_alloc).
TEST_F(FaultInjection, ParticlesThatCannotFitAreRefusedBeforeTheRunStarts) {
  const fs::path out = dir_ / "out";
  const auto [code, output] = runUnderAddressSpaceLimit(1u << 30, smallScene(), {"particles.count=20000000"}, out, log());
  EXPECT_EQ(code, 2) << output;
  EXPECT_NE(output.find("particles.count = 20000000: 2e+07 particles need at least 40 GB on the CPU backend"),
            std::string::npos) << output;
  EXPECT_NE(output.find("this process may use 1.07 GB (the address-space limit, ulimit -v)"), std::string::npos)
      << output;
  EXPECT_FALSE(fs::exists(out));
#ifdef DENSUS_HAVE_CUDA
  // A GPU run is placed and relaxed on the host first: its host share is checked, before the card
  // is asked for (so also where no card is).
  const auto [cudaCode, cudaOutput] = runUnderAddressSpaceLimit(
      1u << 30, smallScene(), {"particles.count=20000000", "backend.name=cuda"}, out, log());
  EXPECT_EQ(cudaCode, 2) << cudaOutput;
  EXPECT_NE(cudaOutput.find("2e+07 particles need at least 4 GB of host memory with the cuda backend"),
            std::string::npos) << cudaOutput;
  EXPECT_FALSE(fs::exists(out));
#endif
}

// One that passes the check but still cannot get its memory: one line saying how many particles
// need about how much, exit 1, not "std::bad_alloc".
TEST_F(FaultInjection, OutOfMemorySaysHowMuchTheParticlesNeed) {
  const fs::path out = dir_ / "out";
  // 5e4 spheres: at least 0.1 GB by the check, about 0.2 GB in fact; the limit is 150 MB.
  const auto [code, output] = runUnderAddressSpaceLimit(150u << 20, smallScene(), {"particles.count=50000"}, out, log());
  EXPECT_EQ(code, 1) << output;
  EXPECT_NE(output.find("out of memory: 5e+04 particles need about 0.2 GB"), std::string::npos) << output;
  EXPECT_EQ(output.find("bad_alloc"), std::string::npos) << output;
}

// A dilute scene's box is vast (100 spheres at phi = 1e-8: 3950 a a side, 1.5·10^9 cells of the
// interaction's width): its pair searches take memory by the particles, not by the volume, so
// it runs within 256 MB (it was out of memory, its message blaming the particles).
TEST_F(FaultInjection, ADiluteSceneRunsInTheMemoryOfItsParticles) {
  const fs::path out = dir_ / "out";
  const auto [code, output] = runUnderAddressSpaceLimit(
      256u << 20, smallScene(), {"particles.phi=1e-8", "integrator.end_strain=0.02"}, out, log());
  EXPECT_EQ(code, 0) << output;
  EXPECT_TRUE(fs::exists(out / "summary.json")) << output;
}

// ---------------------------------------------------------------------------------------------
// Metadata.

// A run from a configuration records the configuration's N and phi (not the scene's unused
// particles.count and particles.phi) in /parameters and summary.json.
TEST_F(FaultInjection, ConfigurationRunRecordsTheParticlesItUsed) {
  const fs::path first = dir_ / "first";
  ASSERT_EQ(runDensus({"run", smallScene(), "--out", first.string()}, log()).code, 0);
  const fs::path out = dir_ / "out";
  const Result r = runDensus({"run", smallScene(), "--set", "particles.configuration=" + (first / "final.conf").string(),
                              "--set", "particles.count=5000", "--set", "particles.phi=0.3", "--out", out.string()},
                             log());
  ASSERT_EQ(r.code, 0) << r.output;
  const densus::Scene recorded = densus::parseScene(densus::testing::recordedSceneToml(out / "trajectory.h5"));
  EXPECT_EQ(recorded.particles.count, 100);
  EXPECT_NEAR(recorded.particles.phi, 0.45, 1e-9);
  EXPECT_EQ(summaryValue(out, "particles"), 100);
  EXPECT_NEAR(summaryValue(out, "phi"), 0.45, 1e-9);
}

// An effect that is off is absent from summary.json (as the README says), not listed with 0.
TEST_F(FaultInjection, EffectThatIsOffIsAbsentFromTheSummary) {
  const fs::path out = dir_ / "out";
  ASSERT_EQ(runDensus({"run", smallScene(), "--set", "repulsion.enabled=false", "--out", out.string()}, log()).code, 0);
  const std::string summary = readText(out / "summary.json");
  EXPECT_EQ(summary.find("\"repulsion\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"lubrication\""), std::string::npos) << summary;
  const std::string readme = readText(fs::path(DENSUS_SOURCE_DIR) / "README.md");
  EXPECT_NE(readme.find("absent from `summary.json`"), std::string::npos);
  EXPECT_EQ(readme.find("shows zero calls"), std::string::npos);
}

// Every default in docs/scenes.md is the default the code has (solver.tolerance said 1e-6).
TEST(SceneDocs, DefaultsInTheReferenceAreTheCodes) {
  const std::string doc = readText(fs::path(DENSUS_SOURCE_DIR) / "docs" / "scenes.md");
  const std::string resolved = densus::sceneToToml(densus::parseScene(""));
  std::istringstream lines(doc);
  std::string line, table;
  int compared = 0;
  for (std::getline(lines, line); lines; std::getline(lines, line)) {
    if (line.rfind("### `[", 0) == 0) {
      table = line.substr(6, line.find(']') - 6);
      continue;
    }
    if (line.rfind("#", 0) == 0) {  // another heading: its tables are not a scene table's fields
      table.clear();
      continue;
    }
    if (table.empty() || table == "[stages" || line.rfind("| `", 0) != 0) continue;
    // | `key` | type | `default` | ...
    std::vector<std::string> cells;
    for (std::size_t a = 1, b; (b = line.find('|', a)) != std::string::npos; a = b + 1) cells.push_back(line.substr(a, b - a));
    if (cells.size() < 3) continue;
    auto unquote = [](std::string s) {
      const auto a = s.find('`'), b = s.rfind('`');
      return a == std::string::npos || a == b ? std::string() : s.substr(a + 1, b - a - 1);
    };
    const std::string key = unquote(cells[0]);
    const std::string documented = unquote(cells[2]);
    if (key.empty() || documented.empty()) continue;
    const std::string::size_type t = resolved.find("\n[" + table + "]\n");
    ASSERT_NE(t, std::string::npos) << table;
    const auto k = resolved.find("\n" + key + " = ", t);
    ASSERT_NE(k, std::string::npos) << table << "." << key;
    const std::string actual = resolved.substr(k + key.size() + 4, resolved.find('\n', k + 1) - (k + key.size() + 4));
    char* end = nullptr;
    const double d = std::strtod(documented.c_str(), &end);
    if (end && *end == '\0' && !documented.empty())
      EXPECT_DOUBLE_EQ(d, std::stod(actual)) << table << "." << key << ": docs " << documented << ", code " << actual;
    else
      EXPECT_EQ(documented, actual) << table << "." << key;
    ++compared;
  }
  EXPECT_GT(compared, 40);
}

// ---------------------------------------------------------------------------------------------
// Signals at random moments, twice (to the process and then to its group, as `timeout` and job
// schedulers do), during checkpoints too: every time exit 4 with a readable checkpoint and an
// "interrupted" summary, and the resumed run completes.

namespace {
// One stopped run: SIGTERM to the process, then to its group, `delay` seconds after the start.
void stopTwiceAndResume(const fs::path& dir, const std::string& sceneFile, double delay, int index) {
  const fs::path out = dir / ("run" + std::to_string(index));
  Child child({"run", sceneFile, "--out", out.string()}, dir / ("run" + std::to_string(index) + ".log"));
  ASSERT_TRUE(waitFor(out / "trajectory.h5", 60));
  std::this_thread::sleep_for(std::chrono::duration<double>(delay));
  child.signal(SIGTERM);
  child.signalGroup(SIGTERM);
  const Result r = child.wait(60);
  if (r.code == 0) return;  // it had finished before the signal: nothing to check
  ASSERT_EQ(r.signal, 0) << "killed by the repeated signal, delay " << delay << ": " << r.output;
  ASSERT_EQ(r.code, 4) << "delay " << delay << ": " << r.output;
  EXPECT_NO_THROW(densus::readCheckpoint((out / "checkpoint.bin").string())) << "delay " << delay;
  EXPECT_NE(readText(out / "summary.json").find("\"status\": \"interrupted\""), std::string::npos);
  EXPECT_GE(trajectoryRecords(out / "trajectory.h5"), 0);
  const Result resumed = runDensus({"run", "--resume", out.string()}, dir / "resume.log", RLIM_INFINITY, 60);
  EXPECT_EQ(resumed.code, 0) << "delay " << delay << ": " << resumed.output;
}
}  // namespace

TEST_F(FaultInjection, RepeatedStopSignalToTheGroupStillWritesTheCheckpoint) {
  // Checkpoints every 0.002 strain (about every step): the signals often land during one.
  const std::string sceneFile = smallScene("checkpoint_interval = 0.002\n", 0.04);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> delay(0.0, 0.15);
  for (int k = 0; k < 4; ++k) stopTwiceAndResume(dir_, sceneFile, delay(rng), k);
}

// The run under GNU timeout (--preserve-status: timeout exits with the run's own code).
TEST_F(FaultInjection, RunUnderTimeoutStopsWithACheckpoint) {
  if (std::system("timeout --version > /dev/null 2>&1") != 0) GTEST_SKIP() << "no GNU timeout";
  const fs::path out = dir_ / "out";
  const std::string cmd = "OMP_NUM_THREADS=1 timeout --preserve-status 0.3 " + std::string(DENSUS_BINARY) + " run " +
                          smallScene("checkpoint_interval = 0.002\n", 5.0) + " --out " + out.string() + " > " +
                          log().string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status)) << readText(log());
  EXPECT_EQ(WEXITSTATUS(status), 4) << readText(log());
  EXPECT_NO_THROW(densus::readCheckpoint((out / "checkpoint.bin").string()));
  EXPECT_NE(readText(out / "summary.json").find("\"status\": \"interrupted\""), std::string::npos);
}

// A relaxation that would take a minute (2·10^4 spheres beyond jamming, φ = 0.66: 25 000
// iterations before it is found trapped) ends at the first signal (it read none, and ran to its
// end or its failure), exit 4, the run directory not made: nothing exists yet to continue from.
TEST_F(FaultInjection, StopSignalDuringTheInitialRelaxationEndsItAndWritesNothing) {
  if (std::system("timeout --version > /dev/null 2>&1") != 0) GTEST_SKIP() << "no GNU timeout";
  const fs::path out = dir_ / "out";
  const auto started = std::chrono::steady_clock::now();
  const std::string cmd = "OMP_NUM_THREADS=1 timeout --preserve-status 0.5 " + std::string(DENSUS_BINARY) + " run " +
                          smallScene() + " --set particles.count=20000 --set particles.phi=0.66 --out " +
                          out.string() + " > " + log().string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  ASSERT_TRUE(WIFEXITED(status)) << readText(log());
  EXPECT_EQ(WEXITSTATUS(status), 4) << readText(log());
  EXPECT_NE(readText(log()).find("densus: stopped by a signal during the initial relaxation (iteration "),
            std::string::npos) << readText(log());
  EXPECT_LT(seconds, 30.0) << "the signal was not read while relaxing";
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(FaultInjectionLong, RepeatedStopSignalsAtManyRandomMoments) {
  const std::string sceneFile = smallScene("checkpoint_interval = 0.002\n", 0.1);
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> delay(0.0, 0.6);
  for (int k = 0; k < 30; ++k) stopTwiceAndResume(dir_, sceneFile, delay(rng), k);
}

// ---------------------------------------------------------------------------------------------
// Write failures at each kind of write besides the trajectory.

// A checkpoint that cannot be written (a file-size limit below its size, in a child process):
// an error naming the file, and the previous checkpoint intact.
TEST_F(FaultInjection, CheckpointWriteFailureKeepsThePreviousCheckpoint) {
  const fs::path path = dir_ / "checkpoint.bin";
  densus::Checkpoint small = sampleCheckpoint();
  densus::writeCheckpoint(path.string(), small);
  const std::string before = readText(path);
  densus::Checkpoint large = sampleCheckpoint();
  large.solution.assign(24, 0.5);
  large.sceneToml = std::string(64 * 1024, '#');
  const pid_t pid = ::fork();
  if (pid == 0) {
    const rlimit limit{16 * 1024, 16 * 1024};
    ::setrlimit(RLIMIT_FSIZE, &limit);
    ::signal(SIGXFSZ, SIG_IGN);
    try {
      densus::writeCheckpoint(path.string(), large);
      ::_exit(10);  // written: the limit did not work
    } catch (const std::exception& e) {
      ::_exit(std::string(e.what()).find("checkpoint.bin") != std::string::npos ? 0 : 11);
    }
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "10: written despite the limit; 11: the message names no file";
  EXPECT_EQ(readText(path), before);
  EXPECT_EQ(densus::readCheckpoint(path.string()).strainTraversed, 0.75);
  int temporaries = 0;
  for (const auto& e : fs::directory_iterator(dir_)) temporaries += e.path().filename() != "checkpoint.bin";
  EXPECT_EQ(temporaries, 0) << "no temporary file left";
}

// summary.json and final.conf that cannot be written (a directory stands where they go, made
// while the run is going): exit 1 naming the file, the checkpoint readable, and once the
// obstacle is gone the run resumes and completes.
TEST_F(FaultInjection, SummaryAndFinalConfigurationWriteFailuresLeaveAResumableRun) {
  for (const char* name : {"summary.json", "final.conf"}) {
    const fs::path out = dir_ / (std::string("out_") + name);
    const bool stopIt = std::string(name) == "summary.json";  // written at a stop; final.conf at the end
    Child child({"run", smallScene("checkpoint_interval = 0.002\n", stopIt ? 0.2 : 0.03), "--out", out.string()},
                log(std::string(name) + ".log"));
    ASSERT_TRUE(waitFor(out / "trajectory.h5"));
    fs::create_directories(out / name / "obstacle");
    ASSERT_TRUE(waitFor(out / "checkpoint.bin"));
    if (stopIt) child.signal(SIGTERM);
    const Result r = child.wait(60);
    EXPECT_EQ(r.code, 1) << name << ": " << r.output;
    EXPECT_NE(r.output.find(name), std::string::npos) << r.output;
    EXPECT_NO_THROW(densus::readCheckpoint((out / "checkpoint.bin").string())) << name;
    EXPECT_GE(trajectoryRecords(out / "trajectory.h5"), 0) << name;
    fs::remove_all(out / name);
    const Result resumed = runDensus({"run", "--resume", out.string()}, log("resume.log"), RLIM_INFINITY, 60);
    EXPECT_EQ(resumed.code, 0) << name << ": " << resumed.output;
    EXPECT_TRUE(fs::is_regular_file(out / "final.conf")) << name;
    EXPECT_NE(readText(out / "summary.json").find("\"status\": \"completed\""), std::string::npos) << name;
  }
}

// ---------------------------------------------------------------------------------------------
// Malformed inputs generated at random (seeded) from valid ones: scenes from the resolved
// default scene, configurations from a run's final.conf. Every one is refused with exit 2 and
// one printable line, or accepted; never a crash, a hang or another exit code.

namespace {
const char* const kJunk[] = {"-1", "0", "1e308", "-1e308", "nan", "inf", "\"text\"", "true", "[1, 2]", "{a = 1}",
                             "2147483648", "1e-300", "\"\"", "0.0", "-0", "99999999999999999999", "=", "\"\\u0000\""};

std::string mutateScene(const std::string& scene, std::mt19937& rng) {
  std::vector<std::string> lines;
  std::istringstream in(scene);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  std::vector<std::size_t> values;
  for (std::size_t k = 0; k < lines.size(); ++k)
    if (lines[k].find(" = ") != std::string::npos) values.push_back(k);
  const int edits = 1 + static_cast<int>(rng() % 3);
  for (int e = 0; e < edits; ++e) {
    std::string& line = lines[values[rng() % values.size()]];
    switch (rng() % 4) {
      case 0:
      case 1:
        line = line.substr(0, line.find(" = ") + 3) + kJunk[rng() % (sizeof kJunk / sizeof *kJunk)];
        break;
      case 2:
        if (!line.empty()) line.erase(rng() % line.size(), 1);
        break;
      default:
        line.insert(line.begin() + static_cast<long>(rng() % (line.size() + 1)), static_cast<char>(rng() % 256));
    }
  }
  std::string out;
  for (const std::string& line : lines) out += line + "\n";
  return out;
}

std::string mutateConfiguration(const std::string& conf, std::mt19937& rng) {
  std::string out = conf;
  const int edits = 1 + static_cast<int>(rng() % 4);
  for (int e = 0; e < edits && !out.empty(); ++e) {
    const std::size_t at = rng() % out.size();
    switch (rng() % 4) {
      case 0: out.erase(at, 1 + rng() % 20); break;
      case 1: out.insert(at, kJunk[rng() % (sizeof kJunk / sizeof *kJunk)]); break;
      case 2: out[at] = static_cast<char>(rng() % 256); break;
      default: out.resize(at); break;  // truncated
    }
  }
  return out;
}

void expectRefusedOrAccepted(const Result& r, const std::string& what) {
  ASSERT_EQ(r.signal, 0) << what << ": crashed: " << r.output;
  ASSERT_TRUE(r.code == 0 || r.code == 2) << what << ": exit " << r.code << ": " << r.output;
  if (r.code == 2) {
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << what << ": " << r.output;
    for (char c : r.output)
      if (!(c == '\n' || (static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f))) {
        ADD_FAILURE() << what << ": raw byte " << int(static_cast<unsigned char>(c)) << " in: " << r.output;
        break;
      }
  }
}

void checkRandomScenes(const fs::path& dir, int count, unsigned seed) {
  std::mt19937 rng(seed);
  const std::string valid = densus::sceneToToml(densus::parseScene("[particles]\ncount = 100\n"));
  int refused = 0;
  for (int k = 0; k < count; ++k) {
    const fs::path file = dir / "mutated.toml";
    const std::string text = mutateScene(valid, rng);
    std::ofstream(file, std::ios::binary | std::ios::trunc) << text;
    const Result r = runDensus({"check", file.string()}, dir / "check.log", RLIM_INFINITY, 20);
    expectRefusedOrAccepted(r, "scene " + std::to_string(k) + ":\n" + text);
    refused += r.code == 2;
  }
  EXPECT_GT(refused, count / 4) << "the mutations must produce bad input";
}

void checkRandomConfigurations(const fs::path& dir, const std::string& sceneFile, int count, unsigned seed) {
  const fs::path first = dir / "first";
  ASSERT_EQ(runDensus({"run", sceneFile, "--out", first.string()}, dir / "first.log").code, 0);
  const std::string valid = readText(first / "final.conf");
  std::mt19937 rng(seed);
  int refused = 0;
  for (int k = 0; k < count; ++k) {
    const fs::path conf = dir / "mutated.conf";
    std::ofstream(conf, std::ios::binary | std::ios::trunc) << mutateConfiguration(valid, rng);
    const fs::path out = dir / "out";
    fs::remove_all(out);
    const Result r = runDensus({"run", sceneFile, "--set", "particles.configuration=" + conf.string(), "--set",
                                "integrator.end_strain=0.004", "--out", out.string()},
                               dir / "run.log", RLIM_INFINITY, 60);
    expectRefusedOrAccepted(r, "configuration " + std::to_string(k));
    if (r.code == 2) EXPECT_FALSE(fs::exists(out)) << "configuration " << k << ": bad input wrote " << out;
    refused += r.code == 2;
  }
  EXPECT_GT(refused, count / 4);
}
}  // namespace

TEST_F(FaultInjection, RandomlyMalformedScenesAreRefusedCleanly) { checkRandomScenes(dir_, 40, 21); }
TEST_F(FaultInjection, RandomlyMalformedConfigurationsAreRefusedCleanly) {
  checkRandomConfigurations(dir_, smallScene(), 15, 22);
}
TEST_F(FaultInjectionLong, ManyRandomlyMalformedScenesAndConfigurations) {
  checkRandomScenes(dir_, 600, 31);
  checkRandomConfigurations(dir_, smallScene(), 150, 32);
}

// Concurrent commands at random: several runs and resumes started on one directory at once;
// at most one of them writes at a time, and the directory holds a readable run at the end.
namespace {
void raceOnOneDirectory(const fs::path& dir, const std::string& sceneFile, int rounds, unsigned seed) {
  std::mt19937 rng(seed);
  const fs::path out = dir / "out";
  for (int round = 0; round < rounds; ++round) {
    fs::remove_all(out);
    std::vector<std::unique_ptr<Child>> children;
    const int n = 2 + static_cast<int>(rng() % 3);
    for (int k = 0; k < n; ++k) {
      std::vector<std::string> args = {"run", sceneFile, "--out", out.string()};
      if (rng() % 2) args.push_back("--force");
      children.push_back(std::make_unique<Child>(args, dir / ("race" + std::to_string(k) + ".log")));
      std::this_thread::sleep_for(std::chrono::milliseconds(rng() % 30));
    }
    int completed = 0;
    for (auto& c : children) {
      const Result r = c->wait(60);
      ASSERT_EQ(r.signal, 0) << r.output;
      ASSERT_TRUE(r.code == 0 || r.code == 2) << r.output;
      if (r.code == 2)
        EXPECT_TRUE(r.output.find("is in use by ") != std::string::npos ||
                    r.output.find("already holds a run") != std::string::npos ||
                    r.output.find("already exists") != std::string::npos)
            << r.output;
      completed += r.code == 0;
    }
    EXPECT_GE(completed, 1) << "round " << round;
    EXPECT_GT(trajectoryRecords(out / "trajectory.h5"), 0) << "round " << round;
    EXPECT_NE(readText(out / "summary.json").find("\"status\": \"completed\""), std::string::npos) << "round " << round;
    EXPECT_TRUE(fs::is_regular_file(out / "final.conf")) << "round " << round;
    EXPECT_FALSE(fs::exists(out / densus::kLockFile));
  }
}
}  // namespace

TEST_F(FaultInjection, ConcurrentRunsOnOneDirectoryNeverWriteTogether) { raceOnOneDirectory(dir_, smallScene(), 3, 41); }
TEST_F(FaultInjectionLong, ManyConcurrentRunsOnOneDirectory) { raceOnOneDirectory(dir_, smallScene(), 30, 42); }

// A sweep whose point is being run by another process (here a `densus run` in the point's
// directory): the sweep sees the live run's lock and leaves the point alone, naming the holder;
// it neither restarts it (which would truncate the point's run.log) nor counts it as failed, and
// the live run is unharmed.
TEST_F(FaultInjection, SweepPointInUseByAnotherProcessIsLeftAlone) {
  const std::string base = smallScene("checkpoint_interval = 0.005\n", 5.0);
  const fs::path sweep = dir_ / "sweep.toml";
  std::ofstream(sweep) << "[sweep]\nname = \"busy\"\nbase = \"" << base << "\"\n[sweep.vary]\n\"particles.seed\" = [1]\n";
  ASSERT_EQ(runDensus({"sweep", sweep.string(), "--out", (dir_ / "runs").string(), "--slurm"}, log()).code, 0);
  const fs::path point = dir_ / "runs" / "busy" / "000_seed=1";
  ASSERT_TRUE(fs::exists(point / "scene.toml"));
  Child live({"run", (point / "scene.toml").string(), "--out", point.string()}, log("live.log"));
  ASSERT_TRUE(waitFor(point / "checkpoint.bin")) << readText(log("live.log"));
  std::ofstream(point / "run.log") << "the live run's log\n";
  const Result r = runDensus({"sweep", sweep.string(), "--out", (dir_ / "runs").string()}, log("sweep.log"));
  EXPECT_EQ(r.code, 4) << r.output;  // not finished, nothing failed
  EXPECT_NE(r.output.find("running in another process (densus pid " + std::to_string(live.pid())), std::string::npos)
      << r.output;
  EXPECT_EQ(readText(point / "run.log"), "the live run's log\n") << r.output;
  EXPECT_TRUE(live.running());
  live.signal(SIGTERM);
  EXPECT_EQ(live.wait().code, 4);
  EXPECT_GE(trajectoryRecords(point / "trajectory.h5"), 0);
}
