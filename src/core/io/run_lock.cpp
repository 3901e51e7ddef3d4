#include "run_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "../simulation.hpp"

namespace densus {
namespace {

std::string readAll(int fd) {
  std::string text;
  char buffer[256];
  if (::lseek(fd, 0, SEEK_SET) < 0) return text;
  ssize_t n;
  while ((n = ::read(fd, buffer, sizeof buffer)) > 0 && text.size() < 1024) text.append(buffer, n);
  while (!text.empty() && (text.back() == '\n' || text.back() == '\0')) text.pop_back();
  return text;
}

std::string describeHolder(const std::string& text) {
  return text.empty() ? "another densus process (it has not written its name yet)" : text;
}

std::string thisHolder() {
  char host[256] = "unknown host";
  ::gethostname(host, sizeof host - 1);
  host[sizeof host - 1] = '\0';
  char when[64] = "";
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return "densus pid " + std::to_string(::getpid()) + " on " + host + " since " + when;
}

}  // namespace

RunDirectoryLock::RunDirectoryLock(const std::string& dir, bool resume)
    : path_((std::filesystem::path(dir) / kLockFile).string()) {
  const auto use = resume ? RunDirectoryError::Use::Resume : RunDirectoryError::Use::NewRun;
  auto inUse = [&](const std::string& holder) {
    return RunDirectoryError(use, dir, "is in use by " + describeHolder(holder) + " (lock " + path_ + ")",
                             RunDirectoryError::Problem::InUse);
  };
  // A holder that releases removes the file; one who opened the old file before may then lock
  // an unlinked inode. So after locking, the path must still be the locked file; else retry.
  for (int attempt = 0; attempt < 100; ++attempt) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0)
      throw RunDirectoryError(use, dir,
                              "cannot create the lock file " + path_ + " (" + std::strerror(errno) + ")");
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      // The holder writes its name just after it takes the lock: give it a moment.
      std::string holder = readAll(fd_);
      for (int wait = 0; holder.empty() && wait < 20; ++wait) {
        ::usleep(5000);
        holder = readAll(fd_);
      }
      ::close(fd_);
      fd_ = -1;
      if (error == EWOULDBLOCK)
        throw inUse(holder);
      throw RunDirectoryError(use, dir,
                              "cannot lock " + path_ + " (" + std::strerror(error) + ")");
    }
    struct stat locked {}, named {};
    if (::fstat(fd_, &locked) == 0 && ::stat(path_.c_str(), &named) == 0 &&
        locked.st_ino == named.st_ino && locked.st_dev == named.st_dev)
      break;
    ::close(fd_);
    fd_ = -1;
  }
  if (fd_ < 0) throw inUse("");
  previous_ = readAll(fd_);
  const std::string me = thisHolder() + "\n";
  if (::ftruncate(fd_, 0) == 0 && ::lseek(fd_, 0, SEEK_SET) == 0) {
    const ssize_t written = ::write(fd_, me.data(), me.size());
    (void)written;  // the name is for messages only; the lock holds without it
  }
}

RunDirectoryLock::~RunDirectoryLock() {
  if (fd_ < 0) return;
  ::unlink(path_.c_str());  // while still locked: nobody can lock this inode meanwhile
  ::close(fd_);             // releases the lock
}

std::string runDirectoryHolder(const std::string& dir) {
  const std::string path = (std::filesystem::path(dir) / kLockFile).string();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return "";
  std::string holder;
  if (::flock(fd, LOCK_SH | LOCK_NB) != 0 && errno == EWOULDBLOCK) holder = describeHolder(readAll(fd));
  ::close(fd);
  return holder;
}

}  // namespace densus
