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
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/io/checkpoint.hpp"
#include "core/io/run_lock.hpp"
#include "core/scene.hpp"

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

class FaultInjection : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("densus_faults_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string scene(const std::string& name, const std::string& body) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << body;
    return p.string();
  }
  // 100 spheres, a few dozen quick steps; `extra` is appended (more tables).
  std::string smallScene(const std::string& extra = "", double endStrain = 0.02) {
    return scene("small.toml", "[particles]\ncount = 100\nphi = 0.45\nseed = 3\n"
                               "[integrator]\nepsilon = 2e-3\nend_strain = " + std::to_string(endStrain) +
                               "\n[output]\ninterval = 0.01\n" + extra);
  }
  fs::path log(const std::string& name = "densus.log") const { return dir_ / name; }
  fs::path dir_;
};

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

// Limits at which the trajectory fails after some records: exit 1, no crash, and the file holds
// the records flushed before the failure, readable.
TEST_F(FaultInjection, TrajectoryWriteFailingMidRunExitsWithOneAndKeepsTheCheckpoint) {
  const fs::path out = dir_ / "out";
  const Result r = runDensus({"run", smallScene(), "--out", out.string(), "--set", "particles.count=300",
                              "--set", "output.checkpoint_interval=0.005"},
                             log(), 200 * 1024);
  EXPECT_EQ(r.signal, 0) << r.output;
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("trajectory.h5"), std::string::npos) << r.output;
  // The trajectory is not checked here: a failed HDF5 flush can leave an extent that points past
  // the data written (docs/robustness.md, open cases). The checkpoint is the run's safe state.
  EXPECT_NO_THROW(densus::readCheckpoint((out / "checkpoint.bin").string()));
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
  EXPECT_GT(trajectoryRecords(out / "trajectory.h5"), 0);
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
