#include "memory_budget.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>

namespace densus {
namespace {

// A byte count from a cgroup file ("max", a number, or absent); 0 when there is no limit.
double cgroupLimit(const char* path) {
  std::ifstream in(path);
  std::string text;
  if (!(in >> text) || text == "max") return 0;
  try {
    const double bytes = std::stod(text);
    return bytes > 0 && bytes < 1e18 ? bytes : 0;  // v1 says "no limit" with about 2^63
  } catch (const std::exception&) {
    return 0;
  }
}

void takeSmaller(MemoryLimit& limit, double bytes, const char* source) {
  if (bytes > 0 && (limit.bytes == 0 || bytes < limit.bytes)) limit = {bytes, source};
}

std::string gigabytes(double bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g GB", bytes / 1e9);
  return text;
}

}  // namespace

double spheresOfScene(const Scene& scene) {
  return static_cast<double>(scene.particles.count) * (scene.particles.shape == "dimer" ? 2 : 1);
}

MemoryLimit processMemoryLimit() {
  MemoryLimit limit;
  const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGESIZE);
  if (pages > 0 && pageSize > 0) takeSmaller(limit, static_cast<double>(pages) * pageSize, "physical memory");
  takeSmaller(limit, cgroupLimit("/sys/fs/cgroup/memory.max"), "the control group's memory.max");
  takeSmaller(limit, cgroupLimit("/sys/fs/cgroup/memory/memory.limit_in_bytes"), "the control group's memory limit");
  rlimit as{};
  if (::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY)
    takeSmaller(limit, static_cast<double>(as.rlim_cur), "the address-space limit, ulimit -v");
  return limit;
}

void checkParticlesFitInMemory(double particles, const std::string& backend, const MemoryLimit& limit,
                               const std::string& what) {
  if (limit.bytes <= 0) return;
  const bool cpu = backend == "cpu";
  const double perParticle = cpu ? kLeastBytesPerParticleCpu : kLeastHostBytesPerParticle;
  const double least = particles * perParticle;
  if (least <= limit.bytes) return;
  char count[32], each[32];
  std::snprintf(count, sizeof count, "%.4g", particles);
  std::snprintf(each, sizeof each, "%g kB each", perParticle / 1e3);
  const std::string where = cpu ? " on the CPU backend (" + std::string(each) + ")"
                                : " of host memory with the " + backend +
                                      " backend (placed and relaxed on the host before the card holds them, " +
                                      each + ")";
  throw InputError(what + ": " + count + " particles need at least " + gigabytes(least) + where +
                   ", and this process may use " + gigabytes(limit.bytes) + " (" + limit.source +
                   "); use fewer particles, or a machine or job with more memory");
}

}  // namespace densus
