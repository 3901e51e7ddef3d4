#include "host_threads.hpp"

#include <sched.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include "scene.hpp"

namespace densus {

int otherRunnableFromLoadavg(const std::string& text) {
  std::istringstream in(text);
  std::string a, b, c, runnable;
  if (!(in >> a >> b >> c >> runnable)) return -1;
  const auto slash = runnable.find('/');
  if (slash == std::string::npos || slash == 0) return -1;
  try {
    return std::max(0, std::stoi(runnable.substr(0, slash)) - 1);
  } catch (const std::exception&) {
    return -1;
  }
}

namespace {

int affinityCores() {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof(set), &set) == 0) return std::max(1, CPU_COUNT(&set));
  return std::max(1u, std::thread::hardware_concurrency());
}

// Median of five samples 10 ms apart: one sample can catch a short-lived task.
int sampleOtherRunnable() {
  std::vector<int> seen;
  for (int k = 0; k < 5; ++k) {
    std::ifstream in("/proc/loadavg");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const int others = otherRunnableFromLoadavg(text);
    if (others >= 0) seen.push_back(others);
    if (k < 4) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (seen.empty()) return 0;
  std::sort(seen.begin(), seen.end());
  return seen[seen.size() / 2];
}

}  // namespace

ThreadChoice defaultThreadCount() {
  ThreadChoice c;
  c.cores = affinityCores();
  if (const char* env = std::getenv("OMP_NUM_THREADS"); env != nullptr && *env != '\0') {
    char* end = nullptr;
    const long requested = std::strtol(env, &end, 10);  // "8" or the first of a list "8,2"
    const bool whole = end != env && (*end == '\0' || *end == ',' || std::isspace(static_cast<unsigned char>(*end)));
    if (!whole || requested < 1)  // "abc", "0": libgomp warns and the run went on on one thread
      throw InputError("OMP_NUM_THREADS=" + std::string(env) +
                       ": must be a whole number >= 1 (or a list such as 8,2, whose first number counts); set it so, "
                       "unset it, or set backend.threads");
    if (requested > kMaxThreads)
      throw InputError("OMP_NUM_THREADS=" + std::string(env) + ": at most " + std::to_string(kMaxThreads) +
                       " threads (set it lower, or set backend.threads)");
    c.threads = static_cast<int>(std::max(1L, requested));
    c.reason = "OMP_NUM_THREADS=" + std::string(env);
    return c;
  }
  c.otherRunnable = sampleOtherRunnable();
  c.threads = std::max(1, c.cores - c.otherRunnable);
  c.reason = std::to_string(c.cores) + " cores, " + std::to_string(c.otherRunnable) +
             " other running processes";
  return c;
}

}  // namespace densus
