#pragma once
// An advisory lock on a run directory, so that two processes never write one run at once (a
// resume or an overwrite of a live run). flock(2) on DIR/.densus.lock: the kernel drops the lock
// when its holder ends, however it ends, so a stale lock (holder gone, file left) is taken over
// without any check of pids. The file names the holder (pid, host, start time) for the message
// of the process that is refused. docs/output.md ("Locks").
#include <string>

namespace densus {

constexpr const char* kLockFile = ".densus.lock";

class RunDirectoryLock {
 public:
  // Takes the lock on the existing directory `dir`, or throws RunDirectoryError (Problem::InUse)
  // naming the directory and the holder. Never blocks. `resume`: for the message only.
  RunDirectoryLock(const std::string& dir, bool resume);
  ~RunDirectoryLock();  // removes the lock file and releases the lock
  RunDirectoryLock(const RunDirectoryLock&) = delete;
  RunDirectoryLock& operator=(const RunDirectoryLock&) = delete;

  // What the lock file said before this process took it over ("" when there was none): a stale
  // lock of a holder that ended without releasing it.
  const std::string& previousHolder() const { return previous_; }

 private:
  std::string path_;
  int fd_ = -1;
  std::string previous_;
};

// Who holds the lock on `dir` now, as the lock file says ("" when nobody holds it).
std::string runDirectoryHolder(const std::string& dir);

}  // namespace densus
